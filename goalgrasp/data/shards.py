"""The feature-shard folder GNet's and MNet's training sets share: ``index.json``, ``bps.pt``
and the shard files, brought up to date incrementally.

The index records the build settings and, per source sequence file, its size and mtime:
when the settings or any recorded source change the folder is rebuilt from scratch;
otherwise only the new sources are pending. Every file is written atomically.
"""

from __future__ import annotations

import bisect
import json
import logging
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalgrasp._atomic import atomic_path
from goalgrasp.objects import BPSBasis

__all__ = ["FeatureFolder", "ShardedSplit", "atomic_write", "open_feature_folder", "read_index",
           "write_index"]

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


class ShardedSplit(torch.utils.data.Dataset):
    """Base of the datasets over one split of a feature folder: its shards, loaded on demand
    into an LRU of ``max_cached_shards``, and the mapping of item indices to (shard, row).

    Subclasses call :meth:`_open` with the split's shard entries, then :meth:`_set_sizes`
    with the items per shard.
    """

    item_name = "item"

    def _open(self, root: Path, shards: list[dict[str, Any]], max_cached_shards: int) -> None:
        self.root = root
        self.shards = shards
        self._cache: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self.max_cached_shards = max(1, int(max_cached_shards))

    def _set_sizes(self, sizes: list[int]) -> None:
        self.shard_sizes = list(sizes)
        self._starts = np.cumsum([0] + self.shard_sizes).tolist()

    def bps(self) -> BPSBasis:
        """The BPS basis the features were computed with."""
        return BPSBasis.from_state_dict(torch.load(self.root / "bps.pt", weights_only=True))

    def __len__(self) -> int:
        return self._starts[-1]

    def shard(self, k: int) -> dict[str, Any]:
        """Shard ``k`` of this split: ``tensors``, ``files``, ``object_sources``."""
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        path = self.root / self.shards[k]["file"]
        try:
            data = torch.load(path, weights_only=True)
        except Exception as exc:  # torch raises many types for damaged files
            raise ValueError(f"feature shard {str(path)!r} is unreadable ({type(exc).__name__}); "
                             "delete the features folder to rebuild it.") from exc
        self._cache[k] = data
        while len(self._cache) > self.max_cached_shards:
            self._cache.popitem(last=False)
        return data

    def locate(self, i: int) -> tuple[int, int]:
        """(shard, row within it) of item ``i``."""
        if not 0 <= i < len(self):
            raise IndexError(f"{self.item_name} {i} outside 0..{len(self) - 1}.")
        k = bisect.bisect_right(self._starts, i) - 1
        return k, i - self._starts[k]
