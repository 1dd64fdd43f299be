"""PNG writing and reading (Pillow) and multi-view picture assembly.

Images are (H, W, 3) RGB, (H, W, 4) RGBA or (H, W) grey uint8 arrays, row 0 at the top. The
bytes written depend only on the pixels and ``compress_level`` (no time or text chunks).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["save_png", "encode_png", "read_png", "image_grid"]

_MODES = {1: "L", 3: "RGB", 4: "RGBA"}  # channels -> Pillow mode (grey, RGB, RGBA)


def _check_image(name: str, image: Any) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8, got {a.dtype}; convert floats in [0, 1] with "
                         "(img * 255).round().astype(np.uint8).")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in _MODES or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name} must have shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}.")
    return a


def encode_png(image: Any, compress_level: int = 6) -> bytes:
    """Encode ``image`` (H, W[, C]) uint8 as PNG bytes (8 bits per channel).

    ``compress_level`` is zlib's 0 (fastest) to 9 (smallest).
    """
    from PIL import Image

    a = _check_image("image", image)
    if not 0 <= compress_level <= 9:
        raise ValueError(f"compress_level must be in 0..9, got {compress_level}.")
    c = a.shape[2]
    picture = Image.fromarray(np.ascontiguousarray(a[:, :, 0] if c == 1 else a), _MODES[c])
    buffer = io.BytesIO()
    picture.save(buffer, format="PNG", compress_level=compress_level)
    return buffer.getvalue()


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


def read_png(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB pixels of the PNG at ``path`` (grey is repeated into the three
    channels, an alpha channel is dropped); ValueError when the file is no PNG."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as picture:
            if picture.format != "PNG":
                raise ValueError(f"{path}: not a PNG file (Pillow reads it as "
                                 f"{picture.format}).")
            return np.asarray(picture.convert("RGB"), dtype=np.uint8)
    except UnidentifiedImageError:
        raise ValueError(f"{path}: not a PNG file.") from None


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
