"""Anny motion -> SMPL-X motion: :func:`retarget_motion`.

Stages (each timed in the report): the skeleton map (:mod:`~goalgrasp.retarget.joint_map`),
the cached surface correspondence (:mod:`~goalgrasp.retarget.correspondence`), the
calibration of this SMPL-X body against the motion's Anny body
(:mod:`~goalgrasp.retarget.calibrate`), the start pose carried over from Anny's bone
rotations, the per-frame fit to the carried joint and surface targets
(:mod:`~goalgrasp.retarget.fit`), temporal smoothing (:mod:`~goalgrasp.retarget.smoothing`),
the grasping arm's reach to Anny's hand (:mod:`~goalgrasp.retarget.reach`), then on the
SMPL-X body itself the grasping hand settled on the object
(:mod:`~goalgrasp.retarget.hand`) and the feet planted
(:func:`goalgrasp.refine.foot_contact.plant_feet`, with the motion's support).

The report's joint errors are distances, over all frames, of SMPL-X's joints to their
targets (``*_target_cm``: body joints pelvis to wrists and the balls of the feet; fingers
knuckle to tip) and to the Anny joints they stand for (``*_anny_cm``: true counterparts only),
after the fit and smoothing (``fit_*``) and in the final motion (``final_*``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.body.base import BodyModel
from goalgrasp.body.mirror import hand_regions
from goalgrasp.motion import Motion
from goalgrasp.objects import ObjectMesh, PlacedObject
from goalgrasp.objects.support import box_support, mesh_support
from goalgrasp.refine.foot_contact import FootPlantConfig, plant_feet
from goalgrasp.refine.hand_contact import FingerSettleConfig
from goalgrasp.retarget.calibrate import anny_frames, calibrate, chain_targets
from goalgrasp.retarget.correspondence import load_or_compute_correspondence
from goalgrasp.retarget.fit import FitConfig, fit_frames
from goalgrasp.retarget.hand import FADE, settle_hand
from goalgrasp.retarget.joint_map import build_joint_map
from goalgrasp.retarget.reach import reach
from goalgrasp.retarget.smoothing import smooth_rotations, smooth_translation
from goalgrasp.retarget.start import start_pose

__all__ = ["RetargetConfig", "RetargetResult", "retarget_motion", "joint_weights"]


@dataclass
class RetargetConfig:
    """Settings of :func:`retarget_motion`."""

    fit: FitConfig = field(default_factory=FitConfig)
    smooth_sigma: float = 1.0    #: Gaussian filter width, frames (0: none)
    reach: bool = True           #: bring the grasping hand to Anny's (reach.py)
    settle: bool = True          #: settle the grasping hand on the object
    settle_config: FingerSettleConfig | None = None
    fade: int = FADE             #: frames over which the settled hand blends in
    plant: bool = True           #: plant the feet on the SMPL-X body
    plant_config: FootPlantConfig | None = None
    body_weight: float = 1.0     #: joint weights: body joints,
    hand_weight: float = 4.0     #: wrists and fingers,
    foot_weight: float = 4.0     #: ankles and balls of the feet


@dataclass
class RetargetResult:
    """The SMPL-X motion and its report (module docstring; seconds per stage, errors)."""

    motion: Motion
    report: dict[str, Any]


def joint_weights(body: BodyModel, cfg: RetargetConfig, neutral: np.ndarray) -> torch.Tensor:
    """(J,) fit weight per SMPL-X joint (0 for the neutral jaw and eyes)."""
    w = torch.full((body.num_joints,), cfg.body_weight, dtype=body.dtype)
    w[body.roles.mask("hand")] = cfg.hand_weight
    w[body.roles.mask("foot")] = cfg.foot_weight
    w[torch.as_tensor(neutral)] = 0.0
    return w


def _placed(motion: Motion) -> PlacedObject:
    pose = motion.object_pose.astype(np.float64)
    local = (motion.object_vertices.astype(np.float64) - pose[:3, 3]) @ pose[:3, :3]
    mesh = ObjectMesh(name=str(motion.meta.get("object_name", "object")),
                      vertices=local.astype(np.float32), faces=motion.object_faces,
                      source=str(motion.meta.get("object_source", "")), watertight=False)
    return PlacedObject(object=mesh, vertices=motion.object_vertices, faces=motion.object_faces,
                        pose=motion.object_pose)


def _errors(joints: torch.Tensor, targets: torch.Tensor, anny: torch.Tensor, jmap,
            prefix: str) -> dict[str, float]:
    mapped = torch.as_tensor(jmap.mapped)
    out = {}
    for name, ids in (("body", jmap.body), ("fingers", jmap.fingers)):
        ids_t = torch.as_tensor(ids)
        out[f"{prefix}_{name}_target_cm"] = 100 * float(
            (joints[:, ids_t] - targets[:, ids_t]).norm(dim=-1).mean())
        true = ids_t[mapped[ids_t]]
        out[f"{prefix}_{name}_anny_cm"] = 100 * float(
            (joints[:, true] - anny[:, true]).norm(dim=-1).mean())
    return out


def _motion_support(motion: Motion):
    """The motion's support; a table or box (8 corners as ``box_support`` writes them) is
    rebuilt as a box, whose signed distance is exact and cheap."""
    v = motion.support_vertices.astype(np.float64)
    support = mesh_support(motion.support_vertices, motion.support_faces)
    if len(v) == 8:
        edge = v[1] - v[0]
        size = [np.linalg.norm(v[1] - v[0]), np.linalg.norm(v[3] - v[0]),
                np.linalg.norm(v[4] - v[0])]
        box = box_support(v.mean(0), size, float(np.arctan2(edge[1], edge[0])), kind="table")
        if np.abs(box.vertices - v).max() < 1e-3:
            return box
    return support


def _support_term(body: BodyModel, rot: torch.Tensor, trans: torch.Tensor, betas: torch.Tensor,
                  support, margin: float = 0.05):
    """The support's signed distance for foot planting, or None when no leg vertex comes
    within ``margin`` (m) of it (the term then costs time for nothing)."""
    if support.empty:
        return None
    legs = torch.cat([body.regions.left_foot, body.regions.right_foot])
    with torch.no_grad():
        v = body(rot[::3], trans[::3], betas, vertex_ids=legs).vertices
        near = float(support.signed_distance(v.reshape(1, -1, 3)).min())
    return support.signed_distance if near < margin else None


def retarget_motion(motion: Motion, smplx: BodyModel, betas: torch.Tensor | None = None, *,
                    anny: AnnyBody | None = None, config: RetargetConfig | None = None,
                    meta: dict[str, Any] | None = None) -> RetargetResult:
    """An Anny motion on an SMPL-X body (module docstring).

    Args:
        motion: a motion of the Anny backend (``body_model == "anny"``).
        smplx: the SMPL-X backend (:class:`~goalgrasp.body.smplx.SMPLXBody`).
        betas: (S,) SMPL-X shape (default zeros).
        anny: the Anny backend (default: built here).
        config: settings.
        meta: extras for the result's meta (e.g. the gender).
    Returns:
        :class:`RetargetResult`: the SMPL-X :class:`~goalgrasp.motion.Motion` (same frames,
        fps, object, support, grasp frame and hand) and the report.
    Raises:
        ValueError: not an Anny motion, or betas of the wrong length (one line).
    """
    cfg = config or RetargetConfig()
    if motion.body_model != "anny":
        raise ValueError(f"retargeting reads Anny motions, this one is {motion.body_model!r}; "
                         "pass a motion.npz made by goalgrasp on the default (anny) body.")
    dtype = smplx.dtype
    betas = (smplx.default_shape()[0] if betas is None
             else torch.as_tensor(betas, dtype=dtype).reshape(-1))
    if betas.shape[0] != smplx.shape_dim:
        raise ValueError(f"betas has {betas.shape[0]} values but the SMPL-X body uses "
                         f"{smplx.shape_dim}; pass {smplx.shape_dim} betas.")
    betas = betas[None]
    times: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        times[name] = now - clock
        clock = now

    anny = anny or AnnyBody()
    if motion.num_joints != anny.num_joints or motion.num_vertices != anny.num_vertices:
        raise ValueError(f"the motion has {motion.num_joints} joints and {motion.num_vertices} "
                         f"vertices, not Anny's {anny.num_joints} and {anny.num_vertices}; "
                         "pass a motion made with goalgrasp's default Anny rig.")
    a_shape = torch.as_tensor(motion.shape, dtype=anny.dtype)[None]
    with torch.no_grad():
        jmap = build_joint_map(smplx, anny, smplx.rest_joints(betas)[0].numpy(),
                               anny.rest(a_shape).joints[0].numpy())
    s_ids, a_ids = load_or_compute_correspondence(smplx, anny, jmap)
    lap("correspondence_s")
    cal = calibrate(smplx, betas, anny, a_shape, jmap, s_ids, a_ids)
    lap("calibration_s")
    with torch.no_grad():
        a = anny_frames(anny, a_shape, torch.as_tensor(motion.rotations),
                        torch.as_tensor(motion.translation), a_ids)
        g = a.global_rotations.to(dtype)
        base = torch.as_tensor(jmap.base)
        anny_j = a.joints[:, base].to(dtype)
        targets = chain_targets(anny_j, g, cal, jmap, smplx.parents)
        wrist = smplx.roles.index("wrist", motion.hand)
        hand_targets = chain_targets(anny_j, g, cal, jmap, smplx.parents,
                                     {wrist: anny_j[:, wrist]})
        surface = targets[:, cal.surface_joints] + (g[:, cal.anny_vertex_bones]
                                                    @ cal.surface_offsets[..., None])[..., 0]
        carried = g[:, torch.as_tensor(jmap.segment)] @ cal.start_rotations
        start = start_pose(carried, smplx.rest_joints(betas)[0], targets, smplx.parents, jmap)
        trans0 = targets[:, 0].clone()
    lap("targets_s")
    fit = fit_frames(smplx, betas, start, trans0, targets, joint_weights(smplx, cfg, jmap.neutral),
                     s_ids, surface, torch.as_tensor(~jmap.neutral), cfg.fit)
    lap("fit_s")
    rot, trans = fit.rotations, fit.translation
    if cfg.smooth_sigma > 0:
        rot = smooth_rotations(rot, cfg.smooth_sigma)
        trans = smooth_translation(trans, cfg.smooth_sigma)
    lap("smoothing_s")
    with torch.no_grad():
        joints_fit = smplx(rot, trans, betas).joints
    report: dict[str, Any] = _errors(joints_fit, targets, anny_j, jmap, "fit")
    if cfg.reach:
        rot = reach(smplx, betas, rot, trans, hand_targets, motion.grasp_frame, motion.hand,
                    cfg.fade, cfg.hand_weight)
    lap("reach_s")
    if cfg.settle:
        rot = settle_hand(smplx, rot, trans, betas, motion.object_vertices, motion.object_faces,
                          motion.grasp_frame, motion.hand, cfg.fade, cfg.settle_config)
    lap("hand_settling_s")
    support = _motion_support(motion)
    if cfg.plant:
        rot, trans = plant_feet(smplx, rot, trans, betas, motion.fps,
                                cfg.plant_config or FootPlantConfig(iterations=40, lr=0.03),
                                support=_support_term(smplx, rot, trans, betas, support))
    lap("foot_planting_s")
    extras = dict(motion.meta)
    extras["retarget"] = {"from": "anny", "anny_shape": [float(x) for x in motion.shape],
                          "correspondence_points": len(s_ids), **(meta or {})}
    out = Motion.from_parameters(smplx, rot.detach(), trans.detach(), betas[0], _placed(motion),
                                 motion.grasp_frame, fps=motion.fps, meta=extras,
                                 support=None if support.empty else support)
    if motion.hand != "right":
        out.hand = motion.hand
        out.hand_vertex_ids = hand_regions(smplx, motion.hand)[0].cpu().numpy()
    lap("motion_s")
    report.update(_errors(torch.as_tensor(out.joints, dtype=dtype), targets, anny_j, jmap,
                          "final"))
    total = sum(times.values())
    report.update(stage_seconds=times, seconds=total, frames=motion.num_frames,
                  seconds_per_motion_second=total / max(motion.duration, 1.0 / motion.fps))
    out.meta["retarget"].update({k: v for k, v in report.items() if k != "stage_seconds"})
    return RetargetResult(motion=out, report=report)
