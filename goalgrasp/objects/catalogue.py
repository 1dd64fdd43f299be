"""The object catalogue: where an object name, source or folder leads to a mesh.

One place resolves every object reference the project writes or takes on a command line:

- a built-in name (``"mug"``) or source (``"builtin:mug"``), :data:`BUILTIN_OBJECTS`;
- ``"gso:NAME"``: the mesh ``NAME`` in the GSO folder (``gso_dir``, else ``$GOALGRASP_GSO_DIR``);
- a mesh file path (any suffix of :data:`MESH_SUFFIXES`, read by trimesh).

And it lists the objects of a folder (:func:`list_folder`): a **GSO folder** (layout of
``../shared/data/objects/gso``: ``NAME.ply`` meshes plus ``index.json``, a JSON list of
``{"name", "extents", ...}``; its hand-sized objects, :func:`list_gso_objects`) or any **folder
of meshes** (each file one object, :func:`list_mesh_folder`), as :class:`ObjectEntry` rows that
:func:`load_pool_object` loads. Suffixes match case-insensitively (``BOX.OBJ`` is a mesh).

Every error is one line saying what was given and how to fix it. Meshes come back in their
canonical frame (:mod:`goalgrasp.objects.mesh`: z-up, meters, bottom centre at the origin).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import NamedTuple

from goalgrasp.objects.builtins import BUILTIN_OBJECTS, builtin_object, is_builtin
from goalgrasp.objects.mesh import ObjectMesh, Units, load_object

__all__ = [
    "GSO_DIR_ENV",
    "HAND_OBJECT_SIZE_M",
    "MESH_SUFFIXES",
    "ObjectEntry",
    "builtin_pool",
    "find_gso_dir",
    "is_mesh_file",
    "list_folder",
    "list_gso_objects",
    "list_mesh_folder",
    "load_pool_object",
    "load_source",
]

#: Mesh file suffixes the catalogue reads (trimesh's formats), in the order a ``gso:NAME``
#: lookup tries them (the GSO folder's own ``.ply`` first).
MESH_SUFFIXES = (".ply", ".obj", ".glb", ".gltf", ".stl", ".off")
#: Environment variable naming the GSO object folder for ``"gso:NAME"`` sources.
GSO_DIR_ENV = "GOALGRASP_GSO_DIR"
#: Longest side of an object one hand grasps, meters (every shipped GSO object fits).
HAND_OBJECT_SIZE_M = (0.02, 0.30)


class ObjectEntry(NamedTuple):
    """One object of a pool: ``source`` (``"gso:NAME"`` / ``"builtin:NAME"`` / a mesh path),
    ``name``, and ``path`` to its mesh file (None for built-ins)."""

    source: str
    name: str
    path: Path | None


def is_mesh_file(path: str | os.PathLike[str]) -> bool:
    """True for an existing file whose suffix (any case) is one of :data:`MESH_SUFFIXES`."""
    path = Path(path)
    return path.suffix.lower() in MESH_SUFFIXES and path.is_file()


def builtin_pool() -> list[ObjectEntry]:
    """All built-in objects as a pool (``path`` None)."""
    return [ObjectEntry(f"builtin:{name}", name, None) for name in BUILTIN_OBJECTS]


def list_gso_objects(gso_dir: str | os.PathLike[str]) -> list[ObjectEntry]:
    """The hand-sized GSO objects of a folder, sorted by name.

    Reads ``index.json`` (a list of ``{"name", "extents", ...}``) and keeps the entries whose
    ``NAME.ply`` exists and whose longest side lies in :data:`HAND_OBJECT_SIZE_M`.

    Raises:
        FileNotFoundError: no folder or no ``index.json`` in it.
        ValueError: ``index.json`` is not a list of objects with names and extents.
    """
    root = Path(gso_dir)
    index = root / "index.json"
    if not index.is_file():
        raise FileNotFoundError(
            f"no GSO index {str(index)!r}; pass the folder holding index.json and the .ply meshes."
        )
    try:
        entries = json.loads(index.read_text())
        rows = [(str(e["name"]), max(float(x) for x in e["extents"])) for e in entries]
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(
            f"{str(index)!r}: expected a JSON list of objects with 'name' and 'extents' ({exc})."
        ) from exc
    pool = []
    for name, longest in sorted(rows):
        path = root / f"{name}.ply"
        if HAND_OBJECT_SIZE_M[0] <= longest <= HAND_OBJECT_SIZE_M[1] and path.is_file():
            pool.append(ObjectEntry(f"gso:{name}", name, path))
    return pool


def list_mesh_folder(folder: str | os.PathLike[str]) -> list[ObjectEntry]:
    """Every mesh file of ``folder`` (not its subfolders) as an entry (source and path the
    file, name its stem), sorted by file name; empty when there is none."""
    return [ObjectEntry(str(p), p.stem, p) for p in sorted(Path(folder).iterdir())
            if is_mesh_file(p)]


def list_folder(
    folder: str | os.PathLike[str],
    hint: str = "pass a folder of mesh files or a GSO folder (with index.json)",
) -> list[ObjectEntry]:
    """The objects of a GSO folder (it holds ``index.json``: :func:`list_gso_objects`) or of a
    folder of mesh files (:func:`list_mesh_folder`).

    Args:
        folder: an existing folder.
        hint: the fix that ends the error message when the folder holds no object.

    Raises:
        ValueError: no such folder, or no object in it.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"{str(root)!r} is not a folder; {hint}.")
    entries = (list_gso_objects(root) if (root / "index.json").is_file()
               else list_mesh_folder(root))
    if not entries:
        raise ValueError(f"no mesh files ({' '.join(MESH_SUFFIXES)}) in {root}; {hint}.")
    return entries


def load_pool_object(entry: ObjectEntry, units: Units = "auto") -> ObjectMesh:
    """The canonical mesh of a pool entry (built-in or file, the file in ``units``)."""
    if entry.path is None:
        return builtin_object(entry.source.removeprefix("builtin:"))
    return load_object(entry.path, units=units, name=entry.name)


def find_gso_dir(data_dir: str | os.PathLike[str], gso_dir: str | os.PathLike[str] | None = None
                 ) -> str | None:
    """``gso_dir``, else ``$GOALGRASP_GSO_DIR``, else the ``objects`` folder named by the
    corpus' ``config.json`` (in ``data_dir`` or its two parents), else None."""
    data_dir = Path(data_dir)
    if gso_dir is not None:
        return os.fspath(gso_dir)
    if os.environ.get(GSO_DIR_ENV):
        return os.environ[GSO_DIR_ENV]
    for folder in [data_dir, *data_dir.parents][:3]:
        config = folder / "config.json"
        if config.is_file():
            try:
                objects = json.loads(config.read_text()).get("objects")
            except (json.JSONDecodeError, AttributeError):
                continue
            if isinstance(objects, str) and Path(objects).is_dir():
                return objects
    return None


def _gso_object(source: str, name: str | None, gso_dir: str | os.PathLike[str] | None,
                units: Units) -> ObjectMesh:
    stem = source.removeprefix("gso:")
    root = gso_dir if gso_dir is not None else os.environ.get(GSO_DIR_ENV)
    if not root:
        raise ValueError(
            f"object {source!r} needs the GSO object folder: pass gso_dir=... or set "
            f"${GSO_DIR_ENV}."
        )
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(
            f"GSO object folder {str(root)!r} (for {source!r}) does not exist; pass the "
            f"folder holding the meshes (gso_dir or ${GSO_DIR_ENV})."
        )
    for suffix in MESH_SUFFIXES:
        candidate = root / f"{stem}{suffix}"
        if candidate.is_file():
            return load_object(candidate, units=units, name=name if name is not None else stem)
    raise FileNotFoundError(
        f"no mesh for {source!r} in {str(root)!r} (looked for {stem}"
        f"{{{','.join(MESH_SUFFIXES)}}})."
    )


def load_source(
    source: str | os.PathLike[str],
    name: str | None = None,
    gso_dir: str | os.PathLike[str] | None = None,
    units: Units = "auto",
) -> ObjectMesh:
    """Load the object a reference names (module docstring), in its canonical frame.

    Args:
        source: ``"builtin:NAME"`` or a built-in name, ``"gso:NAME"``, or a mesh file path.
        name: the object's name (default: the built-in name, GSO name or file stem; a
            built-in keeps its own).
        gso_dir: the GSO object folder for ``"gso:NAME"`` (default ``$GOALGRASP_GSO_DIR``).
        units: length unit of a mesh file (:func:`~goalgrasp.objects.load_object`).

    Raises:
        ValueError: an unknown built-in, a ``gso:`` source with no folder, or a name that is
            neither a built-in nor a file (the messages list the built-ins).
        FileNotFoundError: the GSO folder, its mesh, or a mesh path does not exist.
    """
    spec = os.fspath(source)
    if spec.startswith("builtin:"):
        return builtin_object(spec.removeprefix("builtin:"))  # unknown: lists the built-ins
    if spec.startswith("gso:"):
        return _gso_object(spec, name, gso_dir, units)
    if is_builtin(spec):
        return builtin_object(spec)
    path = Path(spec)
    if not path.exists() and path.suffix.lower() not in MESH_SUFFIXES and len(path.parts) < 2:
        raise ValueError(f"unknown object {spec!r}: not a mesh file and not a built-in; "
                         f"built-ins: {', '.join(BUILTIN_OBJECTS)}")
    return load_object(path, units=units, name=name)
