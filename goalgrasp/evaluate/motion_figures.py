"""Gait and reach figures of a body-model sequence, with the code that measures real mocap.

:func:`sequence_gait` poses a :class:`~goalgrasp.data.Sequence` and feeds
:func:`goalgrasp.evaluate.gait.gait_figures` the same kind of points a CMU clip gives: the
pelvis (root joint), each foot (mean of its ankle joint and sole centre, like a clip's ankle
and ball joints), and, for foot sliding, the whole mesh (DESIGN §9) and, to compare with the
skeleton-only clips, the foot points. Reach timing uses the right wrist relative to the pelvis
with the reach's onset at :data:`REACH_ONSET` of its peak speed (a walking person's swinging
arm never slows to the 5 % used for seated reaches), and the aperture the distance between
the thumb's and the index finger's distal joints.
"""

from __future__ import annotations

import numpy as np
import torch

from goalgrasp.data.sequence import Sequence
from goalgrasp.evaluate.gait import aperture_timing, gait_figures, reach_timing
from goalgrasp.evaluate.metrics import foot_sliding

__all__ = ["sequence_gait", "HAND_JOINTS", "REACH_ONSET"]

REACH_ONSET = 0.3

#: (wrist, thumb distal, index distal, left ankle, right ankle) per backend.
HAND_JOINTS = {
    "anny": ("wrist.R", "finger1-3.R", "finger2-3.R", "foot.L", "foot.R"),
    "smplx": ("right_wrist", "right_thumb3", "right_index3", "left_ankle", "right_ankle"),
}


def sequence_gait(seq: Sequence, body=None) -> dict[str, float]:
    """Gait figures (:func:`~goalgrasp.evaluate.gait.gait_figures` keys) plus
    ``foot_sliding_joints_pct`` (on the foot points, as for a skeleton clip),
    ``reach_peak_time`` and ``aperture_peak_time`` (0..1 of the reach) of one sequence."""
    from goalgrasp.body import create_body

    body = body or create_body(seq.body_model)
    names = HAND_JOINTS[body.name]
    with torch.no_grad():
        out = body(torch.as_tensor(seq.rotations, dtype=body.dtype),
                   torch.as_tensor(seq.translation, dtype=body.dtype),
                   torch.as_tensor(seq.shape, dtype=body.dtype)[None])
    v, j = out.vertices.numpy(), out.joints.numpy()
    regions = body.regions
    feet = []
    for sole, ankle in ((regions.left_sole, names[3]), (regions.right_sole, names[4])):
        feet.append(0.5 * (v[:, sole.numpy()].mean(1) + j[:, body.joint_index(ankle)]))
    pelvis = j[:, 0]
    figures = gait_figures(pelvis, feet[0], feet[1], seq.fps, lowest=v)
    figures["foot_sliding_joints_pct"] = foot_sliding(np.stack(feet, 1), seq.fps)
    end = int(seq.grasp_frame)
    wrist = j[:, body.joint_index(names[0])]
    try:
        reach = reach_timing(wrist, seq.fps, end, pelvis=pelvis, onset=REACH_ONSET)
        aperture = np.linalg.norm(j[:, body.joint_index(names[1])]
                                  - j[:, body.joint_index(names[2])], axis=-1)
        figures["reach_peak_time"] = float(reach.peak_time)
        figures["aperture_peak_time"] = float(aperture_timing(aperture, seq.fps, reach.start,
                                                              end))
        figures["reach_duration_s"] = float(reach.duration)
    except ValueError:
        figures["reach_peak_time"] = figures["aperture_peak_time"] = float("nan")
    return figures
