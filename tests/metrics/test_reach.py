"""goalgrasp.metrics.reach on constructed reaches with known speed and aperture peaks."""

from __future__ import annotations

import numpy as np
import pytest

from goalgrasp.metrics import HUMAN_REACH_REFERENCE, aperture_timing, reach_timing


def _reach(fps=30.0, peak_at=0.35, rest=0.5, duration=1.0, walk=0.0):
    """A hand at rest, then a 0.3 m reach of ``duration`` s with a speed profile tau^2
    (1 - tau)^b peaking at ``peak_at`` (b = 2: minimum jerk), then at rest; optionally the
    pelvis (and the hand with it, swinging) first walks at 1.2 m/s for ``walk`` s.
    Returns hand, pelvis, grasp frame."""
    a = 2.0
    b = a * (1 - peak_at) / peak_at
    tau = np.linspace(0, 1, 2001)
    profile = tau**a * (1 - tau) ** b
    cumulative = np.concatenate([[0], np.cumsum((profile[1:] + profile[:-1]) / 2)])
    cumulative /= cumulative[-1]
    t = np.arange(int((walk + rest + duration + 0.5) * fps)) / fps
    u = np.clip((t - walk - rest) / duration, 0, 1)
    along = 0.3 * np.interp(u, tau, cumulative)
    pelvis = np.stack([1.2 * np.minimum(t, walk), 0 * t, 0.9 + 0 * t], axis=-1)
    hand = pelvis + np.stack([0.2 + along, -0.2 + 0 * t, 0.1 * np.sin(3 * t) * (t < walk)], -1)
    end = int(round((walk + rest + duration) * fps))
    return hand, pelvis, end


def test_reach_timing_finds_the_velocity_peak():
    for peak_at in (0.35, 0.5):
        hand, _, end = _reach(peak_at=peak_at)
        reach = reach_timing(hand, 30.0, end)
        assert abs(reach.peak_time - peak_at) < 0.06, (peak_at, reach)
        assert 0.8 < reach.duration <= 1.05
    # after a walk: relative to the pelvis the walk does not count as reaching
    hand, pelvis, end = _reach(walk=1.0)
    reach = reach_timing(hand, 30.0, end, pelvis=pelvis)
    assert reach.start >= 30 and abs(reach.peak_time - 0.35) < 0.06
    assert reach_timing(hand, 30.0, end).peak < 30  # in the world the walk is the fastest
    low, high = HUMAN_REACH_REFERENCE["peak_speed_time"]
    assert 0 < low < high < 1
    with pytest.raises(ValueError, match="end_frame must be in"):
        reach_timing(hand, 30.0, len(hand))


def test_aperture_timing():
    t = np.arange(61)
    aperture = 0.02 + 0.06 * np.exp(-0.5 * ((t - 10 - 0.65 * 40) / 4.0) ** 2)
    assert abs(aperture_timing(aperture, 30.0, 10, 50) - 0.65) < 0.03
    with pytest.raises(ValueError, match="start < end"):
        aperture_timing(aperture, 30.0, 50, 10)
