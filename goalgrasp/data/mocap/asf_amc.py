"""Acclaim ASF (skeleton) / AMC (motion) reader, as CMU distributes its clips.

Conventions of what it returns: :mod:`goalgrasp.data.mocap.clip` (meters, +z up, ground z = 0).

Units:

- **ASF/AMC** (Acclaim): ``:units length L`` means one file unit is ``1 / L`` inch (CMU: ``length
  0.45``, so one unit = 0.0254 / 0.45 = 0.05644 m; subject 2's femur, 7.59 units, is 0.43 m).
  Angles follow ``:units angle`` (``deg`` or ``rad``).

Rotation order:

- ASF ``axis ... XYZ`` and ``dof rx ry rz``: the first listed axis is applied first (extrinsic
  order, R = Rz Ry Rx for "XYZ"). A bone's world rotation is ``R_parent C M C^T`` with ``C`` the
  bone's ``axis`` frame and ``M`` the AMC rotation; its tip is its start plus that rotation
  applied to ``direction * length`` (the directions are given in the world frame at rest). The
  root's rotation uses the R channels of ``order`` in their listed order and ``C`` from the
  root's ``orientation`` in ``axis`` order; its position is the T channels of ``order`` (an axis
  without a channel keeps the root ``position``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from goalgrasp.data.mocap._parse import check_file, euler, finish_clip, floats
from goalgrasp.data.mocap.clip import INCH_M, MocapClip, MocapFormatError

__all__ = ["read_asf_amc"]


@dataclass
class _Bone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dof: tuple[str, ...] = ()



def _parse_asf(path: Path):
    lines = path.read_text(errors="replace").splitlines()
    section = None
    length_unit, angle_deg = 1.0, True
    root = {"order": ["TX", "TY", "TZ", "RX", "RY", "RZ"], "axis": "XYZ",
            "position": np.zeros(3), "orientation": np.zeros(3)}
    bones: dict[str, _Bone] = {}
    children: dict[str, list[str]] = {}
    current: dict | None = None
    for number, raw in enumerate(lines, start=1):
        where = f"{path}:{number}"
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tok = line.split()
        if tok[0].startswith(":"):
            section = tok[0][1:].lower()
            continue
        key = tok[0].lower()
        if section == "units" and len(tok) >= 2:
            if key == "length":
                length_unit = float(floats(tok[1:2], where)[0])
            elif key == "angle":
                angle_deg = tok[1].lower().startswith("deg")
        elif section == "root":
            if key == "order":
                root["order"] = [t.upper() for t in tok[1:]]
            elif key == "axis":
                root["axis"] = tok[1].upper()
            elif key in ("position", "orientation"):
                root[key] = floats(tok[1:4], where)
        elif section == "bonedata":
            if key == "begin":
                current = {"line": number}
            elif key == "end":
                if current is None or "name" not in current:
                    raise MocapFormatError(f"{where}: bone block without a name.")
                for need in ("direction", "length"):
                    if need not in current:
                        raise MocapFormatError(f"{where}: bone {current['name']!r} has no "
                                               f"{need}.")
                bones[current["name"]] = _Bone(
                    current["name"], current["direction"], current["length"],
                    current.get("axis", np.zeros(3)), current.get("axis_order", "XYZ"),
                    current.get("dof", ()))
                current = None
            elif current is not None:
                if key == "name":
                    current["name"] = tok[1]
                elif key == "direction":
                    current["direction"] = floats(tok[1:4], where)
                elif key == "length":
                    current["length"] = float(floats(tok[1:2], where)[0])
                elif key == "axis":
                    current["axis"] = floats(tok[1:4], where)
                    current["axis_order"] = tok[4].upper() if len(tok) > 4 else "XYZ"
                elif key == "dof":
                    dof = tuple(t.lower() for t in tok[1:])
                    bad = [d for d in dof if d not in ("rx", "ry", "rz")]
                    if bad:
                        raise MocapFormatError(f"{where}: dof {bad} not supported (only rx, ry, "
                                               f"rz rotations).")
                    current["dof"] = dof
        elif section == "hierarchy" and key not in ("begin", "end"):
            children.setdefault(tok[0], []).extend(tok[1:])
    if not bones:
        raise MocapFormatError(f"{path}: no :bonedata bones found; is this an ASF file?")
    if not children:
        raise MocapFormatError(f"{path}: no :hierarchy section found.")
    for parent, kids in children.items():
        for name in [parent, *kids]:
            if name != "root" and name not in bones:
                raise MocapFormatError(f"{path}: hierarchy names bone {name!r}, which has no "
                                       f":bonedata block.")
    bad_order = [c for c in root["order"] if c not in ("TX", "TY", "TZ", "RX", "RY", "RZ")]
    if bad_order:
        raise MocapFormatError(f"{path}: root order has unknown channels {bad_order}; valid: "
                               f"TX TY TZ RX RY RZ.")
    return length_unit, angle_deg, root, bones, children


def _parse_amc(path: Path, root_channels: int, bones: dict[str, _Bone]) -> dict[str, np.ndarray]:
    counts = {name: len(b.dof) for name, b in bones.items()}
    counts["root"] = root_channels
    values: dict[str, list[np.ndarray]] = {name: [] for name, n in counts.items() if n}
    frame_line, seen = 0, set()

    def close_frame(at: str) -> None:
        missing = [n for n in values if n not in seen]
        if missing:
            raise MocapFormatError(f"{at}: the frame starting at line {frame_line} lacks "
                                   f"{missing}.")

    started = False
    lines = path.read_text(errors="replace").splitlines()
    for number, raw in enumerate(lines, start=1):
        where = f"{path}:{number}"
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith(":"):
            continue
        tok = line.split()
        if len(tok) == 1 and tok[0].isdigit():
            if started:
                close_frame(where)
            started, frame_line, seen = True, number, set()
            continue
        if not started:
            raise MocapFormatError(f"{where}: expected a frame number before {tok[0]!r}.")
        name = tok[0]
        if name not in counts:
            raise MocapFormatError(f"{where}: bone {name!r} is not in the ASF skeleton.")
        if len(tok) - 1 != counts[name]:
            raise MocapFormatError(f"{where}: bone {name!r} has {len(tok) - 1} values, the ASF "
                                   f"gives it {counts[name]} dof.")
        if counts[name]:
            values[name].append(floats(tok[1:], where))
            seen.add(name)
    if not started:
        raise MocapFormatError(f"{path}: no frames found; is this an AMC file?")
    close_frame(f"{path}:{len(lines)}")
    return {name: np.stack(v) for name, v in values.items()}


def read_asf_amc(asf_path: str | Path, amc_path: str | Path, scale: float | None = None,
                 fps: float = 120.0, up: str = "y",
                 roles: Mapping[str, str] | None = None) -> MocapClip:
    """Read an Acclaim skeleton (ASF) and motion (AMC) as world joint positions.

    Args:
        asf_path: the skeleton file (``02.asf``).
        amc_path: the motion file (``02_01.amc``).
        scale: meters per file unit; None takes ``0.0254 / L`` from the ASF's ``:units length
            L`` (CMU: 0.05644).
        fps: the AMC frame rate (not in the files; CMU: 120).
        up: the file's up axis, ``"y"`` (CMU) or ``"z"``.
        roles: optional role -> joint name overrides (see :data:`ROLE_NAMES`).
    Returns:
        :class:`MocapClip` with points ``root``, each bone's start, and ``<leaf>_end`` tips.
    """
    asf, amc = check_file(asf_path, "ASF"), check_file(amc_path, "AMC")
    length_unit, angle_deg, root, bones, children = _parse_asf(asf)
    if scale is None:
        if not length_unit > 0:
            raise MocapFormatError(f"{asf}: :units length must be > 0, got {length_unit}.")
        scale = INCH_M / length_unit
    data = _parse_amc(amc, len(root["order"]), bones)
    to_rad = np.pi / 180.0 if angle_deg else 1.0
    t_count = next(iter(data.values())).shape[0]

    root_values = data.get("root", np.zeros((t_count, 0)))
    order = root["order"]
    root_pos = np.broadcast_to(root["position"], (t_count, 3)).copy()
    for k, axis in enumerate("XYZ"):
        if f"T{axis}" in order:
            root_pos[:, k] = root_values[:, order.index(f"T{axis}")]
    rot_channels = [c for c in order if c.startswith("R")]
    m_root = euler("".join(c[1].lower() for c in rot_channels),
                    root_values[:, [order.index(c) for c in rot_channels]] * to_rad)
    c_root = euler(root["axis"].lower(), root["orientation"][None] * to_rad)[0]
    rot = {"root": c_root @ m_root @ c_root.T}
    end = {"root": root_pos}

    names, parents, points = ["root"], [-1], [root_pos]
    point_of = {"root": 0}
    stack = [("root", kid) for kid in reversed(children.get("root", []))]
    while stack:
        parent, name = stack.pop()
        bone = bones[name]
        c = euler(bone.axis_order.lower(), bone.axis[None] * to_rad)[0]
        if bone.dof:
            m = euler("".join(d[1] for d in bone.dof), data[name] * to_rad)
            local = c @ m @ c.T
        else:
            local = np.eye(3)
        rot[name] = rot[parent] @ local
        end[name] = end[parent] + rot[name] @ (bone.direction * bone.length)
        point_of[name] = len(names)
        names.append(name)
        parents.append(point_of[parent])
        points.append(end[parent])
        kids = children.get(name, [])
        if not kids:
            names.append(f"{name}_end")
            parents.append(point_of[name])
            points.append(end[name])
        stack.extend((name, kid) for kid in reversed(kids))
    positions = np.stack(points, axis=1)
    return finish_clip(names, parents, positions, fps, scale, up, roles, str(amc))

