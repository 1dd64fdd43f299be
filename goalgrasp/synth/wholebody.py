"""Whole-body pose for a chosen hand grasp, by batched optimisation over the body model.

Given hand grasps (from :mod:`goalgrasp.synth.grasp_search`), find body poses whose right hand
matches each grasp exactly while the person stands naturally:

* the right hand's vertices on the grasp's (fingers copied from the grasp);
* soles flat on the ground (each sole vertex at its height in the flat standing pose, the
  lowest at z = 0);
* the centre of mass (mean of a uniform vertex sample) over the feet;
* the head looking at the object (head direction towards the object centre);
* joint limits (:mod:`goalgrasp.body.limits`);
* a naturalness prior: each joint near the relaxed standing pose, loosely for the right arm,
  the spine, hips and knees (they do the reaching and bending), tightly for the left arm
  (relaxed) and the neck; and a posture term on anatomical angles
  (:mod:`goalgrasp.body.limits`): people turn and nod the head to look, they rarely tilt it
  sideways, and a relaxed left arm does not swing out (neck and head lateral bending, left
  shoulder abduction kept at their standing values);
* no body vertex inside the object or the support;
* a pose prior (:mod:`goalgrasp.synth.pose_prior`, weight :attr:`WholeBodyConfig.pose_prior`):
  the negative log-likelihood of the posture joints under retargeted CMU mocap (trunk upright,
  the free arm relaxed);
* upright: the trunk's side lean beyond 2° and the head's roll beyond 4° cost (as the
  naturalness figures measure them), and the feet keep within 4 cm of the relaxed standing
  distance and at least 12 cm apart across the hips (never crossed).

The stance is chosen by the solver: it starts from the relaxed standing pose facing the object
at a reachable distance (the right shoulder behind the palm along the approach direction) and
moves root, translation and joints freely. All grasps of a batch are solved at once (Adam).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.body.standing import standing_pose
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.rotation_maps import rotvec_to_rotmat
from goalgrasp.synth.pose_prior import load_default_prior

__all__ = ["WholeBodyConfig", "WholeBodyTarget", "WholeBodyResult", "solve_whole_body"]


@dataclass
class WholeBodyConfig:
    """Weights and schedule of the whole-body solve (weights on squared residuals)."""

    iterations: int = 1000
    lr: float = 0.035
    hand: float = 3e5            #: per m^2 of right-hand vertex error
    soles: float = 3e5           #: per m^2 of sole height error (vs. the flat standing foot)
    com: float = 2e3             #: per m^2 of centre of mass outside 5 cm of the feet's centre
    stance: float = 1e5          #: per m^2 of feet distance beyond 4 cm from standing, or crossed
    posture: float = 30.0        #: per rad^2 of head tilt / left-arm abduction vs standing
    upright: float = 1000.0      #: per sin^2 of trunk side lean (beyond 2 deg), head roll (4 deg)
    head: float = 300.0          #: per (1 - cos) of the head direction error
    limits: float = 3e3          #: per rad^2 beyond the joint limits
    natural: float = 2.0         #: per rad^2 away from the standing pose (scaled per joint)
    pose_prior: float = 0.3      #: per nat of the mocap pose prior's NLL (synth.pose_prior)
    contact: float = 3e5         #: per m^2 of body vertex inside object or support
    clearance: float = 0.004     #: margin kept from the object for non-hand body parts, m
    reach: float = 0.35          #: initial horizontal distance right shoulder -> palm, m
    tolerance: float = 0.02      #: stop when 50 steps lower the loss by less than this share
    hand_done: float = 0.003     #: ... and every hand is within this of its grasp (rms), m


@dataclass
class WholeBodyTarget:
    """Per-grasp inputs (batched, world frame, meters).

    Attributes:
        shape: (B, S) body shapes.
        hand_rotations: (B, J, 3, 3) the grasps' floating-hand rotations (fingers used).
        hand_vertices: (B, K, 3) target right-hand vertices (``regions.right_hand`` order).
        approach: (B, 3) horizontal unit vectors from the body's side towards the object.
        look_at: (B, 3) object centres.
        support_centre, support_size: (B, 3) support boxes.
    """

    shape: torch.Tensor
    hand_rotations: torch.Tensor
    hand_vertices: torch.Tensor
    approach: torch.Tensor
    look_at: torch.Tensor
    support_centre: torch.Tensor
    support_size: torch.Tensor


@dataclass
class WholeBodyResult:
    """Solved poses: rotations (B, J, 3, 3), translation (B, 3), final loss terms (B,) each."""

    rotations: torch.Tensor
    translation: torch.Tensor
    terms: dict[str, torch.Tensor]


def _natural_scale(body: BodyModel) -> torch.Tensor:
    """(J,) per-joint weight of the naturalness prior (relative to the config's weight): 0 for
    the fingers (right: the grasp's; left: standing), eyes, jaw and the free root; 0.05 for the
    right arm (it reaches), 20 for the left one (relaxed), 0.5 for the spine, neck and head, 1
    elsewhere (legs, pelvis)."""
    roles = body.roles
    scale = torch.ones(body.num_joints)
    scale[roles.mask("neck", "head")] = 0.5
    scale[roles.mask("spine")] = 0.5
    scale[roles.mask("arm", side="left")] = 20.0
    scale[roles.mask("arm", side="right")] = 0.05
    scale[roles.mask("palm", "fingers", "eye", "jaw")] = 0.0
    scale[0] = 0.0  # the root is free
    return scale


def _initial_pose(body: BodyModel, target: WholeBodyTarget, cfg: WholeBodyConfig):
    batch = target.shape.shape[0]
    heading = torch.atan2(target.approach[:, 1], target.approach[:, 0])
    rot, trans = standing_pose(body, target.shape, torch.zeros(batch, 2, dtype=body.dtype),
                               heading, legs="relaxed")
    with torch.no_grad():
        joints = body(rot, trans, target.shape, vertex_ids=torch.zeros(0, dtype=torch.long)
                      ).joints
    shoulder = joints[:, body.roles.index("shoulder", "right")]
    palm = target.hand_vertices.mean(1)
    # Put the right shoulder `reach` behind the palm along the approach direction.
    goal = palm[:, :2] - cfg.reach * target.approach[:, :2]
    trans = trans.clone()
    trans[:, :2] += goal - shoulder[:, :2]
    return rot, trans


def solve_whole_body(
    body: BodyModel,
    target: WholeBodyTarget,
    sdf: torch.nn.Module,
    config: WholeBodyConfig | None = None,
) -> WholeBodyResult:
    """Solve whole-body poses for a batch of hand grasps (see the module docstring).

    ``sdf`` maps world points (B, P, 3) to signed distances (B, P) of the object each item
    grasps (e.g. :class:`~goalgrasp.objects.PosedSurfaces`' ``signed_distance``).
    """
    cfg = config or WholeBodyConfig()
    dtype, device = body.dtype, body.device
    batch = target.shape.shape[0]
    regions = body.regions
    limits = joint_limits(body)
    rot0, trans0 = _initial_pose(body, target, cfg)
    # Fingers: the grasp's on the right hand, the standing pose's elsewhere.
    finger_ids = torch.nonzero(body.roles.mask("palm", "fingers"))[:, 0].to(device)
    right_fingers = torch.nonzero(body.roles.mask("palm", "fingers", side="right"))[:, 0].to(
        device)
    base = rot0.clone()
    base[:, right_fingers] = target.hand_rotations[:, right_fingers]
    free = torch.ones(body.num_joints, dtype=torch.bool, device=device)
    free[finger_ids] = False

    hand_k = regions.right_hand_sample
    hand_pos = torch.searchsorted(regions.right_hand, hand_k)  # positions in right_hand order
    com_ids = torch.arange(0, body.num_vertices, max(1, body.num_vertices // 150))
    head = regions.head_pair
    # Every 4th sole vertex keeps each foot flat at a quarter of the cost.
    right_sole, left_sole = regions.right_sole[::4], regions.left_sole[::4]
    soles = torch.cat([right_sole, left_sole])
    rest_ids = torch.cat([regions.body_sample, soles, com_ids, head, hand_k]).unique()
    pos = {name: torch.searchsorted(rest_ids, ids) for name, ids in
           (("hand", hand_k), ("soles", soles), ("com", com_ids), ("head", head))}
    not_hand = ~torch.isin(rest_ids, regions.right_hand)
    rest = body.rest(target.shape, vertex_ids=rest_ids)
    with torch.no_grad():
        standing = body.pose(rest, rot0, trans0).vertices
        sole_height = standing[:, pos["soles"], 2]
        n_right = len(right_sole)
        feet_apart = (standing[:, pos["soles"][:n_right], :2].mean(1)
                      - standing[:, pos["soles"][n_right:], :2].mean(1)).norm(dim=-1)
    target_hand = target.hand_vertices[:, hand_pos]
    natural = (_natural_scale(body).to(device=device, dtype=dtype) * cfg.natural)
    posture_mask = _posture_mask(body).to(device=device, dtype=dtype)  # (J, 3)
    with torch.no_grad():
        posture0 = limits.angles(base)
    prior = load_default_prior(body) if cfg.pose_prior > 0 else None
    roles = body.roles
    upright_ids = torch.tensor([roles.index("hip", "left"), roles.index("hip", "right"),
                                int(roles.ids("neck")[0]), roles.index("eye", "left"),
                                roles.index("eye", "right")], device=device)

    omega = torch.zeros(batch, body.num_joints, 3, dtype=dtype, device=device, requires_grad=True)
    shift = torch.zeros(batch, 3, dtype=dtype, device=device, requires_grad=True)
    optim = torch.optim.Adam([omega, shift], lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, cfg.iterations, eta_min=cfg.lr / 20)

    def evaluate():
        delta = rotvec_to_rotmat(omega * free[None, :, None])
        rotations = base.clone()
        rotations[:, 0] = delta[:, 0] @ base[:, 0]             # root: world-axis delta
        rotations[:, 1:] = base[:, 1:] @ delta[:, 1:]          # joints: local delta
        translation = trans0 + shift
        posed = body.pose(rest, rotations, translation)
        v = posed.vertices
        terms = {}
        terms["hand"] = (v[:, pos["hand"]] - target_hand).square().sum(-1).mean(-1)
        terms["soles"] = (v[:, pos["soles"], 2] - sole_height).square().mean(-1)
        soles = v[:, pos["soles"]]
        feet_centre = soles[..., :2].mean(1)
        com = v[:, pos["com"], :2].mean(1)
        terms["com"] = ((com - feet_centre).norm(dim=-1) - 0.05).clamp(min=0).square()
        apart = (soles[:, :n_right, :2].mean(1) - soles[:, n_right:, :2].mean(1)).norm(dim=-1)
        terms["stance"] = (((apart - feet_apart).abs() - 0.04).clamp(min=0).square()
                           + _crossing_penalty(posed.joints, upright_ids, soles, n_right))
        hv = v[:, pos["head"]]
        head_dir = torch.nn.functional.normalize(hv[:, 1] - hv[:, 0], dim=-1)
        to_obj = torch.nn.functional.normalize(target.look_at - hv.mean(1), dim=-1)
        terms["head"] = 1.0 - (head_dir * to_obj).sum(-1)
        terms["upright"] = _upright_penalty(posed.joints, upright_ids)
        terms["limits"] = limits.penalty(rotations)
        terms["natural"] = (omega.square().sum(-1) * natural).sum(-1)
        terms["posture"] = ((limits.angles(rotations) - posture0).square()
                            * posture_mask).sum((-1, -2))
        body_v = v[:, not_hand]
        inside_obj = (cfg.clearance - sdf(body_v)).clamp(min=0)
        inside_sup = (-box_signed_distance(body_v, target.support_centre[:, None],
                                           target.support_size[:, None])).clamp(min=0)
        terms["contact"] = (inside_obj.square() + inside_sup.square()).sum(-1)
        if prior is not None:
            terms["pose_prior"] = prior.nll(rotations)
        weights = {"hand": cfg.hand, "soles": cfg.soles, "com": cfg.com, "stance": cfg.stance,
                   "head": cfg.head, "upright": cfg.upright,
                   "limits": cfg.limits, "natural": 1.0, "contact": cfg.contact,
                   "posture": cfg.posture, "pose_prior": cfg.pose_prior}
        loss = sum(weights[k] * terms[k] for k in terms)
        return loss, terms, rotations, translation

    previous = None
    for step in range(cfg.iterations):
        optim.zero_grad(set_to_none=True)
        loss, terms, _, _ = evaluate()
        loss.sum().backward()
        optim.step()
        sched.step()
        # Stop early once every hand is on its grasp and the loss has settled.
        if step % 50 == 49:
            total = float(loss.detach().sum())
            settled = previous is not None and previous - total < cfg.tolerance * previous
            if settled and float(terms["hand"].detach().max()) < cfg.hand_done ** 2:
                break
            previous = total
    with torch.no_grad():
        _, terms, rotations, translation = evaluate()
    return WholeBodyResult(rotations=rotations.detach(), translation=translation.detach(),
                           terms={k: t.detach() for k, t in terms.items()})


# Side lean and head roll left free: people stand within 1-2 deg and roll the head 2-5 deg.
_LEAN_FREE = math.sin(math.radians(2.0))
_ROLL_FREE = math.sin(math.radians(4.0))


def _lateral_axis(left_hip: torch.Tensor, right_hip: torch.Tensor) -> torch.Tensor:
    """(B, 3) horizontal unit axis from the right hip joint to the left (the body's left)."""
    d = left_hip - right_hip
    return torch.nn.functional.normalize(torch.cat([d[:, :2], torch.zeros_like(d[:, 2:])], -1),
                                         dim=-1)


def _upright_penalty(joints: torch.Tensor, ids: torch.Tensor) -> torch.Tensor:
    """(B,) squared sines of the trunk's side lean beyond 2 degrees and of the head roll beyond
    4 degrees (as ``goalgrasp.metrics.naturalness.trunk_lean`` / ``head_roll`` measure them).

    Args:
        joints: (B, J, 3) posed joints.
        ids: (5,) left hip, right hip, neck base, left eye, right eye.
    """
    left_hip, right_hip, neck, left_eye, right_eye = joints[:, ids].unbind(1)
    lateral = _lateral_axis(left_hip, right_hip)
    trunk = torch.nn.functional.normalize(neck - 0.5 * (left_hip + right_hip), dim=-1)
    lean = ((trunk * lateral).sum(-1).abs() - _LEAN_FREE).clamp(min=0)
    eyes = torch.nn.functional.normalize(left_eye - right_eye, dim=-1)
    roll = (eyes[:, 2].abs() - _ROLL_FREE).clamp(min=0)
    return lean.square() + roll.square()


_FEET_APART_M = 0.12  # least side-to-side distance of the sole centres: no crossed legs


def _crossing_penalty(joints: torch.Tensor, ids: torch.Tensor, soles: torch.Tensor,
                      n_right: int) -> torch.Tensor:
    """(B,) squared shortfall (m^2) of the left sole centre's distance to the left of the right
    one (across the hips) below :data:`_FEET_APART_M`: crossed or touching feet cost.

    Args:
        joints: (B, J, 3) posed joints; ids: (5,) as for :func:`_upright_penalty`.
        soles: (B, n, 3) right then left sole vertices (``n_right`` right ones).
    """
    lateral = _lateral_axis(joints[:, ids[0]], joints[:, ids[1]])
    across = ((soles[:, n_right:].mean(1) - soles[:, :n_right].mean(1)) * lateral).sum(-1)
    return (_FEET_APART_M - across).clamp(min=0).square()


def _posture_mask(body: BodyModel) -> torch.Tensor:
    """(J, 3) which anatomical angles the posture term keeps at standing: lateral bending
    (abduction) of the neck and head, and the left shoulder's abduction."""
    roles = body.roles
    mask = torch.zeros(body.num_joints, 3)
    mask[roles.mask("neck", "head"), 1] = 1.0
    mask[roles.index("shoulder", "left"), 1] = 1.0
    return mask
