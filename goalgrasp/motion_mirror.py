"""The mirror image of a :class:`~goalgrasp.motion.Motion` (left-hand grasps, ``docs/hands.md``).

:func:`mirror_motion` reflects a whole motion across a vertical plane
(:class:`~goalgrasp.body.mirror.Reflection` ``W``): the body's paired joints and vertices swap
(``body.roles.mirror``, :func:`~goalgrasp.body.mirror.vertex_mirror_map`), its local rotations
are conjugated (:func:`~goalgrasp.body.mirror.mirror_pose`), every point is reflected, the
object and the support are reflected with their faces' winding flipped (so they still face
outwards), the object pose becomes ``W pose diag(M, 1)`` (the pose of the mirrored canonical
mesh), and the grasping hand changes side. Mirroring twice gives the motion back (to float32
rounding). The body's vertices and joints are skinned again from the mirrored pose, so the
motion stays the body model's own (its exports check that); they are the reflected vertices
re-indexed by the twin map within the rig's symmetry (Anny: under a millimetre, its neck
joints being up to 1 mm off the centre line). The body's own triangles are kept: reflected
and re-indexed, they are the body's triangles with outward winding.

Conventions: world frame, meters, +z up.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.mirror import Reflection, mirror_pose, vertex_mirror_map
from goalgrasp.motion import Motion
from goalgrasp.objects.mirror import flip_faces, mirror_pose4

__all__ = ["mirror_motion", "other_hand"]


def other_hand(hand: str) -> str:
    """``"left"`` for ``"right"`` and back."""
    if hand not in ("right", "left"):
        raise ValueError(f"hand must be 'right' or 'left', got {hand!r}.")
    return "left" if hand == "right" else "right"


def _skin(body: BodyModel, rot: torch.Tensor, trans: torch.Tensor, shape: torch.Tensor,
          chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(T, V, 3) vertices and (T, J, 3) joints, float32, of a pose sequence."""
    vertices, joints = [], []
    rot, trans = rot.to(body.device, body.dtype), trans.to(body.device, body.dtype)
    with torch.no_grad():
        rest = body.rest(shape)
        for start in range(0, len(rot), chunk):
            out = body.pose(rest, rot[start:start + chunk], trans[start:start + chunk])
            vertices.append(out.vertices.float().cpu().numpy())
            joints.append(out.joints.float().cpu().numpy())
    return np.concatenate(vertices), np.concatenate(joints)


def mirror_motion(motion: Motion, body: BodyModel, reflection: Reflection) -> Motion:
    """The mirror image of ``motion`` (module docstring).

    Args:
        motion: a motion of ``body``.
        body: its body model (joint twins, vertex twins, rest root joint).
        reflection: the world reflection.
    Returns:
        A new, validated :class:`Motion`; ``meta`` is copied (its ``"hand"`` entry, when
        present, follows the hand).
    Raises:
        ValueError: the motion is of another body, or the body is not mirror-symmetric.
    """
    if body.name != motion.body_model or body.num_vertices != motion.num_vertices:
        raise ValueError(f"the motion was made with {motion.body_model!r} "
                         f"({motion.num_vertices} vertices), not {body.name!r} "
                         f"({body.num_vertices}); pass its body model.")
    twin = vertex_mirror_map(body)
    shape = torch.as_tensor(motion.shape, dtype=body.dtype, device=body.device).reshape(1, -1)
    rot, trans = mirror_pose(body, torch.as_tensor(motion.rotations, dtype=torch.float64),
                             torch.as_tensor(motion.translation, dtype=torch.float64),
                             reflection, shape)
    vertices, joints = _skin(body, rot, trans, shape)
    meta = dict(motion.meta)
    hand = other_hand(motion.hand)
    if "hand" in meta:
        meta["hand"] = hand
    out = dataclasses.replace(
        motion,
        vertices=vertices, joints=joints,
        rotations=rot.float().numpy(), translation=trans.float().numpy(),
        object_vertices=reflection.points(motion.object_vertices),
        object_faces=flip_faces(motion.object_faces),
        object_pose=mirror_pose4(reflection, motion.object_pose),
        head_vertex_ids=twin[motion.head_vertex_ids],
        support_vertices=reflection.points(motion.support_vertices),
        support_faces=flip_faces(motion.support_faces),
        hand=hand, hand_vertex_ids=twin[motion.hand_vertex_ids], meta=meta,
    )
    out.validate("mirror_motion")
    return out

