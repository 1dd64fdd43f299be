"""The feature-shard folder GNet's and MNet's training sets share: ``index.json``, ``bps.pt``
and the shard files, brought up to date incrementally.

The index records the build settings and, per source sequence file, its size and mtime:
when the settings or any recorded source change the folder is rebuilt from scratch;
otherwise only the new sources are pending. Every file is written atomically.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from goalgrasp._atomic import atomic_path
from goalgrasp.objects import BPSBasis

__all__ = ["FeatureFolder", "atomic_write", "open_feature_folder", "read_index", "write_index"]

logger = logging.getLogger(__name__)


def atomic_write(path: Path, write: Callable[[Path], Any]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it onto ``path``
    (:func:`goalgrasp._atomic.atomic_path`)."""
    with atomic_path(path) as tmp:
        write(tmp)


def read_index(out: Path) -> dict[str, Any] | None:
    """The folder's index, or None when it is missing, unreadable or names missing files."""
    path = out / "index.json"
    if not path.is_file() or not (out / "bps.pt").is_file():
        return None
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    ok = all((out / s["file"]).is_file() for s in index.get("shards", []))
    return index if ok and "sources" in index else None


def write_index(out: Path, index: dict[str, Any]) -> None:
    atomic_write(out / "index.json",
                 lambda p: p.write_text(json.dumps(index, indent=1, sort_keys=True)))


@dataclass
class FeatureFolder:
    """An opened feature folder.

    Attributes:
        index: the index to extend (``settings``, ``shards``, ``sources``, ``skipped``).
        stat: per source file (relative path) ``[size, mtime_ns]``.
        bps: the folder's BPS basis.
        pending: the source files not yet built nor skipped.
    """

    index: dict[str, Any]
    stat: dict[str, list[int]]
    bps: BPSBasis
    pending: list[Path]


def open_feature_folder(out: Path, data_dir: Path, files: list[Path], settings: dict[str, Any],
                        bps_points: int, bps_radius: float, bps_seed: int,
                        label: str) -> FeatureFolder:
    """Open (create, or rebuild when ``settings`` or a recorded source changed) the feature
    folder ``out`` for the sequence ``files`` under ``data_dir``; ``label`` names the features
    in the log."""
    out.mkdir(parents=True, exist_ok=True)
    stat = {str(p.relative_to(data_dir)): [p.stat().st_size, p.stat().st_mtime_ns]
            for p in files}
    index = read_index(out)
    if index is not None and (index.get("settings") != settings or any(
            stat.get(k) != v["stat"] for k, v in index["sources"].items())):
        logger.info("%s feature settings or sources changed: rebuilding %s", label, out)
        for shard in index["shards"]:
            (out / shard["file"]).unlink(missing_ok=True)
        index = None
    if index is None:
        index = {"settings": settings, "shards": [], "sources": {}, "skipped": {}}
        bps = BPSBasis.create(bps_points, bps_radius, seed=bps_seed)
        atomic_write(out / "bps.pt", lambda p: torch.save(bps.state_dict(), p))
    bps = BPSBasis.from_state_dict(torch.load(out / "bps.pt", weights_only=True))
    done = set(index["sources"]) | set(index["skipped"])
    pending = [p for p in files if str(p.relative_to(data_dir)) not in done]
    return FeatureFolder(index=index, stat=stat, bps=bps, pending=pending)
