"""Reading trained networks: the checkpoint format, its validation, and what loading a trained
network for inference needs (the checkpoint, its body model and BPS basis).

A checkpoint is a plain dict (no pickled classes; ``torch.load(weights_only=True)`` reads it)
with a format name and a schema version, holding what a network needs to be rebuilt and used
(its kind, config and weights, the body backend's name, the vertex-region indices and the BPS
basis it was trained with) and what training needs to resume (epoch, optimiser, scheduler,
RNG states, history, early-stopping state). Writing and resuming are training's
(:mod:`goalgrasp.train.checkpoint`); this module only reads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from goalgrasp.body import BodyModel, create_body
from goalgrasp.objects import BPSBasis

__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "Checkpoint",
    "check_body",
    "load_checkpoint",
    "load_trained",
]

CHECKPOINT_FORMAT = "goalgrasp-checkpoint"
CHECKPOINT_VERSION = 1


@dataclass
class Checkpoint:
    """Everything one checkpoint file holds.

    Attributes:
        kind: network kind, e.g. ``"gnet"``.
        model_config: the network's config as a plain dict.
        model_state: its ``state_dict``.
        body_model: body backend name the network was trained for (``"anny"``, ``"smplx"``).
        regions: the backend's vertex regions (``VertexRegions.to_dict()``) used in training.
        bps_points: (K, 3) BPS basis points, meters, or None.
        bps_radius: radius of the BPS ball, meters.
        epoch: last finished epoch (0-based; -1 before the first).
        optimizer_state, scheduler_state: for resuming, or None.
        rng_state: :func:`capture_rng_state` at the end of ``epoch``, or None.
        best_metric: best validation value so far (lower is better), or None.
        history: one dict of metrics per finished epoch.
        train_config: the training settings, a plain dict.
        extra: anything else JSON-like (early-stopping counter, feature settings, ...).
    """

    kind: str
    model_config: dict[str, Any]
    model_state: dict[str, torch.Tensor]
    body_model: str
    regions: dict[str, list[int]]
    bps_points: torch.Tensor | None = None
    bps_radius: float = 0.15
    epoch: int = -1
    optimizer_state: dict[str, Any] | None = None
    scheduler_state: dict[str, Any] | None = None
    rng_state: dict[str, Any] | None = None
    best_metric: float | None = None
    history: list[dict[str, float]] = field(default_factory=list)
    train_config: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


def load_checkpoint(
    path: str | os.PathLike[str],
    body: BodyModel | str | None = None,
    kind: str | None = None,
    map_location: str | torch.device = "cpu",
) -> Checkpoint:
    """Read and validate a checkpoint.

    Args:
        path: the ``.pt`` file.
        body: the body model (or its backend name) the caller will use; the checkpoint must be
            for that backend, and, for a model, its vertex regions must match.
        kind: the expected network kind (e.g. ``"gnet"``), or None for any.
        map_location: where tensors go.
    Raises:
        FileNotFoundError: no such file.
        ValueError: a corrupt or truncated file, not a goalgrasp checkpoint, an unknown
            version, another kind, another body backend, or other vertex regions (one line
            each, saying how to fix it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist; check the path.")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # zip, pickle and EOF errors all mean a damaged file
        raise ValueError(
            f"checkpoint {str(path)!r} is corrupt or truncated ({type(exc).__name__}); delete it "
            "and resume from another checkpoint (e.g. checkpoints/best.pt) or retrain."
        ) from exc
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{str(path)!r} is not a goalgrasp checkpoint (no "
                         f"format={CHECKPOINT_FORMAT!r}); pass a file written by goalgrasp.")
    if data.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"checkpoint {str(path)!r} has version {data.get('version')!r}; this "
                         f"goalgrasp reads version {CHECKPOINT_VERSION}: retrain or upgrade.")
    fields = Checkpoint.__dataclass_fields__
    missing = [k for k in ("kind", "model_config", "model_state", "body_model", "regions")
               if k not in data]
    if missing:
        raise ValueError(f"checkpoint {str(path)!r} lacks {missing}; it is damaged, retrain.")
    ckpt = Checkpoint(**{k: v for k, v in data.items() if k in fields})
    if kind is not None and ckpt.kind != kind:
        raise ValueError(f"checkpoint {str(path)!r} holds a {ckpt.kind!r} network, not "
                         f"{kind!r}; pass a {kind} checkpoint.")
    if body is not None:
        check_body(ckpt, body, label=str(path))
    return ckpt


def check_body(checkpoint: Checkpoint, body: BodyModel | str, label: str = "checkpoint") -> None:
    """Raise ValueError unless ``body`` (a model or a backend name) is the backend the
    checkpoint was trained for, with the same vertex regions (for a model)."""
    name = body if isinstance(body, str) else body.name
    if checkpoint.body_model != name:
        raise ValueError(
            f"checkpoint {label!r} was trained for body model {checkpoint.body_model!r}, not "
            f"{name!r}; use create_body({checkpoint.body_model!r}) or a checkpoint trained for "
            f"{name!r}."
        )
    if not isinstance(body, str) and body.regions.to_dict() != checkpoint.regions:
        raise ValueError(
            f"checkpoint {label!r} was trained with other {name} vertex regions than this body "
            "model computes (another anny version or rig?); retrain it."
        )


def load_trained(path: str | os.PathLike[str] | None, default: Path, kind: str,
                 data_hint: str, body: BodyModel | None = None
                 ) -> tuple[Checkpoint, BodyModel, BPSBasis]:
    """What loading a trained network for inference needs, for GNet and MNet alike.

    Args:
        path: a checkpoint or exported weights file, or None for ``default``.
        default: the shipped weights of this network.
        kind: ``"gnet"`` or ``"mnet"``.
        data_hint: the training data folder the message suggests (``CORPUS/grasps``).
        body: the body model to use (default: the checkpoint's backend).
    Returns:
        the validated checkpoint, the body model and the checkpoint's BPS basis.
    Raises:
        FileNotFoundError: no file (the message says how to train one).
        ValueError: corrupt, another kind, another body backend, or no BPS basis.
    """
    file = Path(path) if path is not None else default
    if not file.is_file():
        label = kind[0].upper() + "Net"
        raise FileNotFoundError(
            f"no {label} weights at {str(file)!r}; train one with `goalgrasp train {kind} "
            f"--data {data_hint} --out runs/{kind}` (or `python -m goalgrasp.train.{kind} "
            f"--data ... --out ...`) and load runs/{kind}/checkpoints/best.pt."
        )
    ckpt = load_checkpoint(file, body=body, kind=kind)
    body = body if body is not None else create_body(ckpt.body_model)
    check_body(ckpt, body, label=str(file))
    if ckpt.bps_points is None:
        raise ValueError(f"checkpoint {str(file)!r} holds no BPS basis; retrain it.")
    return ckpt, body, BPSBasis.from_tensor(ckpt.bps_points, ckpt.bps_radius)
