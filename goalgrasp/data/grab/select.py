"""GOAL's selection of GRAB frames: static right-hand grasps (GNet) and reach segments (MNet).

Selection (GOAL, Taheri et al. CVPR 2022), on the object's origin (GRAB ``transl``):

- static grasps (GNet): frames where a right non-thumb finger touches the object (a label in
  41..52 in ``contact.object``), no left finger does (26..40), and the object is 5 mm to 15 cm
  above its frame-0 height and within 10 cm of its frame-0 x/y position.
- motion (MNet): from the motion onset to the grasp frame, the first frame the object is more
  than 4 mm above its frame-0 height; kept only if a right non-thumb finger and no left finger
  touches it there. **Onset**: the first frame from which an elbow's local rotation turns
  faster than 0.42 rad/s over 3 consecutive frame steps; frame 0 if none does (the official
  code thresholds the Frobenius norm of the left elbow's dR/dt at 0.6 /s, about 0.42 rad/s,
  and starts after the third frame above it).
  Downsampled 120 -> 30 fps by keeping every 4th frame counted back from the grasp frame, so
  the grasp frame is the last one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from goalgrasp.body.smplx_file import SMPLX_JOINT_NAMES
from goalgrasp.data.grab.read import GrabSequence

__all__ = [
    "RIGHT_NON_THUMB_LABELS",
    "LEFT_FINGER_LABELS",
    "static_grasp_frames",
    "motion_onset",
    "motion_segment",
]

#: Contact labels (SMPL-X joint index + 1) of the right index, middle, pinky and ring joints.
RIGHT_NON_THUMB_LABELS = tuple(range(41, 53))
#: Contact labels of every left finger joint (thumb included).
LEFT_FINGER_LABELS = tuple(range(26, 41))


def _hand_contacts(seq: GrabSequence) -> tuple[np.ndarray, np.ndarray]:
    """(T,) bools: a right non-thumb finger touches the object; no left finger does."""
    labels = seq.contact_object
    right = np.isin(labels, RIGHT_NON_THUMB_LABELS).any(axis=1)
    left = np.isin(labels, LEFT_FINGER_LABELS).any(axis=1)
    return right, ~left


def static_grasp_frames(
    seq: GrabSequence, lift_min: float = 0.005, lift_max: float = 0.15, max_xy: float = 0.10
) -> np.ndarray:
    """Frames holding a static right-hand grasp, GOAL's GNet selection (module docstring).

    Args:
        seq: the sequence.
        lift_min, lift_max: the object's origin must be this far above its frame-0 height
            (strictly between), meters.
        max_xy: and closer than this to its frame-0 x/y position, meters.
    Returns:
        (K,) int64 frame indices, increasing.
    """
    rise = seq.object_transl[:, 2] - seq.object_transl[0, 2]
    drift = np.linalg.norm(seq.object_transl[:, :2] - seq.object_transl[0, :2], axis=1)
    right, no_left = _hand_contacts(seq)
    keep = (rise > lift_min) & (rise < lift_max) & (drift < max_xy) & right & no_left
    return np.flatnonzero(keep).astype(np.int64)


def motion_onset(
    seq: GrabSequence, before: int | None = None,
    joints: tuple[str, ...] = ("left_elbow", "right_elbow"), speed: float = 0.42, steps: int = 3,
) -> int:
    """First frame from which an elbow turns faster than ``speed`` for ``steps`` frame steps.

    Args:
        seq: the sequence.
        before: search frames before this one only (default: all).
        joints: SMPL-X joints whose local rotations are watched (any one suffices). The
            official code watches ``body_pose[17]``, the left elbow; the right one reaches.
        speed: angular speed threshold, rad/s (geodesic angle between consecutive frames
            times the frame rate).
        steps: consecutive frame steps that must all exceed it.
    Returns:
        The onset frame, or 0 when no watched joint moves that fast.
    """
    ids = [SMPLX_JOINT_NAMES.index(j) for j in joints]
    rot = seq.rotations[:, ids].astype(np.float64)  # (T, n, 3, 3)
    cos = (np.einsum("tnij,tnij->tn", rot[:-1], rot[1:]) - 1.0) / 2.0
    fast = (np.arccos(np.clip(cos, -1.0, 1.0)) * seq.fps > speed).any(axis=1)  # step t -> t+1
    limit = len(fast) if before is None else min(len(fast), before)
    for t in range(max(0, limit - steps + 1)):
        if fast[t:t + steps].all():
            return t
    return 0


def motion_segment(seq: GrabSequence, rise: float = 0.004, **onset: Any) -> tuple[int, int] | None:
    """GOAL's MNet segment: (onset, grasp frame), both included, at the sequence's rate.

    The grasp frame is the first frame the object's origin is more than ``rise`` meters above
    its frame-0 height; ``onset`` options go to :func:`motion_onset`.

    Returns:
        (start, end) frame indices, or None when the object never rises, the grasp frame
        lacks a right non-thumb finger contact or has a left finger contact, or start >= end.
    """
    lifted = np.flatnonzero(seq.object_transl[:, 2] - seq.object_transl[0, 2] > rise)
    if lifted.size == 0:
        return None
    end = int(lifted[0])
    right, no_left = _hand_contacts(seq)
    if not (right[end] and no_left[end]):
        return None
    start = motion_onset(seq, before=end, **onset)
    return (start, end) if start < end else None

