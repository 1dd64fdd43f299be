"""PosedSurfaces: B canonical objects queried through their poses, against a naive loop."""

import math

import numpy as np
import pytest
import torch

from goalgrasp.objects import (
    ObjectSurface,
    PosedSurfaces,
    SDFGrid,
    builtin_object,
    place_object,
)
from tests.conftest import assert_close


def _rotation(axis, angle) -> torch.Tensor:
    """(3, 3) float64 rotation about ``axis`` by ``angle`` radians (Rodrigues)."""
    k = torch.tensor(axis, dtype=torch.float64)
    k = k / k.norm()
    K = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]],
                     dtype=torch.float64)
    return torch.eye(3, dtype=torch.float64) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _pose(axis, angle, position) -> torch.Tensor:
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, :3] = _rotation(axis, angle)
    pose[:3, 3] = torch.tensor(position, dtype=torch.float64)
    return pose


@pytest.fixture(scope="module")
def backends():
    mug, box = builtin_object("mug"), builtin_object("box")
    exact = {"mug": ObjectSurface.from_object(mug), "box": ObjectSurface.from_object(box)}
    grid = {k: SDFGrid.from_object(o, max_cells=40, surface=exact[k])
            for k, o in (("mug", mug), ("box", box))}
    return {"exact": exact, "grid": grid}


# Items 0, 2, 3 see the box, 1, 4 the mug at one pose and 5 the mug at another (tilted) pose.
_ITEMS = [("box", ((0, 0, 1), 0.3, (1.0, 0.0, 0.9))), ("mug", ((1, 2, 0.5), 1.1, (0.3, -0.2, 0.7))),
          ("box", ((0, 0, 1), 0.3, (1.0, 0.0, 0.9))), ("box", ((1, 0, 0), 2.0, (0.0, 1.0, 0.5))),
          ("mug", ((1, 2, 0.5), 1.1, (0.3, -0.2, 0.7))), ("mug", ((0, 1, 0), -0.7, (0, 0, 1.0)))]


def _batch(kind, backends, dtype=torch.float32):
    surfaces = [backends[kind][name] for name, _ in _ITEMS]
    poses = torch.stack([_pose(*p) for _, p in _ITEMS])
    g = torch.Generator().manual_seed(0)
    points = poses[:, None, :3, 3] + 0.05 * torch.randn(len(_ITEMS), 40, 3, generator=g,
                                                        dtype=torch.float64)
    return surfaces, poses, points.to(dtype)


def _naive(surface, pose, points):
    """Offsets (P, 3) and signed distances (P,) of world points (P, 3), one item at a time."""
    rot, trans = pose[:3, :3].to(points), pose[:3, 3].to(points)
    local = (points - trans) @ rot
    if isinstance(surface, SDFGrid):
        from goalgrasp.objects.sdf_grid import grid_offsets

        return grid_offsets(surface, local) @ rot.T, surface(local).to(points)
    q = surface.nearest(local)
    return (q.points.to(points) - local) @ rot.T, q.signed_distances.to(points)


@pytest.mark.parametrize("kind", ["exact", "grid"])
def test_matches_a_naive_per_item_loop(backends, kind):
    surfaces, poses, points = _batch(kind, backends)
    posed = PosedSurfaces(surfaces, poses)
    query = posed.nearest(points)
    sd = posed.signed_distance(points)
    for b, (surface, pose) in enumerate(zip(surfaces, poses, strict=True)):
        off, dist = _naive(surface, pose, points[b])
        assert_close(query.offsets[b], off, 1e-6, f"offsets of item {b}")
        assert_close(query.signed_distances[b], dist, 1e-6, f"distances of item {b}")
        assert_close(sd[b], dist, 1e-6, f"signed_distance of item {b}")
    # The offsets end on the surface: the point plus its offset is at distance ~0.
    if kind == "exact":
        assert float(posed.signed_distance(points + query.offsets).abs().max()) < 1e-5


def test_repeated_objects_are_queried_once_per_group(backends, monkeypatch):
    surfaces, poses, points = _batch("exact", backends)
    calls = []
    for surface in backends["exact"].values():
        original = surface.nearest
        monkeypatch.setattr(surface, "nearest",
                            lambda p, f=original: calls.append(p.shape[0]) or f(p))
    PosedSurfaces(surfaces, poses).nearest(points)
    assert sorted(calls) == [3, 3]                      # box items 0, 2, 3; mug items 1, 4, 5


def test_one_item_broadcasts_over_any_leading_shape(backends):
    obj = builtin_object("mug")
    placed = place_object(obj, (0.3, -0.2, 0.75), 1.1)
    world = ObjectSurface.from_object(placed)
    posed = PosedSurfaces(SDFGrid.from_object(obj), placed.pose)     # a (4, 4) pose: one item
    assert len(posed) == 1
    g = torch.Generator().manual_seed(1)
    points = torch.tensor(placed.centre) + 0.05 * torch.randn(4, 500, 3, generator=g)
    sd = posed(points)
    assert sd.shape == (4, 500)
    exact = world.signed_distance(points)
    near = exact.abs() < 0.01
    assert float((sd - exact)[near].abs().max()) < 0.002            # the grid through the pose
    assert torch.equal(posed(points[0]), sd[0])                      # (P, 3) as well


def test_items_sharing_a_grid_at_different_poses(backends):
    """As the synthesis batches scenes: each item measured against its own placement."""
    grid = backends["grid"]["mug"]
    placed = [place_object(builtin_object("mug"), pos, yaw)
              for pos, yaw in (((0.0, 0.0, 0.7), 0.3), ((1.0, 0.0, 0.9), -1.0))]
    owner = [1, 0, 1]
    posed = PosedSurfaces(grid, np.stack([placed[k].pose for k in owner]))
    g = torch.Generator().manual_seed(2)
    points = torch.stack([torch.tensor(placed[k].centre) for k in owner])[:, None] + 0.05 * (
        torch.randn(3, 50, 3, generator=g))
    points.requires_grad_()
    sd = posed(points)
    expected = torch.stack([PosedSurfaces(grid, placed[k].pose)(points[b])
                            for b, k in enumerate(owner)])
    assert torch.equal(sd, expected)
    sd.sum().backward()
    assert bool((points.grad.norm(dim=-1).mean(1) > 0.5).all())     # gradients reach all items


def test_gradients_flow_and_match_finite_differences():
    sphere = ObjectSurface.from_object(builtin_object("sphere")).double()
    pose = _pose((1, 1, 0), 0.8, (0.2, -0.1, 0.9))
    posed = PosedSurfaces([sphere, sphere], torch.stack([pose, pose]))
    g = torch.Generator().manual_seed(3)
    direction = torch.randn(2, 5, 3, generator=g, dtype=torch.float64)
    local = direction / direction.norm(dim=-1, keepdim=True) * 0.05 + torch.tensor(
        [0.0, 0.0, 0.035], dtype=torch.float64)
    points = (local @ pose[:3, :3].T + pose[:3, 3]).requires_grad_()
    assert torch.autograd.gradcheck(posed.signed_distance, (points,), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda p: posed.nearest(p).offsets, (points,), eps=1e-6,
                                    atol=1e-6)


def test_dtype_and_device_follow_the_points(backends):
    surfaces, poses, points = _batch("exact", backends, torch.float64)
    query = PosedSurfaces(surfaces, poses.float()).nearest(points)
    assert query.offsets.dtype == torch.float64 and query.signed_distances.dtype == torch.float64
    assert query.offsets.device == points.device
    sd32 = PosedSurfaces(surfaces, poses).signed_distance(points.float())
    assert sd32.dtype == torch.float32
    assert_close(query.signed_distances.float(), sd32, 1e-5, "float64 against float32 points")


def test_indexing_selects_items(backends):
    surfaces, poses, points = _batch("grid", backends)
    posed = PosedSurfaces(surfaces, poses)
    full = posed(points)
    idx = torch.tensor([5, 0, 3])
    assert torch.equal(posed[idx](points[idx]), full[idx])
    assert torch.equal(posed[[1, 2]](points[1:3]), full[1:3])
    assert torch.equal(posed[2:4](points[2:4]), full[2:4])
    assert torch.equal(posed[4](points[4]), full[4])                  # one item: (P, 3) points
    assert len(posed[idx]) == 3 and posed[idx].surfaces[0] is surfaces[5]


def test_bad_inputs_raise_one_line_errors(backends):
    grid = backends["grid"]["box"]
    with pytest.raises(ValueError, match=r"one surface or one per pose: got 2 surfaces for 3"):
        PosedSurfaces([grid, grid], torch.eye(4).expand(3, 4, 4))
    with pytest.raises(ValueError, match=r"poses must have shape \(B, 4, 4\)"):
        PosedSurfaces(grid, torch.eye(3))
    with pytest.raises(TypeError, match="ObjectSurface or SDFGrid, got str"):
        PosedSurfaces(["box"], torch.eye(4))
    posed = PosedSurfaces(grid, torch.eye(4).expand(2, 4, 4))
    with pytest.raises(ValueError, match=r"points must have shape \(2, \.\.\., 3\) for 2"):
        posed(torch.zeros(3, 5, 3))
    with pytest.raises(ValueError, match=r"points must have shape \(B, \.\.\., 3\)"):
        posed(torch.zeros(2, 5, 2))
    with pytest.raises(TypeError, match="torch.Tensor"):
        posed(np.zeros((2, 5, 3)))


def test_an_empty_batch_and_one_point_per_item(backends):
    grid = backends["grid"]["box"]
    empty = PosedSurfaces([], torch.zeros(0, 4, 4))
    assert len(empty) == 0 and empty(torch.zeros(0, 7, 3)).shape == (0, 7)
    assert empty.nearest(torch.zeros(0, 7, 3)).offsets.shape == (0, 7, 3)
    posed = PosedSurfaces(grid, torch.eye(4).expand(3, 4, 4))
    points = torch.rand(3, 3)
    assert torch.equal(posed(points), posed(points[:, None])[:, 0])    # (B, 3): one per item


def test_nearest_faces_and_distances_to_them(backends):
    """Per item, the faces are the item's own search's; measured to them, the distances are
    the searched ones; a grid item has none (zeros) and ignores them."""
    surfaces, poses, points = _batch("exact", backends)
    posed = PosedSurfaces(surfaces, poses)
    faces = posed.nearest_faces(points)
    for i, (surface, pose) in enumerate(zip(surfaces, poses, strict=True)):
        local = ((points[i].double() - pose[:3, 3]) @ pose[:3, :3]).float()
        assert_close(surface.signed_distance(local, faces[i]), surface.signed_distance(local),
                     atol=1e-6)  # the item's own nearest triangles (ties aside)
    assert_close(posed.signed_distance(points, faces), posed.signed_distance(points), atol=1e-7)
    walked = posed.nearest_faces(points, faces)  # standing still: as near (ties may differ)
    assert_close(posed.signed_distance(points, walked), posed.signed_distance(points), atol=1e-7)
    grid = PosedSurfaces(*_batch("grid", backends)[:2])
    assert not grid.nearest_faces(points).any()
    assert_close(grid.signed_distance(points, faces), grid.signed_distance(points), atol=0)
