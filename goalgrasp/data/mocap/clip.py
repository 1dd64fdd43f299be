"""A motion-capture clip as world joint positions: the clip type, joint roles, the ground.

Conventions of every clip (DESIGN §2): right-handed world, **+z up**,
**meters**, ground at z = 0. The CMU files are y-up; the readers turn them z-up with the proper
rotation ``(x, y, z) -> (x, -z, y)`` (a +90° turn about x, determinant +1, so handedness is
kept). CMU subjects in their rest pose face +z with their left at +x, so after the turn they face
-y with their left at +x: the same canonical frame as the body models (``goalgrasp.body``).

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
0.1-0.4 m), so gait measurements use local, not absolute, heights (``goalgrasp.metrics.gait``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CMU_UNIT_M",
    "CMU_BVH_SCALE",
    "Y_UP_TO_Z_UP",
    "LEG_SHARE_OF_STATURE",
    "ROLE_NAMES",
    "ROLE_ALIASES",
    "FOOT_ROLES",
    "MocapClip",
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

ROLE_ALIASES: dict[str, tuple[str, ...]] = {
    "pelvis": ("root", "hips", "pelvis", "hip"),
    "left_hip": ("lthigh", "lfemur", "lefthip", "leftupleg", "l_hip"),
    "right_hip": ("rthigh", "rfemur", "righthip", "rightupleg", "r_hip"),
    "left_knee": ("lshin", "ltibia", "leftknee", "leftleg", "l_knee"),
    "right_knee": ("rshin", "rtibia", "rightknee", "rightleg", "r_knee"),
    "left_ankle": ("lfoot", "leftankle", "leftfoot", "lankle", "l_ankle"),
    "right_ankle": ("rfoot", "rightankle", "rightfoot", "rankle", "r_ankle"),
    "left_toe": ("ltoes", "lefttoe", "lefttoebase", "ltoe", "l_toe", "lfoot_end"),
    "right_toe": ("rtoes", "righttoe", "righttoebase", "rtoe", "r_toe", "rfoot_end"),
    "left_toe_end": ("ltoes_end", "lefttoe_end", "lefttoebase_end", "ltoe_end"),
    "right_toe_end": ("rtoes_end", "righttoe_end", "righttoebase_end", "rtoe_end"),
    "neck_base": ("lowerneck", "neck"),
    "head": ("head",),
    "left_eye": ("lefteye", "leye"),
    "right_eye": ("righteye", "reye"),
    "left_shoulder": ("lshldr", "lhumerus", "leftshoulder", "leftarm"),
    "right_shoulder": ("rshldr", "rhumerus", "rightshoulder", "rightarm"),
    "left_elbow": ("lforearm", "lradius", "leftelbow", "leftforearm"),
    "right_elbow": ("rforearm", "rradius", "rightelbow", "rightforearm"),
    "left_wrist": ("lwrist", "leftwrist", "lhand", "lefthand", "l_wrist"),
    "right_wrist": ("rwrist", "rightwrist", "rhand", "righthand", "r_wrist"),
}
"""Lower-case joint names recognised for each role, the first present wins: the one table for
the readers (``MocapClip.roles``), retargeting and the naturalness figures
(:func:`goalgrasp.data.mocap.skeleton.skeleton_roles`). It covers the three CMU skeletons of
``shared/data/mocap``: ASF/AMC (a point is the *start* of a bone: ``lfemur`` hip, ``ltibia``
knee, ``lfoot`` ankle, ``ltoes`` ball of the foot, ``lowerneck`` neck base, ``lhumerus``
shoulder, ``lradius`` elbow, ``lwrist`` wrist, whose ``lhand`` is the hand's start, hence
``lwrist`` before ``lhand``), the "Daz-friendly" BVH (``lThigh``, ``lShin``, ``lFoot``, the
toe tip ``lFoot_end`` as the toe, ``neck``, ``leftEye``, ``lShldr``, ``lForeArm``, ``lHand``
the wrist) and the "3ds Max friendly" BVH (``LeftHip``, ``LeftKnee``, ``LeftAnkle``,
``LeftToe``, ``lowerneck`` before its ``Neck``, ``LeftShoulder``, ``LeftElbow``, ``LeftWrist``
before its ``lhand``)."""
ROLE_NAMES = tuple(ROLE_ALIASES)
"""Every role a clip's points may play (the keys of :data:`ROLE_ALIASES`)."""

FOOT_ROLES = ("left_ankle", "left_toe", "left_toe_end", "right_ankle", "right_toe",
               "right_toe_end")
"""The foot roles (ankles, toes, toe tips of both feet), for the ground and foot sliding."""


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
        found = [self.roles[r] for r in FOOT_ROLES if r in self.roles]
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

