"""Naturalness figures (goalgrasp.metrics.naturalness) on tiny synthetic bodies, known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import goalgrasp.metrics.naturalness as nat
from goalgrasp.metrics import foot_sliding

FPS = 30.0
NAMES = ("pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
         "right_ankle", "left_toe", "right_toe", "neck_base", "left_eye", "right_eye", "head",
         "left_wrist", "right_wrist")
ROLES = {name: i for i, name in enumerate(NAMES)}


def standing(t_count: int = 10, width: float = 0.2) -> np.ndarray:
    """A straight-legged body facing -y (its left at +x), ankles ``width`` apart."""
    p = np.zeros((t_count, len(NAMES), 3))
    points = {
        "pelvis": (0, 0, 0.95), "left_hip": (0.1, 0, 0.9), "right_hip": (-0.1, 0, 0.9),
        "left_knee": (0.5 * (0.1 + width / 2), 0, 0.5), "right_knee": (-0.5 * (0.1 + width / 2), 0,
                                                                        0.5),
        "left_ankle": (width / 2, 0, 0.08), "right_ankle": (-width / 2, 0, 0.08),
        "left_toe": (width / 2, -0.15, 0.02), "right_toe": (-width / 2, -0.15, 0.02),
        "neck_base": (0, 0, 1.45), "left_eye": (0.03, -0.08, 1.6), "right_eye": (-0.03, -0.08, 1.6),
        "head": (0, 0, 1.55), "left_wrist": (0.2, 0, 0.85), "right_wrist": (-0.2, 0, 0.85),
    }
    for name, xyz in points.items():
        p[:, ROLES[name]] = xyz
    # knees exactly on the hip-ankle line: straight legs
    for side in ("left", "right"):
        hip, ankle = p[0, ROLES[f"{side}_hip"]], p[0, ROLES[f"{side}_ankle"]]
        p[:, ROLES[f"{side}_knee"]] = 0.5 * (hip + ankle)
    return p


def walking(seconds: float = 4.0, speed: float = 1.2, cycle: float = 1.0, stance: float = 0.6,
            width: float = 0.14) -> np.ndarray:
    """A body walking along -y at ``speed``; each foot stands ``stance`` of a ``cycle``-second
    gait cycle and swings on a smoothstep between footholds, lifted up to 5 cm; the right foot
    half a cycle behind the left; wrists swing +-0.2 m along the walk; legs straight."""
    t = np.arange(int(round(seconds * FPS)) + 1) / FPS
    p = np.repeat(standing(1, width), len(t), axis=0)
    travel = -speed * t
    for name in NAMES:
        p[:, ROLES[name], 1] += travel
    stride = speed * cycle
    for side, lag in (("left", 0.0), ("right", 0.5)):
        phase = (t / cycle - lag) % 1.0
        cycles = np.floor(t / cycle - lag)
        swing = np.clip((phase - stance) / (1.0 - stance), 0.0, 1.0)
        s = swing * swing * (3 - 2 * swing)
        y = -(cycles + s) * stride - stride * lag
        for j in ("ankle", "toe"):
            base = p[0, ROLES[f"{side}_{j}"], 1] - travel[0]
            p[:, ROLES[f"{side}_{j}"], 1] = base + y
            p[:, ROLES[f"{side}_{j}"], 2] += 0.05 * np.sin(np.pi * swing)  # the swing foot lifts
        hip, ankle = p[:, ROLES[f"{side}_hip"]], p[:, ROLES[f"{side}_ankle"]]
        p[:, ROLES[f"{side}_knee"]] = 0.5 * (hip + ankle)
    arm = 0.2 * np.sin(2 * np.pi * t / cycle)
    p[:, ROLES["left_wrist"], 1] += arm
    p[:, ROLES["right_wrist"], 1] -= arm
    return p


def test_standing_straight_legs_known_width_upright():
    p = standing(width=0.24)
    np.testing.assert_allclose(nat.knee_angles(p, ROLES), 180.0, atol=1e-6)
    np.testing.assert_allclose(nat.stance_width(p, ROLES), 0.24, atol=1e-9)
    np.testing.assert_allclose(nat.trunk_lean(p, ROLES), 0.0, atol=1e-9)
    np.testing.assert_allclose(nat.head_roll(p, ROLES), 0.0, atol=1e-9)
    figures = nat.naturalness_figures(p, ROLES, FPS, frame=3)
    assert figures["stance_width_at_frame_m"] == pytest.approx(0.24)
    assert math.isnan(figures["stance_width_m"])  # no walking frame
    assert figures["peak_knee_flexion_deg"] == pytest.approx(0.0, abs=1e-6)
    assert figures["n_strikes"] == 0 and math.isnan(figures["alternation"])
    assert figures["foot_sliding_pct"] == 0.0 and figures["lowest_m"] == pytest.approx(0.02)


def test_axes_follow_the_body_heading():
    p = standing()
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 deg about z
    q = p @ turn.T
    np.testing.assert_allclose(nat.lateral_axis(q, ROLES)[0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(nat.facing_axis(q, ROLES)[0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(nat.facing_axis(p, ROLES)[0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(nat.stance_width(q, ROLES), nat.stance_width(p, ROLES))


def test_bent_knee_angle():
    p = standing()
    hip = p[:, ROLES["left_hip"]]
    p[:, ROLES["left_knee"]] = hip + [0, -0.4, 0]          # thigh horizontal, forward
    p[:, ROLES["left_ankle"]] = hip + [0, -0.4, -0.4]      # shin vertical: 90 deg knee
    np.testing.assert_allclose(nat.knee_angles(p, ROLES)[:, 0], 90.0, atol=1e-9)
    np.testing.assert_allclose(nat.knee_angles(p, ROLES)[:, 1], 180.0, atol=1e-6)


@pytest.mark.parametrize("angle", [5.0, -12.0])
def test_tilted_trunk_gives_its_angle(angle):
    p = standing()
    a = math.radians(angle)
    centre = 0.5 * (p[:, ROLES["left_hip"]] + p[:, ROLES["right_hip"]])
    forward = centre + 0.55 * np.array([0, -math.sin(a), math.cos(a)])
    p[:, ROLES["neck_base"]] = forward
    lean = nat.trunk_lean(p, ROLES)
    np.testing.assert_allclose(lean[:, 1], angle, atol=1e-9)
    np.testing.assert_allclose(lean[:, 0], 0.0, atol=1e-9)
    p[:, ROLES["neck_base"]] = centre + 0.55 * np.array([math.sin(a), 0, math.cos(a)])
    np.testing.assert_allclose(nat.trunk_lean(p, ROLES)[:, 0], angle, atol=1e-9)  # to the left


def test_head_roll():
    p = standing()
    p[:, ROLES["left_eye"], 2] += 0.06 * math.tan(math.radians(7.0))
    np.testing.assert_allclose(nat.head_roll(p, ROLES), 7.0, atol=1e-9)


def test_walk_strikes_alternate_and_figures():
    p = walking()
    strikes, in_stance = nat.foot_strikes(p, ROLES, FPS)
    sides = [s.side for s in strikes]
    assert len(strikes) >= 6
    assert all(a != b for a, b in zip(sides[:-1], sides[1:], strict=True))
    assert nat.alternation(strikes) == 1.0
    gaps = np.diff([s.frame for s in strikes])
    np.testing.assert_allclose(gaps, 15, atol=1)  # a step every half cycle
    f = nat.naturalness_figures(p, ROLES, FPS)
    assert f["walk_speed_m_s"] == pytest.approx(1.2, rel=0.02)
    assert f["cadence_steps_min"] == pytest.approx(120.0, rel=0.03)
    assert f["stance_width_m"] == pytest.approx(0.14, abs=1e-9)
    assert f["alternation"] == 1.0
    # 60 % stance per foot: both feet down 20 % of the time (the hysteresis adds a frame or two)
    assert 0.15 <= f["double_support_share"] <= 0.3
    assert in_stance.mean() == pytest.approx(0.6, abs=0.08)
    assert f["arm_swing_m"] == pytest.approx(0.4 * math.sin(0.45 * math.pi), abs=0.02)
    # Stance feet never move; the paper's metric only counts the hand-overs where both feet
    # are equally low and the one taken as lowest lifts next (at most one per step).
    assert f["foot_sliding_pct"] < 2.0
    assert f["peak_knee_flexion_deg"] == pytest.approx(0.0, abs=1e-6)  # straight legs


def test_foot_sliding_on_points_and_resampling():
    t_count = 31
    pts = np.zeros((t_count, 2, 3))
    pts[:, 1, 2] = 0.5                                   # a point that is never the lowest
    pts[:, 0, 0] = 0.02 * (np.arange(t_count) // 2 * 2)  # lowest point moves 4 cm every 2nd frame
    assert foot_sliding(pts, FPS) == pytest.approx(50.0)
    assert foot_sliding(pts, FPS, threshold=0.05) == 0.0
    # the same motion at 60 fps (every second frame repeated) measures the same after resampling
    fine = np.repeat(pts, 2, axis=0)[:-1]
    assert foot_sliding(fine, 2 * FPS) == pytest.approx(50.0)
    assert foot_sliding(torch.from_numpy(pts), FPS) == pytest.approx(50.0)


def test_stance_sliding_counts_only_stance_transitions():
    t_count = 10
    pts = np.zeros((t_count, 1, 3))
    pts[5:, 0, 0] = (np.arange(t_count - 5) + 1) * 0.05  # moves from frame 4 to 5 on
    stance = np.arange(t_count) < 6                      # in stance until frame 5
    assert nat.stance_sliding(pts, stance, FPS) == pytest.approx(100.0 / 5)
    assert math.isnan(nat.stance_sliding(pts, np.zeros(t_count, bool), FPS))


def test_walking_frames_threshold():
    p = walking(seconds=2.0, speed=0.15)
    assert not nat.walking_frames(p, ROLES, FPS).any()
    assert nat.walking_frames(walking(seconds=2.0, speed=0.5), ROLES, FPS).all()


def test_errors_name_the_problem():
    p = standing()
    with pytest.raises(ValueError, match=r"positions must have shape \(T, J, 3\)"):
        nat.knee_angles(p[0], ROLES)
    with pytest.raises(ValueError, match="roles lacks 'left_knee'"):
        nat.knee_angles(p, {k: v for k, v in ROLES.items() if k != "left_knee"})
    with pytest.raises(ValueError, match="outside the 15 points"):
        nat.knee_angles(p, {**ROLES, "left_knee": 40})
    with pytest.raises(ValueError, match="fps must be > 0"):
        nat.foot_speeds(p, ROLES, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        bad = p.copy()
        bad[0, 0, 0] = np.nan
        nat.stance_width(bad, ROLES)
    with pytest.raises(ValueError, match="frame must be in"):
        nat.naturalness_figures(p, ROLES, FPS, frame=99)
    no_eyes = {k: v for k, v in ROLES.items() if "eye" not in k}
    assert math.isnan(nat.naturalness_figures(p, no_eyes, FPS)["head_roll_deg"])
