"""Motion quality from per-frame body vertices: foot sliding, ground contact, vertex speed.

Conventions (DESIGN §2, §9): world +z up, ground z = 0, meters in, 30 fps. Foot sliding is in
percent, heights in meters, shares as fractions in [0, 1], speeds in m/s. Inputs are
``torch.Tensor`` or ``numpy.ndarray`` (computed in float64 on the CPU, not differentiable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp._checks import check_shape
from goalgrasp.metrics._arrays import FPS, ArrayLike, as_numpy, check_fps, points64

__all__ = [
    "GroundContact",
    "resample_to_30fps",
    "foot_sliding_flags",
    "foot_sliding",
    "ground_contact",
    "max_vertex_speed",
]


@dataclass
class GroundContact:
    """Ground metrics of one motion (see :func:`ground_contact`).

    Attributes:
        heights: (T,) lowest-vertex height per frame, meters.
        penetration_share: fraction of frames whose lowest vertex is below the penetration
            threshold (-1 cm).
        floating_share: fraction of standing frames whose lowest vertex is above the floating
            threshold (2 cm); 0.0 when no frame is standing.
        min_height: lowest height over the motion, meters.
    """

    heights: np.ndarray
    penetration_share: float
    floating_share: float
    min_height: float


def resample_to_30fps(vertices: ArrayLike, fps: float) -> np.ndarray:
    """Linear resampling of a motion to 30 fps.

    Frame ``k`` of the output is the input at time ``k / 30`` s (linear interpolation between
    the two neighbouring input frames), for every ``k`` with ``k / 30`` within the input's
    duration ``(T - 1) / fps``. At 30 fps the input is returned unchanged (as float64).

    Args:
        vertices: (T, V, 3) per-frame vertices, meters.
        fps: input frame rate, > 0.
    Returns:
        (T', V, 3) float64 array at 30 fps.
    """
    return _resample(vertices, fps).numpy()


def _resample(vertices: ArrayLike, fps: float) -> torch.Tensor:
    v = points64("vertices", vertices, ("T", "V", 3), leading=False)
    check_fps(fps)
    if fps == FPS:
        return v
    t_count = v.shape[0]
    n_out = int(np.floor((t_count - 1) * FPS / fps + 1e-9)) + 1
    src = torch.arange(n_out, dtype=torch.float64) * (fps / FPS)
    lo = src.floor().long().clamp(max=t_count - 1)
    hi = (lo + 1).clamp(max=t_count - 1)
    w = (src - lo.double()).clamp(0.0, 1.0)[:, None, None]
    return v[lo] * (1.0 - w) + v[hi] * w


def foot_sliding_flags(
    vertices: ArrayLike, fps: float = FPS, threshold: float = 0.01
) -> np.ndarray:
    """Per-transition sliding flags of the paper's foot-sliding metric (:func:`foot_sliding`).

    Args:
        vertices: (T, V, 3) per-frame body vertices (the whole mesh or a subset), meters.
        fps: frame rate of ``vertices``; other than 30 it is first resampled to 30 fps
            (:func:`resample_to_30fps`).
        threshold: displacement above which a frame slides, meters (1 cm).
    Returns:
        (T' - 1,) bool: transition t -> t+1 (at 30 fps) slides.
    """
    v = _resample(vertices, fps)
    if v.shape[0] < 2 or v.shape[1] == 0:
        raise ValueError(f"foot sliding needs at least 2 frames (at 30 fps) and 1 vertex, got "
                         f"shape {tuple(v.shape)}.")
    lowest = v[:-1, :, 2].argmin(dim=1)  # (T'-1,) lowest vertex at frame t
    frames = torch.arange(v.shape[0] - 1)
    moved = (v[frames + 1, lowest] - v[frames, lowest]).norm(dim=-1)
    return (moved > threshold).numpy()


def foot_sliding(vertices: ArrayLike, fps: float = FPS, threshold: float = 0.01) -> float:
    """Foot sliding (the paper's definition, DESIGN §9), percent.

    For each frame t take the vertex closest to the ground (lowest z) at t; the frame slides if
    that same vertex moves (3D Euclidean displacement) more than ``threshold`` between t and t+1
    at 30 fps. The result is the percentage of sliding transitions among the T - 1 (after
    resampling to 30 fps when ``fps`` differs, see :func:`resample_to_30fps`).

    Args:
        vertices: (T, V, 3) per-frame body vertices, meters.
        fps: frame rate of ``vertices``.
        threshold: meters (1 cm).
    Returns:
        Percentage in [0, 100].
    """
    return float(100.0 * foot_sliding_flags(vertices, fps, threshold).mean())


def ground_contact(
    vertices: ArrayLike,
    standing: ArrayLike | None = None,
    penetration: float = -0.01,
    floating: float = 0.02,
) -> GroundContact:
    """Ground metrics from the lowest vertex per frame (DESIGN §9).

    Args:
        vertices: (T, V, 3) per-frame body vertices, meters.
        standing: optional (T,) bool, frames where the body should touch the ground; None means
            every frame.
        penetration: height below which a frame penetrates the ground, meters (-1 cm).
        floating: height above which a standing frame floats, meters (2 cm).
    Returns:
        :class:`GroundContact`.
    """
    v = points64("vertices", vertices, ("T", "V", 3), leading=False)
    if v.shape[0] == 0 or v.shape[1] == 0:
        raise ValueError(f"vertices must have shape (T, V, 3) with T, V >= 1, got "
                         f"{tuple(v.shape)}.")
    heights = v[..., 2].min(dim=1).values
    if standing is None:
        stand = torch.ones_like(heights, dtype=torch.bool)
    else:
        stand = torch.as_tensor(as_numpy(standing))
        check_shape("standing", stand, (v.shape[0],))
        stand = stand.bool()
    n_stand = int(stand.sum())
    floating_share = float((heights[stand] > floating).sum()) / n_stand if n_stand else 0.0
    return GroundContact(
        heights=heights.numpy(),
        penetration_share=float((heights < penetration).double().mean()),
        floating_share=floating_share,
        min_height=float(heights.min()),
    )


def max_vertex_speed(vertices: ArrayLike, fps: float = FPS) -> float:
    """Largest vertex speed between consecutive frames, m/s (a "no jumps" check).

    Args:
        vertices: (T, V, 3) per-frame vertices, meters, T >= 2.
        fps: frame rate (no resampling).
    Returns:
        max over frames and vertices of ``|v[t+1] - v[t]| * fps``.
    """
    v = points64("vertices", vertices, ("T", "V", 3), leading=False)
    if v.shape[0] < 2 or v.shape[1] == 0:
        raise ValueError(f"vertices must have shape (T, V, 3) with T >= 2, V >= 1, got "
                         f"{tuple(v.shape)}.")
    check_fps(fps)
    return float((v[1:] - v[:-1]).norm(dim=-1).max() * fps)
