"""Tests for goalgrasp.rotations: the 6D form, rotation_between, rotz, the heading of a body."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body.base import FORWARD
from goalgrasp.rotations import (
    HEADING_EPS,
    heading_angle,
    heading_direction,
    heading_rotation,
    rot6d_to_rotmat,
    rotation_between,
    rotmat_to_6d,
    rotz,
)
from tests.conftest import assert_close

DTYPES = [torch.float32, torch.float64]


def _tol(dtype: torch.dtype) -> float:
    return 2e-6 if dtype == torch.float32 else 1e-12


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True)


def _is_rotation(R: torch.Tensor, tol: float) -> None:
    eye = torch.eye(3, dtype=R.dtype).expand(R.shape)
    assert_close(R.transpose(-1, -2) @ R, eye, tol, "R^T R")
    assert_close(torch.det(R), torch.ones(R.shape[:-2], dtype=R.dtype), tol, "det R")


# --- 6D form ----------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
def test_6d_round_trip(dtype: torch.dtype) -> None:
    rot = roma.random_rotmat(2 * 3 * 5, dtype=dtype, generator=_gen(0)).reshape(2, 3, 5, 3, 3)
    six = rotmat_to_6d(rot)
    assert six.shape == (2, 3, 5, 6) and six.dtype == dtype
    assert_close(six, rot[..., :2].reshape(2, 3, 5, 6), 0.0, "first two columns, row by row")
    assert_close(rot6d_to_rotmat(six), rot, _tol(dtype), "6D round trip")
    assert_close(rotmat_to_6d(torch.eye(3, dtype=dtype)),
                 torch.tensor([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], dtype=dtype), 0.0, "identity")


def test_6d_of_any_numbers_is_a_rotation_with_gradients() -> None:
    x = torch.randn(7, 6, generator=_gen(1), dtype=torch.float64, requires_grad=True)
    R = rot6d_to_rotmat(x)
    _is_rotation(R.detach(), 1e-12)
    # Gram-Schmidt keeps the first column's direction
    first = x.detach().reshape(7, 3, 2)[..., 0]
    assert_close(R.detach()[..., 0], _unit(first), 1e-12, "first column")
    assert torch.autograd.gradcheck(rot6d_to_rotmat, (x,))


def test_6d_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"rot6d must have shape \(\.\.\., 6\), got \(4, 5\)"):
        rot6d_to_rotmat(torch.zeros(4, 5))
    with pytest.raises(ValueError, match="rotations must have shape"):
        rotmat_to_6d(torch.zeros(4, 3, 2))
    with pytest.raises(TypeError, match="rot6d must be a torch.Tensor"):
        rot6d_to_rotmat(np.zeros(6))


# --- rotation_between -------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
def test_rotation_between_generic_vectors(dtype: torch.dtype) -> None:
    a = _unit(torch.randn(200, 3, generator=_gen(2), dtype=dtype))
    b = _unit(torch.randn(200, 3, generator=_gen(3), dtype=dtype))
    R = rotation_between(a, b)
    assert R.shape == (200, 3, 3) and R.dtype == dtype
    _is_rotation(R, _tol(dtype))
    assert_close((R @ a[..., None])[..., 0], b, _tol(dtype), "R a = b")
    # the smallest rotation: about a x b, by the angle between a and b
    rotvec = roma.rotmat_to_rotvec(R.double())
    angle = torch.acos((a * b).sum(-1).double().clamp(-1, 1))
    assert_close(rotvec.norm(dim=-1), angle, 1e-5 if dtype == torch.float32 else 1e-9, "angle")
    axis = _unit(torch.linalg.cross(a, b).double())
    assert_close(_unit(rotvec), axis, 1e-4 if dtype == torch.float32 else 1e-9, "axis")


@pytest.mark.parametrize("dtype", DTYPES)
def test_rotation_between_same_vectors_is_the_identity(dtype: torch.dtype) -> None:
    a = _unit(torch.randn(20, 3, generator=_gen(4), dtype=dtype))
    a = torch.cat([a, torch.eye(3, dtype=dtype), -torch.eye(3, dtype=dtype)])
    R = rotation_between(a, a)
    assert_close(R, torch.eye(3, dtype=dtype).expand_as(R), _tol(dtype), "identity")


@pytest.mark.parametrize("dtype", DTYPES)
def test_rotation_between_opposite_vectors_is_a_half_turn(dtype: torch.dtype) -> None:
    a = _unit(torch.randn(20, 3, generator=_gen(5), dtype=dtype))
    a = torch.cat([a, torch.eye(3, dtype=dtype), -torch.eye(3, dtype=dtype)])
    R = rotation_between(a, -a)
    _is_rotation(R, _tol(dtype))
    assert_close((R @ a[..., None])[..., 0], -a, _tol(dtype), "R a = -a")
    # a half turn (trace -1) about an axis perpendicular to a
    trace = R.diagonal(dim1=-2, dim2=-1).sum(-1)
    assert_close(trace, -torch.ones_like(trace), 10 * _tol(dtype), "trace of a half turn")
    axis = (R + torch.eye(3, dtype=dtype)).sum(-1)  # columns of R + I are multiples of the axis
    assert_close((axis * a).sum(-1), torch.zeros_like(trace), 10 * _tol(dtype), "axis . a")


@pytest.mark.parametrize("dtype", DTYPES)
def test_rotation_between_nearly_opposite_vectors(dtype: torch.dtype) -> None:
    """Just inside and outside the degenerate zone: R a = b either way, the angle near pi."""
    a = torch.tensor([0.0, 0.0, 1.0], dtype=dtype).expand(4, 3)
    eps = math.sqrt(torch.finfo(dtype).eps)
    offsets = torch.tensor([0.1, 0.9, 1.1, 10.0], dtype=dtype) * eps
    b = _unit(torch.stack([offsets, torch.zeros(4, dtype=dtype), -torch.ones(4, dtype=dtype)],
                          -1))
    R = rotation_between(a, b)
    _is_rotation(R, _tol(dtype))
    tol = 1e-5 if dtype == torch.float32 else 1e-9
    assert_close((R @ a[..., None])[..., 0], b, tol, "R a = b")
    angle = roma.rotmat_to_rotvec(R.double()).norm(dim=-1)
    assert bool((angle > math.pi - 2 * offsets.double().max() - 1e-3).all())


def test_rotation_between_broadcasts_and_checks() -> None:
    a = torch.tensor([1.0, 0.0, 0.0])
    b = _unit(torch.randn(2, 5, 3, generator=_gen(6)))
    assert rotation_between(a, b).shape == (2, 5, 3, 3)
    with pytest.raises(ValueError, match=r"a must have shape \(\.\.\., 3\), got \(2,\)"):
        rotation_between(torch.zeros(2), b)


# --- rotz -------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", DTYPES)
def test_rotz_matches_roma_and_cos_sin(dtype: torch.dtype) -> None:
    angle = torch.linspace(-7.0, 7.0, 29, dtype=dtype).reshape(29, 1)
    angle = torch.cat([angle, torch.tensor([[0.0], [1e-8], [-3e-7]], dtype=dtype)])
    R = rotz(angle)
    assert R.shape == (32, 1, 3, 3) and R.dtype == dtype
    assert_close(R[:, 0], roma.euler_to_rotmat("z", angle), _tol(dtype), "rotz vs roma")
    c, s, zero = torch.cos(angle), torch.sin(angle), torch.zeros_like(angle)
    expected = torch.stack([torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1),
                            torch.stack([zero, zero, torch.ones_like(c)], -1)], -2)
    assert_close(R, expected, 1e-7 if dtype == torch.float32 else 1e-13, "cos/sin")
    assert_close(R[..., 2, :], expected[..., 2, :], 0.0, "exact z row")
    assert_close(R[..., :, 2], expected[..., :, 2], 0.0, "exact z column")
    _is_rotation(R, _tol(dtype))
    # counter-clockwise seen from above: +x turns towards +y
    quarter = rotz(torch.tensor(math.pi / 2, dtype=dtype))
    assert quarter.shape == (3, 3)
    assert_close(quarter @ torch.tensor([1.0, 0.0, 0.0], dtype=dtype),
                 torch.tensor([0.0, 1.0, 0.0], dtype=dtype), _tol(dtype), "+x to +y")
    with pytest.raises(TypeError, match="angle must be a torch.Tensor"):
        rotz(0.3)


# --- heading ----------------------------------------------------------------------------------
def test_rest_forward_convention_matches_the_body_models() -> None:
    assert FORWARD == (0.0, -1.0, 0.0)
    assert_close(heading_direction(torch.eye(3, dtype=torch.float64)),
                 torch.tensor(FORWARD, dtype=torch.float64), 0.0, "rest heading")


@pytest.mark.parametrize("dtype", DTYPES)
def test_heading_of_upright_bodies_inverts_heading_rotation(dtype: torch.dtype) -> None:
    angles = torch.linspace(-3.0, 3.0, 13, dtype=dtype)
    R = heading_rotation(angles)
    assert_close(R, rotz(angles + math.pi / 2), 0.0, "heading_rotation = rotz(h + pi/2)")
    assert_close(heading_angle(R), angles, 1e-6 if dtype == torch.float32 else 1e-12)
    # the rest body faces -y: heading -pi/2; heading 0 needs a +90 degree turn about z
    assert_close(heading_angle(torch.eye(3, dtype=dtype)), torch.tensor(-math.pi / 2, dtype=dtype),
                 _tol(dtype))
    forward = heading_rotation(torch.zeros((), dtype=dtype)) @ torch.tensor(FORWARD, dtype=dtype)
    assert_close(forward, torch.tensor([1.0, 0.0, 0.0], dtype=dtype), _tol(dtype))
    with pytest.raises(TypeError, match="heading must be a torch.Tensor"):
        heading_rotation(0.0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_heading_of_tilted_bodies_is_the_ground_projection(dtype: torch.dtype) -> None:
    theta = torch.tensor([0.7, -2.0, 3.0], dtype=dtype)
    tilt = roma.rotvec_to_rotmat(torch.tensor([[0.3, 0.0, 0.0], [0.0, 0.2, 0.0],
                                               [0.5, -0.4, 0.1]], dtype=dtype))
    R = heading_rotation(theta) @ tilt
    forward = -R[..., :, 1]
    expected = torch.atan2(forward[..., 1], forward[..., 0])
    assert_close(heading_angle(R), expected, 1e-6 if dtype == torch.float32 else 1e-12)
    h = heading_direction(R)
    assert_close(h[..., 2], torch.zeros(3, dtype=dtype), 0.0, "on the ground")
    assert_close(h.norm(dim=-1), torch.ones(3, dtype=dtype), _tol(dtype), "unit")
    # a small tilt about the body's left-right axis leaves the heading alone
    pitch = heading_rotation(theta) @ roma.rotvec_to_rotmat(
        torch.tensor([0.4, 0.0, 0.0], dtype=dtype))
    assert_close(heading_angle(pitch), theta, 1e-6 if dtype == torch.float32 else 1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_heading_of_vertical_bodies_falls_back_on_the_up_direction(dtype: torch.dtype) -> None:
    # tip the rest body backwards (about +x) by 90 degrees: forward points up, head points +y
    lying = roma.rotvec_to_rotmat(torch.tensor([-math.pi / 2, 0.0, 0.0], dtype=dtype))
    assert_close(-lying[:, 1], torch.tensor([0.0, 0.0, 1.0], dtype=dtype), _tol(dtype))
    h = heading_direction(lying)
    assert_close(h, torch.tensor([0.0, -1.0, 0.0], dtype=dtype), _tol(dtype), "limit")
    # the limit of the tipping motion: nearly lying gives nearly the same heading
    almost = roma.rotvec_to_rotmat(torch.tensor([-math.pi / 2 + 1e-3, 0.0, 0.0], dtype=dtype))
    assert_close(heading_direction(almost), h, 1e-6 if dtype == torch.float32 else 1e-9)
    face_down = roma.rotvec_to_rotmat(torch.tensor([math.pi / 2, 0.0, 0.0], dtype=dtype))
    assert_close(heading_direction(face_down), h, _tol(dtype), "face down")
    # lying on its back, turned to face +x first: the heading stays +x
    turned = heading_rotation(torch.zeros((), dtype=dtype)) @ lying
    assert_close(heading_angle(turned), torch.zeros((), dtype=dtype), _tol(dtype))
    assert HEADING_EPS > 0


def test_heading_batches_and_checks() -> None:
    R = roma.random_rotmat(2 * 4, generator=_gen(7)).reshape(2, 4, 3, 3)
    assert heading_angle(R).shape == (2, 4)
    assert heading_direction(R).shape == (2, 4, 3)
    with pytest.raises(ValueError, match="root_rotation must have shape"):
        heading_angle(torch.zeros(3))
    with pytest.raises(ValueError, match="root_rotation must have shape"):
        heading_direction(torch.zeros(4, 3, 2))
