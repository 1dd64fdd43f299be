"""goalgrasp.metrics.gait on constructed walks with known answers (the CMU clips are measured
in tests/test_mocap.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from goalgrasp.metrics import foot_contacts, footfalls, gait_figures, steps, walking_frames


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
