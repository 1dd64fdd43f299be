"""goalgrasp.metrics.body_figures: the foot points and the gait/reach figures of a body-model
motion, on a stand-in body with a known layout and on Anny."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from goalgrasp.metrics import body_gait, foot_points, gait_figures, sequence_gait
from goalgrasp.metrics._arrays import array64, check_fps, frames_of, smooth
from tests.metrics.test_gait import _walk
from tests.metrics.test_reach import _reach


class StandInRoles:
    """Joint roles of :class:`StandIn`: (role, side) -> joint ids."""

    table = {("wrist", "right"): [1], ("thumb", "right"): [2], ("index", "right"): [3],
             ("ankle", "left"): [4], ("ankle", "right"): [5]}

    def ids(self, role: str, side: str) -> torch.Tensor:
        return torch.tensor(self.table[role, side])

    def index(self, role: str, side: str) -> int:
        return self.table[role, side][0]


class StandIn:
    """A body of six joints: joint 0 the pelvis, then the right wrist, thumb tip, index tip and
    both ankles (its :class:`StandInRoles`); vertices 0-1 the left sole, 2-3 the right."""

    name = "anny"
    roles = StandInRoles()
    regions = SimpleNamespace(left_sole=torch.tensor([0, 1]), right_sole=torch.tensor([2, 3]))


def _motion(seconds: float = 6.0):
    """(T, 4, 3) vertices and (T, 6, 3) joints of a walk whose hand then reaches."""
    pelvis, left, right = _walk(seconds=seconds)
    t = len(pelvis)
    v = np.stack([left + [0, 0.03, 0], left - [0, 0.03, 0], right + [0, 0.03, 0],
                  right - [0, 0.03, 0]], axis=1)
    hand, _, end = _reach()
    wrist = pelvis + np.resize(hand - hand[0], (t, 3))
    j = np.stack([pelvis, wrist, wrist + [0, 0, 0.05], wrist + [0, 0, 0.01], left + [0, 0, 0.08],
                  right + [0, 0, 0.08]], axis=1)
    return v, j, min(end, t - 1)


def test_foot_points_average_sole_centre_and_ankle():
    v, j, _ = _motion(seconds=1.0)
    left, right = foot_points(v, torch.as_tensor(j), StandIn())
    np.testing.assert_allclose(left, 0.5 * (v[:, :2].mean(1) + j[:, 4]))
    np.testing.assert_allclose(right, 0.5 * (v[:, 2:].mean(1) + j[:, 5]))
    other = StandIn()
    other.name, other.roles = "mystery", None
    with pytest.raises(ValueError, match=r"body 'mystery' has no joint roles \(body.roles\)"):
        foot_points(v, j, other)


def test_body_gait_is_gait_figures_on_the_foot_points_plus_the_reach():
    v, j, end = _motion()
    fig = body_gait(v, j, 30.0, end, StandIn())
    feet = foot_points(v, j, StandIn())
    same = gait_figures(j[:, 0], *feet, 30.0, lowest=v)
    for key, value in same.items():
        assert fig[key] == value or (math.isnan(fig[key]) and math.isnan(value)), key
    assert abs(fig["step_length_m"] / 0.7 - 1) < 0.05
    assert 0.0 <= fig["foot_sliding_joints_pct"] <= 100.0
    assert 0.0 < fig["reach_peak_time"] < 1.0 and 0.0 <= fig["aperture_peak_time"] <= 1.0
    # A hand fastest at the grasp frame ends no reach there: NaN timings, no duration.
    j[:, 1] = j[:, 0] + np.linspace(0, 1, len(j))[:, None] ** 4
    fig = body_gait(v, j, 30.0, len(j) - 1, StandIn())
    assert math.isnan(fig["reach_peak_time"]) and math.isnan(fig["aperture_peak_time"])
    assert "reach_duration_s" not in fig


def test_sequence_gait_poses_the_parameters(anny_body):
    t = 12
    rotations = anny_body.identity_pose(t).to(anny_body.dtype)
    translation = torch.zeros(t, 3, dtype=anny_body.dtype)
    translation[:, 0] = torch.linspace(0, 0.05, t)
    shape = torch.zeros(anny_body.shape_dim, dtype=anny_body.dtype)
    seq = SimpleNamespace(body_model="anny", fps=30.0, grasp_frame=t - 1, rotations=rotations,
                          translation=translation, shape=shape)
    fig = sequence_gait(seq, anny_body)
    with torch.no_grad():
        out = anny_body(rotations, translation, shape[None])
    expected = body_gait(out.vertices, out.joints, 30.0, t - 1, anny_body)
    assert fig.keys() == expected.keys()
    assert fig["n_steps"] == 0.0 and math.isnan(fig["walk_speed_m_s"])
    assert fig["foot_sliding_pct"] == expected["foot_sliding_pct"]


def test_array_helpers_edge_cases():
    assert frames_of(0.001, 30.0) == 1 and frames_of(1.0, 30.0) == 30
    x = np.arange(5.0)
    assert smooth(x, 30.0, 0.01) is x  # a one-frame window leaves the data alone
    np.testing.assert_allclose(smooth(np.ones(7), 30.0, 0.1), 1.0)
    with pytest.raises(ValueError, match="fps must be > 0, got -1"):
        check_fps(-1)
    with pytest.raises(ValueError, match=r"p must have shape \(T, 3\), got \(4, 2\)"):
        array64("p", np.zeros((4, 2)), ("T", 3))
    with pytest.raises(ValueError, match="p holds NaN"):
        array64("p", torch.tensor([[math.inf, 0.0, 0.0]]), ("T", 3))
