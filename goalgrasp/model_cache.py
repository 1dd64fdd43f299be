"""The body model and the trained networks, loaded once per process.

Building the Anny body and loading GNet and MNet take 0.35-0.4 s; :func:`generate` called
for scene after scene (a batch, a corpus worker, an evaluation, a Ray worker) now pays that
once. Entries are keyed by (backend, device, backend options) for the body and, for the
networks, also by each weights file's resolved path, size and modification time, so a
retrained checkpoint written over the old one is loaded afresh.

    gnet, mnet, body = cached_models("anny")          # the shipped weights
    gnet2, _, _ = cached_models("anny")                # the same objects, no loading
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import torch

from goalgrasp._device import resolve_device
from goalgrasp.body import BodyModel, create_body
from goalgrasp.goal_grasp import DEFAULT_WEIGHTS, GoalGraspModel
from goalgrasp.rollout import DEFAULT_MNET_WEIGHTS, MotionModel

__all__ = ["MAX_ENTRIES", "cached_body", "cached_models", "clear_model_cache"]

#: Most (body, GNet, MNet) combinations kept per process (least recently used dropped).
MAX_ENTRIES = 4

_lock = threading.Lock()
_bodies: OrderedDict[tuple, BodyModel] = OrderedDict()
_models: OrderedDict[tuple, tuple[GoalGraspModel, MotionModel]] = OrderedDict()


def _remember(table: OrderedDict, key: tuple, value: Any) -> Any:
    table[key] = value
    table.move_to_end(key)
    while len(table) > MAX_ENTRIES:
        table.popitem(last=False)
    return value


def _file_key(path: str | os.PathLike[str] | None, default: Path) -> tuple:
    """(resolved path, size, mtime_ns) of a weights file; a missing file keys by its path
    (loading it then raises and nothing is cached)."""
    file = Path(path) if path is not None else default
    try:
        stat = file.stat()
    except OSError:
        return (str(file), None, None)
    return (str(file.resolve()), stat.st_size, stat.st_mtime_ns)


def cached_body(name: str = "anny", device: str | torch.device = "cpu", **options: Any
                ) -> BodyModel:
    """:func:`goalgrasp.body.create_body` ``(name, **options)`` on ``device`` (``"cpu"``,
    ``"cuda"``, ``"auto"``: :func:`goalgrasp._device.resolve_device`), built once per process
    and device (float32). Options must be hashable (``model_path`` as a str or Path)."""
    device = resolve_device(device)
    key = (name, str(device), tuple(sorted((k, str(v)) for k, v in options.items())))
    with _lock:
        if key in _bodies:
            _bodies.move_to_end(key)
            return _bodies[key]
    body = create_body(name, **options).to(device)
    with _lock:
        return _remember(_bodies, key, _bodies.get(key, body))


def cached_models(
    body: str = "anny",
    gnet: str | os.PathLike[str] | None = None,
    mnet: str | os.PathLike[str] | None = None,
    device: str | torch.device = "cpu",
    **body_options: Any,
) -> tuple[GoalGraspModel, MotionModel, BodyModel]:
    """GNet and MNet from their weights (None: the shipped ones) on the body of backend
    ``body``, each loaded once per process and device (``cuda`` and ``cuda:0`` are one entry
    on a one-GPU machine); returns ``(gnet, mnet, body)``, all on ``device``.

    Raises:
        FileNotFoundError / ValueError: as :meth:`GoalGraspModel.load` and
            :meth:`MotionModel.load` (nothing is cached then).
    """
    device = resolve_device(device)
    model = cached_body(body, device, **body_options)
    key = (body, str(device), tuple(sorted((k, str(v)) for k, v in body_options.items())),
           _file_key(gnet, DEFAULT_WEIGHTS), _file_key(mnet, DEFAULT_MNET_WEIGHTS))
    with _lock:
        if key in _models:
            _models.move_to_end(key)
            return (*_models[key], model)
    nets = (GoalGraspModel.load(gnet, body=model, device=device),
            MotionModel.load(mnet, body=model, device=device))
    with _lock:
        return (*_remember(_models, key, _models.get(key, nets)), model)


def clear_model_cache() -> None:
    """Forget every cached body and network (the next call loads them again)."""
    with _lock:
        _bodies.clear()
        _models.clear()
