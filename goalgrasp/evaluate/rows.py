"""Per-motion result rows, with the same code for generated motions, sequences and mocap.

A row is a flat JSON-able dict. Every body-model motion (generated, or a reference sequence
turned into a :class:`~goalgrasp.motion.Motion` by :func:`sequence_motion`) is measured by
:func:`motion_row`: ``goalgrasp.evaluate.motion_eval.motion_metrics`` (holds, penetration_mm,
foot_sliding_pct on the whole mesh, ground_min_cm, head_error_last_s_deg, max_vertex_speed_m_s,
n_steps, ...) plus the gait figures of ``goalgrasp.evaluate.gait.gait_figures`` on the same
kind of points a mocap skeleton gives (each foot = the mean of its sole centre and ankle joint,
as ``goalgrasp.evaluate.motion_figures.sequence_gait`` does): ``walk_speed_m_s``,
``step_length_m``, ``cadence_steps_min`` and ``foot_sliding_joints_pct`` (the paper's foot
sliding on those foot points). A CMU clip (:func:`clip_row`) has no mesh and no object: its
``foot_sliding_pct`` and ``foot_sliding_joints_pct`` are both on its foot joints, its
``ground_min_cm`` is of those joints (joint centres, a few cm above the skin), and the hand and
head metrics are absent.

Conventions (DESIGN §2): world frame, +z up, meters; rows carry their units in their names.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp.body import BodyModel, create_body
from goalgrasp.data.sequence import Sequence, resolve_object
from goalgrasp.evaluate.gait import clip_gait_figures, gait_figures
from goalgrasp.evaluate.metrics import foot_sliding, ground_contact, max_vertex_speed
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.evaluate.motion_figures import HAND_JOINTS
from goalgrasp.motion import Motion

__all__ = ["GAIT_KEYS", "SequenceBodies", "clean", "clip_row", "foot_points", "motion_row",
           "sequence_motion"]

#: Gait figures added to every body-model row (units in the names).
GAIT_KEYS = ("walk_speed_m_s", "step_length_m", "cadence_steps_min")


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
    centre and the ankle joint, meters (the points a mocap clip's ankle/toe mean stands for)."""
    names = HAND_JOINTS.get(body.name)
    if names is None:
        raise ValueError(f"no foot joints known for body {body.name!r}; known: "
                         f"{', '.join(HAND_JOINTS)}.")
    feet = []
    for sole, ankle in ((body.regions.left_sole, names[3]), (body.regions.right_sole, names[4])):
        j = motion.joint_names.index(ankle)
        feet.append(0.5 * (motion.vertices[:, sole.cpu().numpy()].mean(1) + motion.joints[:, j]))
    return feet[0], feet[1]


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
    return clean(row)


class SequenceBodies:
    """The body model of each reference sequence, built once per backend or GRAB subject.

    Anny sequences share one Anny body; SMPL-X sequences need the model file
    (``smplx_model``); GRAB conversions (``meta["source"] == "grab"``) get their subject's
    personal template (``goalgrasp.data.grab.grab_subject_body``).
    """

    def __init__(self, smplx_model: str | Path | None = None,
                 anny: BodyModel | None = None) -> None:
        self.smplx_model = smplx_model
        self._cache: dict[tuple[str, ...], BodyModel] = {}
        if anny is not None:
            self._cache[("anny",)] = anny

    def __call__(self, seq: Sequence) -> BodyModel:
        """The body of ``seq``. Raises FileNotFoundError without the SMPL-X model it needs."""
        if seq.body_model == "smplx" and seq.meta.get("source") == "grab":
            key = ("grab", str(seq.meta.get("subject_mesh")), str(seq.meta.get("gender")))
            if key not in self._cache:
                from goalgrasp.data.grab import grab_subject_body

                self._cache[key] = grab_subject_body(self.smplx_model, key[1], key[2])
            return self._cache[key]
        key = (seq.body_model,)
        if key not in self._cache:
            self._cache[key] = (create_body("smplx", model_path=self.smplx_model)
                                if seq.body_model == "smplx" else create_body(seq.body_model))
        return self._cache[key]


def sequence_motion(seq: Sequence, body: BodyModel, gso_dir: str | None = None,
                    label: str = "sequence") -> Motion:
    """A sequence up to its grasp frame as a :class:`Motion` (the object where it is at the
    grasp frame), as ``goalgrasp.evaluate.motion_eval.evaluate_rollouts`` measures the corpus.

    Raises:
        ValueError: a sequence with fewer than 2 frames up to its grasp (a static grasp), or
            an object that cannot be found (``gso_dir``).
    """
    g = int(seq.grasp_frame)
    if g < 1:
        raise ValueError(f"{label}: grasp_frame {g}: a static grasp, not a motion (reference "
                         "sequences must walk up to the object; pass motion sequences).")
    obj = resolve_object(seq, gso_dir)
    return Motion.from_parameters(
        body, seq.rotations[:g + 1], seq.translation[:g + 1], seq.shape, obj, grasp_frame=g,
        object_pose=seq.object_pose[g], fps=seq.fps)


def clip_row(path: str | Path, fps: float = 30.0) -> dict[str, Any]:
    """The gait, sliding and ground metrics of one mocap clip (``goalgrasp.data.mocap``),
    resampled to ``fps``: the same functions as ``goalgrasp.evaluate.gait.cmu_reference``."""
    from goalgrasp.data.mocap import load_mocap

    clip = load_mocap(path)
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
    return clean(row)
