"""goalgrasp.metrics.ground on constructed motions with known answers: foot sliding (the
paper's definition, at 30 fps and resampled), ground contact, vertex speed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalgrasp.metrics import (
    GroundContact,
    foot_sliding,
    foot_sliding_flags,
    ground_contact,
    max_vertex_speed,
    resample_to_30fps,
)


def _sliding_motion(fps: float) -> np.ndarray:
    """Body of 3 vertices; the lowest (id 0) slides 2 cm per 30-fps frame for 10 of 20 frames."""
    t30 = np.arange(21)
    x30 = np.minimum(t30, 10) * 0.02  # moves during transitions 0..9, still after
    t = np.arange(int(20 * fps / 30) + 1) * 30.0 / fps
    x = np.interp(t, t30, x30)
    v = np.zeros((len(t), 3, 3))
    v[:, :, 0] = x[:, None]
    v[:, 1, 2] = 0.5
    v[:, 2, 2] = 1.2
    return v


def test_foot_sliding_half_the_frames() -> None:
    assert foot_sliding(_sliding_motion(30.0)) == pytest.approx(50.0)
    flags = foot_sliding_flags(_sliding_motion(30.0))
    assert flags.shape == (20,) and flags[:10].all() and not flags[10:].any()


def test_foot_sliding_standing_still_and_torch_input() -> None:
    still = torch.zeros(15, 4, 3)
    still[:, 1:, 2] = 1.0
    assert foot_sliding(still) == 0.0
    assert foot_sliding(torch.as_tensor(_sliding_motion(30.0)).float()) == pytest.approx(50.0)


@pytest.mark.parametrize("fps", [60.0, 120.0, 45.0])
def test_foot_sliding_same_at_other_frame_rates(fps: float) -> None:
    assert foot_sliding(_sliding_motion(fps), fps=fps) == pytest.approx(50.0)
    assert resample_to_30fps(_sliding_motion(fps), fps).shape == (21, 3, 3)


def test_foot_sliding_follows_the_lowest_vertex_of_frame_t() -> None:
    # vertex 0 is lowest and still; vertex 1 (higher) jumps: no sliding
    v = np.zeros((3, 2, 3))
    v[:, 1, 2] = 0.3
    v[1:, 1, 0] = 1.0
    assert foot_sliding(v) == 0.0


def test_foot_sliding_bad_inputs() -> None:
    with pytest.raises(ValueError, match=r"vertices must have shape \(T, V, 3\), got \(4, 3\)"):
        foot_sliding(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least 2 frames"):
        foot_sliding(np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="fps must be > 0"):
        foot_sliding(np.zeros((4, 3, 3)), fps=0.0)
    with pytest.raises(TypeError, match="torch.Tensor or numpy.ndarray, got list"):
        foot_sliding([[[0.0, 0.0, 0.0]]])


def test_ground_contact() -> None:
    heights = np.array([0.0, -0.02, 0.05, 0.005])
    v = np.zeros((4, 2, 3))
    v[:, 0, 2] = heights
    v[:, 1, 2] = 1.0
    out = ground_contact(v)
    assert isinstance(out, GroundContact)
    np.testing.assert_allclose(out.heights, heights)
    assert out.penetration_share == pytest.approx(0.25)
    assert out.floating_share == pytest.approx(0.25)
    assert out.min_height == pytest.approx(-0.02)
    standing = torch.tensor([True, True, False, True])
    assert ground_contact(v, standing).floating_share == 0.0
    assert ground_contact(v, np.zeros(4, dtype=bool)).floating_share == 0.0
    with pytest.raises(ValueError, match=r"standing must have shape \(4\)"):
        ground_contact(v, np.ones(3, dtype=bool))


def test_max_vertex_speed() -> None:
    v = np.zeros((3, 2, 3))
    v[2, 1, 1] = 0.1  # 10 cm in one frame at 30 fps
    assert max_vertex_speed(v) == pytest.approx(3.0)
    assert max_vertex_speed(v, fps=60.0) == pytest.approx(6.0)
    with pytest.raises(ValueError, match="T >= 2"):
        max_vertex_speed(np.zeros((1, 2, 3)))
