"""BVH export: the skeleton animation of a motion (no mesh).

The hierarchy is the body's *rest* skeleton for the motion's shape
(:mod:`goalgrasp.export.skeleton`): each joint's ``OFFSET`` is its rest offset from the parent,
so all-zero channels give the rest pose; the root's ``OFFSET`` is 0 and its position channels
hold the root joint's world position. Every joint has three rotation channels,
e.g. ``Zrotation Yrotation Xrotation`` (the rotation is ``Rz(a) Ry(b) Rx(c)`` applied to the
joint's subtree in its parent's axes, angles in degrees, unwrapped over time), the root
three position channels before them. The default order keeps the body's forward axis in the
middle (z-up ``ZYX``, y-up ``YZX``: the same angles), so Euler's gimbal lock needs a 90 degree
roll about it (sideways), not a 90 degree turn of heading or a forward arm raise. Leaf joints
end with an ``End Site`` at the centroid of the rest vertices they move most, or a quarter of
their bone past them.

Axes: ``up="y"`` (default, what most BVH readers assume, Blender's importer included)
converts coordinates, BVH ``(x, y, z)`` = ours ``(x, z, -y)``, so the body faces +z;
``up="z"`` keeps the project's z-up world. Units: meters (``units="m"``) or centimeters.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from goalgrasp.body.base import BodyModel
from goalgrasp.export.files import output_path, write_bytes_atomic
from goalgrasp.export.skeleton import Z_UP_TO_Y_UP, skeleton_animation
from goalgrasp.motion import Motion

__all__ = ["write_bvh", "bvh_text", "EULER_ORDERS"]

#: Accepted rotation channel orders (the matrix is the product in this order, intrinsic).
EULER_ORDERS = ("ZYX", "XYZ", "ZXY", "YXZ", "XZY", "YZX")
_SCALE = {"m": 1.0, "cm": 100.0}


def _name(name: str) -> str:
    return re.sub(r"\s+", "_", name.strip()) or "joint"


def _end_sites(motion: Motion, body: BodyModel, rest_vertices: np.ndarray,
               offsets: np.ndarray, rest_joints: np.ndarray) -> dict[int, np.ndarray]:
    """Rest-frame end-site offsets of the leaf joints."""
    parents = motion.parents
    leaves = [j for j in range(len(parents)) if not (parents == j).any()]
    owner = body.skin_indices.cpu().numpy()[
        np.arange(body.num_vertices), body.skin_weights.cpu().argmax(1).numpy()]
    ends = {}
    for j in leaves:
        mine = rest_vertices[owner == j]
        end = mine.mean(0) - rest_joints[j] if len(mine) else np.zeros(3)
        if np.linalg.norm(end) < 1e-3:
            end = 0.25 * offsets[j] if j else np.array([0.0, 0.0, 0.1])
        ends[j] = end
    return ends


def bvh_text(motion: Motion, body: BodyModel, *, up: Literal["y", "z"] = "y",
             units: Literal["m", "cm"] = "m", euler: str | None = None, precision: int = 6) -> str:
    """The BVH file of :func:`write_bvh` as text (module docstring for the layout)."""
    if up not in ("y", "z"):
        raise ValueError(f"up must be 'y' or 'z', got {up!r}.")
    if units not in _SCALE:
        raise ValueError(f"units must be 'm' or 'cm', got {units!r}.")
    if euler is None:
        euler = "YZX" if up == "y" else "ZYX"
    if euler not in EULER_ORDERS:
        raise ValueError(f"euler must be one of {list(EULER_ORDERS)}, got {euler!r}.")
    motion.validate()
    anim = skeleton_animation(motion, body)
    c = Z_UP_TO_Y_UP if up == "y" else np.eye(3)
    scale = _SCALE[units]
    offsets = anim.offsets @ c.T * scale
    ends = {j: c @ e * scale for j, e in _end_sites(
        motion, body, anim.rest_vertices, anim.offsets, anim.rest_joints).items()}
    local = c @ anim.local_rotations @ c.T
    frames, num_j = local.shape[:2]
    with warnings.catch_warnings():  # at gimbal lock scipy still returns an exact triple
        warnings.simplefilter("ignore", UserWarning)
        angles = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler(euler, degrees=True)
    angles = np.unwrap(angles.reshape(frames, num_j, 3), period=360.0, axis=0)
    root = anim.root_positions @ c.T * scale
    names = [_name(n) for n in anim.names]
    rot_channels = " ".join(f"{axis}rotation" for axis in euler)
    f = f"{{:.{precision}f}}"

    def vec(v: np.ndarray) -> str:
        return " ".join(f.format(float(x)) for x in v)

    lines = ["HIERARCHY"]
    children = {j: [int(k) for k in np.flatnonzero(anim.parents == j)] for j in range(num_j)}

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        if j == 0:
            lines.append(f"ROOT {names[0]}")
            lines.append("{")
            lines.append(f"\tOFFSET {vec(np.zeros(3))}")
            lines.append(f"\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}JOINT {names[j]}")
            lines.append(f"{pad}{{")
            lines.append(f"{pad}\tOFFSET {vec(offsets[j])}")
            lines.append(f"{pad}\tCHANNELS 3 {rot_channels}")
        for k in children[j]:
            emit(k, depth + 1)
        if not children[j]:
            lines.append(f"{pad}\tEnd Site")
            lines.append(f"{pad}\t{{")
            lines.append(f"{pad}\t\tOFFSET {vec(ends[j])}")
            lines.append(f"{pad}\t}}")
        lines.append(f"{pad}}}")

    emit(0, 0)
    order = []  # depth-first order of the joints in the file, the order of the channel values

    def walk(j: int) -> None:
        order.append(j)
        for k in children[j]:
            walk(k)

    walk(0)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    values = np.concatenate([root[:, None, :], angles[:, order]], axis=1).reshape(frames, -1)
    lines += [vec(row) for row in values]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | os.PathLike[str], motion: Motion, body: BodyModel, *,
              up: Literal["y", "z"] = "y", units: Literal["m", "cm"] = "m",
              euler: str | None = None, precision: int = 6) -> Path:
    """Write the skeleton animation of ``motion`` as BVH (atomically).

    Args:
        path: destination ``*.bvh``; its folder must exist.
        motion: the motion (z-up world, meters).
        body: the body model the motion was made with (for the rest skeleton).
        up: ``"y"`` converts to y-up (BVH ``(x, y, z)`` = ours ``(x, z, -y)``), ``"z"`` keeps
            z-up.
        units: ``"m"`` or ``"cm"`` for offsets and root positions.
        euler: rotation channel order, one of :data:`EULER_ORDERS`; None: ``"YZX"`` for y-up,
            ``"ZYX"`` for z-up (module docstring).
        precision: decimals written (6: micrometers and micro-degrees).
    Returns:
        The path written.
    """
    path = output_path(path)
    with torch.no_grad():
        text = bvh_text(motion, body, up=up, units=units, euler=euler, precision=precision)
    write_bytes_atomic(path, text.encode("ascii"))
    return path
