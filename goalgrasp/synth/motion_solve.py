"""Whole-body joint rotations for a :class:`~goalgrasp.synth.walk_plan.MotionPlan`.

One optimisation per sequence, batched over its frames. It starts from a kinematic
initialisation in anatomical joint angles (:mod:`goalgrasp.body.limits`):

* the start pose's angles blended into the goal grasp's (upper body over the reach, legs over
  the final settle), plus a gait pattern while walking: hip flexion from -10 deg (push-off)
  to +25 deg (heel strike), knee flexion peaking near 55 deg early in the swing, a little ankle
  dorsiflexion in swing, arms swinging opposite to the legs with slightly bent elbows (Perry,
  *Gait Analysis*, 1992; Murray et al. 1967);
* right fingers: relaxed -> open (peak aperture) -> the goal grasp's fingers, as planned;

then moves the joint angles, the root rotation and the root translation so that

* the feet's sole vertices follow the planned footprints and swing arches (stance feet
  planted),
* the pelvis follows the planned path, the head looks at the object once the plan says so,
* the right wrist follows the planned bell-shaped reach (position and orientation),
* joint angles stay near the initialisation, change smoothly in time, and inside the limits.

The first frame is exactly the start pose and the last exactly the goal grasp pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.rotation_maps import rotmat_to_rotvec, rotvec_to_rotmat
from goalgrasp.rotations import heading_angle, rotz
from goalgrasp.synth.pose_prior import load_default_prior
from goalgrasp.synth.walk_plan import MotionPlan

__all__ = ["MotionSolveConfig", "solve_motion", "footprints"]


@dataclass
class MotionSolveConfig:
    """Weights (on squared residuals) and schedule of the per-sequence solve."""

    iterations: int = 90
    lr: float = 0.02
    feet: float = 2e4          #: per m^2 of planted sole vertex error (swing: x swing_share)
    swing_share: float = 0.03
    swing_edge: float = 0.2    #: share of the swing at each end weighted up to a stance foot
    ground: float = 2e4        #: per m^2 of sole vertex below the ground
    root_xy: float = 300.0     #: per m^2 off the planned pelvis path
    root_z: float = 30.0
    head: float = 10.0         #: per (1 - cos) of the head direction error
    wrist: float = 2e3         #: per m^2 off the planned reach (grows along the reach)
    wrist_rotation: float = 10.0  #: per squared Frobenius error of the wrist rotation
    prior: float = 2.0         #: per rad^2 away from the initialisation
    smooth: float = 300.0      #: per rad^2 of joint angle acceleration (per frame^2)
    #: the legs' share of ``smooth``: on 12 paired sequences the full weight took 11.4 deg off
    #: the mocap's peak swing-knee flexion (median 79.7 -> 68.3) and passed 8; a third of it
    #: takes 10.1 deg and passes 9 (a third everywhere: 10 pass, but a test motion got too fast)
    smooth_legs: float = 1 / 3
    knot_step: int = 5         #: frames between the knots of the upper body's, root's corrections
    root_smooth: float = 3e4   #: per m^2 of root acceleration (per frame^2)
    limits: float = 1e3        #: per rad^2 beyond the joint limits
    pose_prior: float = 0.0    #: per nat of the mocap pose prior's NLL per frame (off: unmeasured)
    support: float = 1e4       #: per m^2 of body-sample vertex inside the support, summed


REACH_CLEARANCE = 0.06
"""Meters above the support's top the reaching wrist's arch rises to (see :func:`solve_motion`)."""


def footprints(body: BodyModel, vertices: torch.Tensor, joints: torch.Tensor,
               sole_ids: list[torch.Tensor]) -> np.ndarray:
    """(2, 3) footprints (x, y, yaw) of the left and right foot of one posed body.

    Args:
        vertices: (V', 3) posed vertices containing the soles at positions ``sole_ids``.
        joints: (J, 3) posed joints.
        sole_ids: [left, right] positions of each sole's vertices in ``vertices``.
    The yaw points from the ankle joint to the sole's centre (the foot's forward direction).
    """
    ankles = body.roles.pair("ankle")
    out = np.zeros((2, 3))
    for f in (0, 1):
        centre = vertices[sole_ids[f], :2].mean(0)
        ankle = joints[ankles[f], :2]
        d = (centre - ankle).double()
        out[f] = (float(centre[0]), float(centre[1]), math.atan2(float(d[1]), float(d[0])))
    return out


def _local_soles(v: torch.Tensor, foot: np.ndarray) -> torch.Tensor:
    """Sole vertices (n, 3) in their footprint's frame (xy about the centre, yaw removed)."""
    yaw = torch.tensor(-foot[2], dtype=v.dtype)
    centred = v - torch.tensor([foot[0], foot[1], 0.0], dtype=v.dtype)
    return centred @ rotz(yaw).T


def _gait_angles(plan: MotionPlan, dtype) -> dict[str, torch.Tensor]:
    """Hip, knee and ankle flexion (2, T) and shoulder / elbow flexion (2, T), radians."""
    frames = plan.frames
    hip_c = np.full((2, frames), 0.28)        # 0.28 of the way from -10 to +25 deg: 0 deg
    knee = np.zeros((2, frames))
    ankle = np.zeros((2, frames))
    for f in (0, 1):
        sw = plan.swing[f]
        swinging = sw >= 0
        u = np.clip(sw, 0, 1)
        hip_c[f, swinging] = (u ** 3 * (10 - 15 * u + 6 * u ** 2))[swinging]
        knee[f, swinging] = np.radians(55.0) * np.sin(np.pi * u[swinging] ** 0.75)
        ankle[f, swinging] = np.radians(8.0) * np.sin(np.pi * u[swinging])
        # Stance after a landing: the hip extends back towards push-off.
        t = 0
        while t < frames:
            if swinging[t] and (t + 1 == frames or not swinging[t + 1]):
                a = t + 1
                b = a
                while b < frames and not swinging[b]:
                    b += 1
                if b < frames:           # another swing follows: extend until lift-off
                    ramp = np.linspace(1, 0, b - a + 1)[:-1] if b > a else np.zeros(0)
                    hip_c[f, a:b] = ramp
                    knee[f, a:b] = np.radians(10.0) * np.sin(np.pi * np.linspace(0, 1, b - a))
                else:                    # the final stance: settle to neutral
                    n = b - a
                    hip_c[f, a:b] = 0.28 + 0.72 * np.exp(-np.arange(n) / 6.0)
                t = b
            else:
                t += 1
    hip = np.radians(-10.0 + 35.0 * hip_c) * plan.walk
    knee = knee * np.maximum(plan.walk, (plan.swing >= 0).astype(float))
    ankle = ankle * plan.walk
    shoulder = -0.5 * (hip - np.radians(7.5) * plan.walk)
    elbow = np.radians(10.0) * plan.walk + 0.3 * np.clip(shoulder, 0, None)
    as_t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
    return {"hip": as_t(hip), "knee": as_t(knee), "ankle": as_t(ankle),
            "shoulder": as_t(shoulder), "elbow": as_t(elbow)}


def _real_gait(body: BodyModel, plan: MotionPlan, angles0: torch.Tensor) -> torch.Tensor:
    """``angles0`` (T, J, 3) moved onto a real walk's angles ``plan.gait``: each leg (pelvis
    half to toes) while walking or swinging, the arms (clavicle to elbow) while walking and
    before the reach takes them (``1 - body_blend``)."""
    from scipy.ndimage import gaussian_filter1d

    roles = body.roles
    gait = torch.as_tensor(plan.gait, dtype=angles0.dtype)
    out = angles0.clone()
    for f, side in enumerate(("left", "right")):
        w = np.maximum(plan.walk, (plan.swing[f] >= 0).astype(float))
        w = torch.as_tensor(gaussian_filter1d(w, 1.5, mode="nearest"), dtype=out.dtype)
        legs = roles.mask("pelvis_half", "leg", side=side)
        out[:, legs] += w[:, None, None] * (gait[:, legs] - out[:, legs])
        arms = roles.mask("clavicle", "shoulder", "elbow", side=side)
        a = torch.as_tensor(plan.walk * (1 - plan.body_blend), dtype=out.dtype)
        out[:, arms] += a[:, None, None] * (gait[:, arms] - out[:, arms])
    return out


def _open_hand(body: BodyModel, relaxed: torch.Tensor) -> torch.Tensor:
    """(J, 3) angles of a hand opened to grasp: fingers nearly straight, the thumb spread
    away from the palm (palmar abduction +20 deg)."""
    opened = relaxed.clone()
    fingers, thumbs = body.roles.mask("palm", "fingers"), body.roles.mask("thumb")
    opened[fingers, 0] = relaxed[fingers, 0] * 0.15
    opened[thumbs, 0] = relaxed[thumbs, 0] * 0.3
    opened[thumbs, 1] = relaxed[thumbs, 1] + math.radians(20.0)
    return opened


def _joint_groups(body: BodyModel) -> dict[str, torch.Tensor]:
    """(J,) masks: ``legs`` (pelvis halves and legs), ``upper`` (the rest but the root and
    hands' palm and fingers), ``fingers`` (palm and fingers) and ``right_fingers``."""
    roles = body.roles
    legs = roles.mask("pelvis_half", "leg")
    fingers = roles.mask("palm", "fingers")
    right_fingers = roles.mask("palm", "fingers", side="right")
    legs[0] = False
    upper = ~legs & ~fingers
    upper[0] = False
    return {"legs": legs, "upper": upper, "fingers": fingers, "right_fingers": right_fingers}


def _knot_matrix(frames: int, step: int, dtype) -> torch.Tensor:
    """(T, K) weights interpolating K knots (about ``step`` frames apart) linearly in time."""
    count = max(2, math.ceil((frames - 1) / max(step, 1)) + 1)
    at = torch.linspace(0, count - 1, frames, dtype=torch.float64)
    low = at.floor().clamp(max=count - 2).long()
    frac = at - low
    weights = torch.zeros(frames, count, dtype=torch.float64)
    weights[torch.arange(frames), low] = 1 - frac
    weights[torch.arange(frames), low + 1] += frac
    return weights.to(dtype)


def solve_motion(
    body: BodyModel,
    shape: torch.Tensor,
    start: tuple[torch.Tensor, torch.Tensor],
    goal: tuple[torch.Tensor, torch.Tensor],
    plan: MotionPlan,
    look_at: torch.Tensor,
    start_feet: np.ndarray,
    goal_feet: np.ndarray,
    config: MotionSolveConfig | None = None,
    support: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotations (T, J, 3, 3) and translations (T, 3) following ``plan``.

    Args:
        shape: (1, S) body shape.
        start, goal: (rotations (1, J, 3, 3), translation (1, 3)) of the first and last frame.
        plan: the motion plan (its ``frames`` = T).
        look_at: (3,) the object's centre, world frame.
        start_feet, goal_feet: (2, 3) footprints of the two poses (:func:`footprints`).
        support: optional (centre (3,), size (3,)) of the support box: the body sample keeps
            out of it in every frame (the person walks round the table, not through it).
    """
    cfg = config or MotionSolveConfig()
    dtype = body.dtype
    frames = plan.frames
    limits = joint_limits(body)
    roles = body.roles
    regions = body.regions
    groups = _joint_groups(body)
    as_t = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype)  # noqa: E731

    # --- initialisation in anatomical angles -----------------------------------------------
    with torch.no_grad():
        a_start = limits.angles(start[0])[0]
        a_goal = limits.angles(goal[0])[0]
    blend = torch.zeros(frames, body.num_joints, 1, dtype=dtype)
    blend[:, groups["legs"]] = as_t(plan.leg_blend)[:, None, None]
    blend[:, groups["upper"] | (groups["fingers"] & ~groups["right_fingers"])] = as_t(
        plan.body_blend)[:, None, None]
    angles0 = a_start + blend * (a_goal - a_start)
    # Right fingers: relaxed -> open -> the grasp's.
    rf = groups["right_fingers"]
    g = as_t(plan.finger_blend)[:, None, None]
    o = as_t(plan.aperture)[:, None, None]
    closing = (1 - g) * a_start[rf] + g * a_goal[rf]
    angles0[:, rf] = (1 - o) * closing + o * _open_hand(body, a_start)[rf]
    if plan.gait is not None:
        angles0 = _real_gait(body, plan, angles0)
    else:
        gait = _gait_angles(plan, dtype)
        for role in ("hip", "knee", "ankle", "shoulder", "elbow"):
            for f in (0, 1):
                j = roles.pair(role)[f]
                fade = 1 - as_t(plan.body_blend) if role in ("shoulder", "elbow") else 1.0
                angles0[:, j, 0] = angles0[:, j, 0] + gait[role][f] * fade

    yaw_start = heading_angle(start[0][0, 0])
    r_walk = rotz(as_t(plan.root_yaw) - yaw_start) @ start[0][0, 0]
    tilt = rotmat_to_rotvec(r_walk[-1].T @ goal[0][0, 0])
    root0 = r_walk @ rotvec_to_rotmat(as_t(plan.body_blend)[:, None] * tilt)
    trans0 = torch.cat([as_t(plan.root_xy), as_t(plan.root_z)[:, None]], dim=1)
    trans0[0], trans0[-1] = start[1][0], goal[1][0]

    # --- targets --------------------------------------------------------------------------
    soles = [regions.left_sole[::3], regions.right_sole[::3]]
    head = regions.head_pair
    sample = regions.body_sample if support is not None else torch.zeros(0, dtype=torch.long)
    ids = torch.cat([*soles, head, sample]).unique()
    pos = [torch.searchsorted(ids, s.contiguous()) for s in soles]
    head_pos = torch.searchsorted(ids, head)
    sample_pos = torch.searchsorted(ids, sample.contiguous())
    rest = body.rest(shape, vertex_ids=ids)
    with torch.no_grad():
        v_start = body.pose(rest, start[0], start[1]).vertices[0]
        v_goal = body.pose(rest, goal[0], goal[1]).vertices[0]
    sole_targets = []
    for f in (0, 1):
        local_s = _local_soles(v_start[pos[f]], start_feet[f])
        local_g = _local_soles(v_goal[pos[f]], goal_feet[f])
        w = as_t(plan.ref_blend[f])[:, None, None]
        local = (1 - w) * local_s + w * local_g                        # (T, n, 3)
        placed = local @ rotz(as_t(plan.foot_yaw[f])).transpose(-1, -2)
        shift = torch.cat([as_t(plan.foot_xy[f]), as_t(plan.foot_lift[f])[:, None]], dim=1)
        sole_targets.append(placed + shift[:, None])
    stance = as_t(plan.stance)                                         # (2, T)
    # Swing: held loosely mid-swing, firmly at lift-off and landing (where a slip is counted).
    edge = as_t(np.clip(1 - np.minimum(plan.swing, 1 - plan.swing) / cfg.swing_edge, 0, 1))
    foot_w = stance + (1 - stance) * (cfg.swing_share + (1 - cfg.swing_share) * edge)

    wrist = roles.index("wrist", "right")
    with torch.no_grad():
        init_rot = limits.from_angles(angles0)
        init_rot[:, 0] = root0
        init = body.pose(rest, init_rot, trans0)
        goal_out = body.pose(rest, goal[0], goal[1])
    k = plan.reach_start
    p_on, p_goal = init.joints[k, wrist], goal_out.joints[0, wrist]
    r_on, r_goal = init.global_rotations[k, wrist], goal_out.global_rotations[0, wrist]
    s = as_t(plan.reach)[:, None]
    wrist_path = p_on + s * (p_goal - p_on)
    if support is not None:
        # Over the table's edge, not through it: the wrist rises on an arch to REACH_CLEARANCE
        # above the top where the straight path would be lower, and comes down onto the grasp.
        top = support[0][2] + support[1][2] / 2
        lift = (top + REACH_CLEARANCE - torch.minimum(p_on[2], p_goal[2])).clamp(0.0, 0.3)
        wrist_path = wrist_path + torch.stack(
            [torch.zeros_like(s[:, 0]), torch.zeros_like(s[:, 0]),
             lift * torch.sin(math.pi * s[:, 0])], dim=-1)
    wrist_rot = r_on @ rotvec_to_rotmat(s * rotmat_to_rotvec(r_on.T @ r_goal))
    reaching = torch.zeros(frames, dtype=dtype)
    reaching[k:] = 0.2 + 0.8 * as_t(plan.reach[k:])
    look = as_t(plan.look)

    # --- optimisation ---------------------------------------------------------------------
    free_joints = (groups["legs"] | groups["upper"]).to(dtype)[None, :, None]
    free_frames = torch.ones(frames, 1, 1, dtype=dtype)
    free_frames[0] = free_frames[-1] = 0
    # The legs' corrections are per frame (the feet land and lift within a frame or two); the
    # upper body's and the root's are piecewise linear between knots, so that no single frame
    # is kicked (Adam's per-parameter steps did that where the body met the table).
    knots = _knot_matrix(frames, cfg.knot_step, dtype)                   # (T, K)
    d_legs = torch.zeros(frames, body.num_joints, 3, dtype=dtype, requires_grad=True)
    d_upper = torch.zeros(knots.shape[1], body.num_joints, 3, dtype=dtype, requires_grad=True)
    d_root_k = torch.zeros(knots.shape[1], 3, dtype=dtype, requires_grad=True)
    d_trans = torch.zeros(frames, 3, dtype=dtype, requires_grad=True)
    optim = torch.optim.Adam([d_legs, d_upper, d_root_k, d_trans], lr=cfg.lr)
    legs = groups["legs"].to(dtype)[None, :, None]
    upper_only = free_joints - legs
    prior_w = torch.ones(body.num_joints, dtype=dtype)
    prior_w[groups["legs"]] = 0.3
    smooth_w = torch.ones(body.num_joints, 1, dtype=dtype)
    smooth_w[groups["legs"]] = cfg.smooth_legs
    lower, upper = limits.lower.to(dtype), limits.upper.to(dtype)
    edge = free_frames[:, :, 0]

    def evaluate():
        d_angles = d_legs * legs + torch.einsum("tk,kjc->tjc", knots, d_upper) * upper_only
        d_root = knots @ d_root_k
        angles = angles0 + d_angles * free_frames
        rotations = limits.from_angles(angles)
        rotations = torch.cat([(rotvec_to_rotmat(d_root * edge) @ root0)[:, None],
                               rotations[:, 1:]], dim=1)
        translation = trans0 + d_trans * edge
        out = body.pose(rest, rotations, translation)
        v = out.vertices
        loss = 0.0
        for f in (0, 1):
            err = (v[:, pos[f]] - sole_targets[f]).square().sum(-1).mean(-1)
            loss = loss + cfg.feet * (foot_w[f] * err).sum()
            loss = loss + cfg.ground * v[:, pos[f], 2].clamp(max=0).square().sum()
        loss = loss + cfg.root_xy * (translation[:, :2] - trans0[:, :2]).square().sum()
        loss = loss + cfg.root_z * (translation[:, 2] - trans0[:, 2]).square().sum()
        hv = v[:, head_pos]
        head_dir = torch.nn.functional.normalize(hv[:, 1] - hv[:, 0], dim=-1)
        to_obj = torch.nn.functional.normalize(look_at - hv.mean(1), dim=-1)
        loss = loss + cfg.head * (look * (1 - (head_dir * to_obj).sum(-1))).sum()
        loss = loss + cfg.wrist * (reaching * (out.joints[:, wrist] - wrist_path).square()
                                   .sum(-1)).sum()
        loss = loss + cfg.wrist_rotation * (reaching * (out.global_rotations[:, wrist]
                                                        - wrist_rot).square().sum((-1, -2))
                                            ).sum()
        loss = loss + cfg.prior * ((angles - angles0).square().sum(-1) * prior_w).sum()
        if cfg.pose_prior:  # synth.pose_prior: posture likely under the CMU mocap
            loss = loss + cfg.pose_prior * load_default_prior(body).nll(rotations).sum()
        if support is not None:
            inside = -box_signed_distance(v[:, sample_pos], support[0], support[1])
            loss = loss + cfg.support * inside.clamp(min=0).square().sum()
        acc = angles[2:] - 2 * angles[1:-1] + angles[:-2]
        loss = loss + cfg.smooth * (acc.square() * smooth_w).sum()
        root_acc = translation[2:] - 2 * translation[1:-1] + translation[:-2]
        loss = loss + cfg.root_smooth * root_acc.square().sum()
        loss = loss + cfg.smooth * (d_root[2:] - 2 * d_root[1:-1] + d_root[:-2]).square().sum()
        over = torch.relu(lower - angles) + torch.relu(angles - upper)
        loss = loss + cfg.limits * (over.square() * free_joints).sum()
        return loss, rotations, translation

    for _ in range(cfg.iterations):
        optim.zero_grad(set_to_none=True)
        loss, _, _ = evaluate()
        loss.backward()
        optim.step()
    with torch.no_grad():
        _, rotations, translation = evaluate()
    rotations, translation = rotations.detach().clone(), translation.detach().clone()
    rotations[0], translation[0] = start[0][0], start[1][0]
    rotations[-1], translation[-1] = goal[0][0], goal[1][0]
    return rotations, translation
