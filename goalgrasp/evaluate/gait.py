"""Gait and reach measurements from plain arrays, the same code for mocap and generated motion.

Conventions (DESIGN §2): world +z up, meters, seconds; inputs are numpy arrays or tensors at any
frame rate ``fps`` (figures are rates and distances, so they do not depend on it, except the
foot-sliding metric, which is defined at 30 fps and resamples). What to pass:

- CMU clips (``goalgrasp.data.mocap.MocapClip``): pelvis = the root joint, each foot = the mean
  of its ankle and toe (ball) joints, lowest points = the foot joints (ankles, toes, toe tips);
  :func:`clip_gait_figures` does that.
- Body-model motions (corpus, generated): pelvis = the root joint (``output.joints[:, 0]``),
  each foot = the mean of its sole vertices (``body.regions.left_sole`` / ``right_sole``) or of
  its ankle and toe joints, lowest points = the body vertices (e.g. ``body.regions.body_sample``
  or the whole mesh).

Definitions (the thresholds are the module constants below, each a keyword argument):

- **Foot contact** (:func:`foot_contacts`): the foot is within :data:`CONTACT_HEIGHT` of its
  *local floor* (the running minimum of its height over :data:`FLOOR_WINDOW` seconds, so a tilted
  capture floor or uneven terrain does not matter) and its horizontal speed is below
  :data:`CONTACT_SPEED`; contact gaps shorter than :data:`MIN_SWING` are filled (no foot swings
  that fast: a re-planted or pivoting foot), then contact runs shorter than :data:`MIN_CONTACT`
  are dropped.
- **Footfall**: a contact onset (a run that starts after the first frame); its position is the
  foot's median horizontal position over the run. **Step**: two consecutive footfalls (in time,
  both feet together) of opposite feet, at least :data:`MIN_STEP` apart; its length is the
  distance between their positions along the direction of travel (the pelvis's horizontal
  displacement between the two onsets), its duration the time between the onsets.
  **Stride**: two consecutive footfalls of one foot.
- **Walking part** (:func:`walking_frames`): the frames whose pelvis horizontal speed, measured
  as displacement over a centred :data:`SPEED_WINDOW` (1 s, which averages out the sway within
  a stride), exceeds :data:`WALK_SPEED`.
- **Gait figures** (:func:`gait_figures`): walking speed = mean of that pelvis speed over the
  walking part; step length = median and cadence = 60 / interquartile mean step duration (the
  mean of the durations between their 25th and 75th percentiles: robust to pauses, and not
  quantised to whole frames as a median is) over the steps whose two onsets lie in the
  walking part; pelvis vertical range = median over strides lying in the walking part of the
  peak-to-peak pelvis height after removing the straight line between the stride's two ends
  (for tilted floors and slopes); number of steps = all footfalls of the clip; foot sliding =
  ``goalgrasp.evaluate.metrics.foot_sliding`` on the lowest points (DESIGN §9).
- **Reach** (:func:`reach_timing`): within the last :data:`REACH_MAX_DURATION` seconds before
  the grasp frame, the peak of the hand's speed (relative to the pelvis when given, which
  removes the walk; smoothed over :data:`SMOOTH_SECONDS`); the reach starts at the last frame
  before the peak whose speed is below :data:`REACH_ONSET` times the peak (where the hand speed
  last rises above that threshold). Times are normalised: 0 at the start, 1 at the grasp.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.ndimage import minimum_filter1d, uniform_filter1d

from goalgrasp.data.mocap import MocapClip, load_mocap
from goalgrasp.evaluate.metrics import foot_sliding

__all__ = [
    "CONTACT_HEIGHT",
    "CONTACT_SPEED",
    "FLOOR_WINDOW",
    "MIN_CONTACT",
    "MIN_SWING",
    "MIN_STEP",
    "WALK_SPEED",
    "SPEED_WINDOW",
    "SMOOTH_SECONDS",
    "REACH_ONSET",
    "REACH_MAX_DURATION",
    "HUMAN_REACH_REFERENCE",
    "HUMAN_GAIT_REFERENCE",
    "CMU_WALKS",
    "CMU_UNEVEN",
    "Footfall",
    "Step",
    "Reach",
    "horizontal_speed",
    "foot_contacts",
    "footfalls",
    "steps",
    "walking_frames",
    "gait_figures",
    "reach_timing",
    "aperture_timing",
    "clip_gait_figures",
    "cmu_reference",
]

CONTACT_HEIGHT = 0.05
"""Meters above the foot's local floor within which a foot may be in contact."""
CONTACT_SPEED = 0.3
"""Horizontal foot speed (m/s) below which a foot may be in contact."""
FLOOR_WINDOW = 1.5
"""Seconds over which the running minimum of the foot height gives its local floor (longer
than a stride, about 1.1 s, so every window holds a stance)."""
MIN_CONTACT = 0.1
"""Seconds: contact runs shorter than this are dropped."""
MIN_SWING = 0.2
"""Seconds: contact gaps shorter than this are filled (a walking swing lasts 0.3-0.5 s)."""
MIN_STEP = 0.2
"""Seconds: opposite-foot footfalls closer than this are no step (both feet re-planted)."""
WALK_SPEED = 0.2
"""Pelvis horizontal speed (m/s, over :data:`SPEED_WINDOW`) above which a frame is walking
(quiet standing sways below 0.05 m/s, but bending over moves the pelvis at up to 0.25 m/s,
CMU 02_06; CMU 131_02's slow stylised walk moves at 0.2-0.4 m/s)."""
SPEED_WINDOW = 1.0
"""Seconds of the centred window over which the pelvis speed is measured."""
SMOOTH_SECONDS = 0.1
"""Moving-average window (seconds) applied to hand speed and aperture before the peaks."""
REACH_ONSET = 0.05
"""Share of the peak hand speed below which the hand is at rest before a reach (5 %, the usual
movement-onset criterion; a minimum-jerk reach then peaks at 0.47 instead of 0.5)."""
REACH_MAX_DURATION = 2.0
"""Seconds before the grasp frame searched for the reach's speed peak."""

HUMAN_REACH_REFERENCE = {
    "peak_speed_time": (0.30, 0.40),
    "peak_aperture_time": (0.60, 0.70),
    "source": "Jeannerod, 'The timing of natural prehension movements', J. Motor Behavior 16(3), "
              "1984: peak wrist velocity at about 30-40 % and peak grip aperture at about "
              "60-70 % of the reach duration",
}
"""Normalised times (0 = reach start, 1 = grasp) of human reaches, for reports."""
HUMAN_GAIT_REFERENCE = {
    "walk_speed_m_s": (1.2, 1.5),
    "cadence_steps_min": (100.0, 125.0),
    "step_length_m": (0.6, 0.8),
    "pelvis_vertical_range_m": (0.02, 0.05),
    "source": "typical adult free walking, Perry & Burnfield, 'Gait Analysis' (2010), and "
              "Winter, 'Biomechanics and Motor Control of Human Movement' (2009)",
}
"""Typical ranges of healthy adult free walking, for reports (the CMU clips are the measured
reference, :func:`cmu_reference`)."""
CMU_WALKS = ("02_01.amc", "02_02.amc", "03_01.amc", "03_02.amc", "131_01.bvh", "131_02.bvh")
"""The CMU clips of walking in ``shared/data/mocap/cmu`` (``02_06`` bends and lifts: no walk)."""
CMU_UNEVEN = ("03_01", "03_02")
"""CMU walks on uneven terrain (subject 3's feet stand on levels up to 0.4 m apart): their pelvis
vertical range measures the terrain, not the gait, so ``median_level`` leaves them out."""

ArrayLike = np.ndarray | torch.Tensor


@dataclass(frozen=True)
class Footfall:
    """A contact onset: ``frame`` (first contact frame), ``end`` (last contact frame), ``side``
    ("left" or "right"), ``position`` (2,) median horizontal foot position during the contact,
    meters."""

    frame: int
    end: int
    side: str
    position: np.ndarray


@dataclass(frozen=True)
class Step:
    """Two consecutive opposite-foot footfalls: onset frames ``start`` -> ``end``, ``length``
    (meters along the direction of travel) and ``duration`` (seconds)."""

    start: int
    end: int
    length: float
    duration: float


@dataclass(frozen=True)
class Reach:
    """A reach: frames ``start``, ``peak`` (hand speed peak), ``end`` (grasp); ``peak_time``
    = (peak - start) / (end - start) in [0, 1]; ``duration`` in seconds; ``peak_speed`` m/s."""

    start: int
    peak: int
    end: int
    peak_time: float
    duration: float
    peak_speed: float


# --- helpers ----------------------------------------------------------------------------------
def _array(name: str, x: ArrayLike, shape: tuple[int | str, ...]) -> np.ndarray:
    """Float64 array of ``shape`` (an int: that size; a str: any size, named in the message)."""
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != len(shape) or any(isinstance(s, int) and g != s
                                   for g, s in zip(a.shape, shape, strict=True)):
        readable = "(" + ", ".join(str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {readable}, got {a.shape}.")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds NaN or infinite values; pass finite positions.")
    return a


def _check_fps(fps: float) -> None:
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}.")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) inclusive index pairs of the True runs of a 1-D bool array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _frames(seconds: float, fps: float) -> int:
    return max(1, int(round(seconds * fps)))


def _interquartile_mean(values: list[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    low, high = np.percentile(v, 25, method="lower"), np.percentile(v, 75, method="higher")
    return float(v[(v >= low) & (v <= high)].mean())


def _smooth(x: np.ndarray, fps: float, seconds: float) -> np.ndarray:
    size = _frames(seconds, fps)
    return uniform_filter1d(x, size, mode="nearest") if size > 1 else x


def horizontal_speed(points: ArrayLike, fps: float) -> np.ndarray:
    """Horizontal (x, y) speed per frame by central differences.

    Args:
        points: (T, 3) positions, meters, T >= 2.
        fps: frames per second.
    Returns:
        (T,) speeds, m/s.
    """
    _check_fps(fps)
    p = _array("points", points, ("T", 3))
    if p.shape[0] < 2:
        raise ValueError(f"points need at least 2 frames for a speed, got {p.shape[0]}.")
    return np.linalg.norm(np.gradient(p[:, :2], axis=0), axis=-1) * fps


# --- contacts, footfalls, steps -----------------------------------------------------------------
def foot_contacts(foot: ArrayLike, fps: float, height: float = CONTACT_HEIGHT,
                  speed: float = CONTACT_SPEED, floor_window: float = FLOOR_WINDOW,
                  min_duration: float = MIN_CONTACT,
                  min_swing: float = MIN_SWING) -> np.ndarray:
    """Per-frame ground contact of one foot (module docstring: "Foot contact").

    Args:
        foot: (T, 3) foot point, meters, z up.
        fps: frames per second.
        height: meters above the local floor.
        speed: horizontal speed, m/s.
        floor_window: seconds of the running minimum giving the local floor.
        min_duration: seconds; shorter contact runs are dropped.
        min_swing: seconds; shorter gaps between contacts are filled (before the drop).
    Returns:
        (T,) bool, True where the foot is in contact.
    """
    p = _array("foot", foot, ("T", 3))
    v = horizontal_speed(p, fps)
    z = p[:, 2]
    floor = minimum_filter1d(z, 2 * (_frames(floor_window, fps) // 2) + 1, mode="nearest")
    contact = (z - floor < height) & (v < speed)
    for a, b in _runs(~contact):
        if a > 0 and b < len(contact) - 1 and b - a + 1 < _frames(min_swing, fps):
            contact[a:b + 1] = True
    shortest = _frames(min_duration, fps)
    for a, b in _runs(contact):
        if b - a + 1 < shortest:
            contact[a:b + 1] = False
    return contact


def footfalls(left_contact: ArrayLike, right_contact: ArrayLike, left_foot: ArrayLike,
              right_foot: ArrayLike) -> list[Footfall]:
    """Contact onsets of both feet, in time order.

    Args:
        left_contact, right_contact: (T,) bool contacts (:func:`foot_contacts`).
        left_foot, right_foot: (T, 3) foot points, meters.
    Returns:
        Footfalls sorted by frame (a contact already under way at frame 0 is not an onset).
    """
    found = []
    for side, contact, foot in (("left", left_contact, left_foot),
                                ("right", right_contact, right_foot)):
        c = np.asarray(contact, dtype=bool)
        p = _array(f"{side}_foot", foot, (len(c), 3))
        for a, b in _runs(c):
            if a > 0:
                found.append(Footfall(a, b, side, np.median(p[a:b + 1, :2], axis=0)))
    return sorted(found, key=lambda f: (f.frame, f.side))


def steps(falls: list[Footfall], fps: float, pelvis: ArrayLike | None = None,
          min_duration: float = MIN_STEP) -> list[Step]:
    """Steps between consecutive opposite-foot footfalls.

    Args:
        falls: footfalls in time order (:func:`footfalls`).
        fps: frames per second.
        pelvis: optional (T, 3) pelvis positions: lengths are then measured along its horizontal
            displacement between the two onsets (when it moved more than 1 cm); without it they
            are the full horizontal distance.
        min_duration: seconds; closer footfalls are no step.
    Returns:
        One :class:`Step` per consecutive pair of footfalls with different feet at least
        ``min_duration`` apart.
    """
    _check_fps(fps)
    p = None if pelvis is None else _array("pelvis", pelvis, ("T", 3))
    out = []
    for a, b in zip(falls[:-1], falls[1:], strict=True):
        if a.side == b.side or (b.frame - a.frame) / fps < min_duration:
            continue
        delta = b.position - a.position
        length = float(np.linalg.norm(delta))
        if p is not None:
            travel = p[min(b.frame, len(p) - 1), :2] - p[min(a.frame, len(p) - 1), :2]
            if np.linalg.norm(travel) > 0.01:
                length = float(abs(delta @ travel) / np.linalg.norm(travel))
        out.append(Step(a.frame, b.frame, length, (b.frame - a.frame) / fps))
    return out


def walking_frames(pelvis: ArrayLike, fps: float, threshold: float = WALK_SPEED,
                   window: float = SPEED_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """The walking part of a motion (module docstring: "Walking part").

    Args:
        pelvis: (T, 3) pelvis positions, meters.
        fps: frames per second.
        threshold: m/s.
        window: seconds of the centred displacement window (shortened at the ends).
    Returns:
        ``(walking, speed)``: (T,) bool walking frames and (T,) pelvis speeds, m/s.
    """
    _check_fps(fps)
    p = _array("pelvis", pelvis, ("T", 3))
    t_count = p.shape[0]
    if t_count < 2:
        raise ValueError(f"pelvis needs at least 2 frames, got {t_count}.")
    half = max(1, _frames(window, fps) // 2)
    idx = np.arange(t_count)
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half, t_count - 1)
    speed = np.linalg.norm(p[hi, :2] - p[lo, :2], axis=-1) * fps / (hi - lo)
    return speed > threshold, speed


def gait_figures(pelvis: ArrayLike, left_foot: ArrayLike, right_foot: ArrayLike, fps: float,
                 lowest: ArrayLike | None = None, **thresholds: float) -> dict[str, float]:
    """Gait figures of one motion (module docstring: "Gait figures").

    Args:
        pelvis: (T, 3) pelvis (root joint) positions, meters, z up.
        left_foot, right_foot: (T, 3) foot points, meters.
        fps: frames per second.
        lowest: optional (T, P, 3) points whose lowest per frame gives the foot-sliding metric
            (body vertices, or the foot joints of a skeleton).
        thresholds: overrides of :func:`foot_contacts` keywords (``height``, ``speed``,
            ``floor_window``, ``min_duration``, ``min_swing``).
    Returns:
        ``walk_speed_m_s``, ``step_length_m``, ``cadence_steps_min``,
        ``pelvis_vertical_range_m`` (NaN when nothing qualifies), ``n_steps`` (footfalls),
        ``n_measured_steps`` (steps in the walking part), ``walk_duration_s``,
        ``contact_share`` (share of walking frames with each foot down, mean of both feet) and
        ``foot_sliding_pct`` (NaN without ``lowest``).
    """
    p = _array("pelvis", pelvis, ("T", 3))
    t_count = p.shape[0]
    left = _array("left_foot", left_foot, (t_count, 3))
    right = _array("right_foot", right_foot, (t_count, 3))
    walking, speed = walking_frames(p, fps)
    contacts = {s: foot_contacts(f, fps, **thresholds) for s, f in (("left", left),
                                                                   ("right", right))}
    falls = footfalls(contacts["left"], contacts["right"], left, right)
    measured = [s for s in steps(falls, fps, p) if walking[s.start] and walking[s.end]]
    ranges = []
    for side in ("left", "right"):
        own = [f.frame for f in falls if f.side == side]
        for a, b in zip(own[:-1], own[1:], strict=True):
            if walking[a:b + 1].all():
                z = p[a:b + 1, 2] - np.linspace(p[a, 2], p[b, 2], b - a + 1)
                ranges.append(float(z.max() - z.min()))
    nan = float("nan")
    sliding = nan
    if lowest is not None:
        low = lowest.detach().cpu().numpy() if isinstance(lowest, torch.Tensor) else lowest
        sliding = foot_sliding(_array("lowest", low, (t_count, "P", 3)), fps)
    share = (np.mean([contacts[s][walking].mean() for s in contacts])
             if walking.any() else nan)
    return {
        "walk_speed_m_s": float(speed[walking].mean()) if walking.any() else nan,
        "step_length_m": float(np.median([s.length for s in measured])) if measured else nan,
        "cadence_steps_min": (float(60.0 / _interquartile_mean([s.duration for s in measured]))
                              if measured else nan),
        "pelvis_vertical_range_m": float(np.median(ranges)) if ranges else nan,
        "n_steps": float(len(falls)),
        "n_measured_steps": float(len(measured)),
        "walk_duration_s": float(walking.sum() / fps),
        "contact_share": float(share),
        "foot_sliding_pct": float(sliding),
    }


# --- reach ---------------------------------------------------------------------------------------
def reach_timing(hand: ArrayLike, fps: float, end_frame: int, pelvis: ArrayLike | None = None,
                 onset: float = REACH_ONSET,
                 max_duration: float = REACH_MAX_DURATION) -> Reach:
    """When the hand is fastest within the reach (module docstring: "Reach").

    Args:
        hand: (T, 3) hand (wrist) positions, meters.
        fps: frames per second.
        end_frame: the grasp frame (the reach's end), 1 <= end_frame < T.
        pelvis: optional (T, 3) pelvis positions; the speed is then of ``hand - pelvis``.
        onset: share of the peak speed that marks the start.
        max_duration: seconds before ``end_frame`` searched for the peak.
    Returns:
        :class:`Reach`; compare ``peak_time`` with ``HUMAN_REACH_REFERENCE["peak_speed_time"]``.
    """
    _check_fps(fps)
    h = _array("hand", hand, ("T", 3))
    t_count = h.shape[0]
    if not 1 <= end_frame < t_count:
        raise ValueError(f"end_frame must be in [1, {t_count - 1}] for {t_count} frames, got "
                         f"{end_frame}.")
    rel = h - _array("pelvis", pelvis, (t_count, 3)) if pelvis is not None else h
    speed = _smooth(np.linalg.norm(np.gradient(rel, axis=0), axis=-1) * fps, fps, SMOOTH_SECONDS)
    first = max(0, end_frame - _frames(max_duration, fps))
    peak = first + int(np.argmax(speed[first:end_frame + 1]))
    if peak >= end_frame:
        raise ValueError(f"the hand is fastest at the grasp frame {end_frame}, so no reach "
                         f"ends there; pass the frame where the hand arrives.")
    quiet = np.flatnonzero(speed[first:peak] < onset * speed[peak])
    start = first + int(quiet[-1]) if len(quiet) else first
    return Reach(start, peak, end_frame, (peak - start) / (end_frame - start),
                 (end_frame - start) / fps, float(speed[peak]))


def aperture_timing(aperture: ArrayLike, fps: float, start: int, end: int) -> float:
    """Normalised time of the peak grip aperture within a reach.

    Args:
        aperture: (T,) thumb-tip to index-tip distance per frame, meters.
        fps: frames per second (the aperture is smoothed over :data:`SMOOTH_SECONDS`).
        start, end: the reach's first and last frames (:class:`Reach`), start < end < T.
    Returns:
        (peak frame - start) / (end - start) in [0, 1]; compare with
        ``HUMAN_REACH_REFERENCE["peak_aperture_time"]``.
    """
    _check_fps(fps)
    a = _array("aperture", aperture, ("T",))
    if not 0 <= start < end < len(a):
        raise ValueError(f"need 0 <= start < end < {len(a)}, got start={start}, end={end}.")
    peak = start + int(np.argmax(_smooth(a, fps, SMOOTH_SECONDS)[start:end + 1]))
    return (peak - start) / (end - start)


# --- mocap references ---------------------------------------------------------------------------
def clip_gait_figures(clip: MocapClip, fps: float = 30.0) -> dict[str, float]:
    """:func:`gait_figures` of a ``goalgrasp.data.mocap.MocapClip`` resampled to ``fps``: pelvis
    = root, feet = ankle/toe means, lowest points = the foot joints."""
    c = clip.resample(fps)
    left, right = c.feet()
    return gait_figures(c.joint("pelvis"), left, right, c.fps, lowest=c.foot_points())


def cmu_reference(cmu_dir: str | Path, fps: float = 30.0,
                  clips: tuple[str, ...] = CMU_WALKS) -> dict[str, dict[str, float]]:
    """Gait figures of the CMU walking clips and their median, at ``fps``.

    Args:
        cmu_dir: folder of the CMU files (``shared/data/mocap/cmu``).
        fps: frame rate the clips are resampled to (30, the project's).
        clips: file names (:data:`CMU_WALKS`; ``02_06`` is a bend-and-lift, not a walk).
    Returns:
        ``{clip stem: figures, ..., "median": figures, "median_level": figures}``: the median
        over all clips and over those on level ground (not :data:`CMU_UNEVEN`); NaN figures
        are left out of the median of their key.
    """
    folder = Path(cmu_dir)
    if not folder.is_dir():
        raise FileNotFoundError(f"CMU folder not found: {folder}; pass shared/data/mocap/cmu.")
    table = {Path(name).stem: clip_gait_figures(load_mocap(folder / name), fps) for name in clips}
    level = [row for stem, row in table.items() if stem not in CMU_UNEVEN]
    table["median"] = _median(list(table.values()))
    table["median_level"] = _median(level)
    return table


def _median(rows: list[dict[str, float]]) -> dict[str, float]:
    out = {}
    for key in (rows[0] if rows else {}):
        values = np.array([row[key] for row in rows], dtype=np.float64)
        values = values[np.isfinite(values)]
        out[key] = float(np.median(values)) if len(values) else float("nan")
    return out
