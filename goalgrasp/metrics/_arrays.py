"""Input handling shared by the metric modules: array or tensor in, float64 numpy/CPU out.

Every metric takes ``torch.Tensor`` (any device, with or without grad) or ``numpy.ndarray``
inputs; these helpers convert them (float64, CPU, detached) and check their shapes with
one-line ``ValueError`` messages saying what was given and what is expected.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import uniform_filter1d

from goalgrasp._checks import check_shape

__all__ = ["ArrayLike", "FPS", "array64", "as_numpy", "check_fps", "check_same_shape",
           "frames_of", "points64", "scalar_or_array", "smooth", "to64"]

ArrayLike = torch.Tensor | np.ndarray
FPS = 30.0
"""The frame rate the metrics are defined at (DESIGN §2), frames per second."""


def to64(name: str, x: ArrayLike) -> torch.Tensor:
    """``x`` as a detached float64 CPU tensor; TypeError for anything but a tensor or array."""
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.asarray(x, dtype=np.float64))
    if isinstance(x, torch.Tensor):
        return x.detach().to(device="cpu", dtype=torch.float64)
    raise TypeError(f"{name} must be a torch.Tensor or numpy.ndarray, got {type(x).__name__}.")


def points64(
    name: str, x: ArrayLike, tail: tuple[int | str, ...], leading: bool = True
) -> torch.Tensor:
    """Float64 CPU tensor with shape (..., *tail) (exactly ``tail`` when not ``leading``).

    ``tail`` entries are sizes (int) or names of free sizes (str, shown in the message).
    """
    t = to64(name, x)
    if not leading:
        check_shape(name, t, list(tail))
        return t
    got = tuple(t.shape)
    if len(got) < len(tail) or any(
        isinstance(e, int) and g != e for g, e in zip(got[len(got) - len(tail):], tail, strict=True)
    ):
        readable = "(" + ", ".join(["..."] + [str(e) for e in tail]) + ")"
        raise ValueError(f"{name} must have shape {readable}, got {got}.")
    return t


def as_numpy(x: object) -> np.ndarray:
    """Index sets and masks (tensor, array or sequence) as a numpy array."""
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def scalar_or_array(values: torch.Tensor) -> float | np.ndarray:
    """A 0-d tensor as a ``float``, any other as a numpy array."""
    return float(values) if values.dim() == 0 else values.numpy()


def check_same_shape(a: torch.Tensor, b: torch.Tensor, name_b: str = "ref") -> None:
    """ValueError unless ``b`` has ``a``'s shape."""
    check_shape(name_b, b, list(a.shape))


def array64(name: str, x: ArrayLike, shape: tuple[int | str, ...]) -> np.ndarray:
    """Finite float64 numpy array of ``shape`` (an int: that size; a str: any size, named in
    the message)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != len(shape) or any(isinstance(s, int) and g != s
                                   for g, s in zip(a.shape, shape, strict=True)):
        readable = "(" + ", ".join(str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {readable}, got {a.shape}.")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds NaN or infinite values; pass finite positions.")
    return a


def check_fps(fps: float) -> None:
    """ValueError unless ``fps`` > 0."""
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")


def frames_of(seconds: float, fps: float) -> int:
    """``seconds`` as a whole number of frames at ``fps``, at least 1."""
    return max(1, int(round(seconds * fps)))


def smooth(x: np.ndarray, fps: float, seconds: float) -> np.ndarray:
    """Centred moving average of ``x`` (T,) over ``seconds`` (the ends repeat the edge value)."""
    size = frames_of(seconds, fps)
    return uniform_filter1d(x, size, mode="nearest") if size > 1 else x
