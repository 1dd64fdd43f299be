"""Finger settling: the hand of a grasp out of the object, its fingers still on it.

GNet's refinement weighs hand penetration against many other terms, so a refined grasp still
sinks a few millimetres into the object. This last step (our addition to GOAL) moves only the
right hand's joints (fingers, metacarpals and, more stiffly, the wrist; anatomical angles
inside the joint limits) to push every hand vertex out of the object while each finger that
touched keeps touching: its closest vertex stays within ``contact`` of the surface. The root,
the body and the arm are untouched. Only the hand vertices near the object (within
``near``, measured once) enter the optimisation, which keeps it cheap. With a support, those
vertices and the hand vertices within ``near`` of the support are also kept out of it (past
the refinements' 3 mm margin).

The loss (:func:`settle_loss`, set up once as a :class:`SettleProblem`) is minimised by
Levenberg-Marquardt (the default, :mod:`goalgrasp.refine.hand_lm`: a few Gauss-Newton steps,
one nearest-triangle search each) or by Adam (``FingerSettleConfig.solver = "adam"``: up to
``iterations`` steps; after the first ones their nearest triangles are mostly walked to from
the last ones rather than searched for, :meth:`~goalgrasp.objects.ObjectSurface.nearest_faces`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from goalgrasp._checks import check_solver_settings
from goalgrasp.body import BodyModel
from goalgrasp.body.limits import JointLimits, joint_limits
from goalgrasp.objects import ObjectSurface, PosedSurfaces, SDFGrid
from goalgrasp.refine.convergence import Convergence
from goalgrasp.refine.partial_pose import PartialPose
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M, SupportDistance

__all__ = ["FingerSettleConfig", "SettleProblem", "settle_fingers", "settle_loss",
           "settle_pose", "settle_terms"]


@dataclass
class FingerSettleConfig:
    """Settings and weights of :func:`settle_fingers`."""

    solver: str = "lm"           #: "lm": Levenberg-Marquardt (refine/hand_lm.py); "adam"
    lm_iterations: int = 5       #: Levenberg-Marquardt steps
    lm_damping: float = 1e-3     #: its first damping (lambda, relative to diag(J^T J))
    iterations: int = 60         #: Adam steps, at most
    tolerance: float = 0.01      #: stop once a window's mean loss falls less than this (0: off)
    window: int = 10             #: steps per convergence window (:mod:`.convergence`)
    lr: float = 0.01             #: Adam step, radians
    near: float = 0.015          #: hand vertices this close to the object (m) take part
    search_every: int = 5        #: after the first ``window`` steps (the largest moves), a
    #: full nearest-triangle search every this many steps, walks on the mesh between (1: always)
    contact: float = 0.002       #: a touching finger's closest vertex stays this near (m)
    touch: float = 0.005         #: a finger touches when its closest vertex is this near (m)
    penetration: float = 1e5     #: per m^2 of depth, summed over vertices
    keep: float = 1e5            #: per m^2 of a touching finger beyond ``contact``
    prior: float = 1.0           #: per rad^2 away from the start angles
    wrist_prior: float = 20.0    #: the same for the wrist (moving it moves the whole hand)
    limits: float = 1e3          #: per rad^2 beyond the joint limits
    support: float = 1e5         #: per m^2 of depth into the support past its margin

    def __post_init__(self) -> None:
        check_solver_settings(self, ("lm", "adam"), "1e-3", owner="FingerSettleConfig")


@dataclass
class SettleProblem:
    """Finger settling's loss, set up for B grasps (built by :func:`settle_fingers`; both
    solvers evaluate it through :func:`settle_loss` / :func:`settle_terms`).

    Attributes:
        rotations: (B, J, 3, 3) the input grasps' local rotations.
        joints: (L,) the right hand's joints (the wrist first among them: the hand's root);
            limits: their joint limits.
        angles0: (B, L, 3) their input anatomical angles, radians.
        prior: (L, 1) weight per rad^2 of each joint's angle increment (the wrist's stiffer).
        poser: partial posing of the C hand vertices that came within ``config.near`` of the
            object in some grasp (its ``rest``: their rest state, in that order).
        posed: the posed object surfaces.
        mask: (B, C) 1 where that vertex was near the object in that grasp (the penetration
            term reads those only), else 0.
        fingers: (K, C) bool, each finger's columns (only the fingers with some).
        touching: (B, K) 1 where the finger touched the object at the start, else 0.
        support: signed distance to the support (points (B, C, 3) -> (B, C), meters, negative
            inside), or None (no support term).
        config: the weights.
    """

    rotations: torch.Tensor
    joints: torch.Tensor
    limits: JointLimits
    angles0: torch.Tensor
    prior: torch.Tensor
    poser: PartialPose
    posed: PosedSurfaces
    mask: torch.Tensor
    fingers: torch.Tensor
    touching: torch.Tensor
    support: SupportDistance | None
    config: FingerSettleConfig


def settle_pose(problem: SettleProblem, delta: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Rotations (B, J, 3, 3) and hand angles (B, L, 3) (radians) for the hand angle
    increments ``delta`` (B, L, 3), radians."""
    angles = problem.angles0 + delta
    rot = problem.rotations.index_copy(1, problem.joints, problem.limits.from_angles(angles))
    return rot, angles


def settle_terms(problem: SettleProblem, delta: torch.Tensor, angles: torch.Tensor,
                 sd: torch.Tensor, support: torch.Tensor | None) -> torch.Tensor:
    """Finger settling's loss (B,) from the angle increments ``delta`` (B, L, 3) and angles
    ``angles`` (B, L, 3) (radians), the signed distances ``sd`` (B, C) of the hand vertices
    they pose to the object and ``support`` (B, C) to the support or None (meters)."""
    pb, cfg = problem, problem.config
    loss = cfg.penetration * (pb.mask * torch.relu(-sd).square()).sum(1)
    if support is not None:
        loss = loss + cfg.support * torch.relu(SUPPORT_MARGIN_M - support).square().sum(1)
    if pb.fingers.shape[0]:
        # A touching finger's closest vertex stays within ``contact`` of the surface.
        closest = torch.where(pb.fingers, sd[:, None], torch.inf).min(-1).values  # (B, K)
        gap = torch.relu(closest - cfg.contact)
        loss = loss + cfg.keep * (pb.touching * gap.square()).sum(1)
    loss = loss + (pb.prior * delta.square()).sum((1, 2))
    over = torch.relu(pb.limits.lower - angles) + torch.relu(angles - pb.limits.upper)
    return loss + cfg.limits * over.square().sum((1, 2))


def settle_loss(problem: SettleProblem, delta: torch.Tensor, near: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Finger settling's loss (B,) at the hand angle increments ``delta`` (B, L, 3) radians
    (differentiable), the rotations (B, J, 3, 3) they give and the hand vertices' nearest
    triangles (B, C): walked to from ``near`` (B, C), those of a moment ago, or searched for
    (None; :meth:`~goalgrasp.objects.PosedSurfaces.nearest_faces`)."""
    pb = problem
    rot, angles = settle_pose(pb, delta)
    v = pb.poser.vertices(rot)
    faces = pb.posed.nearest_faces(v, near)
    sd = pb.posed.signed_distance(v, faces)
    support = None if pb.support is None else pb.support(v)
    return settle_terms(pb, delta, angles, sd, support), rot, faces


def _settle_adam(problem: SettleProblem) -> torch.Tensor:
    """Hand angle increments (B, L, 3) from Adam on :func:`settle_loss` (detached); a full
    nearest-triangle search at each of the first ``window`` steps and every ``search_every``
    steps after, walks on the mesh between."""
    cfg = problem.config
    delta = torch.zeros_like(problem.angles0, requires_grad=True)
    opt = torch.optim.Adam([delta], lr=cfg.lr)
    stop = Convergence(cfg.window, cfg.tolerance, min_iterations=2 * cfg.window)
    faces = None
    for step in range(cfg.iterations):
        search = step < cfg.window or step % max(cfg.search_every, 1) == 0
        loss, _, faces = settle_loss(problem, delta, None if search else faces)
        loss = loss.sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if stop.update(loss):
            break
    return delta.detach()


def settle_fingers(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    surfaces: ObjectSurface | SDFGrid | Sequence[ObjectSurface | SDFGrid],
    object_poses: torch.Tensor | None = None,
    config: FingerSettleConfig | None = None,
    support: SupportDistance | None = None,
) -> torch.Tensor:
    """Settle the right hand of B grasps (module docstring).

    Args:
        body: the body model.
        rotations: (B, J, 3, 3) local joint rotations; translation: (B, 3) root, meters.
        shape: (B, S) body shapes.
        surfaces: one object surface (or SDF grid) for all grasps, or one per grasp, in the
            objects' canonical frames.
        object_poses: (B, 4, 4) object-to-world (default identity).
        config: settings (the solver: Levenberg-Marquardt, :mod:`.hand_lm`, or Adam).
        support: signed distance to the support in the grasps' frame (points (B, P, 3) ->
            (B, P), negative inside), or None.
    Returns:
        (B, J, 3, 3) rotations: the hand joints changed, every other joint as given.
    """
    cfg = config or FingerSettleConfig()
    batch = rotations.shape[0]
    dtype, device = rotations.dtype, rotations.device
    if object_poses is None:
        object_poses = torch.eye(4, dtype=dtype, device=device).expand(batch, 4, 4)
    posed = PosedSurfaces(surfaces, object_poses.to(dtype=dtype, device=device))
    regions = body.regions
    hand_ids = regions.right_hand.to(device)
    with torch.no_grad():
        rest = body.rest(shape.to(dtype), hand_ids)
        v0 = body.pose(rest, rotations, translation).vertices
        faces0 = posed.nearest_faces(v0)                                 # the one full search
        sd0 = posed.signed_distance(v0, faces0)
    near = sd0 < cfg.near                                            # (B, H)
    if not bool(near.any()):
        return rotations
    # Per finger: the hand-vertex columns of that finger, and whether it touches now.
    column = {int(v): i for i, v in enumerate(hand_ids.tolist())}
    fingers = [torch.tensor([column[int(v)] for v in ids.tolist() if int(v) in column],
                            device=device) for ids in regions.right_fingers.values()]
    touching = torch.stack([sd0[:, f].min(1).values < cfg.touch for f in fingers], 1)
    # Columns near the object in any grasp, and those near the support (a fingertip curled
    # under onto a table is not near the object, but must come out of the table too).
    take = near.any(0)
    if support is not None and cfg.support > 0:
        with torch.no_grad():
            take = take | (support(v0) < cfg.near).any(0)
    cols = torch.nonzero(take).reshape(-1)
    sub = body.rest(shape.to(dtype), hand_ids[cols])
    member = torch.stack([torch.isin(cols, f) for f in fingers])    # (K, C)
    some = member.any(1)                                             # fingers with columns

    limits = joint_limits(body)
    joints = body.roles.ids("hand", "right").to(device)
    hand_limits = limits.subset(joints).to(dtype)
    prior = torch.full((len(joints), 1), cfg.prior, dtype=dtype, device=device)
    parents = body.parents_tensor.to(device)[joints]
    prior[~torch.isin(parents, joints)] = cfg.wrist_prior            # the hand's root: the wrist
    problem = SettleProblem(
        rotations=rotations, joints=joints, limits=hand_limits,
        angles0=hand_limits.angles(rotations[:, joints]), prior=prior,
        poser=PartialPose(body, sub, rotations, translation, joints),  # only the hand moves
        posed=posed, mask=near[:, cols].to(dtype), fingers=member[some],
        touching=touching[:, some].to(dtype),
        support=support if support is not None and cfg.support > 0 else None, config=cfg)
    if cfg.solver == "lm":
        from goalgrasp.refine.hand_lm import settle_levenberg_marquardt

        delta = settle_levenberg_marquardt(problem, faces0[:, cols], cfg.lm_iterations,
                                           cfg.lm_damping)
    else:
        delta = _settle_adam(problem)
    with torch.no_grad():
        return settle_pose(problem, delta)[0]
