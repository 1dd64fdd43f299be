"""Calibration of one SMPL-X body against one Anny body: the alignment pose and the offsets
that carry SMPL-X's joints and surface points along with Anny's bones.

Alignment. Anny's identity pose (its rest A-pose, pelvis at the origin) is the common pose:
the SMPL-X body (a T-pose at rest) is posed into it by matching the direction of every
mapped bone (parent joint -> joint, :mod:`goalgrasp.retarget.joint_map`) to Anny's, with a
small pull towards its rest rotations (so the twist about each bone stays SMPL-X's own),
then placed with its pelvis above Anny's and its soles at Anny's sole height (the feet, not
the pelvis, stand where Anny's stand).

Offsets (all in the carrying Anny bone's axes at the alignment pose, meters), with ``a`` the
Anny joints and ``G`` their skinning rotations (the rotation each applies to its rest
vertices) in a frame ``t``, built from the root down the SMPL-X tree (``p`` the parent):

    joint target    y_0(t) = a_base(0)(t) + G_carrier(0)(t) o_0
                    y_j(t) = y_p(t) + a_base(j)(t) - a_base(p)(t) + G_carrier(j)(t) o_j
    surface target  z_i(t) = y_k(i)(t) + G_bone(i)(t) e_i
    start rotation  Gsx_j(t) = G_segment(j)(t) S_j      (S_j: alignment-pose rotation)

``o_j`` is how much longer SMPL-X's bone p -> j is than Anny's (the difference of the two
bodies' offsets at the alignment pose), carried by the Anny bone ending at ``base(j)``, so
each target bone is Anny's bone of that frame plus a rigidly turning correction: the targets
are Anny's motion on SMPL-X's proportions, and at the alignment pose they are exactly the
aligned SMPL-X joints. ``e_i`` is a surface point's offset from its SMPL-X joint ``k(i)``
(its largest skinning weight), turned by the Anny bone of its corresponding Anny vertex: the
surface gives each bone's twist. The reach (:mod:`goalgrasp.retarget.reach`) builds the same
chain with the wrist at Anny's wrist, so that SMPL-X's hand grasps where Anny's did.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel, BodyOutput
from goalgrasp.retarget.joint_map import JointMap
from goalgrasp.rotation_maps import rotvec_to_rotmat

__all__ = ["Calibration", "align_smplx", "calibrate", "anny_frames", "chain_targets"]


@dataclass
class Calibration:
    """One SMPL-X body calibrated against one Anny body (module docstring).

    Attributes:
        rotations: (55, 3, 3) SMPL-X local rotations of the alignment pose.
        translation: (3,) its pelvis, meters.
        joint_offsets: (55, 3) ``o_j``; start_rotations: (55, 3, 3) ``S_j``.
        surface_offsets: (K, 3) ``e_i`` of the correspondence's points.
        anny_vertex_bones: (K,) the Anny bone turning each point (its Anny vertex's largest
            weight); surface_joints: (K,) ``k(i)``, the SMPL-X joint it hangs from.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    joint_offsets: torch.Tensor
    start_rotations: torch.Tensor
    surface_offsets: torch.Tensor
    anny_vertex_bones: torch.Tensor
    surface_joints: torch.Tensor


def _dominant_bones(body: BodyModel, vertex_ids: torch.Tensor) -> torch.Tensor:
    best = body.skin_weights[vertex_ids].argmax(1)
    return body.skin_indices[vertex_ids].gather(1, best[:, None])[:, 0]


def anny_frames(anny: BodyModel, shape: torch.Tensor, rotations: torch.Tensor,
                translation: torch.Tensor, vertex_ids: torch.Tensor) -> BodyOutput:
    """Anny posed (T frames) with only ``vertex_ids`` skinned: joints (T, J, 3), vertices
    (T, K, 3) and skinning rotations (T, J, 3, 3)."""
    rest = anny.rest(shape.reshape(1, -1).to(anny.dtype), vertex_ids)
    return anny.pose(rest, rotations.to(anny.dtype), translation.to(anny.dtype))


def align_smplx(smplx: BodyModel, betas: torch.Tensor, anny_pose: BodyOutput,
                anny_soles_z: float, jmap: JointMap, iterations: int = 40
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """SMPL-X's alignment pose (module docstring): local rotations (55, 3, 3) and pelvis (3,).

    Args:
        anny_pose: Anny at its identity pose (batch 1); anny_soles_z: its lowest sole height.
    """
    dtype = smplx.dtype
    parents = torch.tensor(smplx.parents)
    mapped = torch.as_tensor(jmap.mapped)
    pairs = torch.tensor([j for j in range(1, smplx.num_joints)
                          if mapped[j] and mapped[parents[j]]])
    base = torch.as_tensor(jmap.base)
    want = anny_pose.joints[0, base[pairs]] - anny_pose.joints[0, base[parents[pairs]]]
    want = want / want.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    rest = smplx.rest(betas.to(dtype), torch.zeros(1, dtype=torch.long))  # joints only
    free = (~torch.as_tensor(jmap.neutral)).to(dtype)[:, None]
    w = torch.zeros(smplx.num_joints, 3, dtype=dtype, requires_grad=True)
    opt = torch.optim.Adam([w], lr=0.1)
    zero = torch.zeros(1, 3, dtype=dtype)
    for _ in range(iterations):
        rot = rotvec_to_rotmat(w * free)[None]
        joints = smplx.pose(rest, rot, zero).joints[0]
        got = joints[pairs] - joints[parents[pairs]]
        got = got / got.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        loss = (got - want).square().sum() + 1e-3 * (w * free).square().sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        rot = rotvec_to_rotmat(w * free)
        soles = smplx.regions.soles.to(rest.vertices.device)
        out = smplx.pose(smplx.rest(betas.to(dtype), soles), rot[None], zero)
        trans = anny_pose.joints[0, int(base[0])].clone()
        trans[2] = trans[2] + anny_soles_z - out.vertices[0, :, 2].min()
    return rot, trans


def calibrate(smplx: BodyModel, betas: torch.Tensor, anny: BodyModel, anny_shape: torch.Tensor,
              jmap: JointMap, smplx_ids: torch.Tensor, anny_ids: torch.Tensor) -> Calibration:
    """Align and compute the offsets (module docstring) for the correspondence
    ``smplx_ids`` (K,) <-> ``anny_ids`` (K,)."""
    dtype = smplx.dtype
    with torch.no_grad():
        ids = torch.cat([anny_ids, anny.regions.soles])
        a = anny_frames(anny, anny_shape, anny.identity_pose(), torch.zeros(1, 3), ids)
        soles_z = float(a.vertices[0, len(anny_ids):, 2].min())
    rot, trans = align_smplx(smplx, betas, a, soles_z, jmap)
    with torch.no_grad():
        s = smplx.pose(smplx.rest(betas.to(dtype), smplx_ids), rot[None], trans[None])
        ga = a.global_rotations[0].to(dtype)
        ja = a.joints[0].to(dtype)
        base, carrier = torch.as_tensor(jmap.base), torch.as_tensor(jmap.carrier)
        segment = torch.as_tensor(jmap.segment)
        offset = s.joints[0] - ja[base]                      # world, alignment pose
        parents = torch.tensor(smplx.parents)
        rel = offset.clone()
        rel[1:] = offset[1:] - offset[parents[1:]]
        o = (ga[carrier].transpose(-1, -2) @ rel[..., None])[..., 0]
        start = ga[segment].transpose(-1, -2) @ s.global_rotations[0]
        bones = _dominant_bones(anny, anny_ids)
        owners = _dominant_bones(smplx, smplx_ids)
        e = (ga[bones].transpose(-1, -2) @ (s.vertices[0] - s.joints[0, owners])[..., None])
    return Calibration(rotations=rot, translation=trans, joint_offsets=o, start_rotations=start,
                       surface_offsets=e[..., 0], anny_vertex_bones=bones, surface_joints=owners)


def chain_targets(anny_joints: torch.Tensor, rotations: torch.Tensor, cal: Calibration,
                  jmap: JointMap, parents: list[int],
                  anchors: dict[int, torch.Tensor] | None = None) -> torch.Tensor:
    """(T, 55, 3) joint targets ``y`` (module docstring), meters.

    Args:
        anny_joints: (T, 55, 3) Anny's joints ``a_base(j)`` for each SMPL-X joint.
        rotations: (T, J, 3, 3) Anny's skinning rotations.
        cal: the calibration; jmap: the joint map; parents: SMPL-X's.
        anchors: SMPL-X joint -> (T, 3) positions replacing its target (its subtree follows).
    """
    carrier = torch.as_tensor(jmap.carrier)
    turned = (rotations[:, carrier] @ cal.joint_offsets[..., None])[..., 0]    # (T, 55, 3)
    out = torch.empty_like(anny_joints)
    out[:, 0] = anny_joints[:, 0] + turned[:, 0]
    for j in range(1, len(parents)):
        p = parents[j]
        out[:, j] = out[:, p] + anny_joints[:, j] - anny_joints[:, p] + turned[:, j]
        if anchors and j in anchors:
            out[:, j] = anchors[j]
    if anchors and 0 in anchors:
        raise ValueError("the root cannot be anchored; anchor joints below it.")
    return out
