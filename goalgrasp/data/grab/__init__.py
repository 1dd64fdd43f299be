"""GRAB (Taheri et al., ECCV 2020): reading its sequences, GOAL's frame selection, and
conversion into goalgrasp sequences (DESIGN §8).

GRAB is licensed (non-commercial, no redistribution): goalgrasp never ships nor downloads it,
nor anything derived from it. Users who have it, and their own SMPL-X model files
(:mod:`goalgrasp.body.smplx_file`), convert it on their machine::

    convert_grab("GRAB", "models/smplx", "out/gnet", kind="gnet")

Modules: :mod:`~goalgrasp.data.grab.read` (the file layout and the conversion of the
parameters), :mod:`~goalgrasp.data.grab.select` (GOAL's GNet and MNet selection),
:mod:`~goalgrasp.data.grab.convert` (writing sequence files).
"""

from goalgrasp.data.grab.convert import convert_grab, grab_to_sequences
from goalgrasp.data.grab.read import (
    GRAB_FPS,
    GRAB_SPLITS,
    GrabSequence,
    grab_split,
    grab_subject_body,
    list_grab_sequences,
    read_grab_sequence,
)
from goalgrasp.data.grab.select import (
    LEFT_FINGER_LABELS,
    RIGHT_NON_THUMB_LABELS,
    motion_onset,
    motion_segment,
    static_grasp_frames,
)

__all__ = [
    "GRAB_FPS",
    "GRAB_SPLITS",
    "LEFT_FINGER_LABELS",
    "RIGHT_NON_THUMB_LABELS",
    "GrabSequence",
    "convert_grab",
    "grab_split",
    "grab_subject_body",
    "grab_to_sequences",
    "list_grab_sequences",
    "motion_onset",
    "motion_segment",
    "read_grab_sequence",
    "static_grasp_frames",
]
