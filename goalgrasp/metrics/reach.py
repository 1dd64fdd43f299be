"""Reach and grip-aperture timing from plain arrays (hand positions, fps).

Conventions (DESIGN §2): world +z up, meters, seconds; inputs are numpy arrays or tensors at any
frame rate ``fps``; times are normalised to the reach (0 at its start, 1 at the grasp).

Definition (the thresholds are the module constants below, each a keyword argument):

- **Reach** (:func:`reach_timing`): within the last :data:`REACH_MAX_DURATION` seconds before
  the grasp frame, the peak of the hand's speed (relative to the pelvis when given, which
  removes the walk; smoothed over :data:`SMOOTH_SECONDS`); the reach starts at the last frame
  before the peak whose speed is below :data:`REACH_ONSET` times the peak (where the hand speed
  last rises above that threshold). Times are normalised: 0 at the start, 1 at the grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from goalgrasp.metrics._arrays import ArrayLike, array64, check_fps, frames_of, smooth

__all__ = [
    "SMOOTH_SECONDS",
    "REACH_ONSET",
    "REACH_MAX_DURATION",
    "HUMAN_REACH_REFERENCE",
    "Reach",
    "reach_timing",
    "aperture_timing",
]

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
    check_fps(fps)
    h = array64("hand", hand, ("T", 3))
    t_count = h.shape[0]
    if not 1 <= end_frame < t_count:
        raise ValueError(f"end_frame must be in [1, {t_count - 1}] for {t_count} frames, got "
                         f"{end_frame}.")
    rel = h - array64("pelvis", pelvis, (t_count, 3)) if pelvis is not None else h
    speed = smooth(np.linalg.norm(np.gradient(rel, axis=0), axis=-1) * fps, fps, SMOOTH_SECONDS)
    first = max(0, end_frame - frames_of(max_duration, fps))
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
    check_fps(fps)
    a = array64("aperture", aperture, ("T",))
    if not 0 <= start < end < len(a):
        raise ValueError(f"need 0 <= start < end < {len(a)}, got start={start}, end={end}.")
    peak = start + int(np.argmax(smooth(a, fps, SMOOTH_SECONDS)[start:end + 1]))
    return (peak - start) / (end - start)

