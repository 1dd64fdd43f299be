"""Which points of a motion-capture skeleton play which part, and a clip made ready to retarget.

The code lives in :mod:`goalgrasp.data.mocap.skeleton` (the data layer, beside the readers and
their one alias table :data:`goalgrasp.data.mocap.ROLE_ALIASES`); this module keeps its names
for the synthesis code. ``SKELETON_ALIASES`` is that same table.
"""

from goalgrasp.data.mocap.clip import ROLE_ALIASES as SKELETON_ALIASES
from goalgrasp.data.mocap.skeleton import (
    DAZ_BVH_SCALE,
    LEAD_IN_GAP,
    LEAD_IN_SECONDS,
    LEAD_IN_SPEED,
    OPTIONAL_ROLES,
    SKELETON_ROLES,
    is_daz_skeleton,
    lead_in_frames,
    naturalness_roles,
    prepare_clip,
    read_cmu_bvh,
    skeleton_roles,
)

__all__ = [
    "SKELETON_ROLES",
    "OPTIONAL_ROLES",
    "SKELETON_ALIASES",
    "DAZ_BVH_SCALE",
    "LEAD_IN_SPEED",
    "LEAD_IN_SECONDS",
    "LEAD_IN_GAP",
    "skeleton_roles",
    "is_daz_skeleton",
    "read_cmu_bvh",
    "lead_in_frames",
    "prepare_clip",
    "naturalness_roles",
]
