"""Per-motion result rows, with the same code for generated motions, sequences and mocap.

A row is a flat JSON-able dict. Every body-model motion (generated, or a reference sequence
turned into a :class:`~goalgrasp.motion.Motion` by
:func:`goalgrasp.data.reference.sequence_to_motion`) is measured by :func:`motion_row`:
``goalgrasp.evaluate.motion_eval.motion_metrics`` (holds, penetration_mm,
foot_sliding_pct on the whole mesh, ground_min_cm, head_error_last_s_deg, max_vertex_speed_m_s,
n_steps, ...) plus the gait figures of ``goalgrasp.metrics.gait.gait_figures`` on the same
kind of points a mocap skeleton gives (each foot = the mean of its sole centre and ankle joint,
as ``goalgrasp.metrics.body_figures.sequence_gait`` does): ``walk_speed_m_s``,
``step_length_m``, ``cadence_steps_min`` and ``foot_sliding_joints_pct`` (the paper's foot
sliding on those foot points). A CMU clip (:func:`clip_row`) has no mesh and no object: its
``foot_sliding_pct`` and ``foot_sliding_joints_pct`` are both on its foot joints, its
``ground_min_cm`` is of those joints (joint centres, a few cm above the skin), and the hand and
head metrics are absent.

Every row also carries the naturalness figures (:data:`NATURALNESS_KEYS`,
``goalgrasp.metrics.naturalness``): a body-model motion's from
:func:`goalgrasp.metrics.body_naturalness.body_naturalness` (its joints by ``body.roles``, toe
points on the soles; the ``*_grasp_*`` figures at its grasp frame), a clip's from
:func:`goalgrasp.data.mocap.clip_naturalness` (the clip made ready; no grasp frame, so its
``*_grasp_*`` figures are None). ``alternating_pairs`` counts consecutive foot strikes made by
alternating feet.

Conventions (DESIGN §2): world frame, +z up, meters; rows carry their units in their names.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp import metrics
from goalgrasp.body import BodyModel, create_body
from goalgrasp.data.mocap import clip_gait_figures, clip_naturalness, load_cmu_clip
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.metrics import foot_sliding, gait_figures, ground_contact, max_vertex_speed
from goalgrasp.metrics.body_naturalness import ROW_KEYS, body_naturalness, naturalness_row
from goalgrasp.motion import Motion

__all__ = ["GAIT_KEYS", "NATURALNESS_KEYS", "clean", "clip_row", "foot_points", "motion_row",
           "naturalness_row"]

#: Gait figures added to every body-model row (units in the names).
GAIT_KEYS = ("walk_speed_m_s", "step_length_m", "cadence_steps_min")
#: Row key -> key of the naturalness figures (``goalgrasp.metrics.body_naturalness``).
NATURALNESS_KEYS = ROW_KEYS


def _finite(x: float) -> float | None:
    """JSON-safe float: None for NaN or infinity."""
    x = float(x)
    return x if math.isfinite(x) else None


def clean(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` with numpy scalars as Python numbers and non-finite floats as None."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if isinstance(v, bool | np.bool_):
            out[k] = bool(v)
        elif isinstance(v, int | np.integer):
            out[k] = int(v)
        elif isinstance(v, float | np.floating):
            out[k] = _finite(v)
        else:
            out[k] = v
    return out


def foot_points(motion: Motion, body: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) left and right foot points of a body-model motion: the mean of the sole's vertex
    centre and the ankle joint, meters (:func:`goalgrasp.metrics.body_figures.foot_points`)."""
    return metrics.foot_points(motion.vertices, motion.joints, body)


def motion_row(motion: Motion, body: BodyModel | None = None) -> dict[str, Any]:
    """The metrics of one body-model motion (module docstring), JSON-safe.

    Args:
        motion: the motion (world frame, meters, 30 fps), at least 2 frames.
        body: its body backend (default ``create_body(motion.body_model)``).
    Returns:
        name -> value; NaN figures (e.g. a step length with no measured step) are None.
    """
    body = body or create_body(motion.body_model)
    row = motion_metrics(motion, body)
    left, right = foot_points(motion, body)
    gait = gait_figures(motion.joints[:, 0], left, right, motion.fps)
    row.update({k: gait[k] for k in GAIT_KEYS})
    row["foot_sliding_joints_pct"] = foot_sliding(np.stack([left, right], 1), motion.fps)
    row["frames"] = motion.num_frames
    frame = min(max(int(motion.grasp_frame), 0), motion.num_frames - 1)
    row.update(naturalness_row(body_naturalness(body, motion.joints, motion.vertices,
                                                motion.fps, frame)))
    return clean(row)




def clip_row(path: str | Path, fps: float = 30.0) -> dict[str, Any]:
    """The gait, sliding, ground and naturalness metrics of one mocap clip
    (``goalgrasp.data.mocap.load_cmu_clip``: ASF/AMC, or BVH with the Daz files at their own
    unit), resampled to ``fps``: the same functions as ``goalgrasp.data.mocap.cmu_reference``
    and ``cmu_naturalness_reference``."""
    clip = load_cmu_clip(path)
    row: dict[str, Any] = dict(clip_gait_figures(clip, fps))
    c = clip.resample(fps)
    feet = c.foot_points()
    row["foot_sliding_joints_pct"] = row["foot_sliding_pct"]
    row["ground_min_cm"] = ground_contact(feet).min_height * 100.0
    row["max_vertex_speed_m_s"] = max_vertex_speed(c.positions, c.fps)
    row["duration_s"] = c.duration
    row["frames"] = c.num_frames
    pelvis = c.joint("pelvis")
    row["walk_distance_m"] = float(np.linalg.norm(pelvis[-1, :2] - pelvis[0, :2]))
    row.update(naturalness_row(clip_naturalness(clip, fps)))
    return clean(row)
