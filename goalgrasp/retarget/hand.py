"""The grasping hand settled on the object, on the SMPL-X body itself.

The fit puts SMPL-X's hand where Anny's was, but two different hands never touch an object at
the same points. This step runs the project's finger settling
(:func:`goalgrasp.refine.hand_contact.settle_fingers`) on the SMPL-X body at the grasp frame,
with a wider notion of touching (a finger within :data:`TOUCH` of the surface is pulled onto
it, every hand vertex is pushed out), then blends the hand joints' change in over the
:data:`FADE` frames before the grasp (so the hand closes on the way in, without a jump) and
keeps it on the frames after it. A left-hand grasp is settled on the mirror image of the body
and the object (the settling works on the right hand), then mirrored back.
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.mirror import Reflection, mirror_pose
from goalgrasp.objects import ObjectSurface
from goalgrasp.refine.hand_contact import FingerSettleConfig, settle_fingers
from goalgrasp.rotation_maps import rotmat_to_rotvec, rotvec_to_rotmat

__all__ = ["TOUCH", "FADE", "settle_hand"]

#: A finger this close to the object (m) at the grasp frame is settled onto it.
TOUCH = 0.03
#: Frames before the grasp over which the settled hand blends in.
FADE = 10


def settle_hand(body: BodyModel, rotations: torch.Tensor, translation: torch.Tensor,
                shape: torch.Tensor, object_vertices: np.ndarray, object_faces: np.ndarray,
                grasp_frame: int, hand: str = "right", fade: int = FADE,
                config: FingerSettleConfig | None = None) -> torch.Tensor:
    """Settle the grasping hand (module docstring).

    Args:
        rotations: (T, J, 3, 3) local rotations; translation: (T, 3) pelvis, meters.
        shape: (1, S); object_vertices (N, 3) world frame, meters; object_faces (M, 3).
        grasp_frame: the frame of the grasp; hand: ``"right"`` or ``"left"``.
        fade: frames of blending before the grasp.
    Returns:
        (T, J, 3, 3) rotations, only the hand joints changed.
    """
    # Adam, as tuned for this wider touch on SMPL-X (whose pose correctives the LM solver's
    # Jacobian leaves out); the LM solver is not measured here.
    cfg = config or FingerSettleConfig(solver="adam", touch=TOUCH, near=TOUCH + 0.01, lr=0.04,
                                       iterations=25)
    g = int(grasp_frame)
    rot_g, trans_g = rotations[g:g + 1], translation[g:g + 1]
    verts = np.asarray(object_vertices, np.float64)
    reflection = None
    if hand == "left":  # settle the mirror image's right hand
        reflection = Reflection((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        rot_g, trans_g = mirror_pose(body, rot_g, trans_g, reflection, shape)
        verts = reflection.points(verts)
        faces = np.asarray(object_faces)[:, ::-1].copy()
    else:
        faces = np.asarray(object_faces)
    surface = ObjectSurface(verts, faces, n_samples=2048)
    settled = settle_fingers(body, rot_g, trans_g, shape, surface, config=cfg)
    if reflection is not None:
        settled, _ = mirror_pose(body, settled, trans_g, reflection, shape)
    joints = body.roles.ids("hand", hand)
    change = settled[0, joints] @ rotations[g, joints].transpose(-1, -2)   # (H, 3, 3)
    log = rotmat_to_rotvec(change)
    frames = rotations.shape[0]
    weight = torch.ones(frames, dtype=rotations.dtype)
    for t in range(frames):
        if t < g:
            weight[t] = max(0.0, 1.0 - (g - t) / max(fade, 1))
    blend = rotvec_to_rotmat(weight[:, None, None] * log[None])        # (T, H, 3, 3)
    out = rotations.clone()
    out[:, joints] = blend @ rotations[:, joints]
    return out
