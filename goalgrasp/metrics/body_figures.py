"""Gait and reach figures of a body-model motion, with the code that measures real mocap.

:func:`body_gait` feeds :func:`goalgrasp.metrics.gait.gait_figures` the same kind of points a
CMU clip gives: the pelvis (root joint), each foot (:func:`foot_points`: the mean of its ankle
joint and sole centre, like a clip's ankle and ball joints), and, for foot sliding, the whole
mesh (DESIGN §9) and, to compare with the skeleton-only clips, the foot points. Reach timing
uses the right wrist relative to the pelvis with the reach's onset at
:data:`WALKING_REACH_ONSET` of its peak speed (a walking person's swinging arm never slows to
the 5 % used for seated reaches), and the aperture the distance between the thumb's and the
index finger's distal joints. :func:`sequence_gait` poses a sequence's parameters first.

Conventions (DESIGN §2): world +z up, meters, seconds; arrays (numpy or torch) at any ``fps``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from goalgrasp.body import BodyModel, create_body
from goalgrasp.metrics._arrays import ArrayLike, as_numpy
from goalgrasp.metrics.gait import gait_figures
from goalgrasp.metrics.ground import foot_sliding
from goalgrasp.metrics.reach import aperture_timing, reach_timing

__all__ = ["HAND_JOINTS", "WALKING_REACH_ONSET", "SequenceLike", "body_gait", "foot_points",
           "sequence_gait"]

WALKING_REACH_ONSET = 0.3
"""Share of the peak hand speed that marks a walking reach's start (see the module docstring)."""

#: (wrist, thumb distal, index distal, left ankle, right ankle) per backend.
HAND_JOINTS = {
    "anny": ("wrist.R", "finger1-3.R", "finger2-3.R", "foot.L", "foot.R"),
    "smplx": ("right_wrist", "right_thumb3", "right_index3", "left_ankle", "right_ankle"),
}


class SequenceLike(Protocol):
    """What :func:`sequence_gait` reads, e.g. a ``goalgrasp.data.Sequence``."""

    body_model: str
    fps: float
    grasp_frame: int
    rotations: np.ndarray  #: (T, J, 3, 3) local joint rotations
    translation: np.ndarray  #: (T, 3) root translation, meters
    shape: np.ndarray  #: (S,) body shape


def _joint_names(body: BodyModel) -> tuple[str, ...]:
    names = HAND_JOINTS.get(body.name)
    if names is None:
        raise ValueError(f"no foot joints known for body {body.name!r}; known: "
                         f"{', '.join(HAND_JOINTS)}.")
    return names


def foot_points(vertices: ArrayLike, joints: ArrayLike, body: BodyModel
                ) -> tuple[np.ndarray, np.ndarray]:
    """Left and right foot points of a body-model motion: the mean of the sole's vertex centre
    and the ankle joint (the points a mocap clip's ankle/toe mean stands for).

    Args:
        vertices: (T, V, 3) full-mesh vertices of ``body``, meters.
        joints: (T, J, 3) joint positions in ``body.joint_names`` order, meters.
        body: the backend (its sole regions and ankle joints).
    Returns:
        (T, 3) left and (T, 3) right foot points, meters, in the inputs' dtype.
    """
    names = _joint_names(body)
    v, j = as_numpy(vertices), as_numpy(joints)
    feet = []
    for sole, ankle in ((body.regions.left_sole, names[3]), (body.regions.right_sole, names[4])):
        feet.append(0.5 * (v[:, sole.cpu().numpy()].mean(1) + j[:, body.joint_index(ankle)]))
    return feet[0], feet[1]


def body_gait(vertices: ArrayLike, joints: ArrayLike, fps: float, grasp_frame: int,
              body: BodyModel) -> dict[str, float]:
    """Gait figures (:func:`~goalgrasp.metrics.gait.gait_figures` keys) plus
    ``foot_sliding_joints_pct`` (on the foot points, as for a skeleton clip),
    ``reach_peak_time`` and ``aperture_peak_time`` (0..1 of the reach, NaN when no reach ends
    at the grasp frame) and ``reach_duration_s`` of one body-model motion.

    Args:
        vertices: (T, V, 3) full-mesh vertices, meters.
        joints: (T, J, 3) joint positions in ``body.joint_names`` order, meters.
        fps: frames per second.
        grasp_frame: the frame the reach ends at.
        body: the backend.
    """
    names = _joint_names(body)
    v, j = as_numpy(vertices), as_numpy(joints)
    feet = foot_points(v, j, body)
    pelvis = j[:, 0]
    figures = gait_figures(pelvis, feet[0], feet[1], fps, lowest=v)
    figures["foot_sliding_joints_pct"] = foot_sliding(np.stack(feet, 1), fps)
    end = int(grasp_frame)
    wrist = j[:, body.joint_index(names[0])]
    try:
        reach = reach_timing(wrist, fps, end, pelvis=pelvis, onset=WALKING_REACH_ONSET)
        aperture = np.linalg.norm(j[:, body.joint_index(names[1])]
                                  - j[:, body.joint_index(names[2])], axis=-1)
        figures["reach_peak_time"] = float(reach.peak_time)
        figures["aperture_peak_time"] = float(aperture_timing(aperture, fps, reach.start, end))
        figures["reach_duration_s"] = float(reach.duration)
    except ValueError:
        figures["reach_peak_time"] = figures["aperture_peak_time"] = float("nan")
    return figures


def sequence_gait(seq: SequenceLike, body: BodyModel | None = None) -> dict[str, float]:
    """:func:`body_gait` of a sequence's parameters, posed by ``body`` (default
    ``create_body(seq.body_model)``) without gradients."""
    body = body or create_body(seq.body_model)
    _joint_names(body)
    with torch.no_grad():
        out = body(torch.as_tensor(seq.rotations, dtype=body.dtype),
                   torch.as_tensor(seq.translation, dtype=body.dtype),
                   torch.as_tensor(seq.shape, dtype=body.dtype)[None])
    return body_gait(out.vertices.numpy(), out.joints.numpy(), seq.fps, seq.grasp_frame, body)
