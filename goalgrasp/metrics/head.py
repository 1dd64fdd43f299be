"""Head orientation error: does the head look at the object (DESIGN §9).

Conventions (DESIGN §2): world frame, meters in, degrees out. Inputs are ``torch.Tensor`` or
``numpy.ndarray`` (computed in float64 on the CPU, not differentiable).
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp._checks import check_shape
from goalgrasp.metrics._arrays import ArrayLike, as_numpy, points64, scalar_or_array

__all__ = ["head_orientation_error"]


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
    v = points64("vertices", vertices, ("V", 3))
    if head_pair is None:
        v = points64("vertices", v, (2, 3))
        back, front = v[..., 0, :], v[..., 1, :]
    else:
        pair = torch.as_tensor(as_numpy(head_pair).astype(np.int64))
        check_shape("head_pair", pair, (2,))
        back, front = v[..., pair[0], :], v[..., pair[1], :]
    target = points64("target_point", target_point, (3,))
    try:
        to_target = target - 0.5 * (back + front)
    except RuntimeError:
        raise ValueError(f"target_point shape {tuple(target.shape)} does not broadcast with the "
                         f"head's {tuple(back.shape)}.") from None
    head = (front - back).expand_as(to_target)
    angle = torch.atan2(torch.linalg.cross(head, to_target).norm(dim=-1),
                        (head * to_target).sum(-1))
    return scalar_or_array(torch.rad2deg(angle))
