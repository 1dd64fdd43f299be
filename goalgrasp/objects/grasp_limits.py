"""What one hand can close around: an object's narrowest width and a body's hand span.

Pure functions shared by inference (``generate`` refuses objects wider than a hand) and the
corpus gate (``goalgrasp.synth.gate`` imports them from here). Conventions: meters.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError

from goalgrasp.body.base import BodyModel

__all__ = ["HAND_LENGTH_M", "HAND_SPAN_M", "hand_span", "min_width"]

#: The widest object one adult hand closes around (thumb on one side, fingers on the other),
#: meters: a chosen value, about 0.58 hand length (a 0.10-0.12 m grasp aperture); the hand
#: search's wraps take parts up to 9.5 cm thick (``synth.grasp_search``), this leaves a margin
#: for a pinch across an edge.
HAND_SPAN_M = 0.11
#: The hand length (wrist to middle fingertip) :data:`HAND_SPAN_M` is for, meters: an adult of
#: about 1.76 m (hand length about 0.108 of stature; Drillis & Contini 1966, in Winter,
#: *Biomechanics and Motor Control of Human Movement*, fig. 4.1).
HAND_LENGTH_M = 0.19


def min_width(points: np.ndarray | torch.Tensor) -> float:
    """The minimum caliper width of points' convex hull (N, 3), meters: the least distance
    between two parallel planes enclosing them, over the hull's face normals (exact where a face
    rests on one plane) and 512 directions spread over the sphere (edge-on cases, within a few
    millimetres of the exact width). Cached on the points' bytes (64 entries)."""
    p = np.asarray(points.detach().cpu() if torch.is_tensor(points) else points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ValueError(f"points must be an (N >= 4, 3) array, got shape {p.shape}; pass the "
                         "object's vertices.")
    return _min_width(np.ascontiguousarray(p).tobytes(), len(p))


@functools.lru_cache(maxsize=64)
def _min_width(data: bytes, count: int) -> float:
    p = np.frombuffer(data, np.float64).reshape(count, 3)
    k = np.arange(512) + 0.5  # a Fibonacci sphere: near-uniform directions
    z, angle = 1 - 2 * k / 512, np.pi * (1 + 5 ** 0.5) * k
    ring = np.sqrt(1 - z ** 2)
    sphere = np.stack([ring * np.cos(angle), ring * np.sin(angle), z], axis=1)
    try:
        normals = np.concatenate([ConvexHull(p).equations[:, :3], sphere])
    except QhullError:  # flat or degenerate: the sampled directions alone
        normals = sphere
    proj = p @ normals.T
    return float((proj.max(0) - proj.min(0)).min())


def hand_span(body: BodyModel, shape: torch.Tensor) -> torch.Tensor:
    """(B,) the hand span of shapes (B, S), meters: :data:`HAND_SPAN_M` scaled by the right
    hand's length (the wrist joint to the farthest middle-finger vertex, rest pose) over
    :data:`HAND_LENGTH_M`."""
    with torch.no_grad():
        rest = body.rest(shape, vertex_ids=body.regions.right_fingers["middle"])
        wrist = rest.joints[:, body.roles.index("wrist", "right")]
        length = (rest.vertices - wrist[:, None]).norm(dim=-1).amax(dim=1)
    return HAND_SPAN_M * length / HAND_LENGTH_M
