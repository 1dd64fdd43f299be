"""Objects: mesh loading and checks, built-in procedural objects, the object catalogue (names,
sources and folders to meshes), surface queries (exact or an SDF grid, posed and batched by
:class:`PosedSurfaces`), the BPS.

Conventions (DESIGN §2): meters, +z up; an :class:`ObjectMesh` is in its canonical frame with
its bottom centre at the origin, a :class:`PlacedObject` is in the world frame.
"""

from goalgrasp.objects.bps import BPSBasis
from goalgrasp.objects.builtins import BUILTIN_OBJECTS, builtin_object, is_builtin
from goalgrasp.objects.catalogue import (
    GSO_DIR_ENV,
    HAND_OBJECT_SIZE_M,
    MESH_SUFFIXES,
    ObjectEntry,
    builtin_pool,
    find_gso_dir,
    is_mesh_file,
    list_folder,
    list_gso_objects,
    list_mesh_folder,
    load_pool_object,
    load_source,
)
from goalgrasp.objects.mesh import (
    ObjectMesh,
    PlacedObject,
    load_object,
    make_object,
    place_at_pose,
    place_object,
    sample_surface,
)
from goalgrasp.objects.posed import PosedQuery, PosedSurfaces
from goalgrasp.objects.sdf_grid import SDFGrid
from goalgrasp.objects.surface import ObjectSurface, SurfaceQuery

__all__ = [
    "BPSBasis",
    "BUILTIN_OBJECTS",
    "GSO_DIR_ENV",
    "HAND_OBJECT_SIZE_M",
    "MESH_SUFFIXES",
    "ObjectEntry",
    "ObjectMesh",
    "ObjectSurface",
    "PlacedObject",
    "PosedQuery",
    "PosedSurfaces",
    "SDFGrid",
    "SurfaceQuery",
    "builtin_object",
    "builtin_pool",
    "find_gso_dir",
    "is_builtin",
    "is_mesh_file",
    "list_folder",
    "list_gso_objects",
    "list_mesh_folder",
    "load_object",
    "load_pool_object",
    "load_source",
    "make_object",
    "place_at_pose",
    "place_object",
    "sample_surface",
]
