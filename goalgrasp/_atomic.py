"""Atomic file writes: the whole new file or the old one, never a part of either; and
:class:`staging`, a folder of outputs moved into place only when all of them were written."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "staging"]


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on leaving the block the file is synced,
    made ``0o644`` and renamed onto ``path``, or removed if the block raised.

        with atomic_path(out / "index.json") as tmp:
            tmp.write_text(text)
    """
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class staging:
    """Write into a temporary folder beside ``out`` and move the files in only on success."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)

    def __enter__(self) -> Path:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.tmp = Path(tempfile.mkdtemp(prefix=".goalgrasp-", dir=self.out))
        except OSError as exc:
            raise OSError(f"cannot write to output folder {self.out}: {exc.strerror}; "
                          "choose another --out") from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                for item in self.tmp.iterdir():
                    os.replace(item, self.out / item.name)
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)
