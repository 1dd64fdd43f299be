"""Naturalness figures of a motion from its joint positions (DESIGN §9, "Naturalness").

The same code measures CMU clips, corpus sequences and generated motions. Inputs are joint
centres (for ASF/AMC a bone's end is its child joint, for BVH a joint's origin; for a body model
its joints), as ``(T, J, 3)`` numpy arrays or tensors, world frame, **+z up, meters**, at any frame
rate ``fps``; a ``roles`` mapping names the points (:data:`ROLES`) by index into ``J``:

- ``pelvis``, ``left_hip``/``right_hip``, ``left_knee``/``right_knee``, ``left_ankle``/
  ``right_ankle``, ``left_toe``/``right_toe`` (ball or tip of the foot), ``neck_base``,
  ``left_wrist``/``right_wrist``; optionally ``left_eye``/``right_eye`` (head roll) and ``head``.

Axes per frame: ``l`` is the horizontal unit axis from the right hip joint to the left one; the
facing axis ``f = l x z`` (horizontal, forward: for a body facing -y with its left at +x, f = -y).

Definitions (thresholds are the module constants, each a keyword argument where it applies):

- **walking frames**: the pelvis's horizontal speed, measured as its displacement over a centred
  window of :data:`SPEED_WINDOW` seconds (shortened at the ends), exceeds :data:`WALK_SPEED`.
- **stance width**: ``|(left ankle - right ankle) . l|`` per frame; summary: median over the
  walking frames (and the value at a given frame, e.g. the grasp frame).
- **knee angle**: the hip-knee-ankle angle, 180 deg straight; **peak swing flexion** = 180 deg
  minus its minimum over the walking frames (both knees; all frames when none walks).
- **trunk lean**: the angle of pelvis -> neck base from vertical, along ``l`` (lateral, positive
  towards the left) and along ``f`` (forward, positive forwards); summary: median of the absolute
  angle over the walking frames (all frames when none walks). The pelvis end is the midpoint of
  the hip joints, not the ``pelvis`` point: skeletons put their root joint anywhere from the hip
  joints' height (Anny) to 10 cm above them (CMU ASF), which alone tilts the line by degrees.
- **head roll**: the angle of the eye line (left eye - right eye) from horizontal, positive when
  the left eye is higher; summary as for the lean.
- **foot strikes**: a foot's (the mean of its ankle and toe) horizontal speed, by central
  differences, rises above :data:`SWING_SPEED` (swing) and then falls below
  :data:`STANCE_SPEED`: the frame where it falls is a strike. A foot is *in stance* from the
  start (until its speed first rises above :data:`SWING_SPEED`) and from each strike until its
  next swing. **alternation** = share of consecutive strikes (both feet, in time order) made by
  alternating feet; **cadence** = strikes per minute between the first and last strike inside
  the walking frames; **double support** = share of walking frames with both feet in stance.
- **walking speed**: mean pelvis speed (as above) over the walking frames.
- **arm swing**: per wrist, the range of ``(wrist - pelvis) . f`` over the walking frames (5th to
  95th percentile, robust to a turn or a stop); the mean of both wrists.
- **foot sliding**: the paper's metric (:func:`goalgrasp.metrics.ground.foot_sliding`) on the
  foot points (ankle and toe joints of a skeleton, or sole vertices). **Stance sliding** is
  the same for one foot's points over the transitions where that foot is in stance at both
  frames (moved more than :data:`SLIDE_THRESHOLD`).

Figures that cannot be measured (no walking frames, fewer than two strikes, no eyes) are NaN.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from goalgrasp.metrics import gait
from goalgrasp.metrics.gait import WALK_SPEED
from goalgrasp.metrics.ground import foot_sliding, resample_to_30fps

__all__ = [
    "ROLES",
    "REQUIRED_ROLES",
    "WALK_SPEED",
    "SPEED_WINDOW",
    "SWING_SPEED",
    "STANCE_SPEED",
    "SLIDE_THRESHOLD",
    "FootStrike",
    "lateral_axis",
    "facing_axis",
    "pelvis_speed",
    "walking_frames",
    "stance_width",
    "knee_angles",
    "trunk_lean",
    "head_roll",
    "foot_speeds",
    "foot_strikes",
    "alternation",
    "arm_swing",
    "stance_sliding",
    "naturalness_figures",
]

ROLES = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
         "right_ankle", "left_toe", "right_toe", "neck_base", "left_eye", "right_eye", "head",
         "left_wrist", "right_wrist")
"""Role names a ``roles`` mapping may hold (name -> point index)."""
REQUIRED_ROLES = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
                  "right_ankle", "left_toe", "right_toe", "neck_base", "left_wrist",
                  "right_wrist")
"""Roles :func:`naturalness_figures` needs (the eyes and head are optional)."""
SPEED_WINDOW = 0.5
"""Seconds of the centred window over which the pelvis speed is measured (averages the sway
within a step)."""
SWING_SPEED = 0.5
"""Foot horizontal speed (m/s) above which a foot swings."""
STANCE_SPEED = 0.15
"""Foot horizontal speed (m/s) below which a swinging foot has struck the ground."""
SLIDE_THRESHOLD = 0.01
"""Meters the lowest point may move between two frames at 30 fps before the frame slides."""

ArrayLike = np.ndarray | torch.Tensor
_SIDES = ("left", "right")


@dataclass(frozen=True)
class FootStrike:
    """One foot strike: ``frame`` (where the foot's speed falls below :data:`STANCE_SPEED`) and
    ``side`` ("left" or "right")."""

    frame: int
    side: str


# --- input checks ------------------------------------------------------------------------------
def _positions(positions: ArrayLike, name: str = "positions") -> np.ndarray:
    if isinstance(positions, torch.Tensor):
        positions = positions.detach().cpu().numpy()
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] < 2:
        raise ValueError(f"{name} must have shape (T, J, 3) with T >= 2, got {p.shape}.")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} holds NaN or infinite values; pass finite positions.")
    return p


def _role(roles: Mapping[str, int], name: str, count: int) -> int:
    if name not in roles:
        raise ValueError(f"roles lacks {name!r}; given {sorted(roles)}, needed {REQUIRED_ROLES}.")
    index = int(roles[name])
    if not 0 <= index < count:
        raise ValueError(f"role {name!r} -> {index} is outside the {count} points.")
    return index


def _point(p: np.ndarray, roles: Mapping[str, int], name: str) -> np.ndarray:
    return p[:, _role(roles, name, p.shape[1])]


def _check_fps(fps: float) -> None:
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _median_abs(x: np.ndarray, mask: np.ndarray) -> float:
    part = x[mask] if mask.any() else x
    return float(np.median(np.abs(part)))


# --- axes and speeds ---------------------------------------------------------------------------
def lateral_axis(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T, 3) horizontal unit axis from the right hip joint to the left one, ``l``."""
    p = _positions(positions)
    d = _point(p, roles, "left_hip") - _point(p, roles, "right_hip")
    d[:, 2] = 0.0
    return _unit(d)


def facing_axis(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T, 3) horizontal unit facing axis ``f = l x z`` (forward)."""
    lat = lateral_axis(positions, roles)
    return np.stack([lat[:, 1], -lat[:, 0], np.zeros(len(lat))], axis=-1)


def pelvis_speed(positions: ArrayLike, roles: Mapping[str, int], fps: float,
                 window: float = SPEED_WINDOW) -> np.ndarray:
    """(T,) pelvis horizontal speed, m/s: displacement over a centred ``window`` (seconds;
    :func:`goalgrasp.metrics.gait.walking_frames`)."""
    return gait.walking_frames(_point(_positions(positions), roles, "pelvis"), fps,
                               window=window)[1]


def walking_frames(positions: ArrayLike, roles: Mapping[str, int], fps: float,
                   threshold: float = WALK_SPEED, window: float = SPEED_WINDOW) -> np.ndarray:
    """(T,) bool: frames whose pelvis speed (:func:`pelvis_speed`) exceeds ``threshold`` m/s."""
    return gait.walking_frames(_point(_positions(positions), roles, "pelvis"), fps, threshold,
                               window)[0]


# --- posture -----------------------------------------------------------------------------------
def stance_width(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T,) ``|(left ankle - right ankle) . l|`` per frame, meters."""
    p = _positions(positions)
    d = _point(p, roles, "left_ankle") - _point(p, roles, "right_ankle")
    return np.abs((d * lateral_axis(p, roles)).sum(-1))


def knee_angles(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T, 2) hip-knee-ankle angles of the left and right knee, degrees (180 = straight)."""
    p = _positions(positions)
    out = []
    for side in _SIDES:
        knee = _point(p, roles, f"{side}_knee")
        a = _point(p, roles, f"{side}_hip") - knee
        b = _point(p, roles, f"{side}_ankle") - knee
        out.append(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), (a * b).sum(-1)))
    return np.degrees(np.stack(out, axis=-1))


def _hip_centre(p: np.ndarray, roles: Mapping[str, int]) -> np.ndarray:
    return 0.5 * (_point(p, roles, "left_hip") + _point(p, roles, "right_hip"))


def trunk_lean(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T, 2) lateral (towards the left, along ``l``) and forward (along ``f``) angles of
    pelvis centre (the hip joints' midpoint) -> neck base from vertical, degrees."""
    p = _positions(positions)
    v = _point(p, roles, "neck_base") - _hip_centre(p, roles)
    lat, fwd = lateral_axis(p, roles), facing_axis(p, roles)
    up = v[:, 2]
    return np.degrees(np.stack([np.arctan2((v * lat).sum(-1), up),
                              np.arctan2((v * fwd).sum(-1), up)], axis=-1))


def head_roll(positions: ArrayLike, roles: Mapping[str, int]) -> np.ndarray:
    """(T,) angle of the eye line (left eye - right eye) from horizontal, degrees, positive when
    the left eye is higher."""
    p = _positions(positions)
    e = _point(p, roles, "left_eye") - _point(p, roles, "right_eye")
    return np.degrees(np.arctan2(e[:, 2], np.linalg.norm(e[:, :2], axis=-1)))


# --- feet --------------------------------------------------------------------------------------
def foot_speeds(positions: ArrayLike, roles: Mapping[str, int], fps: float) -> np.ndarray:
    """(T, 2) horizontal speeds (m/s, central differences) of the left and right foot points,
    each the mean of the ankle and the toe."""
    _check_fps(fps)
    p = _positions(positions)
    out = []
    for side in _SIDES:
        foot = 0.5 * (_point(p, roles, f"{side}_ankle") + _point(p, roles, f"{side}_toe"))
        out.append(np.linalg.norm(np.gradient(foot[:, :2], axis=0), axis=-1) * fps)
    return np.stack(out, axis=-1)


def foot_strikes(positions: ArrayLike, roles: Mapping[str, int], fps: float,
                 swing: float = SWING_SPEED,
                 stance: float = STANCE_SPEED) -> tuple[list[FootStrike], np.ndarray]:
    """Foot strikes and per-frame stance of both feet (module docstring, "foot strikes").

    Args:
        positions: (T, J, 3) joint positions, meters, z up.
        roles: role -> point index (ankles and toes used).
        fps: frames per second.
        swing: m/s a foot's speed must exceed to swing.
        stance: m/s below which a swinging foot strikes.
    Returns:
        ``(strikes, in_stance)``: strikes sorted by frame (left before right on a tie) and
        (T, 2) bool stance of the left and right foot.
    """
    if not 0 < stance < swing:
        raise ValueError(f"need 0 < stance < swing speeds, got stance={stance}, swing={swing}.")
    speeds = foot_speeds(positions, roles, fps)
    strikes: list[FootStrike] = []
    in_stance = np.zeros(speeds.shape, dtype=bool)
    for k, side in enumerate(_SIDES):
        planted = True
        for t, v in enumerate(speeds[:, k]):
            if planted and v > swing:
                planted = False
            elif not planted and v < stance:
                planted = True
                strikes.append(FootStrike(t, side))
            in_stance[t, k] = planted
    strikes.sort(key=lambda s: (s.frame, s.side))
    return strikes, in_stance


def alternation(strikes: list[FootStrike]) -> float:
    """Share of consecutive strikes made by alternating feet (NaN with fewer than 2)."""
    if len(strikes) < 2:
        return float("nan")
    pairs = zip(strikes[:-1], strikes[1:], strict=True)
    return float(np.mean([a.side != b.side for a, b in pairs]))


def arm_swing(positions: ArrayLike, roles: Mapping[str, int],
              frames: np.ndarray | None = None) -> np.ndarray:
    """(2,) forward-backward range (5th to 95th percentile) of each wrist relative to the pelvis
    along ``f`` over ``frames`` ((T,) bool; None: all), meters (left, right)."""
    p = _positions(positions)
    mask = np.ones(len(p), dtype=bool) if frames is None else np.asarray(frames, dtype=bool)
    if mask.shape != (len(p),):
        raise ValueError(f"frames must have shape ({len(p)},), got {mask.shape}.")
    if not mask.any():
        return np.full(2, np.nan)
    fwd = facing_axis(p, roles)
    pelvis = _point(p, roles, "pelvis")
    out = []
    for side in _SIDES:
        x = ((_point(p, roles, f"{side}_wrist") - pelvis) * fwd).sum(-1)[mask]
        out.append(np.percentile(x, 95) - np.percentile(x, 5))
    return np.asarray(out)


def stance_sliding(points: ArrayLike, in_stance: ArrayLike, fps: float,
                   threshold: float = SLIDE_THRESHOLD) -> float:
    """Sliding of one planted foot, percent: over the transitions t -> t+1 (at 30 fps) where the
    foot is in stance at both frames, the share in which its lowest point at t moves more than
    ``threshold``. NaN without such a transition.

    Args:
        points: (T, P, 3) the foot's points (its sole vertices, or ankle and toe), meters.
        in_stance: (T,) bool stance (contact) flags of the foot.
        fps: frame rate of both (resampled to 30 fps when different: nearest frame for the flags).
        threshold: meters (1 cm).
    """
    _check_fps(fps)
    p = _positions(points, "points")
    flags = np.asarray(in_stance.detach().cpu().numpy() if isinstance(in_stance, torch.Tensor)
                       else in_stance, dtype=bool)
    if flags.shape != (len(p),):
        raise ValueError(f"in_stance must have shape ({len(p)},), got {flags.shape}.")
    p = resample_to_30fps(p, fps)
    src = np.rint(np.arange(len(p)) * fps / 30.0).astype(np.int64).clip(0, len(flags) - 1)
    flags = flags[src]
    t = np.flatnonzero(flags[:-1] & flags[1:])
    if len(t) == 0:
        return float("nan")
    lowest = p[t, :, 2].argmin(axis=1)
    moved = np.linalg.norm(p[t + 1, lowest] - p[t, lowest], axis=-1)
    return float(100.0 * (moved > threshold).mean())


# --- all figures -------------------------------------------------------------------------------
def naturalness_figures(positions: ArrayLike, roles: Mapping[str, int], fps: float,
                        frame: int | None = None,
                        lowest: ArrayLike | None = None) -> dict[str, float]:
    """Every naturalness figure of one motion (module docstring).

    Args:
        positions: (T, J, 3) joint positions, meters, z up, T >= 2.
        roles: role -> point index (:data:`REQUIRED_ROLES`; eyes optional).
        fps: frames per second.
        frame: optional frame (e.g. the grasp frame) at which the stance width is also given.
        lowest: optional (T, P, 3) points for foot sliding and the lowest point (foot joints,
            body vertices); default: the ankles and toes of ``positions``.
    Returns:
        ``stance_width_m`` (median, walking), ``stance_width_at_frame_m`` (NaN without
        ``frame``), ``min_knee_angle_deg``, ``peak_knee_flexion_deg``,
        ``trunk_lateral_lean_deg``, ``trunk_forward_lean_deg``, ``head_roll_deg``,
        ``n_strikes``, ``alternation``, ``cadence_steps_min``, ``double_support_share``,
        ``walk_speed_m_s``, ``walk_duration_s``, ``arm_swing_m``, ``foot_sliding_pct``,
        ``lowest_m`` (the lowest height of ``lowest`` over the motion).
    """
    p = _positions(positions)
    for name in REQUIRED_ROLES:
        _role(roles, name, p.shape[1])
    nan = float("nan")
    walking = walking_frames(p, roles, fps)
    any_walk = bool(walking.any())
    speed = pelvis_speed(p, roles, fps)
    width = stance_width(p, roles)
    knees = knee_angles(p, roles)
    lean = trunk_lean(p, roles)
    strikes, in_stance = foot_strikes(p, roles, fps)
    walk_strikes = [s for s in strikes if walking[s.frame]]
    cadence = nan
    if len(walk_strikes) >= 2 and walk_strikes[-1].frame > walk_strikes[0].frame:
        cadence = 60.0 * (len(walk_strikes) - 1) * fps / (walk_strikes[-1].frame
                                                          - walk_strikes[0].frame)
    roll = nan
    if "left_eye" in roles and "right_eye" in roles:
        roll = _median_abs(head_roll(p, roles), walking)
    if frame is not None and not 0 <= frame < len(p):
        raise ValueError(f"frame must be in [0, {len(p) - 1}], got {frame}.")
    if lowest is None:
        feet = [_role(roles, f"{s}_{j}", p.shape[1]) for s in _SIDES for j in ("ankle", "toe")]
        low = p[:, feet]
    else:
        low = _positions(lowest, "lowest")
        if len(low) != len(p):
            raise ValueError(f"lowest must have {len(p)} frames like positions, got {len(low)}.")
    knee_part = knees[walking] if any_walk else knees
    return {
        "stance_width_m": float(np.median(width[walking])) if any_walk else nan,
        "stance_width_at_frame_m": float(width[frame]) if frame is not None else nan,
        "min_knee_angle_deg": float(knee_part.min()),
        "peak_knee_flexion_deg": float(180.0 - knee_part.min()),
        "trunk_lateral_lean_deg": _median_abs(lean[:, 0], walking),
        "trunk_forward_lean_deg": _median_abs(lean[:, 1], walking),
        "head_roll_deg": roll,
        "n_strikes": float(len(strikes)),
        "alternation": alternation(strikes),
        "cadence_steps_min": float(cadence),
        "double_support_share": (float(in_stance[walking].all(axis=1).mean()) if any_walk
                                 else nan),
        "walk_speed_m_s": float(speed[walking].mean()) if any_walk else nan,
        "walk_duration_s": float(walking.sum() / fps),
        "arm_swing_m": float(np.mean(arm_swing(p, roles, walking))) if any_walk else nan,
        "foot_sliding_pct": foot_sliding(low, fps),
        "lowest_m": float(low[..., 2].min()),
    }
