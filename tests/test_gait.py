"""Gait and reach measurements on constructed motions with known answers, and on CMU clips."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from goalgrasp.evaluate.gait import (
    HUMAN_REACH_REFERENCE,
    aperture_timing,
    cmu_reference,
    foot_contacts,
    footfalls,
    gait_figures,
    reach_timing,
    steps,
    walking_frames,
)


def _walk(step=0.7, cadence=110.0, fps=30.0, seconds=6.0, stance=0.6, bob=0.02, heading=0.0,
          slide=0.0, sole=0.0):
    """A steady walk along ``heading`` (radians from +x): pelvis, left and right feet (T, 3).

    Footfall n (left when n is even) lands at time n * 60 / cadence, ``n * step`` ahead; each
    foot stays planted (drifting forward at ``slide`` m/s) for ``stance`` of its stride, then
    swings on a cosine profile 10 cm high. The pelvis moves at step * cadence / 60 m/s and bobs
    ``bob`` m up and down twice per stride.
    """
    ts = 60.0 / cadence
    swing = (1.0 - stance) * 2.0 * ts
    t = np.arange(int(seconds * fps)) / fps
    feet = np.zeros((2, len(t), 3))
    for side in (0, 1):
        for i, time in enumerate(t):
            n = side + 2 * math.floor((time / ts - side) / 2.0)  # last footfall of this side
            landed = n * ts
            lift = (n + 2) * ts - swing
            if time < lift:
                x, z = n * step + slide * (time - landed), 0.0
            else:
                u = (time - lift) / swing
                start = n * step + slide * (lift - landed)
                x = start + ((n + 2) * step - start) * (1 - math.cos(math.pi * u)) / 2
                z = 0.1 * math.sin(math.pi * u)
            feet[side, i] = [x, 0.1 if side == 0 else -0.1, z + sole]
    pelvis = np.stack([t * step / ts - step / 2, 0.02 * np.sin(math.pi * t / ts),
                       0.9 + bob * np.cos(2 * math.pi * t / ts)], axis=-1)
    c, s = math.cos(heading), math.sin(heading)
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return pelvis @ turn.T, feet[0] @ turn.T, feet[1] @ turn.T


def test_steady_walk_figures_are_recovered():
    for fps, heading in ((30.0, 0.0), (120.0, 0.6)):
        pelvis, left, right = _walk(fps=fps, heading=heading)
        fig = gait_figures(pelvis, left, right, fps, lowest=np.stack([left, right], axis=1))
        speed = 0.7 * 110 / 60
        assert abs(fig["walk_speed_m_s"] / speed - 1) < 0.02, fig
        assert abs(fig["step_length_m"] / 0.7 - 1) < 0.02, fig
        assert abs(fig["cadence_steps_min"] / 110 - 1) < 0.03, fig
        assert abs(fig["pelvis_vertical_range_m"] / 0.04 - 1) < 0.05, fig
        assert fig["n_steps"] >= 9 and fig["n_measured_steps"] >= 8
        assert 0.45 < fig["contact_share"] < 0.65
        assert fig["walk_duration_s"] > 5.5


def test_contacts_footfalls_and_steps():
    pelvis, left, right = _walk(seconds=3.0, sole=0.05)  # a foot point 5 cm above the sole
    cl, cr = foot_contacts(left, 30.0), foot_contacts(right, 30.0)
    assert cl.dtype == bool and cl.shape == (90,)
    assert (cl | cr).all()  # someone is always on the ground in a walk
    assert not cl[left[:, 2] > 0.08].any()  # a raised foot is never in contact
    falls = footfalls(cl, cr, left, right)
    sides = [f.side for f in falls]
    assert all(a != b for a, b in zip(sides[:-1], sides[1:], strict=False))  # they alternate
    np.testing.assert_allclose(np.diff([f.position[0] for f in falls]), 0.7, atol=1e-6)
    lengths = [s.length for s in steps(falls, 30.0, pelvis)]  # along the pelvis's travel
    np.testing.assert_allclose(lengths, 0.7, rtol=0.01)
    # without the pelvis the length is the full horizontal distance (0.2 m apart sideways)
    assert np.allclose([s.length for s in steps(falls, 30.0)], math.hypot(0.7, 0.2))


def test_sliding_feet_slide_more_than_planted_ones():
    planted = _walk()
    sliding = _walk(slide=0.5)  # 1.7 cm a frame at 30 fps while "planted"
    fig_p = gait_figures(*planted, 30.0, lowest=np.stack(planted[1:], axis=1))
    tensors = [torch.tensor(x) for x in sliding]  # tensors work as well as arrays
    fig_s = gait_figures(*tensors, 30.0, lowest=torch.stack(tensors[1:], dim=1))
    assert fig_p["foot_sliding_pct"] < 5.0
    assert fig_s["foot_sliding_pct"] > 50.0
    assert math.isnan(gait_figures(*planted, 30.0)["foot_sliding_pct"])


def test_standing_still_has_no_walk():
    t = 60
    pelvis = np.tile([0.0, 0.0, 0.9], (t, 1)) + 0.002 * np.random.default_rng(0).normal(size=(t, 3))
    left = np.tile([0.0, 0.1, 0.0], (t, 1))
    right = np.tile([0.0, -0.1, 0.0], (t, 1))
    walking, speed = walking_frames(pelvis, 30.0)
    assert not walking.any() and speed.max() < 0.05
    fig = gait_figures(pelvis, left, right, 30.0)
    assert fig["n_steps"] == 0 and math.isnan(fig["walk_speed_m_s"])
    assert math.isnan(fig["step_length_m"]) and math.isnan(fig["cadence_steps_min"])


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


def test_input_errors():
    pelvis, left, right = _walk(seconds=1.0)
    with pytest.raises(ValueError, match=r"left_foot must have shape \(30, 3\)"):
        gait_figures(pelvis, left[:10], right, 30.0)
    with pytest.raises(ValueError, match="fps must be > 0"):
        gait_figures(pelvis, left, right, 0.0)
    bad = pelvis.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        walking_frames(bad, 30.0)


def test_cmu_reference(cmu_dir):
    table = cmu_reference(cmu_dir)
    assert {"02_01", "02_02", "03_01", "03_02", "131_01", "131_02", "median",
            "median_level"} == set(table)
    for clip in ("02_01", "02_02"):  # subject 2's ordinary walks
        fig = table[clip]
        assert 0.8 < fig["walk_speed_m_s"] < 1.8, (clip, fig)
        assert 0.5 < fig["step_length_m"] < 0.9, (clip, fig)
        assert 90 < fig["cadence_steps_min"] < 135, (clip, fig)
        assert 0.01 < fig["pelvis_vertical_range_m"] < 0.06, (clip, fig)
        assert fig["n_steps"] >= 4
        # speed ~ step length x cadence
        assert abs(fig["step_length_m"] * fig["cadence_steps_min"] / 60
                   / fig["walk_speed_m_s"] - 1) < 0.15
    assert 0.8 < table["median_level"]["walk_speed_m_s"] < 1.8
