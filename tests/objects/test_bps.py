"""Basis point set: determinism, the ball, distances and offsets against a naive loop,
checkpoint round trips, input checks."""

from __future__ import annotations

import pytest
import torch

from goalgrasp.objects import BPSBasis, ObjectSurface, builtin_object, place_object
from goalgrasp.objects import bps as bps_module


def naive_offsets(basis: torch.Tensor, points: torch.Tensor, centre: torch.Tensor):
    """(B, K, 3) by explicit loops over batch elements and basis points."""
    out = torch.zeros(points.shape[0], basis.shape[0], 3, dtype=points.dtype)
    for b in range(points.shape[0]):
        for k in range(basis.shape[0]):
            diff = points[b] - (centre[b] + basis[k])
            out[b, k] = diff[diff.norm(dim=-1).argmin()]
    return out


def random_points(b: int, n: int, seed: int, dtype=torch.float32) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return 0.1 * torch.randn(b, n, 3, generator=gen, dtype=dtype)


def test_create_is_deterministic_and_ignores_the_global_seed():
    torch.manual_seed(123)
    a = BPSBasis.create(seed=0)
    torch.manual_seed(456)
    b = BPSBasis.create(seed=0)
    c = BPSBasis.create(seed=1)
    torch.testing.assert_close(a.points, b.points, atol=0, rtol=0)
    assert not torch.allclose(a.points, c.points)
    assert a.points.shape == (1024, 3) and a.points.dtype == torch.float32
    assert a.n_points == 1024 and float(a.radius) == pytest.approx(0.15)


def test_points_are_uniform_in_the_ball():
    basis = BPSBasis.create(n_points=4096, radius=0.15, seed=0)
    r = basis.points.norm(dim=-1)
    assert r.max() <= 0.15 + 1e-7
    # uniform in volume: a share (r0 / R)^3 lies within r0
    assert (r < 0.075).float().mean() == pytest.approx(0.125, abs=0.02)
    assert (r < 0.12).float().mean() == pytest.approx(0.512, abs=0.03)
    # no preferred direction
    assert basis.points.mean(0).abs().max() < 0.005


def test_distances_and_offsets_match_a_naive_loop():
    basis = BPSBasis.create(n_points=64, seed=3)
    points = random_points(2, 50, seed=0)
    centre = torch.tensor([[0.01, -0.02, 0.03], [0.5, 0.2, 0.8]])
    points[1] += centre[1]
    ref = naive_offsets(basis.points, points, centre)
    offsets = basis.encode_offsets(points, centre)
    torch.testing.assert_close(offsets, ref, atol=1e-7, rtol=0)
    dist = basis.encode_distances(points, centre)
    assert dist.shape == (2, 64)
    torch.testing.assert_close(dist, ref.norm(dim=-1), atol=1e-7, rtol=0)
    torch.testing.assert_close(basis(points, centre), dist)


def test_offsets_point_to_the_nearest_target():
    basis = BPSBasis.create(seed=0)
    placed = place_object(builtin_object("mug"), (0.3, 0.1, 0.7), 0.4)
    surface = ObjectSurface.from_object(placed, n_samples=2048)
    targets = surface.samples[None]
    centre = torch.from_numpy(placed.centre)[None]
    offsets = basis.encode_offsets(targets, centre)
    hit = centre[:, None] + basis.points[None] + offsets  # (1, 1024, 3)
    gap = (hit[0, :, None] - targets[0, None]).norm(dim=-1)  # (1024, 2048)
    assert gap.min(1).values.max() < 1e-6  # each end point is a target point ...
    all_dist = (centre[0] + basis.points)[:, None].sub(targets[0][None]).norm(dim=-1)
    torch.testing.assert_close(offsets[0].norm(dim=-1), all_dist.min(1).values, atol=1e-6, rtol=0)


def test_translation_invariance_and_dtype():
    basis = BPSBasis.create(n_points=256, seed=0)
    points = random_points(3, 100, seed=1, dtype=torch.float64)
    centre = torch.zeros(3, 3, dtype=torch.float64)
    shift = torch.tensor([2.0, -1.0, 0.5], dtype=torch.float64)
    d0 = basis.encode_distances(points, centre)
    d1 = basis.encode_distances(points + shift, centre + shift)
    assert d0.dtype == torch.float64
    torch.testing.assert_close(d0, d1, atol=1e-12, rtol=0)


def test_chunked_search_matches(monkeypatch):
    basis = BPSBasis.create(n_points=128, seed=0)
    points = random_points(5, 300, seed=2)
    centre = torch.zeros(5, 3)
    full = basis.encode_offsets(points, centre)
    monkeypatch.setattr(bps_module, "_CHUNK", 1000)  # one batch element per chunk
    torch.testing.assert_close(basis.encode_offsets(points, centre), full, atol=0, rtol=0)


def test_gradients_flow_to_the_points():
    basis = BPSBasis.create(n_points=128, seed=0)
    points = random_points(2, 40, seed=3).requires_grad_(True)
    centre = torch.zeros(2, 3, requires_grad=True)
    basis.encode_distances(points, centre).sum().backward()
    assert torch.isfinite(points.grad).all() and points.grad.abs().sum() > 0
    assert torch.isfinite(centre.grad).all()


def test_state_dict_and_tensor_round_trips():
    basis = BPSBasis.create(seed=7)
    other = BPSBasis.create(seed=8)
    other.load_state_dict(basis.state_dict())
    torch.testing.assert_close(other.points, basis.points, atol=0, rtol=0)
    rebuilt = BPSBasis.from_state_dict(basis.state_dict())
    torch.testing.assert_close(rebuilt.points, basis.points, atol=0, rtol=0)
    assert float(rebuilt.radius) == pytest.approx(0.15)
    tensor = basis.to_tensor()
    tensor += 1.0  # a copy: the basis is untouched
    again = BPSBasis.from_tensor(basis.to_tensor(), radius=0.15)
    torch.testing.assert_close(again.points, basis.points, atol=0, rtol=0)
    small = BPSBasis.create(n_points=16)
    with pytest.raises(RuntimeError, match="size mismatch"):
        small.load_state_dict(basis.state_dict())


def test_wrong_tensors_are_rejected():
    with pytest.raises(ValueError, match=r"points must have shape \(K, 3\), got \(1024, 2\)"):
        BPSBasis.from_tensor(torch.zeros(1024, 2))
    with pytest.raises(TypeError, match="torch.Tensor"):
        BPSBasis.from_tensor([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="outside the given radius"):
        BPSBasis.from_tensor(torch.ones(4, 3), radius=0.15)
    with pytest.raises(ValueError, match="lacks"):
        BPSBasis.from_state_dict({"points": torch.zeros(4, 3)})
    with pytest.raises(ValueError, match="n_points must be a positive int"):
        BPSBasis.create(n_points=0)
    basis = BPSBasis.create(n_points=32)
    with pytest.raises(ValueError, match=r"object_points must have shape \(B, N, 3\)"):
        basis.encode_distances(torch.zeros(10, 3), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="batch size 2 but centre has 3"):
        basis.encode_distances(torch.zeros(2, 10, 3), torch.zeros(3, 3))
    with pytest.raises(ValueError, match="NaN or infinite"):
        basis.encode_offsets(torch.full((1, 5, 3), float("nan")), torch.zeros(1, 3))
