"""Evaluation metrics (DESIGN §9): the one set of definitions tests, benchmarks and reports use.

Conventions: world +z up, ground z = 0, meters in, 30 fps (DESIGN §2). Units out are in each
function's name or docstring: percent for foot sliding, mm for penetration depth, cm for vertex,
translation and diversity errors, degrees for angles, m/s for speeds, "shares" as fractions in
[0, 1].

**Inputs and return types.** Every array argument may be a ``torch.Tensor`` (any device, with or
without grad) or a ``numpy.ndarray``; metrics are computed in float64 on the CPU and are not
differentiable (training losses live with the models). Aggregate metrics return a Python
``float`` (or a dataclass of floats and numpy arrays); per-item metrics return a
``numpy.ndarray`` shaped like the leading (batch) dimensions of the input, or a ``float``
(``bool`` for masks' reductions) when the input has no leading dimensions.

**Surfaces.** Functions taking ``surface`` need only its ``signed_distance(points)`` method
(:class:`SurfaceLike`: meters, negative inside). It is called with a ``torch.Tensor``
(..., K, 3) on the caller's device in the caller's floating dtype (numpy input is converted
with ``torch.as_tensor``), under ``torch.no_grad``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import roma
import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.regions import FINGERS

__all__ = [
    "SurfaceLike",
    "GroundContact",
    "HandPenetration",
    "resample_to_30fps",
    "foot_sliding_flags",
    "foot_sliding",
    "ground_contact",
    "hand_penetration",
    "contact_mask",
    "finger_contacts",
    "grasp_holds",
    "head_orientation_error",
    "max_vertex_speed",
    "v2v_error",
    "rotation_error",
    "translation_error",
    "diversity",
]

ArrayLike = torch.Tensor | np.ndarray
FPS = 30.0


class SurfaceLike(Protocol):
    """Anything with a signed distance, e.g. ``goalgrasp.objects.surface.ObjectSurface``."""

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """(..., P, 3) world points, meters -> (..., P) signed distances, negative inside."""
        ...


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


@dataclass
class HandPenetration:
    """Hand-object penetration (see :func:`hand_penetration`).

    Attributes:
        depth_mm: deepest hand vertex inside the object, millimeters (0.0 when none is inside).
        inside_share: fraction of hand vertices inside (signed distance < 0).
    """

    depth_mm: float
    inside_share: float


# --- helpers ----------------------------------------------------------------------------------
def _to64(name: str, x: ArrayLike) -> torch.Tensor:
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.asarray(x, dtype=np.float64))
    if isinstance(x, torch.Tensor):
        return x.detach().to(device="cpu", dtype=torch.float64)
    raise TypeError(f"{name} must be a torch.Tensor or numpy.ndarray, got {type(x).__name__}.")


def _points(
    name: str, x: ArrayLike, tail: tuple[int | str, ...], leading: bool = True
) -> torch.Tensor:
    """Float64 CPU tensor with shape (..., *tail) (exactly ``tail`` when not ``leading``)."""
    t = _to64(name, x)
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


def _numpy(x: object) -> np.ndarray:
    """Index sets and masks (tensor, array or sequence) as a numpy array."""
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def _out(values: torch.Tensor) -> float | np.ndarray:
    return float(values) if values.dim() == 0 else values.numpy()


def _same_shape(a: torch.Tensor, b: torch.Tensor, name_b: str = "ref") -> None:
    check_shape(name_b, b, list(a.shape))


def _signed_distance(surface: SurfaceLike, vertices: ArrayLike) -> torch.Tensor:
    if isinstance(vertices, np.ndarray):
        query = torch.as_tensor(vertices)
    elif isinstance(vertices, torch.Tensor):
        query = vertices.detach()
    else:
        raise TypeError(
            f"vertices must be a torch.Tensor or numpy.ndarray, got {type(vertices).__name__}."
        )
    if query.dim() < 2 or query.shape[-1] != 3:
        raise ValueError(f"vertices must have shape (..., K, 3), got {tuple(query.shape)}.")
    if not query.is_floating_point():
        query = query.double()
    with torch.no_grad():
        sd = surface.signed_distance(query)
    sd = _to64("signed_distance", sd if isinstance(sd, torch.Tensor) else np.asarray(sd))
    if tuple(sd.shape) != tuple(query.shape[:-1]):
        raise ValueError(f"surface.signed_distance returned shape {tuple(sd.shape)}, "
                         f"expected {tuple(query.shape[:-1])}.")
    return sd


# --- motion quality ---------------------------------------------------------------------------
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
    v = _points("vertices", vertices, ("T", "V", 3), leading=False)
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")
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
    v = _points("vertices", vertices, ("T", "V", 3), leading=False)
    if v.shape[0] == 0 or v.shape[1] == 0:
        raise ValueError(f"vertices must have shape (T, V, 3) with T, V >= 1, got "
                         f"{tuple(v.shape)}.")
    heights = v[..., 2].min(dim=1).values
    if standing is None:
        stand = torch.ones_like(heights, dtype=torch.bool)
    else:
        stand = torch.as_tensor(_numpy(standing))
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
    v = _points("vertices", vertices, ("T", "V", 3), leading=False)
    if v.shape[0] < 2 or v.shape[1] == 0:
        raise ValueError(f"vertices must have shape (T, V, 3) with T >= 2, V >= 1, got "
                         f"{tuple(v.shape)}.")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")
    return float((v[1:] - v[:-1]).norm(dim=-1).max() * fps)


# --- hand and object --------------------------------------------------------------------------
def hand_penetration(hand_vertices: ArrayLike, surface: SurfaceLike) -> HandPenetration:
    """Deepest hand vertex inside the object and the share inside (DESIGN §9).

    Args:
        hand_vertices: (..., K, 3) hand vertices, meters (all leading dims are pooled).
        surface: :class:`SurfaceLike` of the object, in the same (world) frame.
    Returns:
        :class:`HandPenetration` (depth in mm, >= 0).
    """
    sd = _signed_distance(surface, hand_vertices)
    if sd.numel() == 0:
        raise ValueError("hand_vertices holds no vertex.")
    return HandPenetration(
        depth_mm=float((-sd.min()).clamp_min(0.0) * 1000.0),
        inside_share=float((sd < 0).double().mean()),
    )


def contact_mask(
    vertices: ArrayLike, surface: SurfaceLike, threshold: float = 0.005
) -> np.ndarray:
    """Vertices in contact: within ``threshold`` of the surface or inside it.

    Args:
        vertices: (..., K, 3) vertices, meters (full-body vertices, or a subset whose body ids
            you pass to :func:`finger_contacts` as ``vertex_ids``).
        surface: :class:`SurfaceLike`.
        threshold: meters (5 mm).
    Returns:
        (..., K) bool array, ``signed_distance <= threshold``.
    """
    return (_signed_distance(surface, vertices) <= threshold).numpy()


def finger_contacts(
    mask: ArrayLike,
    right_fingers: Mapping[str, ArrayLike],
    vertex_ids: ArrayLike | None = None,
) -> dict[str, np.ndarray | bool]:
    """Which right-hand fingers touch: a finger touches if any of its vertices is in contact.

    Args:
        mask: (..., K) bool contact mask, e.g. from :func:`contact_mask`.
        right_fingers: ``VertexRegions.right_fingers``: finger name -> body-mesh vertex ids, for
            each of ``thumb, index, middle, ring, pinky``.
        vertex_ids: (K,) body-mesh ids of ``mask``'s columns; None when ``mask`` covers the
            whole mesh (K = V, column = vertex id).
    Returns:
        finger name -> (...) bool array (a ``bool`` when ``mask`` is (K,)).
    """
    m = _numpy(mask)
    if m.ndim < 1:
        raise ValueError(f"mask must have shape (..., K), got {m.shape}.")
    m = m.astype(bool)
    missing = [f for f in FINGERS if f not in right_fingers]
    if missing:
        raise ValueError(f"right_fingers lacks {missing}; expected the fingers {list(FINGERS)}.")
    k = m.shape[-1]
    if vertex_ids is not None:
        ids = _numpy(vertex_ids).astype(np.int64)
        if ids.shape != (k,):
            raise ValueError(f"vertex_ids must have shape ({k},) to match mask, got {ids.shape}.")
    out: dict[str, np.ndarray | bool] = {}
    for finger in FINGERS:
        fids = _numpy(right_fingers[finger]).astype(np.int64).reshape(-1)
        if vertex_ids is None:
            if fids.size and (fids.min() < 0 or fids.max() >= k):
                raise ValueError(f"finger {finger!r} has vertex ids outside [0, {k}); pass "
                                 f"vertex_ids when mask covers a subset of the mesh.")
            cols = fids
        else:
            cols = np.flatnonzero(np.isin(ids, fids))
        if cols.size == 0:
            raise ValueError(f"finger {finger!r} has no vertex among the {k} of mask; pass "
                             f"vertices covering every finger.")
        touched = m[..., cols].any(axis=-1)
        out[finger] = bool(touched) if m.ndim == 1 else touched
    return out


def grasp_holds(fingers: Mapping[str, np.ndarray | bool]) -> np.ndarray | bool:
    """A grasp holds when the thumb and at least two other fingers touch (DESIGN §9).

    Args:
        fingers: the result of :func:`finger_contacts`.
    Returns:
        (...) bool array, or a ``bool`` for a single grasp.
    """
    missing = [f for f in FINGERS if f not in fingers]
    if missing:
        raise ValueError(f"fingers lacks {missing}; pass the result of finger_contacts.")
    others = sum(np.asarray(fingers[f], dtype=np.int64) for f in FINGERS if f != "thumb")
    holds = np.asarray(fingers["thumb"], dtype=bool) & (others >= 2)
    return bool(holds) if holds.ndim == 0 else holds


def head_orientation_error(
    vertices: ArrayLike, target_point: ArrayLike, head_pair: ArrayLike | None = None
) -> float | np.ndarray:
    """Angle between the head direction and the head-to-object direction, degrees.

    The head direction is front minus back head vertex; the head position is their midpoint.

    Args:
        vertices: (..., V, 3) body vertices with ``head_pair`` (2,) = (back, front) ids, or
            (..., 2, 3) the (back, front) head vertices themselves when ``head_pair`` is None.
        target_point: (..., 3) the point looked at (e.g. the object's centre), meters,
            broadcast against the leading dims.
        head_pair: (2,) vertex ids, e.g. ``VertexRegions.head_pair``.
    Returns:
        (...) degrees in [0, 180], a ``float`` when there are no leading dims.
    """
    v = _points("vertices", vertices, ("V", 3))
    if head_pair is None:
        v = _points("vertices", v, (2, 3))
        back, front = v[..., 0, :], v[..., 1, :]
    else:
        pair = torch.as_tensor(_numpy(head_pair).astype(np.int64))
        check_shape("head_pair", pair, (2,))
        back, front = v[..., pair[0], :], v[..., pair[1], :]
    target = _points("target_point", target_point, (3,))
    try:
        to_target = target - 0.5 * (back + front)
    except RuntimeError:
        raise ValueError(f"target_point shape {tuple(target.shape)} does not broadcast with the "
                         f"head's {tuple(back.shape)}.") from None
    head = (front - back).expand_as(to_target)
    angle = torch.atan2(torch.linalg.cross(head, to_target).norm(dim=-1),
                        (head * to_target).sum(-1))
    return _out(torch.rad2deg(angle))


# --- errors against references and diversity --------------------------------------------------
def v2v_error(pred: ArrayLike, ref: ArrayLike, ids: ArrayLike | None = None) -> float:
    """Mean per-vertex Euclidean error (V2V), cm.

    Args:
        pred, ref: (..., V, 3) vertices, meters, same shape.
        ids: optional (V',) vertex ids to restrict to (e.g. hands, feet).
    Returns:
        mean over all leading dims and (selected) vertices, centimeters.
    """
    p = _points("pred", pred, ("V", 3))
    r = _points("ref", ref, ("V", 3))
    _same_shape(p, r)
    if ids is not None:
        sel = torch.as_tensor(_numpy(ids).astype(np.int64)).reshape(-1)
        p, r = p[..., sel, :], r[..., sel, :]
    if p.numel() == 0:
        raise ValueError("v2v_error got no vertex to compare.")
    return float((p - r).norm(dim=-1).mean() * 100.0)


def rotation_error(pred: ArrayLike, ref: ArrayLike) -> float:
    """Mean geodesic angle between rotations, degrees (``roma.rotmat_geodesic_distance``).

    Args:
        pred, ref: (..., J, 3, 3) rotation matrices, same shape.
    Returns:
        mean over all leading dims and joints, degrees.
    """
    p = _points("pred", pred, (3, 3))
    r = _points("ref", ref, (3, 3))
    _same_shape(p, r)
    if p.numel() == 0:
        raise ValueError("rotation_error got no rotation to compare.")
    return float(torch.rad2deg(roma.rotmat_geodesic_distance(p, r)).mean())


def translation_error(pred: ArrayLike, ref: ArrayLike) -> float:
    """Mean Euclidean translation error, cm.

    Args:
        pred, ref: (..., 3) translations, meters, same shape.
    Returns:
        centimeters.
    """
    p = _points("pred", pred, (3,))
    r = _points("ref", ref, (3,))
    _same_shape(p, r)
    if p.numel() == 0:
        raise ValueError("translation_error got no translation to compare.")
    return float((p - r).norm(dim=-1).mean() * 100.0)


def diversity(samples: ArrayLike) -> float:
    """Mean pairwise distance between samples for the same input, cm (DESIGN §9).

    For each pair i < j, the mean over vertices of ``|s_i - s_j|``; averaged over pairs.

    Args:
        samples: (N, V, 3) vertices of N >= 2 samples, meters.
    Returns:
        centimeters.
    """
    s = _points("samples", samples, ("N", "V", 3), leading=False)
    n = s.shape[0]
    if n < 2 or s.shape[1] == 0:
        raise ValueError(f"diversity needs N >= 2 samples of V >= 1 vertices, got shape "
                         f"{tuple(s.shape)}.")
    total = sum(float((s[i + 1 :] - s[i]).norm(dim=-1).mean(dim=1).sum()) for i in range(n - 1))
    return total / (n * (n - 1) / 2) * 100.0
