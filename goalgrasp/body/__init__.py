"""Body models behind one interface (DESIGN §4): Anny (default) and SMPL-X (bring your own).

    body = create_body("anny")
    out = body(rotations, translation, shape)   # (B,J,3,3), (B,3), (B,S)
    out.vertices, out.joints                    # (B,V,3), (B,J,3), world frame, meters, z-up
    body.roles.index("wrist", "right")          # joint roles (JointRoles): no name matching
"""

from __future__ import annotations

from typing import Literal

import torch

from goalgrasp.body.base import FORWARD, UP, BodyModel, BodyOutput, RestState
from goalgrasp.body.limits import JointLimits, joint_limits
from goalgrasp.body.regions import VertexRegions
from goalgrasp.body.roles import JointRoles
from goalgrasp.body.standing import standing_pose

__all__ = [
    "BACKENDS",
    "FORWARD",
    "UP",
    "BodyModel",
    "BodyOutput",
    "JointLimits",
    "JointRoles",
    "RestState",
    "VertexRegions",
    "create_body",
    "joint_limits",
    "standing_pose",
]

BACKENDS = ("anny", "smplx")


def create_body(
    name: Literal["anny", "smplx"] = "anny",
    dtype: torch.dtype = torch.float32,
    **kwargs,
) -> BodyModel:
    """Build a body model.

    Args:
        name: ``"anny"`` (default; ships its data) or ``"smplx"`` (needs the user's model file:
            pass ``model_path=...``).
        dtype: float32 (default) or float64.
        kwargs: backend options (Anny: ``rig``; SMPL-X: ``model_path``, ``num_betas``,
            ``v_template``).
    """
    if name == "anny":
        from goalgrasp.body.anny_body import AnnyBody

        return AnnyBody(dtype=dtype, **kwargs)
    if name == "smplx":
        from goalgrasp.body.smplx import SMPLXBody

        return SMPLXBody(dtype=dtype, **kwargs)
    raise ValueError(f"Unknown body model {name!r}; available: {list(BACKENDS)}")
