"""Joint-angle transfer from a motion-capture skeleton onto Anny, rest-pose differences removed.

Step 2 of :mod:`goalgrasp.synth.mocap_retarget`. Inputs are the (scaled) clip's points per role
(``goalgrasp.data.mocap.skeleton.SKELETON_ROLES``), each (T, 3), world frame, z up, meters.
Rotations are (T, 3, 3) world rotations of Anny's bones (their chained rotations ``F``: they take
a vector of the reference pose, all rotations identity, to the world) or local rotations in
rest-aligned axes (``F_parent^T F``), float32.

Each bone's world rotation turns its reference-pose direction onto the clip's bone direction
and a second reference direction onto the clip's matching one (:func:`~goalgrasp.synth.
mocap_plant.align`); only directions between joint centres are used, never the two rest poses'
own angles (Anny's A-pose, the clip's T-pose), so the rest differences drop out:

- **pelvis**: the hip line, with world up as the second direction (yaw and obliquity from the
  clip, no pitch: pelvis tilt is not seen from joint centres);
- **trunk**: hip midpoint -> neck base with the shoulder line, spread evenly over
  ``spine05..spine01`` and turned as a whole so that the chain's tip follows the clip
  (:func:`spread`);
- **neck and head**: their rotation relative to the trunk (neck base -> head with the eye line,
  or the shoulder line) and the head's relative to the neck (head -> eyes with the eye line),
  less the clip's mean inclination (the part about the lateral axis of its mean over the
  clip): where skeletons put the head joint differs by 10-20 deg of neck inclination (Anny's
  cervical line leans 19 deg forward at rest, the Daz-friendly CMU skeleton's 10), which a
  direct transfer would turn into a raised chin; the clip's mean head roll and turn are kept;
- **upper arm, forearm**: shoulder -> elbow -> wrist with the elbow's hinge axis (the normal of
  their plane); **thigh, shin**: hip -> knee -> ankle with the knee's hinge axis; a hinge bent
  less than ``straight`` blends its axis into the parent's (:func:`hinge_axis`).

Clavicles, twist bones, wrists, fingers and eyes keep the reference pose; the feet and the final
legs come from the planting step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.rotation_maps import (
    rotmat_to_rotvec,
    rotmat_to_unitquat,
    rotvec_to_rotmat,
    special_procrustes,
    unitquat_to_rotmat,
)
from goalgrasp.synth import mocap_plant as plant

__all__ = [
    "ANNY_JOINTS",
    "SIDES",
    "AnnyReference",
    "anny_reference",
    "joint_index",
    "apply",
    "power",
    "rotation_between",
    "neutral_pitch",
    "hinge_axis",
    "spread",
    "transfer_angles",
]

ANNY_JOINTS = {
    "root": "root", "spine": ("spine05", "spine04", "spine03", "spine02", "spine01"),
    "neck": ("neck01", "neck02", "neck03"), "head": "head", "eyes": ("eye.L", "eye.R"),
    "hip": ("upperleg01.L", "upperleg01.R"), "knee": ("lowerleg01.L", "lowerleg01.R"),
    "ankle": ("foot.L", "foot.R"), "shoulder": ("upperarm01.L", "upperarm01.R"),
    "elbow": ("lowerarm01.L", "lowerarm01.R"), "wrist": ("wrist.L", "wrist.R"),
}
"""The Anny (``anny-notoes`` rig) joints the retargeting drives or reads; (left, right) pairs."""
SIDES = ("left", "right")


@dataclass
class AnnyReference:
    """Anny's reference pose (identity rotations) for one shape: joints and foot geometry.

    Attributes:
        joints: (J, 3) reference joint positions, meters, root at the origin.
        sole_ids: (n_l + n_r,) vertex ids of both soles, left then right.
        n_left: how many of them are the left sole's.
        sole: per side (n, 3) sole vertices relative to the ankle joint.
        heel, toe: per side (3,) heel and toe pivot points relative to the ankle (at the
            height of the lowest sole vertex).
        forward: per side (3,) horizontal heel -> toe unit direction.
        toe_ids: per side the positions (into ``sole_ids``) of the vertices averaged as the toe.
        thigh, shin: per side hip-knee and knee-ankle lengths, meters.
    """

    joints: torch.Tensor
    sole_ids: torch.Tensor
    n_left: int
    sole: list[torch.Tensor]
    heel: list[torch.Tensor]
    toe: list[torch.Tensor]
    forward: list[torch.Tensor]
    toe_ids: list[torch.Tensor]
    thigh: list[float]
    shin: list[float]

    @property
    def leg(self) -> float:
        """Hip-to-ankle length (thigh + shin), mean of both legs, meters."""
        return 0.5 * sum(t + s for t, s in zip(self.thigh, self.shin, strict=True))


def joint_index(body: BodyModel, name: str) -> int:
    """Index of Anny joint ``name`` in ``body``; ValueError when the body is no Anny."""
    if name not in body.joint_names:
        raise ValueError(f"retargeting drives Anny's joints; body {body.name!r} has no joint "
                         f"{name!r} (use goalgrasp.body.anny_body.AnnyBody()).")
    return body.joint_names.index(name)


def anny_reference(body: BodyModel, shape: torch.Tensor) -> AnnyReference:
    """:class:`AnnyReference` of ``body`` for ``shape`` (1, S)."""
    regions = body.regions
    ids = torch.cat([regions.left_sole, regions.right_sole]).long()
    with torch.no_grad():
        rest = body.rest(shape, vertex_ids=ids)
        eye = body.identity_pose(1).to(shape.dtype)
        out = body.pose(rest, eye, torch.zeros(1, 3, dtype=shape.dtype))
    joints, verts = out.joints[0].float(), out.vertices[0].float()
    n_left = len(regions.left_sole)
    sole, heel, toe, forward, toe_ids, thigh, shin = [], [], [], [], [], [], []
    for k, part in enumerate((verts[:n_left], verts[n_left:])):
        hip, knee, ankle = (joints[joint_index(body, ANNY_JOINTS[j][k])] for j in
                            ("hip", "knee", "ankle"))
        rel = part - ankle
        along = -rel[:, 1]  # the body faces -y: forward coordinate
        front = torch.nonzero(along >= along.max() - 0.03)[:, 0]
        heel_pt = rel[along <= along.min() + 0.02].mean(0)
        toe_pt = rel[front].mean(0)
        heel_pt[2] = toe_pt[2] = rel[:, 2].min()
        f = toe_pt - heel_pt
        f[2] = 0.0
        sole.append(rel)
        heel.append(heel_pt)
        toe.append(toe_pt)
        forward.append(plant.unit(f))
        toe_ids.append(front + (0 if k == 0 else n_left))
        thigh.append(float((knee - hip).norm()))
        shin.append(float((ankle - knee).norm()))
    return AnnyReference(joints, ids, n_left, sole, heel, toe, forward, toe_ids, thigh, shin)


# --- rotation helpers ----------------------------------------------------------------------------
def apply(rot: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """(T, 3) rotations (T, 3, 3) applied to vectors (3,) or (T, 3)."""
    return (rot @ v.expand(rot.shape[0], 3)[..., None])[..., 0]


def power(rotation: torch.Tensor, share: float) -> torch.Tensor:
    """(..., 3, 3) the rotation about the same axis by ``share`` of its angle."""
    return rotvec_to_rotmat(rotmat_to_rotvec(rotation) * share)


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(T, 3, 3) smallest rotations taking unit vectors ``a`` to ``b`` (T, 3)."""
    axis = torch.linalg.cross(a, b)
    angle = torch.atan2(axis.norm(dim=-1), (a * b).sum(-1))
    return rotvec_to_rotmat(plant.unit(axis) * angle[:, None])


def neutral_pitch(rotations: torch.Tensor) -> torch.Tensor:
    """(3, 3) the part about the second axis (y) of the rotation nearest the mean of (T, 3, 3)
    rotations (the twist of their chordal mean's swing-twist decomposition about y)."""
    mean = rotmat_to_unitquat(special_procrustes(rotations.mean(0)))  # x, y, z, w
    twist = mean * mean.new_tensor([0.0, 1.0, 0.0, 1.0])
    return unitquat_to_rotmat(twist / twist.norm().clamp_min(1e-9))


def hinge_axis(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor, fallback: torch.Tensor,
               straight: float) -> torch.Tensor:
    """(T, 3) hinge axis of the chain a -> b -> c (the normal of its plane, on the side of
    ``fallback``), blended into ``fallback`` (T, 3) as the chain straightens below
    ``straight`` radians of bend."""
    upper, lower = b - a, c - b
    n = torch.linalg.cross(upper, lower)
    sin = n.norm(dim=-1) / (upper.norm(dim=-1) * lower.norm(dim=-1)).clamp_min(1e-9)
    n = plant.unit(n)
    fb = plant.unit(fallback)
    n = torch.where(((n * fb).sum(-1) < 0)[:, None], -n, n)
    w = (sin / math.sin(straight)).clamp(0.0, 1.0)[:, None]
    return plant.unit(w * n + (1.0 - w) * fb)


def spread(rot: torch.Tensor, joints: torch.Tensor, chain: list[int], g_parent: torch.Tensor,
           g_target: torch.Tensor, direction: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
    """Spread the rotation from ``g_parent`` to ``g_target`` evenly over the joints of
    ``chain`` (each the parent of the next; its last entry is the tip joint), in place on
    ``rot``, turned as a whole so that ``base`` (T, 3) plus the chain's span points along
    ``direction`` (T, 3). Returns the (T, 3, 3) world rotation of the chain's last joint."""
    links = chain[:-1]
    piece = power(g_parent.transpose(-1, -2) @ g_target, 1.0 / len(links))
    span = torch.zeros_like(base)
    world = g_parent
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        world = world @ piece
        span = span + apply(world, joints[b] - joints[a])
    turn = torch.eye(3).expand_as(piece)
    for _ in range(2):  # the base does not turn with the chain: converge in two steps
        now = plant.unit(base + apply(turn, span))
        turn = rotation_between(now, plant.unit(direction)) @ turn
    for k, index in enumerate(links):
        rot[:, index] = piece
        if k == 0:
            rot[:, index] = g_parent.transpose(-1, -2) @ turn @ g_parent @ piece
    return turn @ g_target


# --- the transfer ------------------------------------------------------------------------------
def _relative(g_parent: torch.Tensor, rest_parent: torch.Tensor, clip_parent: torch.Tensor,
              clip_child: torch.Tensor) -> torch.Tensor:
    """(T, 3, 3) world rotation of a child bone that deviates from ``g_parent`` as the clip's
    child frame (relative to the clip's parent frame) deviates from its mean inclination about
    the parent's lateral axis (module docstring, "neck and head"); the deviation is carried
    into Anny's rest axes by ``rest_parent``. Frames are :func:`~goalgrasp.synth.mocap_plant.
    frame` (primary, lateral), so their second axis is the lateral one."""
    relative = clip_parent.transpose(-1, -2) @ clip_child
    change = relative @ neutral_pitch(relative).T
    return g_parent @ rest_parent @ change @ rest_parent.T


def transfer_angles(body: BodyModel, ref: AnnyReference, q: dict[str, torch.Tensor],
                    straight_deg: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Local rotations of the root, trunk, neck, head and arms (module docstring).

    Args:
        body: the Anny body model.
        ref: its :class:`AnnyReference`.
        q: role -> (T, 3) clip points (scaled to Anny), the roles of
            ``goalgrasp.data.mocap.skeleton.skeleton_roles``.
        straight_deg: degrees of bend below which a hinge axis blends into its parent's.
    Returns:
        ``(rot, world)``: (T, J, 3, 3) local rotations (identity for the legs and the rest),
        and the world rotations ``root``, ``left_thigh``, ``right_thigh`` (T, 3, 3).
    """
    t_count = q["pelvis"].shape[0]
    j = ref.joints
    at = {name: joint_index(body, name) for group in ANNY_JOINTS.values()
          for name in ((group,) if isinstance(group, str) else group)}
    rot = torch.eye(3).expand(t_count, len(body.joint_names), 3, 3).clone()
    x_axis, z_axis = j.new_tensor([1.0, 0.0, 0.0]), j.new_tensor([0.0, 0.0, 1.0])
    hips = [j[at[n]] for n in ANNY_JOINTS["hip"]]
    shoulders = [j[at[n]] for n in ANNY_JOINTS["shoulder"]]
    g_root = plant.align(q["left_hip"] - q["right_hip"], z_axis.expand(t_count, 3),
                         hips[0] - hips[1], z_axis)
    rot[:, at["root"]] = g_root
    mid = 0.5 * (q["left_hip"] + q["right_hip"])
    rest_trunk = plant.frame(j[at["neck01"]] - 0.5 * (hips[0] + hips[1]),
                             shoulders[0] - shoulders[1])
    clip_trunk = plant.frame(q["neck_base"] - mid, q["left_shoulder"] - q["right_shoulder"])
    chain = [at[n] for n in ANNY_JOINTS["spine"]] + [at["neck01"]]
    base = apply(g_root, j[chain[0]] - 0.5 * (hips[0] + hips[1]))
    g_trunk = spread(rot, j, chain, g_root, clip_trunk @ rest_trunk.T, q["neck_base"] - mid,
                     base)
    if "head" in q:
        eyes = ("left_eye" in q and "right_eye" in q)
        side = q["left_eye"] - q["right_eye"] if eyes else q["left_shoulder"] - q["right_shoulder"]
        rest_eyes = j[at["eye.L"]] - j[at["eye.R"]]
        clip_neck = plant.frame(q["head"] - q["neck_base"], side)
        g_neck = _relative(g_trunk, rest_trunk, clip_trunk, clip_neck)
        chain = [at[n] for n in ANNY_JOINTS["neck"]] + [at["head"]]
        g_neck = spread(rot, j, chain, g_trunk, g_neck,
                        apply(g_neck, j[at["head"]] - j[at["neck01"]]), torch.zeros_like(mid))
        if eyes:
            rest_neck = plant.frame(j[at["head"]] - j[at["neck01"]], rest_eyes)
            gaze = 0.5 * (q["left_eye"] + q["right_eye"]) - q["head"]
            g_head = _relative(g_neck, rest_neck, clip_neck, plant.frame(gaze, side))
            rot[:, at["head"]] = g_neck.transpose(-1, -2) @ g_head
    straight = math.radians(straight_deg)
    thighs = []
    for k, s in enumerate(SIDES):
        sh, el, wr = (at[ANNY_JOINTS[n][k]] for n in ("shoulder", "elbow", "wrist"))
        u_up, u_low = j[el] - j[sh], j[wr] - j[el]
        n_rest = plant.unit(torch.linalg.cross(u_up, u_low))
        axis = hinge_axis(q[f"{s}_shoulder"], q[f"{s}_elbow"], q[f"{s}_wrist"],
                          apply(g_trunk, n_rest), straight)
        g_up = plant.align(q[f"{s}_elbow"] - q[f"{s}_shoulder"], axis, u_up, n_rest)
        g_low = plant.align(q[f"{s}_wrist"] - q[f"{s}_elbow"], axis, u_low, n_rest)
        rot[:, sh] = g_trunk.transpose(-1, -2) @ g_up
        rot[:, el] = g_up.transpose(-1, -2) @ g_low
        hp, kn = at[ANNY_JOINTS["hip"][k]], at[ANNY_JOINTS["knee"][k]]
        axis = hinge_axis(q[f"{s}_hip"], q[f"{s}_knee"], q[f"{s}_ankle"],
                          apply(g_root, x_axis), straight)
        thighs.append(plant.align(q[f"{s}_knee"] - q[f"{s}_hip"], axis, j[kn] - j[hp], x_axis))
    return rot, {"root": g_root, "left_thigh": thighs[0], "right_thigh": thighs[1]}
