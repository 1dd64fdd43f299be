"""Evaluation of generated (or reference) motions with the shared metrics (DESIGN §9).

Per motion (:func:`motion_metrics`; units in the names):

- ``holds``: issue 15's hold at the grasp frame (:func:`goalgrasp.metrics.firm_hold`): at
  least 10 vertices of the grasping hand (``motion.hand``; the left hand's are the mirror
  twins of the right's) within 5 mm of the object, their contact normals at least 120° apart,
  none deeper than 10 mm; ``contact_vertices`` and ``contact_spread_deg`` are its figures;
  ``fingers_touch``: the thumb and two other fingers within 5 mm (the earlier test, which a hand
  resting on an edge passes); ``penetration_mm``: the deepest vertex of that hand inside it,
  and ``inside_pct``: the share of that hand's vertices inside; ``hand_gap_mm``: how far the
  nearest of them is from the object (0 when one touches: a hand that stops short of the
  object, which no hold test tells from one that grips badly); ``hand_side_cm``: how far the
  grasping hand's centre is on its own side of the pelvis at the grasp (negative: across the
  body's midline);
- ``foot_sliding_pct``: the paper's foot sliding on the whole mesh;
- ``ground_penetration_pct``: frames whose lowest vertex is below -1 cm, ``ground_min_cm``: the
  lowest height, ``floating_pct``: frames whose lowest vertex is above 2 cm;
- ``head_error_last_s_deg``: mean angle between the head direction and the head-to-object
  direction over the last second before the grasp;
- ``max_vertex_speed_m_s``: the fastest vertex between two frames (jumps);
- ``n_steps``: footfalls (:func:`goalgrasp.metrics.gait.gait_figures`), ``start_distance_m``
  (horizontal, from the start root to the object centre) and ``steps_per_m``;
- ``support_penetration_mm``: the deepest body vertex inside the support over the whole
  motion, and ``support_ok`` (at most :data:`SUPPORT_TOLERANCE_MM`; true with no support);
- ``duration_s``; ``reached`` (the roll-out reached the grasp by itself) when ``meta`` says.

:func:`evaluate_motions` averages them over motions (``holds_pct``: percent holding);
:func:`evaluate_rollouts` rolls MNet out from the start of held-out corpus sequences to their
own goal grasps and measures both (generated and corpus).
Conventions: world frame, meters in, 30 fps.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from goalgrasp.body import BodyModel, create_body
from goalgrasp.body.mirror import hand_regions
from goalgrasp.metrics import (
    contact_mask,
    finger_contacts,
    firm_hold,
    foot_sliding,
    gait_figures,
    grasp_holds,
    ground_contact,
    hand_penetration,
    head_orientation_error,
    max_vertex_speed,
)
from goalgrasp.motion import Motion
from goalgrasp.objects import ObjectSurface
from goalgrasp.objects.support import mesh_support, support_depth

if TYPE_CHECKING:
    from goalgrasp.refine.mnet_refine import MNetRefineConfig
    from goalgrasp.rollout import MotionModel, RolloutConfig

__all__ = ["SUPPORT_TOLERANCE_MM", "evaluate_motions", "evaluate_rollouts", "motion_metrics",
           "motion_table"]

#: Deepest a body vertex may go into the support over a motion, mm (issue 15).
SUPPORT_TOLERANCE_MM = 10.0


def motion_metrics(motion: Motion, body: BodyModel | None = None,
                   surface: ObjectSurface | None = None) -> dict[str, Any]:
    """The metrics of one motion (module docstring).

    Args:
        motion: the motion (full mesh per frame, world frame).
        body: its body backend (for the finger regions; default ``create_body(name)``).
        surface: the object's surface in the world frame (default: built from the motion's
            object mesh).
    Returns:
        name -> float (``holds`` and ``reached`` bool).
    """
    if body is None:
        body = create_body(motion.body_model)
    if body.name != motion.body_model or body.num_vertices != motion.num_vertices:
        raise ValueError(f"the motion was made with {motion.body_model!r} "
                         f"({motion.num_vertices} vertices), not {body.name!r} "
                         f"({body.num_vertices}); pass its body model.")
    if motion.num_frames < 2:
        raise ValueError("a motion needs at least 2 frames to be evaluated.")
    surface = surface or ObjectSurface(motion.object_vertices, motion.object_faces)
    regions = body.regions
    v = torch.as_tensor(motion.vertices)
    g = int(motion.grasp_frame)
    hand_ids, fingers = hand_regions(body, motion.hand)  # the grasping hand's
    hand = v[g, hand_ids]
    mask = contact_mask(hand, surface)
    pen = hand_penetration(hand, surface)
    ground = ground_contact(v)
    lo, hi = motion.object_vertices.min(0), motion.object_vertices.max(0)
    centre = (lo + hi) / 2.0
    last = v[max(0, g - int(round(motion.fps)) + 1): g + 1]
    head = np.asarray(head_orientation_error(last, torch.as_tensor(centre),
                                             regions.head_pair)).reshape(-1)
    joints = motion.joints
    feet = [motion.vertices[:, ids.numpy()].mean(1) for ids in (regions.left_sole,
                                                                 regions.right_sole)]
    gait = gait_figures(joints[:, 0], feet[0], feet[1], motion.fps)
    distance = float(np.linalg.norm(motion.translation[0, :2] - centre[:2]))
    heading = motion.heading(g)
    lateral = float((hand.double().mean(0)[:2].numpy() - motion.joints[g, 0, :2])
                    @ np.array([-math.sin(heading), math.cos(heading)]))
    firm = firm_hold(hand, surface)
    out: dict[str, Any] = {
        "holds": firm.holds,
        "contact_vertices": firm.contacts,
        "contact_spread_deg": firm.spread_deg,
        "fingers_touch": bool(grasp_holds(finger_contacts(mask, fingers, hand_ids))),
        "penetration_mm": pen.depth_mm,
        "hand_gap_mm": pen.gap_mm,
        "hand_side_cm": 100.0 * (lateral if motion.hand == "left" else -lateral),
        "inside_pct": pen.inside_share * 100.0,
        "foot_sliding_pct": foot_sliding(v, motion.fps),
        "ground_penetration_pct": ground.penetration_share * 100.0,
        "ground_min_cm": ground.min_height * 100.0,
        "floating_pct": ground.floating_share * 100.0,
        "head_error_last_s_deg": float(head.mean()),
        "max_vertex_speed_m_s": max_vertex_speed(v, motion.fps),
        "n_steps": gait["n_steps"],
        "start_distance_m": distance,
        "steps_per_m": gait["n_steps"] / distance if distance > 1e-6 else math.nan,
        "duration_s": motion.duration,
    }
    support = mesh_support(motion.support_vertices, motion.support_faces)
    depth_mm = float(support_depth(support, motion.vertices).max()) * 1000.0
    out["support_penetration_mm"] = depth_mm
    out["support_ok"] = depth_mm <= SUPPORT_TOLERANCE_MM
    if "reached" in motion.meta:
        out["reached"] = bool(motion.meta["reached"])
    return out


def evaluate_motions(motions: Sequence[Motion], body: BodyModel | None = None
                     ) -> dict[str, Any]:
    """Mean metrics over ``motions`` (each measured by :func:`motion_metrics`).

    Returns:
        ``motions`` (count), ``holds_pct`` and ``reached_pct`` (percent; the latter when the
        motions' meta has it), the mean of every other metric, and ``per_motion`` (the list
        of per-motion dicts).
    """
    if not motions:
        raise ValueError("evaluate_motions needs at least one motion.")
    body = body or create_body(motions[0].body_model)
    rows = [motion_metrics(m, body) for m in motions]
    summary: dict[str, Any] = {"motions": len(rows)}
    for key in rows[0]:
        values = [r[key] for r in rows if key in r]
        if key in ("holds", "fingers_touch", "reached", "support_ok"):
            summary[f"{key}_pct"] = 100.0 * float(np.mean(values))
        else:
            summary[key] = float(np.nanmean(values)) if not all(
                math.isnan(x) for x in values) else math.nan
    summary["per_motion"] = rows
    return summary


def motion_table(summary: dict[str, Any]) -> str:
    """A two-column Markdown table of :func:`evaluate_motions`'s means."""
    lines = ["| metric | value |", "| --- | --- |"]
    for key, value in summary.items():
        if key != "per_motion":
            lines.append(f"| {key} | {value:.3g} |" if isinstance(value, float)
                         else f"| {key} | {value} |")
    return "\n".join(lines)


def evaluate_rollouts(
    model: MotionModel,
    data_dir: str | os.PathLike[str],
    split: str = "validation",
    max_sequences: int | None = None,
    refine: bool = True,
    batch: int = 16,
    rollout_config: RolloutConfig | None = None,
    refine_config: MNetRefineConfig | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Roll MNet out from the first frame of each ``split`` sequence under ``data_dir`` to
    that sequence's own grasp frame (its goal), refine (if asked), and measure.

    Returns:
        ``generated`` and ``corpus``: :func:`evaluate_motions` summaries of the generated
        motions and of the sequences themselves (up to their grasp frames).
    """
    from goalgrasp.data.sequence import load_sequence, resolve_object
    from goalgrasp.features import goal_context, object_centre_local
    from goalgrasp.objects.catalogue import find_gso_dir
    from goalgrasp.refine.mnet_refine import refine_motions
    from goalgrasp.rollout import rollout

    files = sorted(p for p in Path(data_dir).rglob("*.npz") if not p.name.startswith("."))
    seqs = [s for s in (load_sequence(p) for p in files)
            if s.split == split and s.grasp_frame > 0][:max_sequences]
    if not seqs:
        raise ValueError(f"no {split!r} motion sequence under {str(data_dir)!r}.")
    body, dev = model.body, model.device
    gso = find_gso_dir(data_dir, gso_dir)
    generated, corpus = [], []
    for start in range(0, len(seqs), batch):
        part = seqs[start:start + batch]
        objs = [resolve_object(s, gso) for s in part]
        g = [int(s.grasp_frame) for s in part]

        def stack(values):
            return torch.as_tensor(np.stack(values), dtype=torch.float32, device=dev)
        rot0 = stack([s.rotations[0] for s in part])
        trans0 = stack([s.translation[0] for s in part])
        goal_r = stack([s.rotations[i] for s, i in zip(part, g, strict=True)])
        goal_t = stack([s.translation[i] for s, i in zip(part, g, strict=True)])
        shape = stack([s.shape for s in part])
        poses = stack([s.object_pose[i] for s, i in zip(part, g, strict=True)])
        centre = torch.stack([p[:3, :3] @ torch.as_tensor(object_centre_local(o)).float()
                              .to(dev) + p[:3, 3] for p, o in zip(poses, objs, strict=True)])
        goal = goal_context(body, goal_r, goal_t, shape, centre, model.bps)
        surfaces = {id(o): ObjectSurface.from_object(o).to(dev) for o in objs}
        res = rollout(model, rot0, trans0, shape, goal, [surfaces[id(o)] for o in objs], poses,
                      rollout_config)
        rot, trans, lengths = res.rotations, res.translation, res.lengths
        if refine:
            ref = refine_motions(body, rot, trans, lengths, shape, goal_r, goal_t,
                                 refine_config)
            rot, trans, lengths = ref.rotations, ref.translation, ref.lengths
        for i, (s, o) in enumerate(zip(part, objs, strict=True)):
            n = int(lengths[i])
            generated.append(Motion.from_parameters(
                body, rot[i, :n].cpu(), trans[i, :n].cpu(), s.shape, o, grasp_frame=n - 1,
                object_pose=s.object_pose[g[i]], meta={"reached": bool(res.reached[i])}))
            corpus.append(Motion.from_parameters(
                body, s.rotations[: g[i] + 1], s.translation[: g[i] + 1], s.shape, o,
                grasp_frame=g[i], object_pose=s.object_pose[g[i]]))
    return {"generated": evaluate_motions(generated, body),
            "corpus": evaluate_motions(corpus, body)}
