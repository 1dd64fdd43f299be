"""Foot planting: remove foot sliding from a motion by moving the legs only.

An auto-regressive network's feet drift while they should stand. This clean-up (our addition
to GOAL's pipeline) finds, per foot, the runs of frames where the foot is low and slow (a
contact), pins the foot's sole vertices during each run where they were at the run's middle
frame, flattened onto the ground (between runs the foot keeps its own path, shifted so that it
leaves and lands where it is pinned), and solves the leg joints (hips to ankles, in anatomical
angles, inside the joint limits) for it over all frames at once, with a smoothness term and a
pull towards the original angles (Levenberg-Marquardt, :mod:`goalgrasp.refine.foot_lm`, or
Adam). The root and the upper body are not touched, so the hand's path and the grasp stay
exactly as they were. The first frame (the start pose) is kept; the last one's legs may move,
so that the final stance stands where the feet landed. A ground term keeps the soles and the
other leg vertices that come near the floor above it. With a support, a support term keeps
the leg vertices that come near it out of it (:mod:`goalgrasp.refine.support_term`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel, RestState
from goalgrasp.body.limits import JointLimits, joint_limits
from goalgrasp.features import repeat_rest
from goalgrasp.refine.convergence import Convergence
from goalgrasp.refine.partial_pose import PartialPose, depends_on
from goalgrasp.refine.support_term import (
    SUPPORT_MARGIN_M,
    SupportDistance,
    support_candidates,
    support_penalty,
)

__all__ = ["FootPlantConfig", "PlantProblem", "foot_contacts_of", "leg_joint_ids", "plant_feet",
           "plant_loss"]


@dataclass
class FootPlantConfig:
    """Contact detection and solve settings."""

    height: float = 0.05       #: a foot whose lowest sole vertex is below this (m) ...
    speed: float = 1.0         #: ... and whose sole centre moves slower than this (m/s) stands
    min_frames: int = 4        #: shorter contact runs are ignored
    solver: str = "lm"         #: "lm": Levenberg-Marquardt (refine/foot_lm.py); "adam"
    lm_iterations: int = 8     #: Levenberg-Marquardt steps
    iterations: int = 150      #: Adam steps, at most
    tolerance: float = 0.01    #: stop once a window's mean loss falls less than this (0: off)
    window: int = 10           #: steps per convergence window (:mod:`.convergence`)
    lr: float = 0.02
    feet: float = 2e4          #: per m^2 of pinned sole vertex error
    swing: float = 0.2         #: weight of the shifted path between contacts (pins: 1)
    step_travel: float = 0.03  #: a foot moving farther than this (m) between contacts ...
    clearance: float = 0.04    #: ... lifts its lowest sole vertex this high (m) mid-way
    ground: float = 2e4        #: per m^2 of sole vertex below the ground
    prior: float = 1.0         #: per rad^2 away from the original leg angles
    smooth: float = 100.0      #: per rad^2 of leg angle acceleration (per frame^2)
    limits: float = 1e3        #: per rad^2 beyond the joint limits
    support: float = 20.0      #: per meter of summed vertex depth inside the support


def _height(points: torch.Tensor) -> torch.Tensor:
    """Signed distance (..., P) of points (..., P, 3) to the floor (z = 0), meters."""
    return points[..., 2]


def leg_joint_ids(body: BodyModel) -> torch.Tensor:
    """(L,) the joints foot planting may move, in the body's order: both legs, hips to toes,
    not the pelvis (``body.roles``' ``"leg"``)."""
    return torch.nonzero(body.roles.mask("leg"))[:, 0]


def foot_contacts_of(soles: torch.Tensor, fps: float, config: FootPlantConfig | None = None
                     ) -> torch.Tensor:
    """(T,) bool: the foot stands, from its sole vertices (T, n, 3)."""
    cfg = config or FootPlantConfig()
    low = soles[..., 2].min(dim=1).values < cfg.height
    centre = soles[..., :2].mean(1)
    speed = torch.zeros(len(soles), dtype=soles.dtype, device=soles.device)
    speed[1:-1] = (centre[2:] - centre[:-2]).norm(dim=-1) * fps / 2
    if len(soles) > 1:
        speed[0], speed[-1] = speed[1], speed[-2]
    contact = low & (speed < cfg.speed)
    # Drop runs shorter than min_frames.
    out = contact.clone()
    t = 0
    while t < len(contact):
        if contact[t]:
            end = t
            while end < len(contact) and contact[end]:
                end += 1
            if end - t < cfg.min_frames:
                out[t:end] = False
            t = end
        else:
            t += 1
    return out


def _out_of_support(points: torch.Tensor, support: SupportDistance | None,
                    clearance: float = 0.015, steps: int = 4) -> torch.Tensor:
    """Points (n, 3) of one pinned foot's sole, moved horizontally, together, ``clearance``
    (m) past the support's margin where some are inside it (the toes and the instep overhang
    the sole's outline); as given without a support."""
    if support is None:
        return points
    for _ in range(steps):
        probe = points.detach().clone().requires_grad_(True)
        with torch.enable_grad():
            sd = support(probe[None])[0]
            deepest = sd.argmin()
            depth = float(SUPPORT_MARGIN_M - sd[deepest].detach())
            if depth <= 0:
                break
            (normal,) = torch.autograd.grad(sd[deepest], probe)
        away = normal[deepest].clone()
        away[2] = 0.0  # the foot stays on the ground
        if float(away.norm()) < 1e-9:
            break
        points = points + (depth + clearance) * away / away.norm()
    return points


def _pins(soles: torch.Tensor, length: int, fps: float, cfg: FootPlantConfig,
          support: SupportDistance | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Sole targets (T, n, 3) and their weights (T,) of one foot's sole vertices (T, n, 3)
    over its first ``length`` frames (the rest, padding, weigh nothing).

    During a contact run the foot is pinned where it was at the run's middle frame, flattened
    onto the ground (a run holding frame 0, the kept start pose, where it is at frame 0). The
    last frame is always a contact (the body stands at the grasp). Between runs the foot keeps
    its own path shifted by the pins' horizontal offsets, interpolated from the one where the
    last run ended to the one where the next begins, eased out of and into the pins, with the
    weight ``cfg.swing`` (so the foot leaves and lands without a jump), and lifted to
    ``cfg.clearance`` mid-way when it travels more than ``cfg.step_travel`` (a step, not a
    drag). With a support, a pin inside it is moved out horizontally (the foot stands beside the
    table, not under it).
    """
    target = soles.clone()
    weight = torch.zeros(soles.shape[0], dtype=soles.dtype, device=soles.device)
    contact = foot_contacts_of(soles[:length], fps, cfg)
    runs, t = [], 0
    while t < length:
        if contact[t]:
            end = t
            while end < length and contact[end]:
                end += 1
            runs.append((t, end))
            t = end
        else:
            t += 1
    if not runs or runs[-1][1] < length:
        runs.append((length - 1, length))  # the body stands at the grasp: both feet down
    offsets = []  # the pin minus the foot's own place at the run's first and last frame
    for s, e in runs:
        ref = soles[0].clone() if s == 0 else soles[(s + e) // 2].clone()
        if s > 0:
            ref[:, 2] -= ref[:, 2].min()          # its lowest vertex on the ground
            ref = _out_of_support(ref, support)
        target[s:e] = ref
        weight[s:e] = 1.0
        first, last = ref - soles[s], ref - soles[e - 1]
        first[:, 2] = last[:, 2] = 0.0            # the swing keeps its own heights
        offsets.append((first, last))
    zero = torch.zeros_like(soles[0])
    bounds = [(0, runs[0][0], zero, offsets[0][0])]  # before the first run: from frame 0
    bounds += [(runs[k][1], runs[k + 1][0], offsets[k][1], offsets[k + 1][0])
               for k in range(len(runs) - 1)]
    bounds.append((runs[-1][1], length, offsets[-1][1], offsets[-1][1]))
    for a, b, before, after in bounds:
        leave, land = target[max(a - 1, 0)].clone(), target[min(b, length - 1)].clone()
        travel = float((land - leave)[:, :2].norm(dim=-1).mean())
        for t in range(a, b):
            w = (t - a + 1) / (b - a + 1)
            shifted = soles[t] + (1 - w) * before + w * after
            # Ease out of the last pin and into the next one: a foot leaves and lands slowly.
            hold = (1.0 - math.sin(math.pi * w)) ** 2
            target[t] = shifted + hold * ((leave if w < 0.5 else land) - shifted)
            weight[t] = cfg.swing
            if travel > cfg.step_travel:
                # A foot that moves from one place to another steps: it clears the ground.
                lift = cfg.clearance * math.sin(math.pi * w) - float(target[t, :, 2].min())
                target[t, :, 2] += max(0.0, lift)
    return target, weight


@dataclass
class PlantProblem:
    """Foot planting's loss, set up for B padded motions of T frames (built by
    :func:`plant_feet`; the solvers read it).

    Attributes:
        body, legs (L,), limits: the body, the leg joints that move and their joint limits.
        rotations: (B, T, J, 3, 3) the input motions; translation: (B, T, 3) meters (fixed).
        rest: the rest state of the B * T frames' bodies, of the vertices the terms read:
            the soles' sample first, then the other leg vertices near the floor, then those
            near the support (each may be none).
        angles0: (B, T, L, 3) the input's anatomical leg angles, radians.
        targets, weights, soles: per foot (left, right), the sole targets (B, T, n, 3), their
            weights (B, T) and the sole vertices' rows in ``rest`` (n,).
        grounded: (G,) the rows the ground term keeps above the floor: the soles and the leg
            vertices that come within 5 cm of it.
        valid: (B, T) 1 on the motions' frames, 0 on padding; free: the same but 0 at frame
            0 (the start pose is kept).
        support: signed distance to the support, or None (no support term).
        config: the weights; poser: partial posing of the legs.
    """

    body: BodyModel
    legs: torch.Tensor
    limits: JointLimits
    rotations: torch.Tensor
    translation: torch.Tensor
    rest: RestState
    angles0: torch.Tensor
    targets: list[torch.Tensor]
    weights: list[torch.Tensor]
    soles: list[torch.Tensor]
    grounded: torch.Tensor
    valid: torch.Tensor
    free: torch.Tensor
    support: SupportDistance | None
    config: FootPlantConfig
    poser: PartialPose


def plant_loss(problem: PlantProblem, delta: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """Foot planting's loss (B,) for leg angle increments ``delta`` (B, T, L, 3) radians
    (frames that are not free are held), and the rotations (B, T, J, 3, 3) they give."""
    pb, cfg = problem, problem.config
    batch, frames = pb.valid.shape
    free = pb.free[..., None, None]                                        # (B, T, 1, 1)
    angles = pb.angles0 + delta * free
    rot = pb.rotations.index_copy(2, pb.legs, pb.limits.from_angles(angles))
    v = pb.poser.vertices(rot.flatten(0, 1)).reshape(batch, frames, -1, 3)
    loss = v.new_zeros(batch)
    for f in (0, 1):
        err = (v[:, :, pb.soles[f]] - pb.targets[f]).square().sum(-1).mean(-1)
        loss = loss + cfg.feet * (pb.weights[f] * err).sum(1)
    below = v[:, :, pb.grounded, 2].clamp(max=0).square().sum(-1)
    loss = loss + cfg.ground * (pb.valid * below).sum(1)
    if pb.support is not None:  # the soles and the leg vertices near it
        inside = support_penalty(pb.support(v))                                # (B, T)
        loss = loss + cfg.support * (inside * pb.free).sum(1)
    loss = loss + cfg.prior * (delta * free).square().sum((1, 2, 3))
    acc = angles[:, 2:] - 2 * angles[:, 1:-1] + angles[:, :-2]
    inner = pb.valid[:, 2:, None, None]  # a second difference needs its next frame
    loss = loss + cfg.smooth * (acc * free[:, 1:-1] * inner).square().sum((1, 2, 3))
    over = torch.relu(pb.limits.lower - angles) + torch.relu(angles - pb.limits.upper)
    loss = loss + cfg.limits * (over.square() * free).sum((1, 2, 3))
    return loss, rot


def _plant_adam(problem: PlantProblem) -> torch.Tensor:
    """Leg angle increments (B, T, L, 3) from Adam on :func:`plant_loss` (detached)."""
    cfg = problem.config
    delta = torch.zeros_like(problem.angles0, requires_grad=True)
    optim = torch.optim.Adam([delta], lr=cfg.lr)
    stop = Convergence(cfg.window, cfg.tolerance, min_iterations=2 * cfg.window)
    for _ in range(cfg.iterations):
        optim.zero_grad(set_to_none=True)
        loss = plant_loss(problem, delta)[0].sum()
        loss.backward()
        optim.step()
        if stop.update(loss):
            break
    return delta.detach()


def plant_feet(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    fps: float = 30.0,
    config: FootPlantConfig | None = None,
    lengths: torch.Tensor | None = None,
    support: SupportDistance | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Motions with planted feet; the translation is returned unchanged.

    Args:
        rotations: (T, J, 3, 3) one motion's local joint rotations, or (B, T, J, 3, 3) several
            (padded: frames past ``lengths[b]`` are ignored and returned as given).
        translation: (T, 3) or (B, T, 3) root joint world positions, meters.
        shape: (1, S) or (B, S) body shapes.
        fps: frame rate.
        config: contact detection and solve settings.
        lengths: (B,) valid frames per motion (default: all T).
        support: world-frame signed distance to the support (points (..., P, 3) -> (..., P)),
            or None (no support term).
    Returns:
        rotations and translation of the input's shapes.
    """
    cfg = config or FootPlantConfig()
    if cfg.solver not in ("lm", "adam"):
        raise ValueError(f"FootPlantConfig.solver must be 'lm' or 'adam', got {cfg.solver!r}.")
    single = rotations.dim() == 4
    rot_in = rotations[None] if single else rotations
    trans_in = translation[None] if single else translation
    batch, frames = rot_in.shape[:2]
    if lengths is None:
        lengths = torch.full((batch,), frames, dtype=torch.long)
    lengths = lengths.to("cpu").long()
    if frames < 3:
        return rotations, translation
    dtype, dev = rot_in.dtype, rot_in.device
    legs = leg_joint_ids(body).to(dev)
    leg_limits = joint_limits(body).subset(legs).to(dtype)
    regions = body.regions
    soles = [regions.left_sole[::3], regions.right_sole[::3]]
    ids = torch.cat(soles).unique()
    pos = [torch.searchsorted(ids, s.contiguous()) for s in soles]
    shapes = shape.expand(batch, -1) if shape.shape[0] == 1 else shape
    # Leg vertices near the floor besides the soles (a foot's edges; the knees of a body that
    # MNet crouches): the ground term keeps them above it too.
    floor = support_candidates(body, shapes.to(dtype), rot_in, trans_in, _height, radius=0.05,
                               cap=120, stride=6)
    floor = floor[depends_on(body, floor, legs) & ~torch.isin(floor, ids.to(floor.device))]
    ids = torch.cat([ids, floor.to(ids.device)])
    grounded = torch.arange(len(ids), device=dev)
    if support is not None and cfg.support > 0:
        near = support_candidates(body, shapes.to(dtype), rot_in, trans_in, support, cap=400,
                                  stride=3)
        near = near[depends_on(body, near, legs)]  # the others do not move with the legs
        ids = torch.cat([ids, near.to(ids.device)])
    rest = repeat_rest(body.rest(shapes, vertex_ids=ids.to(dev)), frames)  # B * T bodies
    flat_r, flat_t = rot_in.flatten(0, 1), trans_in.flatten(0, 1)
    with torch.no_grad():
        v0 = body.pose(rest, flat_r, flat_t).vertices
        v0 = v0.reshape(batch, frames, -1, 3)
        angles0 = leg_limits.angles(rot_in[:, :, legs])
    targets, weights = [], []
    host = v0.cpu()  # the contact runs and pins are host logic (loops over frames): one copy
    pin_support = None if support is None or cfg.support <= 0 else (
        lambda p: support(p.to(dev)).cpu())
    for f in (0, 1):
        tw = [_pins(host[b, :, pos[f]], int(lengths[b]), fps, cfg, pin_support)
              for b in range(batch)]
        targets.append(torch.stack([t for t, _ in tw]).to(dev))
        weights.append(torch.stack([w for _, w in tw]))
    if not any(bool(w.any()) for w in weights):
        return rotations, translation
    weights = [w.to(dev) for w in weights]
    pos = [p.to(dev) for p in pos]
    valid = (torch.arange(frames, device=dev)[None] < lengths.to(dev)[:, None]).to(dtype)
    # Frame 0 (the start pose) and the padding stay as they are.
    free = valid.clone()
    free[:, 0] = 0.0
    problem = PlantProblem(
        body=body, legs=legs, limits=leg_limits, rotations=rot_in, translation=trans_in,
        rest=rest, angles0=angles0, targets=targets, weights=weights,
        soles=pos, grounded=grounded, valid=valid, free=free,
        support=support if cfg.support > 0 else None, config=cfg,
        poser=PartialPose(body, rest, flat_r, flat_t, legs))
    if cfg.solver == "lm":
        from goalgrasp.refine.foot_lm import plant_levenberg_marquardt

        delta = plant_levenberg_marquardt(problem, cfg.lm_iterations)
    else:
        delta = _plant_adam(problem)
    with torch.no_grad():
        _, rot = plant_loss(problem, delta)
    keep = (free > 0)[..., None, None, None]                              # (B, T, 1, 1, 1)
    out = torch.where(keep, rot.detach(), rot_in)
    return (out[0] if single else out), translation
