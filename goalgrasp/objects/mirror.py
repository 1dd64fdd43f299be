"""Mirror images of objects, placements and supports (for left-hand grasps, ``docs/hands.md``).

The mirror of a placed object under a world :class:`~goalgrasp.body.mirror.Reflection` ``W``
is its canonical mesh mirrored by ``M`` (x -> -x, faces' winding flipped so they still face
outwards: :func:`mirror_object`) placed at ``W p`` with yaw ``yaw'`` where
``W Rz(yaw) M = Rz(yaw')`` (:func:`mirror_placement`): both are rigid placements of a mesh, and
mirroring twice gives the object, its placement and its support back.

Conventions: meters, +z up, the canonical frame of ``mesh.py``.
"""

from __future__ import annotations

import numpy as np

from goalgrasp.body.mirror import REST_MIRROR, Reflection
from goalgrasp.objects.mesh import ObjectMesh, PlacedObject, place_object
from goalgrasp.objects.support import Support

__all__ = ["flip_faces", "mirror_object", "mirror_placed", "mirror_placement", "mirror_pose4",
           "mirror_support"]


def flip_faces(faces: np.ndarray) -> np.ndarray:
    """(M, 3) the triangles with their winding reversed (same dtype)."""
    return np.ascontiguousarray(np.asarray(faces)[:, [0, 2, 1]])


def mirror_object(obj: ObjectMesh) -> ObjectMesh:
    """The canonical mesh mirrored by x -> -x (still bottom-centred; same name and source)."""
    vertices = (obj.vertices.astype(np.float64) @ REST_MIRROR).astype(obj.vertices.dtype)
    return ObjectMesh(name=obj.name, vertices=vertices, faces=flip_faces(obj.faces),
                      source=obj.source, watertight=obj.watertight)


def mirror_placement(reflection: Reflection, position, yaw: float) -> tuple[np.ndarray, float]:
    """The bottom-centre position (3,) and yaw (radians) placing :func:`mirror_object`'s mesh
    where the reflection puts the object placed at ``position`` with ``yaw``."""
    return reflection.points(np.asarray(position, np.float64).reshape(3)), reflection.yaw(yaw)


def mirror_pose4(reflection: Reflection, pose: np.ndarray) -> np.ndarray:
    """(4, 4) the object-to-world transform of the mirrored mesh: ``W pose diag(M, 1)``
    (float64, a rigid transform)."""
    flip = np.eye(4)
    flip[:3, :3] = REST_MIRROR
    return reflection.matrix @ np.asarray(pose, np.float64) @ flip


def mirror_placed(reflection: Reflection, placed: PlacedObject) -> PlacedObject:
    """The mirror image of a placed object (its mesh mirrored and placed by the reflection)."""
    position, yaw = mirror_placement(reflection, placed.position, placed.yaw)
    return place_object(mirror_object(placed.object), position, yaw)


def mirror_support(reflection: Reflection, support: Support) -> Support:
    """The mirror image of a support (a box stays a box: its centre reflected, its yaw
    reflected; same kind and source)."""
    vertices = reflection.points(np.asarray(support.vertices, np.float32).reshape(-1, 3))
    centre, yaw = support.box_centre, support.box_yaw
    if centre is not None:
        centre = reflection.points(np.asarray(centre, np.float64))
        yaw = reflection.yaw(yaw)
    return Support(kind=support.kind, vertices=vertices, faces=flip_faces(support.faces),
                   box_centre=centre, box_size=support.box_size, box_yaw=float(yaw),
                   source=support.source)
