"""Errors against reference motions (V2V, rotation, translation) and sample diversity.

Conventions (DESIGN §2, §9): meters in; vertex, translation and diversity errors out in
centimeters, rotation errors in degrees. Inputs are ``torch.Tensor`` or ``numpy.ndarray``
(computed in float64 on the CPU, not differentiable).
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp.metrics._arrays import ArrayLike, as_numpy, check_same_shape, points64
from goalgrasp.rotation_maps import rotmat_geodesic_distance

__all__ = ["v2v_error", "rotation_error", "translation_error", "diversity"]


def v2v_error(pred: ArrayLike, ref: ArrayLike, ids: ArrayLike | None = None) -> float:
    """Mean per-vertex Euclidean error (V2V), cm.

    Args:
        pred, ref: (..., V, 3) vertices, meters, same shape.
        ids: optional (V',) vertex ids to restrict to (e.g. hands, feet).
    Returns:
        mean over all leading dims and (selected) vertices, centimeters.
    """
    p = points64("pred", pred, ("V", 3))
    r = points64("ref", ref, ("V", 3))
    check_same_shape(p, r)
    if ids is not None:
        sel = torch.as_tensor(as_numpy(ids).astype(np.int64)).reshape(-1)
        p, r = p[..., sel, :], r[..., sel, :]
    if p.numel() == 0:
        raise ValueError("v2v_error got no vertex to compare.")
    return float((p - r).norm(dim=-1).mean() * 100.0)


def rotation_error(pred: ArrayLike, ref: ArrayLike) -> float:
    """Mean geodesic angle between rotations, degrees
    (:func:`~goalgrasp.rotation_maps.rotmat_geodesic_distance`).

    Args:
        pred, ref: (..., J, 3, 3) rotation matrices, same shape.
    Returns:
        mean over all leading dims and joints, degrees.
    """
    p = points64("pred", pred, (3, 3))
    r = points64("ref", ref, (3, 3))
    check_same_shape(p, r)
    if p.numel() == 0:
        raise ValueError("rotation_error got no rotation to compare.")
    return float(torch.rad2deg(rotmat_geodesic_distance(p, r)).mean())


def translation_error(pred: ArrayLike, ref: ArrayLike) -> float:
    """Mean Euclidean translation error, cm.

    Args:
        pred, ref: (..., 3) translations, meters, same shape.
    Returns:
        centimeters.
    """
    p = points64("pred", pred, (3,))
    r = points64("ref", ref, (3,))
    check_same_shape(p, r)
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
    s = points64("samples", samples, ("N", "V", 3), leading=False)
    n = s.shape[0]
    if n < 2 or s.shape[1] == 0:
        raise ValueError(f"diversity needs N >= 2 samples of V >= 1 vertices, got shape "
                         f"{tuple(s.shape)}.")
    total = sum(float((s[i + 1 :] - s[i]).norm(dim=-1).mean(dim=1).sum()) for i in range(n - 1))
    return total / (n * (n - 1) / 2) * 100.0
