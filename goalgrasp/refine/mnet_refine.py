"""MNet refinement (DESIGN §7): the last approach of the hand, pulled onto a straight path that
ends exactly at the goal grasp.

Per motion (all motions of a batch are optimised together, each independently):

1. **Start.** ``t0``: the first frame where the mean distance of the right-hand-sample
   vertices to their goal positions is below ``radius`` (10 cm); a motion that never comes
   that close starts from its closest frame (what comes after it is dropped). With a
   support, ``t0`` is at the latest the frame before MNet's body first enters it.
2. **Speed.** ``s``: MNet's mean hand speed (mean vertex displacement per frame) over the
   frames around ``t0`` (``speed_frames`` before and after, within the motion), clamped to
   [``min_speed``, ``max_speed``].
3. **Path.** ``n = ceil(d(t0) / s)`` frames, and at least as many as the root needs to reach
   the goal's root at ``max_root_speed`` (at most ``max_path_frames``; the speed then
   becomes ``d(t0) / n``); hand vertex ``i`` at refined frame ``k`` (1..n)
   targets ``p_i(k) = h_i(t0) + (k / n) (g_i - h_i(t0))``: each vertex on the straight line to
   its goal position, together at the mean speed ``s`` (the paper's
   ``v_{t+1} = v_t + |v'| unit(v_goal - v_t)`` with the vertices arriving together).
4. **Body targets.** The rest of the body keeps MNet's motion: refined frame ``k`` takes
   MNet's frame ``t0 + k`` (its last frame once the roll-out has ended; MNet's motion is not
   sped up, which would make the feet skate), and, so that the motion ends on the goal pose
   without a jump, it is blended into the goal grasp with the weight ``smoothstep(k / n)``
   (1 at the last frame).
5. **Optimisation** of the pose and the translation of frames 1..n-1 (frame n *is* the goal
   grasp), by Levenberg-Marquardt (:mod:`goalgrasp.refine.mnet_lm`, the default) or Adam on
   the free 6D values (``solver="adam"``), of one loss (:mod:`goalgrasp.refine.mnet_problem`):
   **path** (mean distance of the hand vertices to their path points),
   **pose** coupling (squared 6D distance to the body targets; the right hand more loosely),
   **translation** coupling, **ground** (the lowest sole vertex at the target's height) and
   **smooth** (squared second differences of the 6D pose and translation over
   ``t0, 1..n-1, goal``), and with a support **support** (the summed depth of the body
   vertices near the support past a 3 mm margin, :mod:`goalgrasp.refine.support_term`; the
   vertices that move with the legs are left to foot planting).

Output: frames ``0..t0`` of MNet's motion, the refined frames, and the goal grasp as the last
frame (``grasp_frame = length - 1``). Conventions: world frame, meters, +z up, 30 fps.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from goalgrasp._checks import check_shape, check_solver_settings
from goalgrasp.body import BodyModel
from goalgrasp.features import repeat_rest
from goalgrasp.refine.convergence import Convergence
from goalgrasp.refine.foot_contact import leg_joint_ids
from goalgrasp.refine.mnet_lm import mnet_levenberg_marquardt
from goalgrasp.refine.mnet_problem import MNetProblem, mnet_loss, mnet_terms
from goalgrasp.refine.partial_pose import depends_on
from goalgrasp.refine.smoothing import smoothstep
from goalgrasp.refine.support_term import (
    SupportDistance,
    first_entry,
    support_candidates,
)
from goalgrasp.rotation_maps import rotmat_to_rotvec, rotvec_to_rotmat
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d

__all__ = ["MNetRefineConfig", "MNetRefineResult", "refine_motions", "slerp_rotations"]


@dataclass
class MNetRefineConfig:
    """Settings and weights of the MNet refinement."""

    radius: float = 0.10
    """Mean hand-to-goal distance at which the refinement takes over, meters."""
    min_speed: float = 0.15
    """Floor of the hand speed along the path, m/s."""
    max_speed: float = 1.5
    """Cap of the hand speed along the path, m/s."""
    speed_frames: int = 10
    """MNet frames before and after ``t0`` whose hand speed is averaged."""
    max_root_speed: float = 1.0
    """Cap of the root's mean speed from ``t0`` to the goal root, m/s: a body still far from
    its goal pose gets more frames, so that a short hand path does not rush the root into the
    goal (a guard: the 9-13 cm last-frame root steps traced so far came from the legs' support
    push instead)."""
    max_path_frames: int = 45
    """Cap on the refined frames (a hand that is still far away goes faster)."""
    solver: str = "lm"
    """``"lm"`` (Levenberg-Marquardt, :mod:`goalgrasp.refine.mnet_lm`: ``lm_iterations``
    damped Gauss-Newton steps; the default) or ``"adam"`` (``iterations`` steps of Adam at
    ``lr`` on the same loss)."""
    lm_iterations: int = 8
    """Levenberg-Marquardt steps (``solver="lm"``)."""
    lm_damping: float = 1e-3
    """First Levenberg-Marquardt lambda (relative to the diagonal of J^T J)."""
    iterations: int = 150
    """Adam steps (at most; ``solver="adam"``)."""
    tolerance: float = 0.01
    """Stop early once the mean loss of a window of ``window`` steps falls by less than this
    share of the previous window's (:class:`~goalgrasp.refine.convergence.Convergence`; 0: run
    every step)."""
    window: int = 10
    """Steps per convergence window (the loss is read on the host once per window)."""
    lr: float = 5e-3
    """Adam learning rate (6D entries and meters)."""
    path: float = 10.0
    """Weight of the mean hand-vertex distance to the path, per meter."""
    pose: float = 0.05
    """Weight of the squared 6D distance of the body joints to the targets."""
    hand_pose: float = 0.005
    """Weight of the same for the right-hand joints (looser)."""
    translation: float = 1.0
    """Weight of the squared root distance to the targets, per m^2."""
    ground: float = 1.0
    """Weight of |lowest sole height - the target's|, per meter."""
    smooth: float = 1.0
    """Weight of the squared second differences of the 6D pose and translation."""
    fps: float = 30.0
    """Frame rate of the motions."""
    support: float = 2.0
    """Weight of the summed depth of body vertices inside the support, per meter (0: off;
    lower than the GNet refinement's: at 20 an arm pushed out of a table jumped between frames,
    up to 12 m/s, on 2 of 16 test motions)."""

    def __post_init__(self) -> None:
        check_solver_settings(self, ("lm", "adam"), "1e-3")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class MNetRefineResult:
    """Refined motions, padded to the longest (padding repeats the last frame).

    Attributes:
        rotations: (B, T, J, 3, 3); translation: (B, T, 3) meters.
        lengths: (B,) frames; the last one of each motion is its goal grasp.
        start: (B,) frame ``t0`` where the refinement took over.
        path_frames: (B,) refined frames ``n`` (the goal frame included).
        speed: (B,) mean hand speed along the path, m/s.
        path_error_before, path_error_after: (B,) mean distance of the hand vertices to their
            path points over the refined frames, for the initial body targets and the result,
            meters.
    """

    rotations: torch.Tensor
    translation: torch.Tensor
    lengths: torch.Tensor
    start: torch.Tensor
    path_frames: torch.Tensor
    speed: torch.Tensor
    path_error_before: torch.Tensor
    path_error_after: torch.Tensor


def _refine_adam(pb: MNetProblem, cfg: MNetRefineConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, K, J, 3, 3) rotations and (B, K, 3) roots after ``cfg.iterations`` Adam steps on
    the free 6D poses and roots, from the targets."""
    x6 = pb.target6.clone().requires_grad_(True)
    xt = pb.target_t.clone().requires_grad_(True)
    opt = torch.optim.Adam([x6, xt], lr=cfg.lr)
    stop = Convergence(cfg.window, cfg.tolerance, min_iterations=2 * cfg.window)
    for _ in range(cfg.iterations):
        loss = mnet_loss(pb, mnet_terms(pb, x6, xt)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if stop.update(loss):
            break
    return rot6d_to_rotmat(x6).detach(), xt.detach()


def slerp_rotations(r0: torch.Tensor, r1: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations ``weight`` (...) of the way from ``r0`` to ``r1`` (..., 3, 3)
    along the shortest arc (elementwise)."""
    delta = rotmat_to_rotvec(r0.transpose(-1, -2) @ r1)
    return r0 @ rotvec_to_rotmat(weight[..., None] * delta)


def refine_motions(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    lengths: torch.Tensor,
    shape: torch.Tensor,
    goal_rotations: torch.Tensor,
    goal_translation: torch.Tensor,
    config: MNetRefineConfig | None = None,
    support: SupportDistance | None = None,
) -> MNetRefineResult:
    """Refine the end of B motions onto their goal grasps (module docstring).

    Args:
        body: the body model.
        rotations: (B, T, J, 3, 3) MNet's motions (padded); translation: (B, T, 3) meters.
        lengths: (B,) valid frames of each.
        shape: (B, S) body shapes.
        goal_rotations: (B, J, 3, 3) goal grasps; goal_translation: (B, 3) meters.
        config: settings and weights.
        support: world-frame signed distance to the support (points (..., P, 3) -> (..., P),
            negative inside), or None (no support term).
    Returns:
        :class:`MNetRefineResult`.
    """
    cfg = config or MNetRefineConfig()
    batch, frames = rotations.shape[:2]
    joints = body.num_joints
    check_shape("rotations", rotations, (batch, frames, joints, 3, 3))
    check_shape("translation", translation, (batch, frames, 3))
    check_shape("lengths", lengths, (batch,))
    check_shape("shape", shape, (batch, body.shape_dim))
    check_shape("goal_rotations", goal_rotations, (batch, joints, 3, 3))
    check_shape("goal_translation", goal_translation, (batch, 3))
    if bool((lengths < 1).any()) or bool((lengths > frames).any()):
        raise ValueError(f"lengths must be in 1..{frames}, got {lengths.tolist()}.")
    dev, dtype = body.device, body.dtype
    regions = body.regions
    n_hand = len(regions.right_hand_sample)
    ids = torch.cat([regions.right_hand_sample, regions.soles]).to(dev)
    rot = rotations.to(dev, dtype)
    trans = translation.to(dev, dtype)
    goal_r, goal_t = goal_rotations.to(dev, dtype), goal_translation.to(dev, dtype)
    lengths = lengths.to(dev)
    with torch.no_grad():
        rest = body.rest(shape.to(dev, dtype), ids)
        motion_v = body.pose(repeat_rest(rest, frames), rot.flatten(0, 1), trans.flatten(0, 1)
                             ).vertices.reshape(batch, frames, -1, 3)
        goal_v = body.pose(rest, goal_r, goal_t).vertices
    hand, goal_hand = motion_v[:, :, :n_hand], goal_v[:, :n_hand]
    dist = (hand - goal_hand[:, None]).norm(dim=-1).mean(-1)  # (B, T)
    valid = torch.arange(frames, device=dev)[None] < lengths[:, None]
    dist = torch.where(valid, dist, torch.full_like(dist, math.inf))
    inside = dist < cfg.radius
    t0 = torch.where(inside.any(1), inside.float().argmax(1), dist.argmin(1))
    if support is not None and cfg.support > 0:
        # MNet's body (a hand, often) may dip into the support before t0: take over before.
        first = first_entry(body, shape.to(dev, dtype), rot, trans, lengths, support)
        t0 = torch.minimum(t0, (first - 1).clamp(min=0))
    speed = _hand_speed(hand, lengths, t0, cfg)
    rows = torch.arange(batch, device=dev)
    d0 = dist[rows, t0]
    root_gap = (trans[rows, t0] - goal_t).norm(dim=-1)
    n_root = root_gap / (cfg.max_root_speed / cfg.fps)
    n = torch.maximum(torch.ceil(d0 / speed - 1e-6), torch.ceil(n_root - 1e-6))
    n = torch.clamp(n, min=1, max=max(1, cfg.max_path_frames)).long()
    speed = d0 / n
    n_max = int(n.max())
    k = torch.arange(1, n_max + 1, device=dev)[None].to(dtype)  # (1, K)
    frac = (k / n[:, None]).clamp(max=1.0)  # (B, K)
    # MNet's frames after t0, one to one (held at its last frame), blended into the goal.
    src = torch.minimum(t0[:, None] + k.long(), (lengths - 1)[:, None])
    retimed, t_ret = rot[rows[:, None], src], trans[rows[:, None], src]
    blend = smoothstep(frac)
    target_r = slerp_rotations(retimed, goal_r[:, None].expand_as(retimed),
                               blend[..., None].expand(-1, -1, joints))
    target_t = t_ret * (1 - blend[..., None]) + goal_t[:, None] * blend[..., None]
    path = hand[rows, t0][:, None] + frac[..., None, None] * (goal_hand - hand[rows, t0])[:, None]
    active = k < n[:, None]  # frames 1..n-1 are optimised; frame n is the goal
    n_fixed = len(ids)
    if support is not None and cfg.support > 0:
        near = support_candidates(body, shape.to(dev, dtype), target_r, target_t, support)
        # What moves with the legs is foot planting's (it keeps exactly those vertices out):
        # the goal frame may stand a foot under the table's edge, and pushing the leg out of
        # the frames before the goal only made it jump back in at the last one (20 m/s).
        near = near[~depends_on(body, near, leg_joint_ids(body))]
        if len(near):
            ids = torch.cat([ids, near.to(dev)])
            with torch.no_grad():
                rest = body.rest(shape.to(dev, dtype), ids)
    with torch.no_grad():
        target_sole = body.pose(repeat_rest(rest, n_max), target_r.flatten(0, 1),
                                target_t.flatten(0, 1)).vertices[:, n_hand:n_fixed, 2]
        target_sole = target_sole.min(1).values
    target_sole = target_sole.reshape(batch, n_max)
    weights = torch.full((joints,), cfg.pose, dtype=dtype, device=dev)
    weights[body.roles.ids("hand", "right").to(dev)] = cfg.hand_pose
    problem = MNetProblem(
        body=body, rest=repeat_rest(rest, n_max), n_hand=n_hand, n_fixed=n_fixed,
        support=support if len(ids) > n_fixed else None, active=active, path=path,
        target6=rotmat_to_6d(target_r), target_t=target_t, target_sole=target_sole,
        first6=rotmat_to_6d(rot[rows, t0]), first_t=trans[rows, t0], goal_r=goal_r,
        goal_t=goal_t, joint_weights=weights,
        factors={"path": cfg.path, "pose": 1.0, "translation": cfg.translation,
                 "ground": cfg.ground, "smooth": cfg.smooth, "support": cfg.support})
    with torch.no_grad():
        before = mnet_terms(problem, problem.target6, target_t)["path"]
    new_r, new_t = rot6d_to_rotmat(problem.target6), target_t
    if bool(active.any()) and cfg.solver == "lm":
        new_r, new_t = mnet_levenberg_marquardt(problem, cfg.lm_iterations, cfg.lm_damping)
    elif bool(active.any()):
        new_r, new_t = _refine_adam(problem, cfg)
    with torch.no_grad():
        after = mnet_terms(problem, rotmat_to_6d(new_r), new_t, new_r)["path"]
        new_r = torch.where(active[..., None, None, None], new_r,
                            goal_r[:, None].expand_as(target_r))
        new_t = torch.where(active[..., None], new_t, goal_t[:, None].expand_as(target_t))
    span = n.to(dtype)
    out_len = t0 + 1 + n
    longest = int(out_len.max())
    t = torch.arange(longest, device=dev)[None].expand(batch, -1)
    from_motion = t <= t0[:, None]
    ref_idx = (t - t0[:, None] - 1).clamp(0, n_max - 1)
    ref_idx = torch.minimum(ref_idx, (n - 1)[:, None])
    mot_idx = torch.minimum(t, t0[:, None])
    rows2 = rows[:, None]
    out_r = torch.where(from_motion[..., None, None, None], rot[rows2, mot_idx],
                        new_r[rows2, ref_idx])
    out_t = torch.where(from_motion[..., None], trans[rows2, mot_idx], new_t[rows2, ref_idx])
    err_b = (before * (k <= span[:, None])).sum(1) / span
    err_a = (after * (k <= span[:, None])).sum(1) / span
    return MNetRefineResult(
        rotations=out_r.detach(), translation=out_t.detach(), lengths=out_len, start=t0,
        path_frames=n, speed=speed * cfg.fps, path_error_before=err_b.detach(),
        path_error_after=err_a.detach())


def _hand_speed(hand: torch.Tensor, lengths: torch.Tensor, t0: torch.Tensor,
                cfg: MNetRefineConfig) -> torch.Tensor:
    """(B,) MNet's mean hand speed around ``t0``, meters per frame, clamped."""
    frames = hand.shape[1]
    if frames < 2:
        return torch.full(lengths.shape, cfg.min_speed / cfg.fps, dtype=hand.dtype,
                          device=hand.device)
    step = (hand[:, 1:] - hand[:, :-1]).norm(dim=-1).mean(-1)  # (B, T-1): t -> t+1
    t = torch.arange(frames - 1, device=hand.device)[None]
    near = ((t >= (t0 - cfg.speed_frames)[:, None]) & (t < (t0 + cfg.speed_frames)[:, None])
            & (t < (lengths - 1)[:, None]))
    mean = (step * near).sum(1) / near.sum(1).clamp_min(1)
    mean = torch.where(near.any(1), mean, torch.zeros_like(mean))
    return mean.clamp(cfg.min_speed / cfg.fps, cfg.max_speed / cfg.fps)
