"""Object meshes: the container, loading with checks, placement in the world, surface sampling.

Conventions (DESIGN §2): meters, right-handed, +z up, ground z = 0. Every :class:`ObjectMesh`
is stored in the object's own *canonical frame*: z-up, meters, **bottom centre at the origin**
(the mesh rests on z = 0 and the centre of its x/y bounding box is at x = y = 0). Loading and
:func:`make_object` normalise to that frame; :func:`place_object` moves an object into the world.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:  # trimesh is imported where it is used: it costs 0.5 s at start-up
    import trimesh

__all__ = [
    "ObjectMesh",
    "PlacedObject",
    "UNITS",
    "is_watertight",
    "MIN_SIZE_M",
    "MAX_SIZE_M",
    "load_object",
    "make_object",
    "place_object",
    "sample_surface",
]

#: Scale from each accepted unit to meters.
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: Smallest accepted longest side of an object, meters.
MIN_SIZE_M = 0.01
#: Largest accepted longest side of an object, meters.
MAX_SIZE_M = 1.5
# A mesh is "flat" when its smallest bounding-box side is below this share of its longest.
_FLAT_RATIO = 1e-4

Units = Literal["auto", "m", "cm", "mm"]


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """A triangle mesh in its canonical frame (z-up, meters, bottom centre at the origin).

    Attributes:
        name: short name (file stem or built-in name).
        vertices: (N, 3) float32 vertex positions, meters.
        faces: (M, 3) int64 vertex indices, counter-clockwise seen from outside when watertight.
        source: the file path it was loaded from, or ``"builtin:<name>"``.
        watertight: True when every edge is shared by exactly two faces (inside tests are exact).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    source: str
    watertight: bool

    @property
    def extents(self) -> np.ndarray:
        """(3,) float32 bounding-box side lengths along x, y, z, meters."""
        return (self.vertices.max(0) - self.vertices.min(0)).astype(np.float32)

    @property
    def height(self) -> float:
        """Height above its bottom (the z extent), meters."""
        return float(self.extents[2])

    def to_trimesh(self) -> trimesh.Trimesh:
        """A ``trimesh.Trimesh`` copy (float64 vertices, no reprocessing)."""
        import trimesh

        return trimesh.Trimesh(self.vertices.astype(np.float64), self.faces.copy(), process=False)


@dataclass(frozen=True, eq=False)
class PlacedObject:
    """An object placed in the world.

    Attributes:
        object: the canonical :class:`ObjectMesh`.
        vertices: (N, 3) float32 world-frame vertices, meters.
        faces: (M, 3) int64, the object's faces.
        pose: (4, 4) float32 object-to-world transform (rotation about +z, then translation).
    """

    object: ObjectMesh
    vertices: np.ndarray
    faces: np.ndarray
    pose: np.ndarray

    @property
    def position(self) -> np.ndarray:
        """(3,) float32 world position of the object's bottom centre, meters."""
        return self.pose[:3, 3].copy()

    @property
    def yaw(self) -> float:
        """Rotation about +z, radians in (-pi, pi]."""
        return float(np.arctan2(self.pose[1, 0], self.pose[0, 0]))

    @property
    def centre(self) -> np.ndarray:
        """(3,) float32 world position of the bounding-box centre (e.g. the BPS centre)."""
        lo, hi = self.object.vertices.min(0), self.object.vertices.max(0)
        local = np.append((lo + hi) / 2.0, 1.0)
        return (self.pose @ local)[:3].astype(np.float32)

    def to_trimesh(self) -> trimesh.Trimesh:
        """A ``trimesh.Trimesh`` of the world-frame mesh."""
        import trimesh

        return trimesh.Trimesh(self.vertices.astype(np.float64), self.faces.copy(), process=False)


def _unit_scale(longest: float, units: str, label: str) -> float:
    """Scale to meters for ``units``; raise a fix-it ValueError for implausible sizes."""
    if units not in ("auto", *UNITS):
        raise ValueError(f"units must be one of 'auto', 'm', 'cm', 'mm', got {units!r}.")
    if units == "auto":
        if 20.0 <= longest <= 2000.0:
            raise ValueError(
                f"{label}: longest side {longest:.4g} units: this looks like millimetres; "
                "pass units='mm' (CLI: --object-units mm), or units='cm' if it is in centimetres."
            )
        if 2.0 <= longest < 20.0:
            raise ValueError(
                f"{label}: longest side {longest:.4g} units is too big for meters: this looks like "
                "centimetres; pass units='cm' (CLI: --object-units cm)."
            )
        scale = 1.0
    else:
        scale = UNITS[units]
    size = longest * scale
    if not MIN_SIZE_M <= size <= MAX_SIZE_M:
        raise ValueError(
            f"{label}: longest side {size:.4g} m (units={units!r}) is outside the graspable range "
            f"{MIN_SIZE_M} m to {MAX_SIZE_M} m; pass the file's real units with units='m', 'cm' "
            "or 'mm' (CLI: --object-units)."
        )
    return scale


def is_watertight(faces: np.ndarray) -> bool:
    """True when every edge of the triangles ``faces`` (F, 3) is shared by exactly two of them
    (trimesh's definition of watertight, without importing trimesh)."""
    f = np.asarray(faces, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        return False
    edges = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool((counts == 2).all())


def make_object(
    vertices: np.ndarray,
    faces: np.ndarray,
    name: str = "object",
    *,
    source: str | None = None,
    units: Units = "m",
    up: Literal["z", "y"] = "z",
) -> ObjectMesh:
    """Check, clean and normalise a triangle mesh into an :class:`ObjectMesh`.

    Duplicate vertices are merged, faces that repeat a vertex and unreferenced vertices are
    removed, a watertight mesh gets consistent outward winding, and the result is moved to the
    canonical frame (bottom centre at the origin).

    Args:
        vertices: (N, 3) vertex positions in ``units``.
        faces: (M, 3) integer vertex indices.
        name: object name used in messages and in the result.
        source: where it came from (defaults to ``name``).
        units: "m", "cm", "mm", or "auto" (meters, refusing sizes that look like mm or cm).
        up: the mesh's up axis; "y" rotates +y onto +z (glTF and many exporters are y-up).

    Raises:
        ValueError: empty, non-finite, degenerate (zero area or flat) or implausibly sized mesh.
    """
    label = f"object {name!r}"
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{label}: vertices must have shape (N, 3), got {v.shape}.")
    if f.size == 0 or v.shape[0] == 0:
        raise ValueError(f"{label}: the mesh is empty (no faces); pass a triangle mesh.")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(
            f"{label}: faces must be an integer (M, 3) array, got {f.shape} {f.dtype}."
        )
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(f"{label}: faces index vertices outside 0..{v.shape[0] - 1}.")
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v).all(axis=1)).sum())
        raise ValueError(
            f"{label}: {bad} vertices are NaN or infinite; repair or re-export the mesh."
        )
    if up == "y":
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    elif up != "z":
        raise ValueError(f"up must be 'z' or 'y', got {up!r}.")

    import trimesh

    mesh = trimesh.Trimesh(v, f.astype(np.int64), process=False)
    mesh.merge_vertices()
    keep = (
        (mesh.faces[:, 0] != mesh.faces[:, 1])
        & (mesh.faces[:, 1] != mesh.faces[:, 2])
        & (mesh.faces[:, 2] != mesh.faces[:, 0])
    )
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or not (mesh.area_faces > 0.0).any():
        raise ValueError(
            f"{label}: degenerate mesh, all {len(f)} faces have zero area; pass a solid mesh."
        )
    extents = mesh.vertices.max(0) - mesh.vertices.min(0)
    if extents.min() <= _FLAT_RATIO * extents.max():
        raise ValueError(
            f"{label}: degenerate mesh, flat (extents {np.round(extents, 6).tolist()}); "
            "pass a solid object, not a plane or a line."
        )
    scale = _unit_scale(float(extents.max()), units, label)
    watertight = is_watertight(mesh.faces)
    if watertight:
        trimesh.repair.fix_normals(mesh, multibody=True)
    else:
        warnings.warn(
            f"{label} is not watertight: distances still work, but inside tests (contains, the "
            "sign of signed distances, penetration) may be wrong; repair the mesh for those.",
            UserWarning,
            stacklevel=2,
        )
    verts = mesh.vertices * scale
    lo, hi = verts.min(0), verts.max(0)
    offset = np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    return ObjectMesh(
        name=name,
        vertices=(verts - offset).astype(np.float32),
        faces=np.ascontiguousarray(mesh.faces, dtype=np.int64),
        source=source if source is not None else name,
        watertight=watertight,
    )


def load_object(
    path: str | os.PathLike[str],
    units: Units = "auto",
    *,
    name: str | None = None,
    up: Literal["z", "y"] = "z",
) -> ObjectMesh:
    """Load a mesh file (any format trimesh reads; scenes are merged) as an :class:`ObjectMesh`.

    Args:
        path: mesh file (.obj, .ply, .stl, .off, .glb, ...).
        units: the file's length unit: "m", "cm", "mm", or "auto" (meters; a longest side of
            2 to 20 units or 20 to 2000 units raises, suggesting 'cm' or 'mm').
        name: object name (default: the file stem).
        up: the file's up axis, "z" (default) or "y".

    Returns:
        The object in its canonical frame (z-up, meters, bottom centre at the origin).

    Raises:
        FileNotFoundError: no such file.
        ValueError: unreadable, empty, non-finite, degenerate or implausibly sized mesh.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"object mesh {path!r} does not exist; check the path.")
    stem = name if name is not None else os.path.splitext(os.path.basename(path))[0]
    import trimesh

    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        raise ValueError(
            f"cannot read object mesh {path!r} ({type(exc).__name__}: {exc}); pass a mesh file "
            "trimesh reads (.obj, .ply, .stl, .off, .glb)."
        ) from exc
    faces = getattr(loaded, "faces", None)
    if faces is None or len(faces) == 0:
        raise ValueError(
            f"object mesh {path!r} is empty (no faces); pass a triangle mesh, not a point cloud."
        )
    return make_object(
        np.asarray(loaded.vertices), np.asarray(faces), stem, source=path, units=units, up=up
    )


def place_object(
    obj: ObjectMesh, position: np.ndarray | list[float] | tuple[float, ...], yaw_rad: float = 0.0
) -> PlacedObject:
    """Place an object in the world: rotate by ``yaw_rad`` about +z, then translate.

    Args:
        obj: the canonical object.
        position: (3,) world position of the object's bottom centre, meters (z >= 0).
        yaw_rad: rotation about the world +z axis, radians.

    Raises:
        ValueError: wrong shape, non-finite values, or a bottom under the floor (z < 0).
    """
    if not isinstance(obj, ObjectMesh):
        raise TypeError(f"obj must be an ObjectMesh, got {type(obj).__name__}.")
    pos = np.asarray(position, dtype=np.float64)
    if pos.shape != (3,):
        raise ValueError(f"position must have shape (3,), got {pos.shape}.")
    yaw = float(yaw_rad)
    if not (np.isfinite(pos).all() and np.isfinite(yaw)):
        raise ValueError(f"position and yaw must be finite, got {pos.tolist()} and {yaw}.")
    if pos[2] < 0.0:
        raise ValueError(
            f"position z = {pos[2]:.4g} m puts the object's bottom under the floor (z = 0); "
            "pass z >= 0 (0 stands it on the ground, a table top's height puts it on the table)."
        )
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.array(
        [[c, -s, 0.0, pos[0]], [s, c, 0.0, pos[1]], [0.0, 0.0, 1.0, pos[2]], [0.0, 0.0, 0.0, 1.0]]
    )
    world = obj.vertices.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
    return PlacedObject(
        object=obj, vertices=world.astype(np.float32), faces=obj.faces, pose=pose.astype(np.float32)
    )


def place_at_pose(obj: ObjectMesh, pose: np.ndarray) -> PlacedObject:
    """:func:`place_object` from a stored (4, 4) object-to-world pose (a yaw and a position,
    as :func:`place_object` writes it, e.g. a sequence's ``object_pose[t]``)."""
    pose = np.asarray(pose)
    return place_object(obj, pose[:3, 3], float(np.arctan2(pose[1, 0], pose[0, 0])))


def _as_arrays(mesh: ObjectMesh | PlacedObject | tuple[np.ndarray, np.ndarray]):
    """(vertices float64 (N,3), faces int64 (M,3)) from any accepted mesh form."""
    if isinstance(mesh, ObjectMesh | PlacedObject):
        return mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64)
    if isinstance(mesh, tuple) and len(mesh) == 2:
        v = np.asarray(mesh[0], dtype=np.float64)
        f = np.asarray(mesh[1], dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ValueError(
                f"(vertices, faces) must have shapes (N, 3) and (M, 3), M > 0; got {v.shape}, "
                f"{f.shape}."
            )
        return v, f
    raise TypeError(
        "mesh must be an ObjectMesh, a PlacedObject or a (vertices, faces) tuple, "
        f"got {type(mesh).__name__}."
    )


def surface_samples(
    vertices: np.ndarray, faces: np.ndarray, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted uniform samples: points (n,3), unit face normals (n,3), face index (n,)."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}.")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}.")
    tri = vertices[faces]  # (M, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    total = double_area.sum()
    if not total > 0.0:
        raise ValueError("cannot sample a mesh whose faces all have zero area.")
    rng = np.random.default_rng(int(seed))
    cum = np.cumsum(double_area)
    face = np.minimum(np.searchsorted(cum, rng.random(n) * total, side="right"), len(faces) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)
    points = np.einsum("nk,nkd->nd", bary, tri[face])
    normals = cross[face] / np.maximum(double_area[face], 1e-300)[:, None]
    return points.astype(np.float32), normals.astype(np.float32), face.astype(np.int64)


def sample_surface(
    mesh: ObjectMesh | PlacedObject | tuple[np.ndarray, np.ndarray], n: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``n`` points uniformly (area-weighted) on a mesh surface, deterministic per seed.

    Args:
        mesh: an :class:`ObjectMesh` (canonical frame), a :class:`PlacedObject` (world frame)
            or a ``(vertices (N,3), faces (M,3))`` tuple.
        n: number of samples.
        seed: random seed; the same seed gives the same samples.

    Returns:
        points (n, 3) float32 meters, and the unit face normals there (n, 3) float32 (outward
        for a watertight object).
    """
    v, f = _as_arrays(mesh)
    points, normals, _ = surface_samples(v, f, n, seed)
    return points, normals
