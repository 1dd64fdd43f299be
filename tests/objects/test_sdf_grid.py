"""The sampled SDF grid against the exact surface queries."""

import torch

from goalgrasp.objects import ObjectSurface, builtin_object, place_object
from goalgrasp.objects.sdf_grid import SDFGrid


def test_grid_matches_exact_near_the_surface_and_keeps_signs():
    placed = place_object(builtin_object("bottle"), (0.5, 0.2, 0.8), 0.4)
    surface = ObjectSurface.from_object(placed)
    grid = SDFGrid.from_object(placed, surface=surface)
    g = torch.Generator().manual_seed(0)
    centre = torch.tensor(placed.centre, dtype=torch.float32)
    points = centre + 0.06 * torch.randn(5000, 3, generator=g)
    exact = surface.signed_distance(points)
    approx = grid(points)
    near = exact.abs() < 0.01
    assert int(near.sum()) > 500
    assert float((approx - exact)[near].abs().max()) < 0.002          # 2 mm near the surface
    clear = exact.abs() > 0.003
    assert bool(((approx < 0) == (exact < 0))[clear].all())           # signs agree
    far = torch.tensor([[5.0, 5.0, 5.0]])
    assert float(grid(far)) > 4.0                                      # beyond the grid: far


def test_grid_is_differentiable():
    grid = SDFGrid.from_object(place_object(builtin_object("sphere"), (0.0, 0.0, 0.0), 0.0))
    p = torch.tensor([[0.05, 0.0, 0.035]], requires_grad=True)          # right of the ball
    grid(p).sum().backward()
    assert p.grad[0, 0] > 0.5                                          # gradient ~ outward normal


def test_box_signed_distance_known_values():
    from goalgrasp.objects.sdf_grid import box_signed_distance

    centre, size = torch.tensor([0.0, 0.0, 0.4]), torch.tensor([1.0, 2.0, 0.8])
    points = torch.tensor([[0.0, 0.0, 0.4], [0.0, 0.0, 1.0], [0.8, 0.0, 0.4], [0.8, 1.3, 0.4]])
    d = box_signed_distance(points, centre, size)
    expected = torch.tensor([-0.4, 0.2, 0.3, (0.3 ** 2 + 0.3 ** 2) ** 0.5])
    assert torch.allclose(d, expected, atol=1e-6)
