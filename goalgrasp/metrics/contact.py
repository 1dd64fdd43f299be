"""Hand and object: penetration, contact, which fingers touch, whether a grasp holds
(:func:`grasp_holds`: the fingers touch; :func:`firm_hold`: enough skin touches from opposite
sides, issue 15's definition).

Conventions (DESIGN §2, §9): world frame, meters in; penetration depth out in millimeters,
shares as fractions in [0, 1]. Inputs are ``torch.Tensor`` or ``numpy.ndarray`` (computed in
float64 on the CPU, not differentiable).

**Surfaces.** Functions taking ``surface`` need only its ``signed_distance(points)`` method
(:class:`SurfaceLike`: meters, negative inside). It is called with a ``torch.Tensor``
(..., K, 3) on the caller's device in the caller's floating dtype (numpy input is converted
with ``torch.as_tensor``), under ``torch.no_grad``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from goalgrasp.body.regions import FINGERS
from goalgrasp.metrics._arrays import ArrayLike, as_numpy, to64

__all__ = [
    "SurfaceLike",
    "HandPenetration",
    "hand_penetration",
    "contact_mask",
    "finger_contacts",
    "grasp_holds",
    "FirmHold",
    "firm_hold",
]


class SurfaceLike(Protocol):
    """Anything with a signed distance, e.g. ``goalgrasp.objects.surface.ObjectSurface``."""

    def signed_distance(self, points: torch.Tensor) -> torch.Tensor:
        """(..., P, 3) world points, meters -> (..., P) signed distances, negative inside."""
        ...


@dataclass
class HandPenetration:
    """Hand-object penetration (see :func:`hand_penetration`).

    Attributes:
        depth_mm: deepest hand vertex inside the object, millimeters (0.0 when none is inside).
        inside_share: fraction of hand vertices inside (signed distance < 0).
        gap_mm: how far the nearest hand vertex is from the surface outside it, millimeters
            (0.0 when one touches or is inside: a hand that stops short has a gap).
    """

    depth_mm: float
    inside_share: float
    gap_mm: float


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
    sd = to64("signed_distance", sd if isinstance(sd, torch.Tensor) else np.asarray(sd))
    if tuple(sd.shape) != tuple(query.shape[:-1]):
        raise ValueError(f"surface.signed_distance returned shape {tuple(sd.shape)}, "
                         f"expected {tuple(query.shape[:-1])}.")
    return sd


def hand_penetration(hand_vertices: ArrayLike, surface: SurfaceLike) -> HandPenetration:
    """Deepest hand vertex inside the object, the share inside (DESIGN §9), and the gap when
    none touches.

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
        gap_mm=float(sd.min().clamp_min(0.0) * 1000.0),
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
    m = as_numpy(mask)
    if m.ndim < 1:
        raise ValueError(f"mask must have shape (..., K), got {m.shape}.")
    m = m.astype(bool)
    missing = [f for f in FINGERS if f not in right_fingers]
    if missing:
        raise ValueError(f"right_fingers lacks {missing}; expected the fingers {list(FINGERS)}.")
    k = m.shape[-1]
    if vertex_ids is not None:
        ids = as_numpy(vertex_ids).astype(np.int64)
        if ids.shape != (k,):
            raise ValueError(f"vertex_ids must have shape ({k},) to match mask, got {ids.shape}.")
    out: dict[str, np.ndarray | bool] = {}
    for finger in FINGERS:
        fids = as_numpy(right_fingers[finger]).astype(np.int64).reshape(-1)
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


#: Issue 15's hold: this many hand vertices within 5 mm of the surface, their surface normals
#: spread at least this far apart (opposite sides of the object), the hand at most this deep.
FIRM_MIN_CONTACTS, FIRM_MIN_SPREAD_DEG, FIRM_MAX_DEPTH_MM = 10, 120.0, 10.0


@dataclass
class FirmHold:
    """Whether one hand pose holds the object firmly (see :func:`firm_hold`).

    Attributes:
        holds: all three conditions below.
        contacts: hand vertices within the contact threshold of the surface.
        spread_deg: the largest angle between the outward surface normals at the contacts'
            nearest points (0 with fewer than two contacts), degrees; a grip on opposite faces
            reads near 180, fingers resting on one face or an edge near 0-90.
        depth_mm: the deepest hand vertex inside the object, millimeters.
    """

    holds: bool
    contacts: int
    spread_deg: float
    depth_mm: float


def firm_hold(hand_vertices: ArrayLike, surface, threshold: float = 0.005) -> FirmHold:
    """Issue 15's hold test of one hand pose: at least :data:`FIRM_MIN_CONTACTS` vertices
    within ``threshold`` of the surface, contact normals at least :data:`FIRM_MIN_SPREAD_DEG`
    apart, no vertex deeper than :data:`FIRM_MAX_DEPTH_MM`.

    Args:
        hand_vertices: (K, 3) the grasping hand's vertices, meters, world frame.
        surface: the object's surface with ``nearest(points)`` (normals) and
            ``signed_distance(points)``, e.g. :class:`goalgrasp.objects.ObjectSurface`.
        threshold: contact distance, meters (5 mm).
    Returns:
        :class:`FirmHold`.
    """
    v = torch.as_tensor(as_numpy(hand_vertices), dtype=torch.float64)
    if v.dim() != 2 or v.shape[-1] != 3 or v.shape[0] == 0:
        raise ValueError(f"hand_vertices must have shape (K, 3) with K > 0, got "
                         f"{tuple(v.shape)}.")
    with torch.no_grad():
        query = surface.nearest(v.to(surface.vertices.dtype))
    sd = query.signed_distances.double().cpu()
    touching = sd <= threshold
    normals = query.normals.double().cpu()[touching]
    spread = 0.0
    if len(normals) >= 2:
        lowest_cos = float((normals @ normals.T).min().clamp(-1.0, 1.0))
        spread = math.degrees(math.acos(lowest_cos))
    contacts = int(touching.sum())
    depth = float((-sd.min()).clamp_min(0.0) * 1000.0)
    holds = (contacts >= FIRM_MIN_CONTACTS and spread >= FIRM_MIN_SPREAD_DEG
             and depth <= FIRM_MAX_DEPTH_MM)
    return FirmHold(holds=holds, contacts=contacts, spread_deg=spread, depth_mm=depth)
