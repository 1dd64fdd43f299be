"""Gait measurements from plain arrays, the same code for mocap and generated motion.

Conventions (DESIGN §2): world +z up, meters, seconds; inputs are numpy arrays or tensors at any
frame rate ``fps`` (figures are rates and distances, so they do not depend on it, except the
foot-sliding metric, which is defined at 30 fps and resamples). What to pass:

- CMU clips (``goalgrasp.data.mocap.MocapClip``): pelvis = the root joint, each foot = the mean
  of its ankle and toe (ball) joints, lowest points = the foot joints (ankles, toes, toe tips);
  ``goalgrasp.data.mocap.clip_gait_figures`` does that.
- Body-model motions (corpus, generated): pelvis = the root joint (``output.joints[:, 0]``),
  each foot = the mean of its sole vertices (``body.regions.left_sole`` / ``right_sole``) or of
  its ankle and toe joints, lowest points = the body vertices (e.g. ``body.regions.body_sample``
  or the whole mesh); :mod:`goalgrasp.metrics.body_figures` does that.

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
  :func:`goalgrasp.metrics.ground.foot_sliding` on the lowest points (DESIGN §9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import minimum_filter1d

from goalgrasp.metrics._arrays import ArrayLike, array64, check_fps, frames_of
from goalgrasp.metrics.ground import foot_sliding

__all__ = [
    "CONTACT_HEIGHT",
    "CONTACT_SPEED",
    "FLOOR_WINDOW",
    "MIN_CONTACT",
    "MIN_SWING",
    "MIN_STEP",
    "WALK_SPEED",
    "SPEED_WINDOW",
    "HUMAN_GAIT_REFERENCE",
    "Footfall",
    "Step",
    "horizontal_speed",
    "foot_contacts",
    "footfalls",
    "steps",
    "walking_frames",
    "gait_figures",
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
HUMAN_GAIT_REFERENCE = {
    "walk_speed_m_s": (1.2, 1.5),
    "cadence_steps_min": (100.0, 125.0),
    "step_length_m": (0.6, 0.8),
    "pelvis_vertical_range_m": (0.02, 0.05),
    "source": "typical adult free walking, Perry & Burnfield, 'Gait Analysis' (2010), and "
              "Winter, 'Biomechanics and Motor Control of Human Movement' (2009)",
}
"""Typical ranges of healthy adult free walking, for reports (the CMU clips are the measured
reference, :func:`goalgrasp.data.mocap.cmu_reference`)."""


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




# --- helpers ---------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) inclusive index pairs of the True runs of a 1-D bool array."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]



def _interquartile_mean(values: list[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    low, high = np.percentile(v, 25, method="lower"), np.percentile(v, 75, method="higher")
    return float(v[(v >= low) & (v <= high)].mean())



def horizontal_speed(points: ArrayLike, fps: float) -> np.ndarray:
    """Horizontal (x, y) speed per frame by central differences.

    Args:
        points: (T, 3) positions, meters, T >= 2.
        fps: frames per second.
    Returns:
        (T,) speeds, m/s.
    """
    check_fps(fps)
    p = array64("points", points, ("T", 3))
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
    p = array64("foot", foot, ("T", 3))
    v = horizontal_speed(p, fps)
    z = p[:, 2]
    floor = minimum_filter1d(z, 2 * (frames_of(floor_window, fps) // 2) + 1, mode="nearest")
    contact = (z - floor < height) & (v < speed)
    for a, b in _runs(~contact):
        if a > 0 and b < len(contact) - 1 and b - a + 1 < frames_of(min_swing, fps):
            contact[a:b + 1] = True
    shortest = frames_of(min_duration, fps)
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
        p = array64(f"{side}_foot", foot, (len(c), 3))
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
    check_fps(fps)
    p = None if pelvis is None else array64("pelvis", pelvis, ("T", 3))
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
    check_fps(fps)
    p = array64("pelvis", pelvis, ("T", 3))
    t_count = p.shape[0]
    if t_count < 2:
        raise ValueError(f"pelvis needs at least 2 frames, got {t_count}.")
    half = max(1, frames_of(window, fps) // 2)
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
    p = array64("pelvis", pelvis, ("T", 3))
    t_count = p.shape[0]
    left = array64("left_foot", left_foot, (t_count, 3))
    right = array64("right_foot", right_foot, (t_count, 3))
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
        sliding = foot_sliding(array64("lowest", low, (t_count, "P", 3)), fps)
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

