"""The quality gate every synthetic grasp must pass (shared metrics, exact surface queries).

A grasp is kept only if all hold (thresholds are module constants):

* the grasp holds: thumb and at least two other fingers within 5 mm of the object;
* the thumb opposes a finger: ``opposition_cos``, the lowest cosine between the thumb's contact
  normal and a touching finger's, is at most :data:`OPPOSITION_COS` (a firm wrap or pinch reads
  near -1; fingertips resting on one face of a board near +1);
* the object fits one hand: its minimum caliper width (the narrowest distance between two
  parallel planes enclosing its convex hull) is at most the hand's span,
  :data:`HAND_SPAN_M` scaled by the body's hand length over :data:`HAND_LENGTH_M`;
* the deepest right-hand vertex is at most 3 mm inside the object;
* no other body vertex is more than 5 mm inside the object or the support;
* each foot's lowest sole vertex is within 1 cm of the ground;
* the head looks at the object: orientation error at most 15°;
* joint limits respected (within 2°);
* the person stands upright, as people do when they grasp: trunk side lean and head roll at most
  :data:`LEAN_DEG` and :data:`ROLL_DEG`, ankles at most :data:`STANCE_WIDTH_M` apart across the
  pelvis (``goalgrasp.metrics.naturalness`` definitions), the left ankle on the left of the
  right one (legs not crossed).

Failures are rejected and counted by reason (:data:`REASONS`), never kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from goalgrasp import metrics
from goalgrasp.body.base import BodyModel
from goalgrasp.body.limits import joint_limits
from goalgrasp.metrics.naturalness import head_roll, lateral_axis, trunk_lean
from goalgrasp.objects.grasp_limits import HAND_LENGTH_M, HAND_SPAN_M, hand_span, min_width
from goalgrasp.objects.sdf_grid import box_signed_distance
from goalgrasp.objects.surface import ObjectSurface

__all__ = ["GateResult", "grasp_gate", "hand_span", "min_width", "REASONS",
           "HAND_PENETRATION_MM", "BODY_PENETRATION_MM", "SOLE_TOLERANCE_M", "HEAD_ERROR_DEG",
           "LIMIT_TOLERANCE_DEG", "OPPOSITION_COS", "HAND_SPAN_M", "HAND_LENGTH_M", "LEAN_DEG",
           "ROLL_DEG", "STANCE_WIDTH_M"]

HAND_PENETRATION_MM = 3.0
BODY_PENETRATION_MM = 5.0
SOLE_TOLERANCE_M = 0.01
HEAD_ERROR_DEG = 15.0
LIMIT_TOLERANCE_DEG = 2.0
OPPOSITION_COS = -0.3
#: Posture limits: CMU people grasping and walking lean 1-2° sideways, roll the head 2-5° and
#: stand with the ankles 0.09-0.27 m apart (issue 14's reference); these leave a margin.
LEAN_DEG = 12.0
ROLL_DEG = 12.0
STANCE_WIDTH_M = 0.35
#: Every rejection reason, in the order the checks run.
REASONS = ("grasp does not hold", "thumb not opposing", "object wider than the hand",
           "hand penetration", "body penetrates object", "body penetrates support",
           "soles off the ground", "head not looking", "joint limits", "trunk leans sideways",
           "head tilted sideways", "feet too wide", "legs crossed")


@dataclass
class GateResult:
    """Per-grasp gate outcome (batched over B grasps).

    Attributes:
        passed: (B,) bool.
        reasons: per grasp, the names of the failed checks.
        metrics: per-grasp figures, each (B,) numpy: hand_penetration_mm, hand_inside_share,
            body_penetration_mm, support_penetration_mm, sole_height_m (worst foot),
            head_error_deg, fingers_in_contact, holds, opposition_cos, object_width_m,
            hand_span_m, limit_violation_deg, trunk_lateral_lean_deg, head_roll_deg (absolute),
            stance_width_m.
        contact: (B, K) bool right-hand vertices within 5 mm of the object.
    """

    passed: np.ndarray
    reasons: list[list[str]]
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    contact: np.ndarray | None = None


def _posture(body: BodyModel, joints: torch.Tensor) -> tuple[np.ndarray, ...]:
    """(B,) each: |trunk side lean| and |head roll| (degrees) and the signed stance width (m;
    negative: the left ankle on the right of the right one) of posed joints (B, J, 3), by the
    naturalness figures' definitions."""
    r = body.roles
    roles = {"pelvis": r.index("root"), "neck_base": int(r.ids("neck")[0])}
    for side in ("left", "right"):
        for role in ("hip", "ankle", "eye"):
            roles[f"{side}_{role}"] = r.index(role, side)
    batch = joints.shape[0]
    # The figures read motions (T >= 2 frames); poses are measured one by one as frames.
    p = np.concatenate([joints.double().cpu().numpy()] * 2)
    across = ((p[:batch, roles["left_ankle"]] - p[:batch, roles["right_ankle"]])
              * lateral_axis(p, roles)[:batch]).sum(-1)
    return (np.abs(trunk_lean(p, roles)[:batch, 0]), np.abs(head_roll(p, roles)[:batch]),
            across)


def _opposition(hand: torch.Tensor, surface: ObjectSurface, regions) -> np.ndarray:
    """(B,) the most opposed pair: the lowest cosine between the thumb's contact normal and a
    touching finger's (each at its vertex nearest the object; touching within 5 mm). A wrap
    or pinch has the thumb against some finger (near -1); fingertips resting on one face of a
    flat board do not (near +1). 1.0 when the thumb or every finger is off the object."""
    query = surface.nearest(hand)
    normals, dist = query.normals, query.distances
    rows = torch.arange(len(hand))
    contact = []
    for ids in regions.right_fingers.values():
        cols = torch.nonzero(torch.isin(regions.right_hand, ids))[:, 0]
        best = cols[dist[:, cols].argmin(dim=1)]
        contact.append((normals[rows, best], dist[rows, best] <= 0.005))
    thumb, thumb_touch = contact[0]
    cosines = torch.stack([torch.where(touch & thumb_touch, (thumb * n).sum(-1),
                                       torch.ones_like(touch, dtype=n.dtype))
                           for n, touch in contact[1:]])
    return cosines.min(0).values.numpy()


def grasp_gate(
    body: BodyModel,
    rotations: torch.Tensor,
    translation: torch.Tensor,
    shape: torch.Tensor,
    surface: ObjectSurface,
    support_centre: torch.Tensor,
    support_size: torch.Tensor,
    look_at: torch.Tensor,
) -> GateResult:
    """Check B whole-body grasps of one placed object (world frame; ``surface`` exact).

    Args:
        rotations: (B, J, 3, 3), translation: (B, 3), shape: (B, S) or (1, S).
        surface: the placed object's exact surface.
        support_centre, support_size: (3,) the support box.
        look_at: (3,) the object centre the head should face.
    """
    regions = body.regions
    with torch.no_grad():
        posed = body(rotations, translation, shape)
        v = posed.vertices
        hand = v[:, regions.right_hand]
        pens = [metrics.hand_penetration(h, surface) for h in hand]  # pooled per grasp
        depth = np.array([p.depth_mm for p in pens])
        inside = np.array([p.inside_share for p in pens])
        mask = metrics.contact_mask(hand, surface)
        fingers = metrics.finger_contacts(mask, regions.right_fingers,
                                          vertex_ids=regions.right_hand)
        holds = np.atleast_1d(metrics.grasp_holds(fingers))
        opposition = _opposition(hand, surface, regions)
        others = torch.ones(v.shape[1], dtype=torch.bool)
        others[regions.right_hand] = False
        # Exact queries only where a vertex could be inside: within the object's box.
        rest = v[:, others]
        lo = surface.vertices.min(0).values - 0.01
        hi = surface.vertices.max(0).values + 0.01
        near = ((rest > lo) & (rest < hi)).all(-1)
        body_pen = torch.zeros(v.shape[0], dtype=v.dtype)
        for i in torch.nonzero(near.any(1))[:, 0].tolist():
            sd = surface.signed_distance(rest[i, near[i]])
            body_pen[i] = (-sd).clamp(min=0).max() * 1e3
        sup_pen = (-box_signed_distance(v, support_centre, support_size)).clamp(min=0)
        sup_pen = sup_pen.amax(dim=1) * 1e3
        soles = torch.stack([v[:, regions.right_sole, 2].min(1).values,
                             v[:, regions.left_sole, 2].min(1).values], 1)
        sole_worst = soles.abs().amax(1)
        head = np.atleast_1d(metrics.head_orientation_error(
            v, look_at.expand(v.shape[0], 3), regions.head_pair))
        violation = joint_limits(body).violation(rotations).amax(dim=(1, 2)).rad2deg()
        lean, roll, stance = _posture(body, posed.joints)
    n_fingers = np.sum([np.atleast_1d(f) for f in fingers.values()], axis=0)
    width = min_width(surface.vertices)
    span = hand_span(body, shape).double().cpu().numpy()
    span = np.broadcast_to(span, (v.shape[0],)).copy()
    checks = {
        "grasp does not hold": ~holds,
        "thumb not opposing": opposition > OPPOSITION_COS,
        "object wider than the hand": np.full(v.shape[0], width) > span,
        "hand penetration": depth > HAND_PENETRATION_MM,
        "body penetrates object": body_pen.numpy() > BODY_PENETRATION_MM,
        "body penetrates support": sup_pen.numpy() > BODY_PENETRATION_MM,
        "soles off the ground": sole_worst.numpy() > SOLE_TOLERANCE_M,
        "head not looking": head > HEAD_ERROR_DEG,
        "joint limits": violation.numpy() > LIMIT_TOLERANCE_DEG,
        "trunk leans sideways": lean > LEAN_DEG,
        "head tilted sideways": roll > ROLL_DEG,
        "feet too wide": np.abs(stance) > STANCE_WIDTH_M,
        "legs crossed": stance < 0.0,
    }
    batch = v.shape[0]
    reasons = [[k for k, bad in checks.items() if bool(bad[i])] for i in range(batch)]
    return GateResult(
        passed=np.array([not r for r in reasons]),
        reasons=reasons,
        metrics={
            "hand_penetration_mm": depth,
            "hand_inside_share": inside,
            "body_penetration_mm": body_pen.numpy(),
            "support_penetration_mm": sup_pen.numpy(),
            "sole_height_m": sole_worst.numpy(),
            "head_error_deg": head,
            "fingers_in_contact": n_fingers,
            "holds": holds,
            "opposition_cos": opposition,
            "object_width_m": np.full(batch, width),
            "hand_span_m": span,
            "limit_violation_deg": violation.numpy(),
            "trunk_lateral_lean_deg": lean,
            "head_roll_deg": roll,
            "stance_width_m": np.abs(stance),
        },
        contact=np.asarray(mask),
    )
