"""A natural standing pose for any body shape, placed on the ground (z = 0).

The pose: the backend's identity (reference) pose with the arms lowered beside the body
(upper arm pointing down, :data:`ARM_ABDUCTION` out to the side and
:data:`ARM_FORWARD` forward) and the elbows slightly bent (:data:`ELBOW_FLEX`); the lowest
sole vertex touches z = 0; the root stands above ``position`` and the body faces ``heading``.

Heading convention (CLI and everywhere, :mod:`goalgrasp.rotations`): radians about +z,
0 = facing +x, counter-clockwise. Every backend's rest body faces -y, so heading 0 is a +90°
turn of the root about z (:func:`goalgrasp.rotations.heading_rotation`).
"""

from __future__ import annotations

import math

import roma
import torch

from goalgrasp._checks import check_shape
from goalgrasp.body.base import FORWARD, BodyModel
from goalgrasp.rotations import heading_rotation, rotation_between

__all__ = ["standing_pose", "ARM_ABDUCTION", "ARM_FORWARD", "ELBOW_FLEX"]

ARM_ABDUCTION = math.radians(9.0)
ARM_FORWARD = math.radians(4.0)
ELBOW_FLEX = math.radians(14.0)


def _arm_pose(body: BodyModel, rotations: torch.Tensor, joints: torch.Tensor) -> None:
    """Lower both arms and bend the elbows, in place on ``rotations`` (identity elsewhere)."""
    dtype, device = rotations.dtype, rotations.device
    forward = torch.tensor(FORWARD, dtype=dtype, device=device)
    down = torch.tensor([0.0, 0.0, -1.0], dtype=dtype, device=device)
    for side in ("right", "left"):
        u, lo, h = (body.roles.index(role, side) for role in ("shoulder", "elbow", "wrist"))
        outward = torch.tensor([-1.0 if side == "right" else 1.0, 0.0, 0.0], dtype=dtype,
                               device=device)  # +x is the body's left
        target = (down * math.cos(ARM_ABDUCTION) + outward * math.sin(ARM_ABDUCTION)
                  + forward * math.sin(ARM_FORWARD))
        target = (target / target.norm()).expand(joints.shape[0], 3)
        upper_rot = rotation_between(_unit(joints[:, lo] - joints[:, u]), target)
        rotations[:, u] = upper_rot
        # Forearm: from its reference direction (after the upper arm turned) to the upper arm's
        # direction bent forward by ELBOW_FLEX about the arm's lateral axis.
        axis = _unit(torch.linalg.cross(target, forward.expand_as(target)))
        bent = (roma.rotvec_to_rotmat(axis * ELBOW_FLEX) @ target[..., None])[..., 0]
        forearm = (upper_rot @ _unit(joints[:, h] - joints[:, lo])[..., None])[..., 0]
        world = rotation_between(forearm, bent)
        # Local rotation of the forearm: its parents' chained rotation is upper_rot.
        rotations[:, lo] = upper_rot.transpose(-1, -2) @ world @ upper_rot


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def standing_pose(
    body: BodyModel,
    shape: torch.Tensor,
    position: torch.Tensor | None = None,
    heading: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Relaxed standing pose with the soles on z = 0.

    Args:
        body: a body model.
        shape: (B, S) shapes.
        position: (B, 2) ground position (x, y) under the root joint, meters; default origin.
        heading: (B,) facing direction in radians (0 = +x, counter-clockwise); default 0.
    Returns:
        rotations (B, J, 3, 3) and translation (B, 3) for ``body(rotations, translation, shape)``.
    """
    check_shape("shape", shape, ("B", body.shape_dim))
    batch = shape.shape[0]
    dtype, device = shape.dtype, shape.device
    position = torch.zeros(batch, 2, dtype=dtype, device=device) if position is None else position
    heading = torch.zeros(batch, dtype=dtype, device=device) if heading is None else heading
    check_shape("position", position, (batch, 2))
    check_shape("heading", heading, (batch,))
    with torch.no_grad():
        rest = body.rest(shape, vertex_ids=body.regions.soles.to(device))
        rotations = body.identity_pose(batch).to(dtype)
        zero = torch.zeros(batch, 3, dtype=dtype, device=device)
        joints = body.pose(rest, rotations, zero).joints
        _arm_pose(body, rotations, joints)
        rotations[:, 0] = heading_rotation(heading)
        soles = body.pose(rest, rotations, zero).vertices
        lowest = soles[..., 2].min(dim=1).values
    translation = torch.cat([position, -lowest[:, None]], dim=1)
    return rotations, translation
