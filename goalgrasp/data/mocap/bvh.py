"""BVH reader (any joint layout; the CMU "3ds Max friendly" release by default).

Conventions of what it returns: :mod:`goalgrasp.data.mocap.clip` (meters, +z up, ground z = 0).

Units:

- **BVH** from the CMU "3ds Max friendly" release (``131_01.bvh``, ``131_02.bvh``): offsets and
  root positions are in the **same unit as the ASF files, 0.05644 m** (:data:`CMU_BVH_SCALE`).
  Checked on subject 131: femur 7.29 units = 0.41 m, tibia 6.97 units = 0.39 m, hip joint to
  floor 0.86 m, highest point (top of the head end site) about 1.54 m while walking; read as
  inches instead, the same subject would be 0.98 m tall, and as centimetres 0.39 m. Angles are
  degrees (the BVH convention).

Rotation order:

- BVH ``CHANNELS ... Zrotation Yrotation Xrotation``: the matrix is the product in the listed
  order (intrinsic, R = Rz Ry Rx); a joint's local transform is a translation by ``OFFSET`` plus
  its position channels (any joint, the root's usual 6-channel layout in any order), then the
  rotation.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from goalgrasp.data.mocap._parse import check_file, euler, finish_clip, floats
from goalgrasp.data.mocap.clip import CMU_BVH_SCALE, MocapClip, MocapFormatError

__all__ = ["read_bvh"]

_CHANNELS = {"xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"}


def read_bvh(path: str | Path, scale: float = CMU_BVH_SCALE, up: str = "y",
             roles: Mapping[str, str] | None = None) -> MocapClip:
    """Read a BVH file as world joint positions.

    Args:
        path: the ``.bvh`` file.
        scale: meters per file unit (default :data:`CMU_BVH_SCALE`, the CMU "3ds Max friendly"
            release's unit; 0.01 for centimetre files, 0.0254 for inches).
        up: the file's up axis, ``"y"`` (usual) or ``"z"``.
        roles: optional role -> joint name overrides (see :data:`ROLE_NAMES`).
    Returns:
        :class:`MocapClip` with one point per ``ROOT``/``JOINT`` and ``<joint>_end`` per
        ``End Site``; fps from ``Frame Time`` (rounded to an integer when within 0.01).
    """
    p = check_file(path, "BVH")
    lines = p.read_text(errors="replace").splitlines()
    tokens = [(t, n) for n, raw in enumerate(lines, start=1) for t in raw.split()]
    pos = 0

    def take(expect: str | None = None) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            raise MocapFormatError(f"{p}:{len(lines)}: file ends inside the HIERARCHY.")
        tok, number = tokens[pos]
        pos += 1
        if expect is not None and tok.upper() != expect.upper():
            raise MocapFormatError(f"{p}:{number}: expected {expect!r}, got {tok!r}.")
        return tok, number

    def take_floats(k: int) -> np.ndarray:
        got = [take() for _ in range(k)]
        return floats([t for t, _ in got], f"{p}:{got[0][1]}")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[list[str]] = []
    take("HIERARCHY")
    take("ROOT")
    stack: list[tuple[int, bool]] = []  # (point index, is end site)
    name, _ = take()
    pending: tuple[str, int, bool] | None = (name, -1, False)
    while True:
        if pending is not None:
            name, parent, is_end = pending
            pending = None
            take("{")
            take("OFFSET")
            offset = take_floats(3)
            chans: list[str] = []
            if not is_end:
                tok, number = take("CHANNELS")
                count_tok, number = take()
                if not count_tok.isdigit():
                    raise MocapFormatError(f"{p}:{number}: CHANNELS count must be an integer, "
                                           f"got {count_tok!r}.")
                for _ in range(int(count_tok)):
                    ch, number = take()
                    if ch.lower() not in _CHANNELS:
                        raise MocapFormatError(f"{p}:{number}: unknown channel {ch!r}; valid: "
                                               f"X/Y/Z position and rotation.")
                    chans.append(ch.lower())
            names.append(name)
            parents.append(parent)
            offsets.append(offset)
            channels.append(chans)
            stack.append((len(names) - 1, is_end))
            continue
        tok, number = take()
        key = tok.upper()
        if key == "}":
            stack.pop()
            if not stack:
                break
        elif key == "JOINT":
            child, _ = take()
            pending = (child, stack[-1][0], False)
        elif key == "END":
            take("Site")
            pending = (f"{names[stack[-1][0]]}_end", stack[-1][0], True)
        else:
            raise MocapFormatError(f"{p}:{number}: expected JOINT, End Site or '}}', got "
                                   f"{tok!r}.")
    take("MOTION")
    take("Frames:")
    frames_tok, number = take()
    if not frames_tok.isdigit():
        raise MocapFormatError(f"{p}:{number}: Frames must be an integer, got {frames_tok!r}.")
    take("Frame")
    take("Time:")
    frame_time = float(take_floats(1)[0])
    if not frame_time > 0:
        raise MocapFormatError(f"{p}:{number}: Frame Time must be > 0, got {frame_time}.")
    n_frames = int(frames_tok)
    n_channels = sum(len(c) for c in channels)
    first_line = tokens[pos][1] if pos < len(tokens) else len(lines) + 1
    rows = []
    for number in range(first_line, len(lines) + 1):
        text = lines[number - 1].split()
        if not text:
            continue
        if len(text) != n_channels:
            raise MocapFormatError(f"{p}:{number}: {len(text)} values, the HIERARCHY has "
                                   f"{n_channels} channels.")
        rows.append(floats(text, f"{p}:{number}"))
    if len(rows) != n_frames:
        raise MocapFormatError(f"{p}: 'Frames: {n_frames}' but {len(rows)} frame lines follow.")
    if n_frames == 0:
        raise MocapFormatError(f"{p}: the clip has no frames.")
    motion = np.stack(rows)

    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 0.01:
        fps = float(round(fps))
    g_rot: list[np.ndarray] = []
    g_pos: list[np.ndarray] = []
    column = 0
    for j, chans in enumerate(channels):
        values = motion[:, column:column + len(chans)]
        column += len(chans)
        translation = np.broadcast_to(offsets[j], (n_frames, 3)).copy()
        rot_axes, rot_cols = "", []
        for k, ch in enumerate(chans):
            if ch.endswith("position"):
                translation[:, "xyz".index(ch[0])] += values[:, k]
            else:
                rot_axes += ch[0].upper()
                rot_cols.append(k)
        local = euler(rot_axes, np.deg2rad(values[:, rot_cols]))
        parent = parents[j]
        if parent < 0:
            g_rot.append(local)
            g_pos.append(translation)
        else:
            g_pos.append(g_pos[parent] + np.einsum("tij,tj->ti", g_rot[parent], translation))
            g_rot.append(g_rot[parent] @ local)
    positions = np.stack(g_pos, axis=1)
    return finish_clip(names, parents, positions, fps, scale, up, roles, str(p))

