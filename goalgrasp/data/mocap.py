"""Real motion capture as world joint positions: CMU ASF/AMC and BVH readers.

Conventions of everything this module returns (DESIGN §2): right-handed world, **+z up**,
**meters**, ground at z = 0. The CMU files are y-up; the readers turn them z-up with the proper
rotation ``(x, y, z) -> (x, -z, y)`` (a +90° turn about x, determinant +1, so handedness is
kept). CMU subjects in their rest pose face +z with their left at +x, so after the turn they face
-y with their left at +x: the same canonical frame as the body models (``goalgrasp.body``).

Units:

- **ASF/AMC** (Acclaim): ``:units length L`` means one file unit is ``1 / L`` inch (CMU: ``length
  0.45``, so one unit = 0.0254 / 0.45 = 0.05644 m; subject 2's femur, 7.59 units, is 0.43 m).
  Angles follow ``:units angle`` (``deg`` or ``rad``).
- **BVH** from the CMU "3ds Max friendly" release (``131_01.bvh``, ``131_02.bvh``): offsets and
  root positions are in the **same unit as the ASF files, 0.05644 m** (:data:`CMU_BVH_SCALE`).
  Checked on subject 131: femur 7.29 units = 0.41 m, tibia 6.97 units = 0.39 m, hip joint to
  floor 0.86 m, highest point (top of the head end site) about 1.54 m while walking; read as
  inches instead, the same subject would be 0.98 m tall, and as centimetres 0.39 m. Angles are
  degrees (the BVH convention).

Rotation orders:

- ASF ``axis ... XYZ`` and ``dof rx ry rz``: the first listed axis is applied first (extrinsic
  order, R = Rz Ry Rx for "XYZ"). A bone's world rotation is ``R_parent C M C^T`` with ``C`` the
  bone's ``axis`` frame and ``M`` the AMC rotation; its tip is its start plus that rotation
  applied to ``direction * length`` (the directions are given in the world frame at rest). The
  root's rotation uses the R channels of ``order`` in their listed order and ``C`` from the
  root's ``orientation`` in ``axis`` order; its position is the T channels of ``order`` (an axis
  without a channel keeps the root ``position``).
- BVH ``CHANNELS ... Zrotation Yrotation Xrotation``: the matrix is the product in the listed
  order (intrinsic, R = Rz Ry Rx); a joint's local transform is a translation by ``OFFSET`` plus
  its position channels (any joint, the root's usual 6-channel layout in any order), then the
  rotation.

Joints. A clip's points are rotation centres: for ASF the root and the *start* of every bone
(so ``lfoot`` is the ankle, ``ltoes`` the ball of the foot), for BVH every ``ROOT``/``JOINT``;
both add an end point ``<name>_end`` at the tip of each leaf (ASF leaf bone tip, BVH
``End Site``), e.g. ``ltoes_end`` (toe tip), ``head_end`` (top of the head). Named **roles**
(:data:`ROLE_NAMES`) say which point is the pelvis, ankles, toes (ball of the foot), toe tips,
head and wrists, found from the usual CMU names (:data:`ROLE_ALIASES`) or passed explicitly.

Ground: after the unit and axis change the clip is shifted in z so that its lowest foot point
(ankle, toe, toe tip of both feet) over the standing frames sits at 0 (:func:`ground_offset`).
The clip is only shifted, not levelled: CMU subject 2's floor rises about 6 cm over the 3.4 m
of ``02_01`` (a 1° tilt of the capture frame), and subject 3 walks on uneven terrain (steps of
0.1-0.4 m), so gait measurements use local, not absolute, heights (``goalgrasp.evaluate.gait``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import roma
import torch

__all__ = [
    "CMU_UNIT_M",
    "CMU_BVH_SCALE",
    "Y_UP_TO_Z_UP",
    "LEG_SHARE_OF_STATURE",
    "ROLE_NAMES",
    "ROLE_ALIASES",
    "MocapClip",
    "read_asf_amc",
    "read_bvh",
    "load_mocap",
    "ground_offset",
    "STANDING_SPEED",
    "UPRIGHT_SHARE",
    "MocapFormatError",
]

INCH_M = 0.0254
CMU_UNIT_M = INCH_M / 0.45
"""One CMU ASF length unit in meters (``length 0.45``: 1/0.45 inch), 0.05644 m."""
CMU_BVH_SCALE = CMU_UNIT_M
"""Meters per unit of the CMU "3ds Max friendly" BVH files (same unit as the ASF files)."""
LEG_SHARE_OF_STATURE = 0.530 - 0.039
"""Hip-joint-to-ankle length as a share of stature (Drillis-Contini proportions)."""
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(3, 3) rotation taking y-up coordinates to z-up ones: (x, y, z) -> (x, -z, y)."""

ROLE_NAMES = (
    "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_toe", "right_toe", "left_toe_end", "right_toe_end", "head", "left_wrist",
    "right_wrist",
)
ROLE_ALIASES: dict[str, tuple[str, ...]] = {
    "pelvis": ("root", "hips", "pelvis", "hip"),
    "left_hip": ("lfemur", "lefthip", "leftupleg", "l_hip"),
    "right_hip": ("rfemur", "righthip", "rightupleg", "r_hip"),
    "left_knee": ("ltibia", "leftknee", "leftleg", "l_knee"),
    "right_knee": ("rtibia", "rightknee", "rightleg", "r_knee"),
    "left_ankle": ("lfoot", "leftankle", "leftfoot", "lankle", "l_ankle"),
    "right_ankle": ("rfoot", "rightankle", "rightfoot", "rankle", "r_ankle"),
    "left_toe": ("ltoes", "lefttoe", "lefttoebase", "ltoe", "l_toe"),
    "right_toe": ("rtoes", "righttoe", "righttoebase", "rtoe", "r_toe"),
    "left_toe_end": ("ltoes_end", "lefttoe_end", "lefttoebase_end", "ltoe_end"),
    "right_toe_end": ("rtoes_end", "righttoe_end", "righttoebase_end", "rtoe_end"),
    "head": ("head",),
    "left_wrist": ("lwrist", "leftwrist", "lefthand", "l_wrist"),
    "right_wrist": ("rwrist", "rightwrist", "righthand", "r_wrist"),
}
"""Lower-case joint names recognised for each role (the first present wins)."""

_FOOT_ROLES = ("left_ankle", "left_toe", "left_toe_end", "right_ankle", "right_toe",
               "right_toe_end")


class MocapFormatError(ValueError):
    """A malformed motion-capture file (the message names the file and line)."""


@dataclass
class MocapClip:
    """One motion-capture clip as world joint positions.

    Attributes:
        fps: frames per second.
        joint_names: (J,) point names (rotation centres plus ``<leaf>_end`` tips).
        parents: (J,) int64 parent index per point, -1 for the root.
        positions: (T, J, 3) float64 world positions, meters, +z up, ground z = 0.
        roles: role name (:data:`ROLE_NAMES`) -> point index, for the roles found.
        source: where the clip was read from.
    """

    fps: float
    joint_names: tuple[str, ...]
    parents: np.ndarray
    positions: np.ndarray
    roles: dict[str, int] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        j = len(self.joint_names)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (j, 3):
            raise ValueError(f"positions must have shape (T, {j}, 3) for {j} joint names, got "
                             f"{self.positions.shape}.")
        if self.parents.shape != (j,):
            raise ValueError(f"parents must have shape ({j},), got {self.parents.shape}.")
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}.")
        for role, index in self.roles.items():
            if role not in ROLE_NAMES or not 0 <= index < j:
                raise ValueError(f"role {role!r} -> {index} is invalid; roles are {ROLE_NAMES} "
                                 f"and indices in [0, {j}).")

    @property
    def num_frames(self) -> int:
        """T, the number of frames."""
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def index(self, name: str) -> int:
        """Point index of a role (``"left_ankle"``) or a joint name (``"lfoot"``)."""
        if name in self.roles:
            return self.roles[name]
        if name in self.joint_names:
            return self.joint_names.index(name)
        raise KeyError(f"{name!r} is neither a role found in {self.source or 'this clip'} "
                       f"({sorted(self.roles)}) nor a joint name; pass roles= to the reader.")

    def joint(self, name: str) -> np.ndarray:
        """(T, 3) world positions of a role or joint name, meters."""
        return self.positions[:, self.index(name)]

    def feet(self) -> tuple[np.ndarray, np.ndarray]:
        """Left and right foot points, each (T, 3): the mean of the ankle and the toe (ball)."""
        return tuple(0.5 * (self.joint(f"{s}_ankle") + self.joint(f"{s}_toe"))
                     for s in ("left", "right"))

    def foot_points(self) -> np.ndarray:
        """(T, P, 3) the foot points found (ankles, toes, toe tips), for ground and sliding."""
        found = [self.roles[r] for r in _FOOT_ROLES if r in self.roles]
        if not found:
            raise KeyError(f"no foot joints found in {self.source or 'this clip'}; pass roles= "
                           f"with left_ankle, right_ankle, left_toe, right_toe.")
        return self.positions[:, found]

    def top_height(self) -> float:
        """Median over frames of the highest point's height, meters. For CMU skeletons that is
        the head's end point, which sits 5-15 cm below the top of the head."""
        return float(np.median(self.positions[..., 2].max(axis=1)))

    def stature(self) -> float:
        """Stature estimated from the legs, meters, independent of the pose and the ground.

        Hip-to-ankle length (hip-knee plus knee-ankle, median over frames, mean of both legs)
        divided by :data:`LEG_SHARE_OF_STATURE` (0.491: hip 0.530 H, ankle 0.039 H, the
        Drillis-Contini segment proportions reproduced in Winter, *Biomechanics and Motor
        Control of Human Movement*).
        """
        legs = []
        for side in ("left", "right"):
            hip, knee, ankle = (self.joint(f"{side}_{j}") for j in ("hip", "knee", "ankle"))
            legs.append(np.linalg.norm(hip - knee, axis=-1) + np.linalg.norm(knee - ankle, axis=-1))
        return float(np.median(np.mean(legs, axis=0)) / LEG_SHARE_OF_STATURE)

    def resample(self, fps: float) -> MocapClip:
        """The clip at another frame rate.

        An integer ratio ``self.fps / fps`` keeps every k-th frame (120 -> 30 fps: frames 0, 4,
        8, ...); otherwise frame ``k`` is the linear interpolation of positions at time
        ``k / fps`` within the clip's duration.
        """
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}.")
        ratio = self.fps / fps
        if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
            positions = self.positions[:: int(round(ratio))]
        else:
            n_out = int(np.floor(self.duration * fps + 1e-9)) + 1
            src = np.arange(n_out) * ratio
            lo = np.minimum(np.floor(src).astype(np.int64), self.num_frames - 1)
            hi = np.minimum(lo + 1, self.num_frames - 1)
            w = np.clip(src - lo, 0.0, 1.0)[:, None, None]
            positions = self.positions[lo] * (1.0 - w) + self.positions[hi] * w
        return MocapClip(float(fps), self.joint_names, self.parents.copy(),
                         np.ascontiguousarray(positions), dict(self.roles), self.source)


# --- shared helpers --------------------------------------------------------------------------
def _check_file(path: str | Path, what: str) -> Path:
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{what} file not found: {p}; check the path.")
    return p


def _euler(order: str, angles: np.ndarray) -> np.ndarray:
    """(T, k) angles in radians about the axes ``order`` (k letters; lower case = extrinsic,
    upper case = intrinsic, as roma/scipy) -> (T, 3, 3)."""
    if not order:
        return np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    return roma.euler_to_rotmat(order, torch.from_numpy(np.ascontiguousarray(angles))).numpy()


def _find_roles(names: tuple[str, ...], roles: Mapping[str, str] | None) -> dict[str, int]:
    lower = {n.lower(): i for i, n in reversed(list(enumerate(names)))}
    found: dict[str, int] = {"pelvis": 0}
    for role, aliases in ROLE_ALIASES.items():
        for alias in aliases:
            if alias in lower:
                found[role] = lower[alias]
                break
    for role, name in (roles or {}).items():
        if role not in ROLE_NAMES:
            raise ValueError(f"unknown role {role!r}; roles are {ROLE_NAMES}.")
        if name not in names:
            raise ValueError(f"role {role!r} names joint {name!r}, which is not in the clip; "
                             f"joints are {list(names)}.")
        found[role] = names.index(name)
    return found


STANDING_SPEED = 0.1
"""Horizontal speed (m/s) below which a frame's lowest foot point counts as planted."""
UPRIGHT_SHARE = 0.85
"""A frame is upright when its pelvis is at least this share of the clip's median pelvis height
(both measured above the frame's lowest foot point)."""


def ground_offset(positions: np.ndarray, fps: float, foot_indices: list[int] | None = None,
                  pelvis_index: int = 0) -> float:
    """Height of the ground in ``positions``: the lowest foot point over the standing frames.

    A frame *stands* when its lowest foot point is planted (moves less than
    :data:`STANDING_SPEED` horizontally to the next frame) and the body is upright (pelvis
    height above that point at least :data:`UPRIGHT_SHARE` of its median over the clip). This
    leaves out swinging toes that dip below the floor level and crouches where the skeleton's
    foot joints sink (both seen in CMU subject 131). Without any standing frame every frame
    counts.

    Args:
        positions: (T, J, 3) z-up positions, meters.
        fps: frame rate, frames per second.
        foot_indices: the foot points (ankles, toes, toe tips); None or empty uses every point.
        pelvis_index: the pelvis point.
    Returns:
        The z to subtract so that the clip's lowest standing foot point sits at 0, meters.
    """
    feet = positions if not foot_indices else positions[:, foot_indices]
    if feet.shape[0] < 2:
        return float(feet[..., 2].min())
    t = np.arange(feet.shape[0] - 1)
    lowest = feet[:-1, :, 2].argmin(axis=1)
    height = feet[t, lowest, 2]
    speed = np.linalg.norm(feet[t + 1, lowest, :2] - feet[t, lowest, :2], axis=-1) * fps
    pelvis = positions[:-1, pelvis_index, 2] - height
    standing = (speed < STANDING_SPEED) & (pelvis >= UPRIGHT_SHARE * np.median(pelvis))
    return float(height[standing].min() if standing.any() else feet[..., 2].min())


def _finish(names: list[str], parents: list[int], positions: np.ndarray, fps: float,
            scale: float, up: str, roles: Mapping[str, str] | None, source: str) -> MocapClip:
    if up not in ("y", "z"):
        raise ValueError(f"up must be 'y' or 'z', got {up!r}.")
    pos = positions * scale
    if up == "y":
        pos = pos @ Y_UP_TO_Z_UP.T
    names_t = tuple(names)
    found = _find_roles(names_t, roles)
    feet = [found[r] for r in _FOOT_ROLES if r in found]
    pos[..., 2] -= ground_offset(pos, fps, feet, found["pelvis"])
    return MocapClip(fps, names_t, np.asarray(parents, dtype=np.int64), pos, found, source)


# --- ASF / AMC ---------------------------------------------------------------------------------
@dataclass
class _Bone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dof: tuple[str, ...] = ()


def _floats(tokens: list[str], where: str) -> np.ndarray:
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise MocapFormatError(f"{where}: expected numbers, got {' '.join(tokens)!r}.") from None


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
                length_unit = float(_floats(tok[1:2], where)[0])
            elif key == "angle":
                angle_deg = tok[1].lower().startswith("deg")
        elif section == "root":
            if key == "order":
                root["order"] = [t.upper() for t in tok[1:]]
            elif key == "axis":
                root["axis"] = tok[1].upper()
            elif key in ("position", "orientation"):
                root[key] = _floats(tok[1:4], where)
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
                    current["direction"] = _floats(tok[1:4], where)
                elif key == "length":
                    current["length"] = float(_floats(tok[1:2], where)[0])
                elif key == "axis":
                    current["axis"] = _floats(tok[1:4], where)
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
            values[name].append(_floats(tok[1:], where))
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
    asf, amc = _check_file(asf_path, "ASF"), _check_file(amc_path, "AMC")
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
    m_root = _euler("".join(c[1].lower() for c in rot_channels),
                    root_values[:, [order.index(c) for c in rot_channels]] * to_rad)
    c_root = _euler(root["axis"].lower(), root["orientation"][None] * to_rad)[0]
    rot = {"root": c_root @ m_root @ c_root.T}
    end = {"root": root_pos}

    names, parents, points = ["root"], [-1], [root_pos]
    point_of = {"root": 0}
    stack = [("root", kid) for kid in reversed(children.get("root", []))]
    while stack:
        parent, name = stack.pop()
        bone = bones[name]
        c = _euler(bone.axis_order.lower(), bone.axis[None] * to_rad)[0]
        if bone.dof:
            m = _euler("".join(d[1] for d in bone.dof), data[name] * to_rad)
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
    return _finish(names, parents, positions, fps, scale, up, roles, str(amc))


# --- BVH ---------------------------------------------------------------------------------------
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
    p = _check_file(path, "BVH")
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
        return _floats([t for t, _ in got], f"{p}:{got[0][1]}")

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
        rows.append(_floats(text, f"{p}:{number}"))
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
        local = _euler(rot_axes, np.deg2rad(values[:, rot_cols]))
        parent = parents[j]
        if parent < 0:
            g_rot.append(local)
            g_pos.append(translation)
        else:
            g_pos.append(g_pos[parent] + np.einsum("tij,tj->ti", g_rot[parent], translation))
            g_rot.append(g_rot[parent] @ local)
    positions = np.stack(g_pos, axis=1)
    return _finish(names, parents, positions, fps, scale, up, roles, str(p))


# --- dispatch ---------------------------------------------------------------------------------
def _guess_asf(amc: Path) -> Path:
    subject = re.split(r"[_\-]", amc.stem, maxsplit=1)[0]
    candidate = amc.with_name(f"{subject}.asf")
    if candidate.is_file():
        return candidate
    others = sorted(amc.parent.glob("*.asf"))
    if len(others) == 1:
        return others[0]
    raise FileNotFoundError(f"no ASF skeleton found for {amc} (looked for {candidate.name} and "
                            f"a single .asf in its folder); pass asf=PATH.")


def load_mocap(path: str | Path, asf: str | Path | None = None, **kwargs) -> MocapClip:
    """Read a clip by its suffix: ``.amc`` (with ``asf``, or ``<subject>.asf`` beside it, e.g.
    ``02.asf`` for ``02_01.amc``) or ``.bvh``. ``kwargs`` go to the reader."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".amc":
        _check_file(p, "AMC")
        return read_asf_amc(asf if asf is not None else _guess_asf(p), p, **kwargs)
    if suffix == ".bvh":
        return read_bvh(p, **kwargs)
    raise ValueError(f"cannot read motion capture {p}: suffix {p.suffix!r}; supported: .amc "
                     f"(with its .asf), .bvh.")
