"""Finger settling: the hand of a grasp out of the object, its fingers still on it.

GNet's refinement weighs hand penetration against many other terms, so a refined grasp still
sinks a few millimetres into the object. This last step (our addition to GOAL) moves only the
right hand's joints (fingers, metacarpals and, more stiffly, the wrist; anatomical angles
inside the joint limits) to push every hand vertex out of the object while each finger that
touched keeps touching: its closest vertex stays within ``contact`` of the surface. The root,
the body and the arm are untouched. Only the hand vertices near the object (within
``near``, measured once) enter the optimisation, which keeps it cheap, and after the first
steps their nearest triangles are mostly walked to from the last ones rather than searched for
(:meth:`~goalgrasp.objects.ObjectSurface.nearest_faces`). With a support, those vertices and
the hand vertices within ``near`` of the support are also kept out of it (past the
refinements' 3 mm margin).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from goalgrasp.body import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.objects import ObjectSurface, PosedSurfaces, SDFGrid
from goalgrasp.refine.convergence import Convergence
from goalgrasp.refine.partial_pose import PartialPose
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M, SupportDistance

__all__ = ["FingerSettleConfig", "settle_fingers"]


@dataclass
class FingerSettleConfig:
    """Settings and weights of :func:`settle_fingers`."""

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
        config: settings.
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
        sd0 = posed.signed_distance(v0)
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

    limits = joint_limits(body)
    joints = body.roles.ids("hand", "right").to(device)
    hand_limits = limits.subset(joints).to(dtype)
    lower, upper = hand_limits.lower, hand_limits.upper
    angles0 = hand_limits.angles(rotations[:, joints])
    prior = torch.full((len(joints), 1), cfg.prior, dtype=dtype, device=device)
    parents = body.parents_tensor.to(device)[joints]
    prior[~torch.isin(parents, joints)] = cfg.wrist_prior            # the hand's root: the wrist
    finger_cols = [torch.nonzero(torch.isin(cols, f)).reshape(-1) for f in fingers]
    mask = near[:, cols].to(dtype)
    delta = torch.zeros_like(angles0, requires_grad=True)
    opt = torch.optim.Adam([delta], lr=cfg.lr)
    poser = PartialPose(body, sub, rotations, translation, joints)  # only the hand moves

    def pose(d):
        angles = angles0 + d
        rot = rotations.index_copy(1, joints, hand_limits.from_angles(angles))
        return rot, angles

    stop = Convergence(cfg.window, cfg.tolerance, min_iterations=2 * cfg.window)
    faces = None
    for step in range(cfg.iterations):
        rot, angles = pose(delta)
        v = poser.vertices(rot)
        search = step < cfg.window or step % max(cfg.search_every, 1) == 0
        faces = posed.nearest_faces(v, None if search else faces)
        sd = posed.signed_distance(v, faces)
        loss = cfg.penetration * (mask * torch.relu(-sd).square()).sum()
        if support is not None and cfg.support > 0:
            loss = loss + cfg.support * torch.relu(SUPPORT_MARGIN_M - support(v)).square().sum()
        for k, fc in enumerate(finger_cols):
            if len(fc):
                gap = torch.relu(sd[:, fc].min(1).values - cfg.contact)
                loss = loss + cfg.keep * (touching[:, k] * gap.square()).sum()
        loss = loss + (prior * delta.square()).sum()
        over = torch.relu(lower - angles) + torch.relu(angles - upper)
        loss = loss + cfg.limits * over.square().sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if stop.update(loss):
            break
    with torch.no_grad():
        return pose(delta)[0]
