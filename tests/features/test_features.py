"""Tests for goalgrasp.features: offsets, attention, head direction, body frame, approach frame,
window inputs."""

from __future__ import annotations

import math

import pytest
import roma
import torch

from goalgrasp.features import (
    approach_frame,
    body_frame,
    directions_from_frame,
    directions_to_frame,
    head_direction,
    interaction_attention,
    nearest_indices,
    nearest_offsets,
    points_from_frame,
    points_to_frame,
    pose_from_frame,
    pose_to_frame,
)
from goalgrasp.rotations import heading_angle, heading_rotation, rotz


def assert_close(actual: torch.Tensor, expected: torch.Tensor, atol: float = 1e-10) -> None:
    """Close within ``atol``; the message gives the largest difference and where."""
    expected = torch.as_tensor(expected, dtype=actual.dtype)
    diff = (actual - expected).abs()
    if diff.numel() and float(diff.max()) > atol:
        where = tuple(int(i) for i in torch.nonzero(diff == diff.max())[0])
        raise AssertionError(f"max |diff| {float(diff.max()):.3e} at {where} > {atol}")


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


# --- offsets ----------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_nearest_offsets_matches_naive_loop(dtype: torch.dtype) -> None:
    g = _gen(1)
    src = torch.rand(2, 37, 3, generator=g, dtype=dtype)
    tgt = torch.rand(2, 23, 3, generator=g, dtype=dtype)
    out = nearest_offsets(src, tgt, chunk_size=8)
    expected = torch.empty_like(src)
    for b in range(2):
        for i in range(37):
            d = [float(((tgt[b, j] - src[b, i]) ** 2).sum()) for j in range(23)]
            expected[b, i] = tgt[b, min(range(23), key=d.__getitem__)] - src[b, i]
    assert_close(out, expected, atol=1e-6 if dtype == torch.float32 else 1e-12)
    assert nearest_indices(src, tgt).shape == (2, 37)


def test_nearest_offsets_gradient_reaches_both_inputs() -> None:
    g = _gen(2)
    src = torch.rand(1, 6, 3, generator=g, dtype=torch.float64, requires_grad=True)
    tgt = torch.rand(1, 5, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda s, t: nearest_offsets(s, t), (src, tgt))
    nearest_offsets(src, tgt).sum().backward()
    assert src.grad is not None and tgt.grad is not None
    assert_close(src.grad, -torch.ones_like(src))  # each source point enters once, negated


def test_nearest_offsets_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"target must have shape \(2, M, 3\), got \(3, 4, 3\)"):
        nearest_offsets(torch.zeros(2, 5, 3), torch.zeros(3, 4, 3))
    with pytest.raises(ValueError, match="source must have shape"):
        nearest_offsets(torch.zeros(5, 3), torch.zeros(1, 4, 3))
    with pytest.raises(ValueError, match="at least one point"):
        nearest_offsets(torch.zeros(1, 5, 3), torch.zeros(1, 0, 3))


def test_interaction_attention() -> None:
    d = torch.tensor([0.0, 0.2, 1.0])
    assert_close(interaction_attention(d), torch.exp(-5.0 * d), atol=1e-7)
    assert_close(interaction_attention(d, w=2.0)[2:], torch.tensor([math.exp(-2.0)]), atol=1e-7)


def test_head_direction_unit_front_minus_back() -> None:
    v = torch.zeros(2, 4, 3)
    v[:, 1] = torch.tensor([0.0, 0.1, 1.6])  # back
    v[:, 3] = torch.tensor([0.0, -0.1, 1.6])  # front
    out = head_direction(v, torch.tensor([1, 3]))
    assert_close(out, torch.tensor([[0.0, -1.0, 0.0]] * 2), atol=1e-7)
    with pytest.raises(ValueError, match="head_pair must have shape"):
        head_direction(v, torch.tensor([1, 2, 3]))


# --- body frame -----------------------------------------------------------------------------
def test_body_facing_plus_x_frame_axes() -> None:
    rot = heading_rotation(torch.zeros(1, dtype=torch.float64))
    pos = torch.tensor([[2.0, 3.0, 0.9]], dtype=torch.float64)
    R, origin = body_frame(rot, pos)
    assert_close(origin, torch.tensor([[2.0, 3.0, 0.0]]))
    assert_close(R, torch.eye(3)[None])
    front = torch.tensor([[3.0, 3.0, 0.0]], dtype=torch.float64)  # 1 m in front of the body
    left = torch.tensor([[2.0, 4.0, 0.5]], dtype=torch.float64)  # 1 m to its left (+y)
    assert_close(points_to_frame(front, R, origin), torch.tensor([[1.0, 0.0, 0.0]]))
    assert_close(points_to_frame(left, R, origin), torch.tensor([[0.0, 1.0, 0.5]]))


def test_body_frame_of_heading_rotation_is_rz() -> None:
    theta = torch.tensor([0.7, -2.0], dtype=torch.float64)
    tilt = roma.rotvec_to_rotmat(torch.tensor([[0.3, 0.0, 0.0], [0.0, 0.2, 0.0]],
                                              dtype=torch.float64))
    R, _ = body_frame(heading_rotation(theta) @ tilt, torch.zeros(2, 3, dtype=torch.float64))
    c, s = torch.cos(theta), torch.sin(theta)
    assert_close(R[:, :2, 0], torch.stack([c, s], -1))  # forward, unaffected by a small tilt
    assert_close(R[:, :2, 1], torch.stack([-s, c], -1))  # left
    assert_close(torch.det(R), torch.ones(2))


def test_body_frame_of_a_lying_body_is_finite() -> None:
    lying = roma.rotvec_to_rotmat(torch.tensor([[-math.pi / 2, 0.0, 0.0]], dtype=torch.float64))
    R, _ = body_frame(lying, torch.zeros(1, 3, dtype=torch.float64))
    assert_close(R[0, :, 0], torch.tensor([0.0, -1.0, 0.0]))  # the heading's fallback
    assert_close(torch.det(R), torch.ones(1))


# --- round trips ------------------------------------------------------------------------------
def test_frame_round_trips_float64() -> None:
    torch.manual_seed(3)
    rot = roma.random_rotmat(4, dtype=torch.float64)
    pos = torch.randn(4, 3, dtype=torch.float64)
    R, origin = body_frame(rot, pos)
    assert_close(R.transpose(1, 2) @ R, torch.eye(3).expand(4, 3, 3), atol=1e-12)
    assert_close(R[:, 2], torch.tensor([0.0, 0.0, 1.0]).expand(4, 3))  # rotation about +z
    pts = torch.randn(4, 5, 7, 3, dtype=torch.float64)
    assert_close(points_from_frame(points_to_frame(pts, R, origin), R, origin), pts, 1e-12)
    assert_close(directions_from_frame(directions_to_frame(pts, R), R), pts, 1e-12)
    assert_close(points_to_frame(pts, R, origin) - points_to_frame(torch.zeros_like(pts), R,
                                                                   origin),
                 directions_to_frame(pts, R), 1e-12)
    rots = roma.random_rotmat(4 * 6, dtype=torch.float64).reshape(4, 6, 3, 3)
    trans = torch.randn(4, 6, 3, dtype=torch.float64)
    local_r, local_t = pose_to_frame(rots, trans, R, origin)
    back_r, back_t = pose_from_frame(local_r, local_t, R, origin)
    assert_close(back_r, rots, 1e-12)
    assert_close(back_t, trans, 1e-12)
    # the root itself: heading 0 in its own frame, position straight above the origin
    own_r, own_t = pose_to_frame(rot, pos, R, origin)
    assert_close(heading_angle(own_r), torch.zeros(4), 1e-12)
    assert_close(own_t[:, :2], torch.zeros(4, 2), 1e-12)
    assert_close(own_t[:, 2], pos[:, 2], 1e-12)


def test_frame_float32_and_bad_shapes() -> None:
    rot = roma.random_rotmat(2, dtype=torch.float32)
    R, origin = body_frame(rot, torch.zeros(2, 3))
    assert R.dtype == torch.float32
    pts = torch.randn(2, 10, 3)
    assert_close(points_from_frame(points_to_frame(pts, R, origin), R, origin), pts, 1e-5)
    with pytest.raises(ValueError, match=r"root_position must have shape \(2, 3\)"):
        body_frame(rot, torch.zeros(3, 3))
    with pytest.raises(ValueError, match=r"points must have shape \(2, \.\.\., 3\), got \(3, 3\)"):
        points_to_frame(torch.zeros(3, 3), R, origin)
    with pytest.raises(ValueError, match=r"root_rotation must have shape \(2, \.\.\., 3, 3\)"):
        pose_to_frame(torch.zeros(2, 3, 3, 2), torch.zeros(2, 3), R, origin)
    with pytest.raises(ValueError, match="root_rotation must have shape"):
        body_frame(torch.zeros(2, 3), torch.zeros(2, 3))


# --- approach frame ---------------------------------------------------------------------------
def test_approach_frame_is_rz_of_the_direction_and_checks_its_inputs() -> None:
    centre = torch.tensor([[1.0, 2.0, 0.8], [-0.5, 0.0, 1.0]], dtype=torch.float64)
    direction = torch.tensor([[0.0, 2.0], [-1.0, -1.0]], dtype=torch.float64)
    R, origin, yaw = approach_frame(centre, direction)
    assert_close(yaw, torch.tensor([math.pi / 2, -3 * math.pi / 4], dtype=torch.float64), 1e-12)
    assert_close(R, rotz(yaw), 0.0)
    assert_close(origin, torch.tensor([[1.0, 2.0, 0.0], [-0.5, 0.0, 0.0]]))
    # the direction becomes +x in the frame
    d3 = torch.cat([direction, torch.zeros(2, 1, dtype=torch.float64)], 1)
    local = directions_to_frame(d3[:, None], R)[:, 0]
    assert_close(local / local.norm(dim=-1, keepdim=True), torch.tensor([[1.0, 0, 0]] * 2))
    with pytest.raises(ValueError, match="zero length"):
        approach_frame(centre, torch.zeros(2, 2, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"shapes \(B, 3\) and \(B, 2\)"):
        approach_frame(centre, torch.zeros(2, 3, dtype=torch.float64))
