"""Real motion capture as world joint positions: CMU ASF/AMC and BVH readers.

Conventions of everything this package returns (DESIGN §2): right-handed world, **+z up**,
**meters**, ground at z = 0 (:mod:`~goalgrasp.data.mocap.clip` says how the CMU files are
turned into that frame). Modules: :mod:`~goalgrasp.data.mocap.clip` (the clip, joint roles,
the ground), :mod:`~goalgrasp.data.mocap.asf_amc` and :mod:`~goalgrasp.data.mocap.bvh` (the
readers with their units and rotation orders), :mod:`~goalgrasp.data.mocap.load` (by suffix),
:mod:`~goalgrasp.data.mocap.figures` (gait figures of clips, the CMU reference walks),
:mod:`~goalgrasp.data.mocap.skeleton` (skeleton roles, the Daz BVH unit, a clip made ready),
:mod:`~goalgrasp.data.mocap.naturalness` (naturalness figures of clips, the CMU rows).
"""

from goalgrasp.data.mocap.asf_amc import read_asf_amc
from goalgrasp.data.mocap.bvh import read_bvh
from goalgrasp.data.mocap.clip import (
    CMU_BVH_SCALE,
    CMU_UNIT_M,
    FOOT_ROLES,
    LEG_SHARE_OF_STATURE,
    ROLE_ALIASES,
    ROLE_NAMES,
    STANDING_SPEED,
    UPRIGHT_SHARE,
    Y_UP_TO_Z_UP,
    MocapClip,
    MocapFormatError,
    ground_offset,
)
from goalgrasp.data.mocap.figures import CMU_UNEVEN, CMU_WALKS, clip_gait_figures, cmu_reference
from goalgrasp.data.mocap.load import load_mocap
from goalgrasp.data.mocap.naturalness import (
    ASF_GROUP,
    CORPUS_GROUP,
    HELD_OUT_GROUP,
    HELD_OUT_SUBJECTS,
    NATURALNESS_TARGETS,
    clip_naturalness,
    clip_naturalness_points,
    cmu_bvh_walks,
    cmu_naturalness_reference,
    load_cmu_clip,
)
from goalgrasp.data.mocap.skeleton import (
    DAZ_BVH_SCALE,
    naturalness_roles,
    prepare_clip,
    read_cmu_bvh,
    skeleton_roles,
)

__all__ = [
    "ASF_GROUP",
    "CORPUS_GROUP",
    "DAZ_BVH_SCALE",
    "HELD_OUT_GROUP",
    "HELD_OUT_SUBJECTS",
    "NATURALNESS_TARGETS",
    "clip_naturalness",
    "clip_naturalness_points",
    "cmu_bvh_walks",
    "cmu_naturalness_reference",
    "load_cmu_clip",
    "naturalness_roles",
    "prepare_clip",
    "read_cmu_bvh",
    "skeleton_roles",
    "CMU_BVH_SCALE",
    "CMU_UNEVEN",
    "CMU_UNIT_M",
    "CMU_WALKS",
    "FOOT_ROLES",
    "LEG_SHARE_OF_STATURE",
    "ROLE_ALIASES",
    "ROLE_NAMES",
    "STANDING_SPEED",
    "UPRIGHT_SHARE",
    "Y_UP_TO_Z_UP",
    "MocapClip",
    "MocapFormatError",
    "clip_gait_figures",
    "cmu_reference",
    "ground_offset",
    "load_mocap",
    "read_asf_amc",
    "read_bvh",
]
