"""Training checkpoints: writing one ``.pt`` file atomically, the RNG states for resuming, and
the weights file to ship.

The format (:class:`~goalgrasp.models.loading.Checkpoint`) and reading it
(:func:`~goalgrasp.models.loading.load_checkpoint`) live with the networks in
:mod:`goalgrasp.models.loading`, so inference never imports training code. Writes go to a
temporary file in the same folder and then ``os.replace`` it, so a kill mid-write leaves the
previous file whole.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalgrasp._atomic import atomic_path
from goalgrasp.models.loading import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    Checkpoint,
    load_checkpoint,
)

__all__ = [
    "capture_rng_state",
    "export_weights",
    "restore_rng_state",
    "save_checkpoint",
]


def capture_rng_state() -> dict[str, Any]:
    """Python, numpy and torch (CPU and CUDA) RNG states, in a ``weights_only``-safe form."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    state = {
        "python": random.getstate(),
        "numpy": [kind, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss),
                  float(gauss)],
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    kind, keys, pos, has_gauss, gauss = state["numpy"]
    np.random.set_state((kind, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(path: str | os.PathLike[str], checkpoint: Checkpoint) -> Path:
    """Write ``checkpoint`` to ``path`` atomically (temporary file, fsync, ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
               **{k: getattr(checkpoint, k) for k in Checkpoint.__dataclass_fields__}}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def export_weights(
    source: str | os.PathLike[str], destination: str | os.PathLike[str], half: bool = False
) -> Path:
    """Copy a checkpoint without its optimiser, scheduler and RNG states (a file to ship,
    about a third of a training checkpoint); ``load_checkpoint`` reads it the same way.

    ``half`` stores the floating-point weights as float16 (half the size again);
    ``load_state_dict`` casts them back to the model's float32 on loading."""
    ckpt = load_checkpoint(source)
    ckpt.optimizer_state = ckpt.scheduler_state = ckpt.rng_state = None
    if half:
        ckpt.model_state = {k: v.half() if v.is_floating_point() else v
                            for k, v in ckpt.model_state.items()}
    return save_checkpoint(destination, ckpt)
