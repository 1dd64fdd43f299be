"""PNG writing (standard library only: zlib + struct) and multi-view picture assembly.

Images are (H, W, 3) RGB, (H, W, 4) RGBA or (H, W) grey uint8 arrays, row 0 at the top.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_png", "encode_png", "image_grid"]

_COLOR_TYPE = {1: 0, 3: 2, 4: 6}  # channels -> PNG colour type (grey, RGB, RGBA)


def _check_image(name: str, image: Any) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8, got {a.dtype}; convert floats in [0, 1] with "
                         "(img * 255).round().astype(np.uint8).")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in _COLOR_TYPE or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name} must have shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}.")
    return a


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: Any, compress_level: int = 6) -> bytes:
    """Encode ``image`` (H, W[, C]) uint8 as PNG bytes (8 bits per channel, Sub filter)."""
    a = _check_image("image", image)
    h, w, c = a.shape
    # Sub filter (type 1): each byte minus the same channel of the pixel to its left, mod 256.
    sub = a.copy()
    sub[:, 1:] -= a[:, :-1]
    raw = np.empty((h, 1 + w * c), dtype=np.uint8)
    raw[:, 0] = 1
    raw[:, 1:] = sub.reshape(h, w * c)
    header = struct.pack(">IIBBBBB", w, h, 8, _COLOR_TYPE[c], 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", zlib.compress(raw.tobytes(), compress_level)) + _chunk(b"IEND", b""))


def save_png(path: str | Path, image: Any, compress_level: int = 6) -> Path:
    """Write ``image`` (H, W), (H, W, 3) or (H, W, 4) uint8 to ``path`` as PNG; returns the path.

    The parent folder must exist. ``compress_level`` is zlib's 0 (fastest) to 9 (smallest).
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"folder {path.parent} does not exist; create it before saving "
                         f"{path.name}.")
    path.write_bytes(encode_png(image, compress_level))
    return path


def image_grid(images: Sequence[Any], cols: int, pad: int = 0,
               background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Tile (H_i, W_i, 3) uint8 images row by row into one (rows * H, cols * W, 3) uint8 picture.

    Every cell is as large as the largest image; smaller ones are centred. ``pad`` pixels of
    ``background`` (RGB 0-255) separate the cells and surround the grid.
    """
    if len(images) == 0:
        raise ValueError("images is empty; pass at least one (H, W, 3) uint8 image.")
    if cols < 1 or pad < 0:
        raise ValueError(f"cols must be >= 1 and pad >= 0, got cols={cols}, pad={pad}.")
    arrays = []
    for i, im in enumerate(images):
        a = _check_image(f"images[{i}]", im)
        if a.shape[2] != 3:
            raise ValueError(f"images[{i}] must be RGB (H, W, 3), got {a.shape}.")
        arrays.append(a)
    ch, cw = max(a.shape[0] for a in arrays), max(a.shape[1] for a in arrays)
    cols = min(cols, len(arrays))
    rows = -(-len(arrays) // cols)
    out = np.empty((rows * (ch + pad) + pad, cols * (cw + pad) + pad, 3), dtype=np.uint8)
    out[:] = np.asarray(background, dtype=np.uint8)
    for i, a in enumerate(arrays):
        r, c = divmod(i, cols)
        top = pad + r * (ch + pad) + (ch - a.shape[0]) // 2
        left = pad + c * (cw + pad) + (cw - a.shape[1]) // 2
        out[top:top + a.shape[0], left:left + a.shape[1]] = a
    return out
