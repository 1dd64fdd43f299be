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

__all__ = ["WALKING_REACH_ONSET", "SequenceLike", "body_gait", "foot_points",
           "sequence_gait"]

WALKING_REACH_ONSET = 0.3
"""Share of the peak hand speed that marks a walking reach's start (see the module docstring)."""



class SequenceLike(Protocol):
    """What :func:`sequence_gait` reads, e.g. a ``goalgrasp.data.Sequence``."""

    body_model: str
    fps: float
    grasp_frame: int
    rotations: np.ndarray  #: (T, J, 3, 3) local joint rotations
    translation: np.ndarray  #: (T, 3) root translation, meters
    shape: np.ndarray  #: (S,) body shape


def _landmarks(body: BodyModel) -> tuple[int, int, int, int, int]:
    """Joint indices of the right wrist, the right thumb's and index finger's tips (the last of
    each finger's joints: the roles list them knuckle to tip), the left and right ankles."""
    roles = getattr(body, "roles", None)
    if roles is None:
        raise ValueError(f"body {body.name!r} has no joint roles (body.roles); the gait figures "
                         "need its wrist, finger and ankle joints.")
    return (roles.index("wrist", "right"), int(roles.ids("thumb", "right")[-1]),
            int(roles.ids("index", "right")[-1]), roles.index("ankle", "left"),
            roles.index("ankle", "right"))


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
    ids = _landmarks(body)
    v, j = as_numpy(vertices), as_numpy(joints)
    feet = []
    for sole, ankle in ((body.regions.left_sole, ids[3]), (body.regions.right_sole, ids[4])):
        feet.append(0.5 * (v[:, sole.cpu().numpy()].mean(1) + j[:, ankle]))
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
    ids = _landmarks(body)
    v, j = as_numpy(vertices), as_numpy(joints)
    feet = foot_points(v, j, body)
    pelvis = j[:, 0]
    figures = gait_figures(pelvis, feet[0], feet[1], fps, lowest=v)
    figures["foot_sliding_joints_pct"] = foot_sliding(np.stack(feet, 1), fps)
    end = int(grasp_frame)
    wrist = j[:, ids[0]]
    try:
        reach = reach_timing(wrist, fps, end, pelvis=pelvis, onset=WALKING_REACH_ONSET)
        aperture = np.linalg.norm(j[:, ids[1]] - j[:, ids[2]], axis=-1)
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
    _landmarks(body)
    with torch.no_grad():
        out = body(torch.as_tensor(seq.rotations, dtype=body.dtype),
                   torch.as_tensor(seq.translation, dtype=body.dtype),
                   torch.as_tensor(seq.shape, dtype=body.dtype)[None])
    return body_gait(out.vertices.numpy(), out.joints.numpy(), seq.fps, seq.grasp_frame, body)
