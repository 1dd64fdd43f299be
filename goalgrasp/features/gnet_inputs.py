"""GNet's input frame: the approach frame, and the object centre it is built on.

**Approach frame** (our addition to the paper). Each grasp is expressed in a frame with the
object centre (bounding-box centre, :attr:`~goalgrasp.objects.mesh.PlacedObject.centre`) at
x = y = 0, its height kept, rotated about +z so that the horizontal direction from the body's
root (at the grasp frame) to the object centre is +x. GRAB's people always come from one side
of the table; our corpus approaches from random directions, and GNet has no other input that
says where the person comes from, so without this frame it would have to average over all
directions. At inference the approach direction is the start-to-object direction, which the
user knows (:mod:`goalgrasp.goal_grasp`). The frame uses the conventions of
:func:`goalgrasp.features.body_frame`: axes ``R`` (columns, world coordinates) and ``origin``,
``world = R @ local + origin``; ``R = rotz(yaw)`` with ``yaw`` the approach direction's angle
from world +x, ``origin = (c_x, c_y, 0)``.

Conventions (DESIGN §2): world right-handed, +z up, ground z = 0, meters, radians.
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp.objects import ObjectMesh
from goalgrasp.rotations import rotz

__all__ = ["approach_frame", "object_centre_local"]


def approach_frame(
    object_centre: torch.Tensor, direction: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The approach frame (module docstring) of objects approached along ``direction``.

    Args:
        object_centre: (B, 3) world object centres, meters.
        direction: (B, 2) horizontal world directions from the person towards the object (any
            length > 0; e.g. ``centre_xy - start_xy``).
    Returns:
        ``(R, origin, yaw)``: R (B, 3, 3) = rotz(yaw) (frame axes as columns), origin (B, 3) =
        (c_x, c_y, 0) meters, yaw (B,) radians.
    """
    if direction.dim() != 2 or direction.shape[1] != 2 or object_centre.shape != (
            direction.shape[0], 3):
        raise ValueError(f"object_centre and direction must have shapes (B, 3) and (B, 2), got "
                         f"{tuple(object_centre.shape)} and {tuple(direction.shape)}.")
    if bool((direction.norm(dim=1) < 1e-9).any()):
        raise ValueError("an approach direction has zero length; pass a start position away "
                         "from the object (or a non-zero direction).")
    yaw = torch.atan2(direction[:, 1], direction[:, 0])
    origin = torch.cat([object_centre[:, :2], torch.zeros_like(object_centre[:, :1])], dim=1)
    return rotz(yaw), origin, yaw


def object_centre_local(obj: ObjectMesh) -> np.ndarray:
    """(3,) the bounding-box centre of ``obj`` in its canonical frame, meters."""
    lo, hi = obj.vertices.min(0), obj.vertices.max(0)
    return ((lo + hi) / 2.0).astype(np.float64)
