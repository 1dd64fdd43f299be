"""Retarget a motion-capture clip onto Anny of any shape: joint-angle transfer plus planted feet.

Input: a :class:`goalgrasp.data.mocap.MocapClip` (joint positions only: ``read_bvh``,
``read_asf_amc``, ``load_mocap``, or :func:`goalgrasp.data.mocap.skeleton.read_cmu_bvh`), whose
points :func:`~goalgrasp.data.mocap.skeleton.skeleton_roles` names. Output: a
:class:`RetargetResult` for ``body(rotations, translation, shape)`` at 30 fps (DESIGN §2:
z-up, meters, the body's rotations relative to their parents in rest-aligned axes,
``rotations[:, 0]`` the root's world orientation, ``translation`` the root joint's world
position), with per-frame foot contacts.

Method, per frame and batched over frames (torch float32, deterministic, no optimiser):

1. **The clip, ready** (:func:`~goalgrasp.data.mocap.skeleton.prepare_clip`): its rest-pose
   lead-in dropped, resampled to 30 fps, then scaled by ``s`` = Anny's hip-to-ankle length over
   the clip's (median over frames, both legs), so every length, speed and the root path are
   Anny-sized.
2. **Angle transfer, rest-pose differences removed** (:mod:`goalgrasp.synth.mocap_transfer`):
   each bone's world rotation turns Anny's reference-pose bone direction onto the clip's, with a
   second direction for the twist (hip line for the pelvis, shoulder line for the trunk, the
   knee's and elbow's hinge axes for the limbs); neck and head move as the clip's deviate from
   their mean.
3. **Contacts** (:mod:`goalgrasp.synth.mocap_plant`): stance per foot from the clip's foot speed
   and height; short moments with neither foot down go to the landing foot.
4. **Feet planted**: each contact is laid flat on z = 0 with one yaw where the clip's ankle is on
   average, and rolls without slipping about its heel or toe while the clip's foot pitches (its
   pitch measured from the clip's own flat stance); between contacts a foot follows the clip's
   ankle path and orientation, offset by a smoothstep from one plant to the next.
5. **Root height**: the clip's, shifted per frame so that each stance leg keeps the clip's
   hip-to-ankle distance (its knee angle), smoothed, and lowered where a stance leg could not
   reach (:attr:`RetargetConfig.reach`).
6. **Legs**: a two-bone IK per leg (the knee's swivel from the transferred thigh) onto the ankle
   targets; swing legs keep the clip's hip-to-ankle distance from :attr:`RetargetConfig.
   swing_blend` after a contact on; the foot keeps its planted or carried orientation. The
   skinned soles are then checked and the targets corrected (:attr:`RetargetConfig.passes`):
   planted soles on z = 0 (the leaving foot of a double support 1 mm up), swing soles at least
   :attr:`RetargetConfig.clearance` above it.

What is kept from the clip: the root path (scaled), the pelvis yaw and obliquity, trunk lean and
twist, neck and head motion, arm swing with the elbows, the knee and hip motion (up to the two
skeletons' thigh/shin proportions), ankle pitch, foot placement and stance width (scaled by
``s``). What is not: pelvis tilt, wrist and finger motion, toe bending (the ``anny-notoes`` rig),
foot roll about its long axis, and any foot skating of the clip.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from goalgrasp.body.base import BodyModel
from goalgrasp.data.mocap import MocapClip
from goalgrasp.data.mocap.skeleton import lead_in_frames, prepare_clip, skeleton_roles
from goalgrasp.synth import mocap_plant as plant
from goalgrasp.synth.mocap_transfer import (
    ANNY_JOINTS,
    SIDES,
    AnnyReference,
    anny_reference,
    apply,
    joint_index,
    transfer_angles,
)

__all__ = ["RetargetConfig", "RetargetResult", "retarget_clip", "retarget_points"]


@dataclass(frozen=True)
class RetargetConfig:
    """Settings of :func:`retarget_clip` (module docstring)."""

    fps: float = 30.0
    """Output frame rate."""
    contact_speed: float = 0.6
    """m/s (Anny-scaled clip): the slower of a foot's ankle and toe is slower in contact. Not
    lower: the Daz-friendly CMU clips' feet slide at 0.3-0.6 m/s at heel strike and push-off
    (their skeleton is not the subject's)."""
    pivot_speed: float = 1.5
    """m/s: the faster of a foot's ankle and toe is slower in contact (a foot turning on its toe
    or heel faster than that is re-placed)."""
    contact_height: float = 0.04
    """Meters above the foot's local floor within which it may be in contact."""
    floor_window: float = 1.0
    """Seconds of the running minimum that gives a foot's local floor."""
    min_contact: float = 0.1
    """Seconds: shorter contacts are dropped."""
    min_swing: float = 0.1
    """Seconds: shorter gaps between contacts are filled."""
    max_flight: float = 0.1
    """Seconds: a shorter moment with neither foot down goes to the landing foot (a walk has
    no flight phase)."""
    flat_deadband_deg: float = 3.0
    """Degrees of foot pitch (from the clip's flat stance) within which a planted foot is flat."""
    straight_deg: float = 20.0
    """Degrees of bend from which a knee's or elbow's own plane alone gives its hinge axis."""
    root_smooth: float = 0.1
    """Seconds (Gaussian sigma) over which the root's height shift is smoothed."""
    reach: float = 0.995
    """Largest hip-to-ankle distance of a stance leg, as a share of its length."""
    passes: int = 3
    """Corrections from the skinned soles (the last one lifts swing feet, the others turn
    them)."""
    swing_blend: float = 0.1
    """Seconds from a contact over which a swing leg turns from following the planted ankle path
    to keeping the clip's own hip-to-ankle distance (its knee angle)."""
    clearance: float = 0.005
    """Meters a swing foot's lowest sole point stays above the ground (so the lowest point of
    the body is the planted foot's)."""
    unload: float = 0.001
    """Meters the leaving foot stands above the ground in double support
    (``mocap_plant.unloading``)."""

    def __post_init__(self) -> None:
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}.")
        if not 0.5 < self.reach < 1.0:
            raise ValueError(f"reach must be in (0.5, 1), got {self.reach}.")
        if self.passes < 0:
            raise ValueError(f"passes must be >= 0, got {self.passes}.")


@dataclass
class RetargetResult:
    """A retargeted clip.

    Attributes:
        rotations: (T, J, 3, 3) float32 local joint rotations of the body model.
        translation: (T, 3) float32 root joint world positions, meters, z up, ground z = 0.
        shape: (S,) float32 body shape.
        contacts: (T, 2) bool planted frames of the left and right foot (the clip's contacts).
        fps: frames per second (30).
        source: the clip's source.
        scale: the clip's lengths were multiplied by this (Anny leg / clip leg).
        lead_in: frames of the clip (at its own rate) dropped at the start as rest-pose lead-in.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    shape: torch.Tensor
    contacts: np.ndarray
    fps: float = 30.0
    source: str = ""
    scale: float = 1.0
    lead_in: int = 0

    @property
    def num_frames(self) -> int:
        """T, the number of frames."""
        return int(self.rotations.shape[0])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    return gaussian_filter1d(x, sigma, mode="nearest") if sigma > 0 else x


def _feet(q: dict[str, torch.Tensor], contacts: np.ndarray, ref: AnnyReference,
          cfg: RetargetConfig) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
    """Ankle targets (T, 3), foot yaws and pitches (T,) per side (step 4: planted contacts,
    swings carried from the clip)."""
    ankles, yaws, pitches = [], [], []
    lateral = q["left_hip"] - q["right_hip"]
    zero = torch.zeros_like(lateral[:, 0])
    facing = plant.unit(torch.stack([lateral[:, 1], -lateral[:, 0], zero], dim=-1))
    for k, s in enumerate(SIDES):
        ankle, toe = q[f"{s}_ankle"], q[f"{s}_toe"]
        yaw, pitch = plant.foot_angles(ankle, toe, facing)
        a_np, t_np = ankle.double().numpy(), toe.double().numpy()
        speed = np.maximum(*(np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * cfg.fps
                             for p in (a_np, t_np)))
        known = contacts[:, k]
        flat = known & (speed < 0.5 * cfg.contact_speed)
        calib = flat if flat.any() else (known if known.any() else np.ones_like(known))
        pitch = pitch - pitch[torch.from_numpy(calib)].median()
        runs = plant.contact_runs(known)
        planted, yaw_p, pitch_p = plant.stance_ankles(
            yaw, pitch, ankle, speed, runs, ref.sole[k], ref.heel[k], ref.toe[k],
            ref.forward[k], math.radians(cfg.flat_deadband_deg))
        offset = planted - ankle
        target = ankle + torch.cat([plant.fill_offsets(offset[:, :2], known, through_zero=True),
                                    plant.fill_offsets(offset[:, 2:], known)], dim=1)
        ankles.append(target)
        yaws.append(yaw + plant.fill_offsets(yaw_p - yaw, known))
        pitches.append(pitch + plant.fill_offsets(pitch_p - pitch, known))
    return ankles, yaws, pitches


def _root_height(q: dict[str, torch.Tensor], ankles: list[torch.Tensor], hips: list[torch.Tensor],
                 contacts: np.ndarray, ref: AnnyReference, cfg: RetargetConfig) -> torch.Tensor:
    """(T,) height shift of the root so that each stance leg keeps the clip's hip-to-ankle
    distance, smoothed, lowered where a stance leg could not reach (step 5)."""
    t_count = contacts.shape[0]
    need = np.zeros((t_count, 2))
    cap = np.full((t_count, 2), np.inf)
    for k, s in enumerate(SIDES):
        dist = (q[f"{s}_ankle"] - q[f"{s}_hip"]).norm(dim=-1).double().numpy()
        flat = (hips[k][:, :2] - ankles[k][:, :2]).norm(dim=-1).double().numpy()
        rise = (ankles[k][:, 2] - hips[k][:, 2]).double().numpy()
        length = cfg.reach * (ref.thigh[k] + ref.shin[k])
        need[:, k] = rise + np.sqrt(np.maximum(dist ** 2 - flat ** 2, (0.25 * dist) ** 2))
        cap[contacts[:, k], k] = (rise + np.sqrt(np.maximum(length ** 2 - flat ** 2, 0.0))
                                  )[contacts[:, k]]
    stance = contacts.any(axis=1)
    if not stance.any():
        return torch.zeros(t_count)
    share = contacts / np.maximum(contacts.sum(axis=1, keepdims=True), 1)
    shift = (need * share).sum(axis=1)
    frames = np.arange(t_count)
    shift = np.interp(frames, frames[stance], shift[stance])
    sigma = cfg.root_smooth * cfg.fps
    shift = _smooth(shift, sigma)
    deficit = np.minimum(0.0, cap.min(axis=1) - shift)
    width = 2 * max(1, int(round(2 * sigma))) + 1
    shift = shift + np.minimum(_smooth(minimum_filter1d(deficit, width, mode="nearest"), sigma),
                               deficit)
    return torch.from_numpy(shift).float()


def _swing_weights(contact: np.ndarray, cfg: RetargetConfig) -> torch.Tensor:
    """(T,) share of the clip's own hip-to-ankle distance a swing frame keeps (its knee angle):
    0 on contact frames, rising by a smoothstep to 1 over :attr:`RetargetConfig.swing_blend`
    seconds away from the nearest contact frame."""
    t_count = len(contact)
    if not contact.any():
        return torch.ones(t_count)
    frames = np.arange(t_count)
    known = np.flatnonzero(contact)
    after = np.searchsorted(known, frames).clip(0, len(known) - 1)
    before = (after - 1).clip(0, len(known) - 1)
    gap = np.minimum(np.abs(known[after] - frames), np.abs(known[before] - frames))
    u = np.clip(gap / max(cfg.swing_blend * cfg.fps, 1e-9), 0.0, 1.0)
    return torch.from_numpy(u * u * (3.0 - 2.0 * u)).float()


def _legs(rot: torch.Tensor, body: BodyModel, ref: AnnyReference, globals_: dict[str, torch.Tensor],
          hips: list[torch.Tensor], ankles: list[torch.Tensor],
          feet: list[torch.Tensor]) -> None:
    """Two-bone IK of both legs onto the ankle targets, in place on ``rot`` (step 6)."""
    j = ref.joints
    x_axis = j.new_tensor([1.0, 0.0, 0.0])
    g_root = globals_["root"]
    for k, s in enumerate(SIDES):
        hp, kn, an = (joint_index(body, ANNY_JOINTS[n][k]) for n in ("hip", "knee", "ankle"))
        u_thigh, u_shin = j[kn] - j[hp], j[an] - j[kn]
        knee_forward = plant.unit(torch.linalg.cross(u_thigh, x_axis))
        pole = apply(globals_[f"{s}_thigh"], knee_forward)
        knee, axis = plant.two_bone_ik(hips[k], ankles[k], pole, ref.thigh[k], ref.shin[k])
        g_thigh = plant.align(knee - hips[k], axis, u_thigh, x_axis)
        g_shin = plant.align(ankles[k] - knee, axis, u_shin, x_axis)
        rot[:, hp] = g_root.transpose(-1, -2) @ g_thigh
        rot[:, kn] = g_thigh.transpose(-1, -2) @ g_shin
        rot[:, an] = g_shin.transpose(-1, -2) @ feet[k]


def _toe_turn(rel: torch.Tensor, front: torch.Tensor, yaw: torch.Tensor, height: torch.Tensor
              ) -> torch.Tensor:
    """(T,) pitch change (radians, + raises the toes, at most 0.5 in size) about the ankle that
    brings a sole point at ``rel`` (T, 3) from the ankle up to ``height`` (T,) below the ankle;
    ``front`` (T,) bool says whether the point lies ahead of the ankle on the foot (a toe
    point, raised by lifting the toes) or behind it (a heel point); 0 where no turn can."""
    forward = torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)
    lever = (rel[:, :2] * forward).sum(-1)
    radius = torch.sqrt(lever ** 2 + rel[:, 2] ** 2).clamp_min(1e-6)
    angle = torch.atan2(rel[:, 2], lever)  # in the foot's sagittal plane, from forward
    limit = torch.asin((height / radius).clamp(0.0, 1.0))
    toes_up = (-limit - angle).clamp_min(0.0)
    heel = torch.where(angle > 0, angle - 2.0 * math.pi, angle)  # heel points: angle near -pi
    toes_down = (limit - math.pi - heel).clamp_max(0.0)
    turn = torch.where(front, toes_up, toes_down).clamp(-0.5, 0.5)
    return torch.where((height > 0) & (height < radius), turn, 0.0)


def _settle(rot: torch.Tensor, body: BodyModel, shape: torch.Tensor, ref: AnnyReference,
            globals_: dict[str, torch.Tensor], q: dict[str, torch.Tensor], contacts: np.ndarray,
            hips: list[torch.Tensor], ankles: list[torch.Tensor], yaws: list[torch.Tensor],
            pitches: list[torch.Tensor], translation: torch.Tensor, cfg: RetargetConfig) -> None:
    """Leg IK onto the ankle targets, then corrections from the skinned soles, in place on
    ``rot`` (step 6): planted soles to their ground height; a swing foot whose sole goes below
    :attr:`RetargetConfig.clearance` is first turned about its ankle (less plantar flexion:
    Anny's rigid toes reach further than a clip's toe point, the ball of the foot) and in the
    last pass lifted."""
    rest = body.rest(shape, vertex_ids=ref.sole_ids)
    up = torch.tensor([0.0, 0.0, 1.0])
    swing = [_swing_weights(contacts[:, k], cfg) for k in range(2)]
    dist = [(q[f"{s}_ankle"] - q[f"{s}_hip"]).norm(dim=-1) for s in SIDES]
    unload = torch.from_numpy(plant.unloading(contacts, cfg.unload)).float()
    fix = [unload[:, 0].clone(), unload[:, 1].clone()]
    tilt = [torch.zeros_like(unload[:, 0]), torch.zeros_like(unload[:, 0])]
    ankle_ids = [joint_index(body, n) for n in ANNY_JOINTS["ankle"]]
    for step in range(cfg.passes + 1):
        targets, feet = [], []
        for k in range(2):
            along = ankles[k] - hips[k]
            reach = along.norm(dim=-1)
            keep = reach + swing[k] * (dist[k] - reach)
            targets.append(hips[k] + plant.unit(along) * keep[:, None] + fix[k][:, None] * up)
            feet.append(plant.foot_rotation(yaws[k], pitches[k] + tilt[k], ref.forward[k]))
        _legs(rot, body, ref, globals_, hips, targets, feet)
        if step == cfg.passes:
            break
        out = body.pose(rest, rot.to(body.dtype), translation.to(body.dtype))
        for k in range(2):
            part = (out.vertices[:, : ref.n_left] if k == 0 else out.vertices[:, ref.n_left:]
                    ).float()
            low, lowest = part[..., 2].min(dim=1)
            known = torch.from_numpy(contacts[:, k])
            need = torch.where(known, torch.zeros_like(low), (cfg.clearance - low).clamp_min(0.0))
            ankle = out.joints[:, ankle_ids[k]].float()
            front = (ref.sole[k][lowest] * ref.forward[k]).sum(-1) > 0
            turn = _toe_turn(part[torch.arange(len(low)), lowest] - ankle, front, yaws[k],
                             ankle[:, 2] - cfg.clearance)
            turn = torch.where((need > 0) & (step < cfg.passes - 1), turn, 0.0)
            tilt[k] = tilt[k] + turn
            fix[k] = fix[k] + torch.where(known, unload[:, k] - low,
                                          torch.where(turn != 0, 0.0, need))


@torch.no_grad()
def retarget_clip(clip: MocapClip, body: BodyModel, shape: torch.Tensor | None = None,
                  roles: Mapping[str, str] | None = None,
                  config: RetargetConfig | None = None) -> RetargetResult:
    """Retarget a motion-capture clip onto Anny (module docstring).

    Args:
        clip: joint positions (z-up, meters, any frame rate), e.g. from ``read_bvh``.
        body: an Anny body model (``goalgrasp.body.anny_body.AnnyBody``, ``anny-notoes`` rig).
        shape: (S,) or (1, S) body shape; default ``body.default_shape()``.
        roles: optional role -> clip joint name overrides
            (``goalgrasp.data.mocap.skeleton.SKELETON_ROLES``).
        config: :class:`RetargetConfig`.
    Returns:
        :class:`RetargetResult` at ``config.fps``.
    """
    cfg = config or RetargetConfig()
    found = skeleton_roles(clip.joint_names, roles)
    shape = body.default_shape() if shape is None else shape
    shape = shape.reshape(1, -1).to(body.dtype)
    ref = anny_reference(body, shape)
    lead = lead_in_frames(clip, found)
    ready = prepare_clip(clip, cfg.fps, found)
    p = torch.from_numpy(ready.positions).float()
    legs = [(p[:, found[f"{s}_hip"]] - p[:, found[f"{s}_knee"]]).norm(dim=-1)
            + (p[:, found[f"{s}_knee"]] - p[:, found[f"{s}_ankle"]]).norm(dim=-1)
            for s in SIDES]
    clip_leg = float(torch.stack(legs).mean(0).median())
    scale = ref.leg / clip_leg
    q = {role: scale * p[:, index] for role, index in found.items()}
    contacts = np.stack([plant.clip_contacts(
        q[f"{s}_ankle"].double().numpy(), q[f"{s}_toe"].double().numpy(), cfg.fps,
        cfg.contact_speed, cfg.contact_height, cfg.floor_window, cfg.min_contact,
        cfg.min_swing, cfg.pivot_speed) for s in SIDES], axis=1)
    contacts = plant.close_flight(contacts, max(1, round(cfg.max_flight * cfg.fps)))

    rot, globals_ = transfer_angles(body, ref, q, cfg.straight_deg)
    g_root = globals_["root"]
    j = ref.joints
    hip_rest = [j[joint_index(body, n)] for n in ANNY_JOINTS["hip"]]
    mid = 0.5 * (q["left_hip"] + q["right_hip"])
    translation = mid - apply(g_root, 0.5 * (hip_rest[0] + hip_rest[1]))
    ankles, yaws, pitches = _feet(q, contacts, ref, cfg)
    hips = [translation + apply(g_root, h) for h in hip_rest]
    shift = _root_height(q, ankles, hips, contacts, ref, cfg)
    up = torch.tensor([0.0, 0.0, 1.0])
    translation = translation + shift[:, None] * up
    hips = [h + shift[:, None] * up for h in hips]
    _settle(rot, body, shape, ref, globals_, q, contacts, hips, ankles, yaws, pitches,
            translation, cfg)
    return RetargetResult(rotations=rot.float().contiguous(),
                          translation=translation.float().contiguous(),
                          shape=shape[0].float().clone(), contacts=contacts, fps=float(cfg.fps),
                          source=clip.source, scale=float(scale), lead_in=int(lead))


@torch.no_grad()
def retarget_points(body: BodyModel, result: RetargetResult
                    ) -> tuple[torch.Tensor, dict[str, int], torch.Tensor]:
    """Joint positions, naturalness roles and sole vertices of a retargeted motion.

    Args:
        body: the body model the result was made for.
        result: :class:`RetargetResult`.
    Returns:
        ``(points, roles, soles)``: (T, J + 2, 3) the body's joints followed by a toe point per
        foot (left, right: the front of the sole, rigid with the foot), meters; role -> index
        for ``goalgrasp.metrics.naturalness``; (T, n, 3) the sole vertices of both feet.
    """
    shape = result.shape.reshape(1, -1).to(body.dtype)
    ref = anny_reference(body, shape)
    out = body(result.rotations.to(body.dtype), result.translation.to(body.dtype), shape,
               vertex_ids=ref.sole_ids)
    joints, soles = out.joints.float(), out.vertices.float()
    toes = [soles[:, ids].mean(dim=1) for ids in ref.toe_ids]
    n = joints.shape[1]
    roles = {"pelvis": joint_index(body, "root"), "neck_base": joint_index(body, "neck01"),
             "head": joint_index(body, "head"), "left_toe": n, "right_toe": n + 1}
    for k, s in enumerate(SIDES):
        for role in ("hip", "knee", "ankle", "wrist"):
            roles[f"{s}_{role}"] = joint_index(body, ANNY_JOINTS[role][k])
        roles[f"{s}_eye"] = joint_index(body, ANNY_JOINTS["eyes"][k])
    return torch.cat([joints, torch.stack(toes, dim=1)], dim=1), roles, soles
