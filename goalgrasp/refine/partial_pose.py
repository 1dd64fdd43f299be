"""Posing when only some joints move: forward kinematics of their subtrees alone.

Finger settling moves the right hand's joints and foot planting the legs'; every other joint
keeps its pose through the whole optimisation. :class:`PartialPose` runs the full forward
kinematics once (no gradients), then, per call, chains only the joints below the moving ones
(the hand: about 5 of the body's 16 levels) and skins the requested vertices with the same
formulas as :meth:`goalgrasp.body.BodyModel.pose` (``goalgrasp/body/skinning.py``), so the
result is the same to rounding. A backend with pose correctives (SMPL-X: its vertices depend
on every joint's rotation) falls back to the full :meth:`~goalgrasp.body.BodyModel.pose`.
:func:`depends_on` tells which vertices move at all when only those joints do.
Conventions: meters, the body's dtype and device.
"""

from __future__ import annotations

import torch

from goalgrasp.body import BodyModel
from goalgrasp.body.base import RestState
from goalgrasp.body.skinning import (
    forward_kinematics,
    linear_blend_skinning,
    reference_offsets,
    skinning_rotations,
)

__all__ = ["PartialPose", "depends_on", "subtree_mask"]


def subtree_mask(body: BodyModel, joints: torch.Tensor) -> torch.Tensor:
    """(J,) bool: the joints ``joints`` (M,) and every joint below them."""
    parents = body.parents
    mask = torch.zeros(len(parents), dtype=torch.bool, device="cpu")  # host bookkeeping, once
    mask[joints.cpu()] = True
    for j in range(1, len(parents)):  # parents come before their children
        mask[j] |= bool(mask[parents[j]])
    return mask.to(joints.device)


def depends_on(body: BodyModel, vertex_ids: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """(V',) bool: which of the vertices ``vertex_ids`` (V',) move when the joints ``joints``
    (M,) rotate (one of their skinning joints, with a nonzero weight, is in those subtrees)."""
    moving = subtree_mask(body, joints).to(body.skin_indices.device)
    ids = vertex_ids.to(body.skin_indices.device)
    hit = moving[body.skin_indices[ids]] & (body.skin_weights[ids] > 0)
    return hit.any(-1).to(vertex_ids.device)


class PartialPose:
    """Vertices of N poses in which only the joints ``moving`` (and so their subtrees) change.

    Args:
        body: the body model.
        rest: its rest state of the N poses' bodies (batch N or 1; the vertices to skin).
        rotations: (N, J, 3, 3) the poses' local rotations (those of the fixed joints are
            used as given); translation: (N, 3) root positions, meters (fixed).
        moving: (M,) the joints that may change.
    """

    def __init__(self, body: BodyModel, rest: RestState, rotations: torch.Tensor,
                 translation: torch.Tensor, moving: torch.Tensor) -> None:
        self.body, self.rest, self.translation = body, rest, translation
        self.full = type(body).pose_correctives is not BodyModel.pose_correctives
        if self.full:
            return
        dev = rotations.device
        parents = body.parents_tensor.to(dev)
        self.parents = parents
        levels = [idx.to(dev) for idx in body.fk_levels]  # built once with the body
        with torch.no_grad():
            self.offsets = reference_offsets(rest.joints, parents, rest.orientations)
            self.chained, self.joints = forward_kinematics(
                rotations.detach(), translation.detach(), self.offsets, parents, levels)
        sub = subtree_mask(body, moving).to(dev)
        self.levels = [idx[sub[idx]] for idx in levels if bool(sub[idx].any())]
        ids = rest.vertex_ids
        self.weights = body.skin_weights if ids is None else body.skin_weights[ids]
        self.indices = body.skin_indices if ids is None else body.skin_indices[ids]

    def vertices(self, rotations: torch.Tensor) -> torch.Tensor:
        """(N, V', 3) posed vertices for rotations (N, J, 3, 3) that differ from the fixed
        poses' only at the moving joints (differentiable)."""
        return self.pose(rotations)[0]

    def pose(self, rotations: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`vertices` (N, V', 3) with the skinning rotations ``F A`` (N, J, 3, 3) and the
        world joint positions (N, J, 3) (meters) they were skinned with."""
        if self.full:
            out = self.body.pose(self.rest, rotations, self.translation)
            return out.vertices, out.global_rotations, out.joints
        batch = rotations.shape[0]
        offsets = self.offsets.expand(batch, -1, -1)
        glob_r, glob_p = self.chained.clone(), self.joints.clone()
        for idx in self.levels:
            par = self.parents[idx]
            parent_r = glob_r[:, par]
            glob_r[:, idx] = parent_r @ rotations[:, idx]
            glob_p[:, idx] = glob_p[:, par] + (parent_r @ offsets[:, idx, :, None])[..., 0]
        glob = skinning_rotations(glob_r, self.rest.orientations)
        vertices = linear_blend_skinning(self.rest.vertices.expand(batch, -1, -1), self.weights,
                                         self.indices, glob, glob_p, self.rest.joints)
        return vertices, glob, glob_p
