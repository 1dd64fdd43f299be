"""The project's ``.npz`` files (sequences, motions): reproducible bytes, written atomically.

Members are ``NAME.npy`` in a zip with a fixed date and mode, so equal content gives equal
files; a file is written to a temporary name beside it and renamed, so a reader never sees
half of one. Metadata is canonical JSON (sorted keys, no NaN).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp._atomic import atomic_path

__all__ = ["canonical_json", "write_npz_atomic"]

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def canonical_json(meta: dict[str, Any]) -> str:
    """Canonical JSON of ``meta`` (sorted keys, no NaN; numpy values and paths converted), so
    equal content gives equal bytes. Raises TypeError or ValueError for what JSON can't hold."""
    return json.dumps(meta, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      default=_json_default)


def write_npz_atomic(path: Path, arrays: Mapping[str, np.ndarray], compress: bool = True) -> None:
    """Write ``arrays`` as the members of the ``.npz`` file ``path``, atomically.

    Args:
        path: destination; its folder must exist.
        arrays: member name (without ``.npy``) -> array (no object arrays).
        compress: deflate the members (zlib level 6), or store them.
    """
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        with zipfile.ZipFile(fh, "w", compression=method, allowZip64=True) as zf:
            for key, array in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
                info.compress_type = method
                info.create_system = 3
                info.external_attr = 0o644 << 16
                array = np.asarray(array, order="C")
                with zf.open(info, "w", force_zip64=array.nbytes > 2**31) as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)
