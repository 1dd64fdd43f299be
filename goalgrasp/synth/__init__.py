"""The synthetic corpus: scenes (support, object, approach side, body shape) and object pools.

Conventions (DESIGN §2): right-handed world, +z up, ground z = 0, meters, radians.
"""

from goalgrasp.synth.scenes import (
    STATURE_M,
    VALIDATION_BUILTINS,
    ObjectEntry,
    Scene,
    builtin_pool,
    list_gso_objects,
    load_pool_object,
    object_split,
    sample_scene,
    sample_shapes,
    scene_at,
    scene_stream,
    split_of,
)

__all__ = [
    "STATURE_M",
    "VALIDATION_BUILTINS",
    "ObjectEntry",
    "Scene",
    "builtin_pool",
    "list_gso_objects",
    "load_pool_object",
    "object_split",
    "sample_scene",
    "sample_shapes",
    "scene_at",
    "scene_stream",
    "split_of",
]
