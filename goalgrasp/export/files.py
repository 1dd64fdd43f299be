"""Small file helpers shared by the exporters: folder checks and atomic writes."""

from __future__ import annotations

import os
from pathlib import Path

from goalgrasp._atomic import atomic_path

__all__ = ["output_path", "write_bytes_atomic"]


def output_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path whose folder exists; ValueError saying to create it otherwise."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"folder {path.parent} does not exist; create it before writing "
                         f"{path.name}.")
    return path


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`goalgrasp._atomic.atomic_path`): readers
    see the old file or the whole new one, never a part."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
