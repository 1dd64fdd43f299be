"""GLB (binary glTF 2.0) export: the skinned, animated body and the placed object.

What the file holds (one scene):

- nodes ``0 .. J-1``: the joints, in the body model's order and with its names, a hierarchy
  over the *rest* skeleton of the motion's shape (:mod:`goalgrasp.export.skeleton`): each
  node's translation is its offset from the parent and its rotation is identity in the
  default (bind) pose, so an importer's rest pose is the mesh's bind pose;
- node ``J``: the body mesh (the rest mesh of the motion's shape, smooth normals), skinned
  with the ``max_influences`` strongest weights per vertex renormalised (``JOINTS_0`` /
  ``WEIGHTS_0``, plus ``JOINTS_1`` / ``WEIGHTS_1`` for 8) and inverse bind matrices
  ``x -> x - h_j``; node ``J + 1``: the object mesh as placed (static, flat-shaded);
- one animation ``"motion"``: a rotation channel per joint and the root's translation,
  one key per frame at the motion's fps, linear interpolation.

Axes: glTF is y-up, the project z-up. Coordinates are *converted* (no extra root node):
glTF ``(x, y, z)`` = ours ``(x, z, -y)``
(:data:`~goalgrasp.export.skeleton.Z_UP_TO_Y_UP`), so the body's forward (-y) is glTF's front
(+z); importers that convert back to z-up (Blender) show the project's world. Meters.
Quaternions are XYZW, as in glTF (:func:`~goalgrasp.rotation_maps.rotmat_to_unitquat`).

Fidelity: joint positions are exact (float32). Skinned vertices differ from the motion's by
the weight truncation (8 influences: under a millimetre for Anny; 4: centimetres near the
shoulders) and, for SMPL-X, by its pose correctives, which linear blend skinning has no slot
for. The writer uses only the standard library and numpy.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from goalgrasp._version import __version__
from goalgrasp.body.base import BodyModel
from goalgrasp.export.files import output_path, write_bytes_atomic
from goalgrasp.export.skeleton import Z_UP_TO_Y_UP, dominant_weights, skeleton_animation
from goalgrasp.motion import Motion
from goalgrasp.rotation_maps import rotmat_to_unitquat

__all__ = ["write_glb", "glb_bytes", "BODY_COLOR", "OBJECT_COLOR"]

BODY_COLOR = (0.85, 0.66, 0.55)
OBJECT_COLOR = (0.25, 0.45, 0.8)
#: Colour of the support (a table), as the corpus pictures draw tables.
SUPPORT_COLOR = (0.62, 0.5, 0.4)

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
_COMPONENT = {np.dtype(np.float32): _FLOAT, np.dtype(np.uint8): _UBYTE,
              np.dtype(np.uint16): _USHORT, np.dtype(np.uint32): _UINT}


class _Builder:
    """Collects binary data into one buffer (4-byte aligned views) and its accessors."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def accessor(self, array: np.ndarray, target: int | None = None,
                 bounds: bool = False) -> int:
        """Add ``array`` (count, width) or (count,) as one view + accessor; returns its index."""
        array = np.ascontiguousarray(array)
        count = array.shape[0]
        width = int(np.prod(array.shape[1:])) if array.ndim > 1 else 1
        data = array.tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.chunks.append(data + b"\0" * (-len(data) % 4))
        self.size += len(data) + (-len(data) % 4)
        acc = {"bufferView": len(self.views) - 1, "componentType": _COMPONENT[array.dtype],
               "count": count, "type": _TYPES[width]}
        if bounds:
            flat = array.reshape(count, width)
            acc["min"] = [float(x) for x in flat.min(0)]
            acc["max"] = [float(x) for x in flat.max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def binary(self) -> bytes:
        return b"".join(self.chunks)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals (counter-clockwise faces point outward)."""
    tri = vertices[faces]
    area_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for c in range(3):
        np.add.at(normals, faces[:, c], area_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    fallback = np.array([0.0, 0.0, 1.0])
    return np.where(length > 1e-20, normals / np.maximum(length, 1e-20), fallback)


def _indices(faces: np.ndarray, num_vertices: int) -> np.ndarray:
    dtype = np.uint16 if num_vertices <= 65535 else np.uint32
    return np.ascontiguousarray(faces.reshape(-1).astype(dtype))


def _continuous(quats: np.ndarray) -> np.ndarray:
    """(T, J, 4) quaternions with consecutive keys in the same hemisphere (shortest paths)."""
    out = quats.copy()
    for t in range(1, len(out)):
        flip = (out[t] * out[t - 1]).sum(-1) < 0
        out[t, flip] *= -1.0
    return out


def _material(name: str, color: tuple[float, float, float], double_sided: bool) -> dict:
    return {"name": name, "doubleSided": double_sided,
            "pbrMetallicRoughness": {"baseColorFactor": [*map(float, color), 1.0],
                                     "metallicFactor": 0.0, "roughnessFactor": 0.7}}


def glb_bytes(motion: Motion, body: BodyModel, *, max_influences: Literal[4, 8] = 8,
              body_color: tuple[float, float, float] = BODY_COLOR,
              object_color: tuple[float, float, float] = OBJECT_COLOR) -> bytes:
    """The GLB file of :func:`write_glb` as bytes (module docstring for the layout)."""
    if max_influences not in (4, 8):
        raise ValueError(f"max_influences must be 4 or 8, got {max_influences!r}.")
    motion.validate()
    anim = skeleton_animation(motion, body)
    c = Z_UP_TO_Y_UP
    num_j, frames = len(anim.names), motion.num_frames
    b = _Builder()

    # Body mesh in the bind (rest) pose, y-up.
    rest_v = anim.rest_vertices @ c.T
    faces = motion.faces
    attributes = {
        "POSITION": b.accessor(rest_v.astype(np.float32), _ARRAY_BUFFER, bounds=True),
        "NORMAL": b.accessor(_vertex_normals(rest_v, faces).astype(np.float32), _ARRAY_BUFFER),
    }
    joints, weights = dominant_weights(body, max_influences)
    weights32 = weights.astype(np.float32)
    top = weights32.argmax(1)
    weights32[np.arange(len(top)), top] += 1.0 - weights32.sum(1)  # float32 sums of 1
    joint_dtype = np.uint8 if num_j <= 256 else np.uint16
    sets = 1 if max_influences == 4 or not weights32[:, 4:].any() else 2
    for k in range(sets):
        cols = slice(4 * k, 4 * k + 4)
        attributes[f"JOINTS_{k}"] = b.accessor(joints[:, cols].astype(joint_dtype), _ARRAY_BUFFER)
        attributes[f"WEIGHTS_{k}"] = b.accessor(np.ascontiguousarray(weights32[:, cols]),
                                                _ARRAY_BUFFER)
    body_indices = b.accessor(_indices(faces, len(rest_v)), _ELEMENT_ARRAY_BUFFER)
    # Inverse bind matrices x -> x - C h_j, column-major.
    ibm = np.tile(np.eye(4), (num_j, 1, 1))
    ibm[:, :3, 3] = -(anim.rest_joints @ c.T)
    ibm_acc = b.accessor(np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(num_j, 16)
                         .astype(np.float32))

    # Object as placed (world), y-up; no normals: glTF viewers shade it flat.
    obj_v = (motion.object_vertices.astype(np.float64) @ c.T).astype(np.float32)
    obj_pos = b.accessor(obj_v, _ARRAY_BUFFER, bounds=True)
    obj_indices = b.accessor(_indices(motion.object_faces, len(obj_v)), _ELEMENT_ARRAY_BUFFER)

    # Animation: local rotations conjugated into y-up axes, root translation.
    local = c @ anim.local_rotations @ c.T
    quats = rotmat_to_unitquat(torch.from_numpy(local)).numpy()  # XYZW
    quats = _continuous(quats).astype(np.float32)
    times = b.accessor((np.arange(frames) / motion.fps).astype(np.float32), bounds=True)
    samplers, channels = [], []
    for j in range(num_j):
        samplers.append({"input": times, "output": b.accessor(np.ascontiguousarray(quats[:, j])),
                         "interpolation": "LINEAR"})
        channels.append({"sampler": j, "target": {"node": j, "path": "rotation"}})
    root_t = (anim.root_positions @ c.T).astype(np.float32)
    samplers.append({"input": times, "output": b.accessor(root_t), "interpolation": "LINEAR"})
    channels.append({"sampler": num_j, "target": {"node": 0, "path": "translation"}})

    offsets = anim.offsets @ c.T
    nodes = []
    for j, name in enumerate(anim.names):
        node = {"name": name, "translation": [float(x) for x in offsets[j]]}
        children = [int(k) for k in np.flatnonzero(anim.parents == j)]
        if children:
            node["children"] = children
        nodes.append(node)
    nodes.append({"name": "body", "mesh": 0, "skin": 0})
    nodes.append({"name": str(motion.meta.get("object_name", "object")), "mesh": 1})
    meshes = [
        {"name": "body", "primitives": [{"attributes": attributes, "indices": body_indices,
                                         "material": 0, "mode": 4}]},
        {"name": "object", "primitives": [{"attributes": {"POSITION": obj_pos},
                                           "indices": obj_indices, "material": 1, "mode": 4}]},
    ]
    materials = [_material("body", body_color, False), _material("object", object_color, True)]
    roots = [0, num_j, num_j + 1]
    if len(motion.support_faces):  # the support, fixed in the world like the object
        sup_v = (motion.support_vertices.astype(np.float64) @ c.T).astype(np.float32)
        sup_pos = b.accessor(sup_v, _ARRAY_BUFFER, bounds=True)
        sup_idx = b.accessor(_indices(motion.support_faces, len(sup_v)), _ELEMENT_ARRAY_BUFFER)
        meshes.append({"name": "support", "primitives": [{"attributes": {"POSITION": sup_pos},
                                                          "indices": sup_idx, "material": 2,
                                                          "mode": 4}]})
        materials.append(_material("support", SUPPORT_COLOR, True))
        nodes.append({"name": "support", "mesh": 2})
        roots.append(num_j + 2)
    gltf = {
        "asset": {"version": "2.0", "generator": f"goalgrasp {__version__}",
                  "extras": {"fps": motion.fps, "frames": frames,
                             "grasp_frame": motion.grasp_frame, "body_model": motion.body_model,
                             "axes": "y-up; glTF (x, y, z) = goalgrasp z-up world (x, z, -y)"}},
        "scene": 0,
        "scenes": [{"name": "motion", "nodes": roots}],
        "nodes": nodes,
        "skins": [{"name": "skeleton", "joints": list(range(num_j)), "skeleton": 0,
                   "inverseBindMatrices": ibm_acc}],
        "meshes": meshes,
        "materials": materials,
        "animations": [{"name": "motion", "samplers": samplers, "channels": channels}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": b.size}],
    }
    text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary = b.binary()
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(text), b"JSON"), text,
        struct.pack("<I4s", len(binary), b"BIN\0"), binary,
    ])


def write_glb(path: str | os.PathLike[str], motion: Motion, body: BodyModel, *,
              max_influences: Literal[4, 8] = 8,
              body_color: tuple[float, float, float] = BODY_COLOR,
              object_color: tuple[float, float, float] = OBJECT_COLOR) -> Path:
    """Write ``motion`` as a GLB file (atomically): skinned animated body plus the object.

    Args:
        path: destination ``*.glb``; its folder must exist.
        motion: the motion (z-up world, meters).
        body: the body model the motion was made with (for the rest mesh and the weights).
        max_influences: skinning influences kept per vertex, 4 (``JOINTS_0`` only; the most
            widely supported) or 8 (adds ``JOINTS_1`` / ``WEIGHTS_1``; three.js and Blender
            read both).
        body_color, object_color: RGB base colours in [0, 1].
    Returns:
        The path written.
    Raises:
        ValueError: the motion is invalid or ``body`` is not the model it was made with.
    """
    path = output_path(path)
    data = glb_bytes(motion, body, max_influences=max_influences, body_color=body_color,
                     object_color=object_color)
    write_bytes_atomic(path, data)
    return path

