"""Small file helpers shared by the exporters: folder checks and atomic writes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["output_path", "write_bytes_atomic"]


def output_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path whose folder exists; ValueError saying to create it otherwise."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"folder {path.parent} does not exist; create it before writing "
                         f"{path.name}.")
    return path


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and
    ``os.replace``: readers see the old file or the whole new one, never a part."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
