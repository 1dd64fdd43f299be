"""Surface queries: signed distance against analytic and brute-force references, signs,
gradients, nearest points, inside tests, batching and input checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.objects import ObjectSurface, builtin_object, load_object, place_object
from goalgrasp.objects.surface import _knn_dense

SPHERE_R = 0.035  # the built-in sphere: icosphere, 5120 faces, resting on z = 0
# Largest gap between that icosphere and the true sphere (its faces' sagitta), meters.
SPHERE_MESH_TOL = 5e-5


@pytest.fixture(scope="module")
def sphere():
    return ObjectSurface.from_object(builtin_object("sphere"))


@pytest.fixture(scope="module")
def box():
    return ObjectSurface.from_object(builtin_object("box"))


@pytest.fixture(scope="module")
def mug():
    return ObjectSurface.from_object(builtin_object("mug"))


def around(obj_surface: ObjectSurface, n: int, margin: float, seed: int) -> torch.Tensor:
    """(n, 3) points uniform in the object's bounding box grown by ``margin`` meters."""
    gen = torch.Generator().manual_seed(seed)
    lo = obj_surface.vertices.min(0).values - margin
    hi = obj_surface.vertices.max(0).values + margin
    return lo + (hi - lo) * torch.rand(n, 3, generator=gen)


def box_sdf(points: torch.Tensor, half: torch.Tensor, centre: torch.Tensor) -> torch.Tensor:
    q = (points - centre).abs() - half
    outside = q.clamp_min(0).norm(dim=-1)
    inside = q.max(-1).values.clamp_max(0)
    return outside + inside


def test_sphere_signed_distance_matches_analytic(sphere):
    pts = around(sphere, 2000, 0.03, seed=0)
    centre = torch.tensor([0.0, 0.0, SPHERE_R])
    analytic = (pts - centre).norm(dim=-1) - SPHERE_R
    sd = sphere.signed_distance(pts)
    assert sd.shape == (2000,) and sd.dtype == torch.float32
    err = (sd - analytic).abs()
    assert err.max() < SPHERE_MESH_TOL, f"max error {err.max():.3g} m"
    inside = analytic < -SPHERE_MESH_TOL
    outside = analytic > SPHERE_MESH_TOL
    assert inside.sum() > 100 and outside.sum() > 100
    assert (sd[inside] < 0).all() and (sd[outside] > 0).all()


def test_box_signed_distance_is_exact(box):
    pts = around(box, 3000, 0.04, seed=1)
    half = torch.tensor([0.095, 0.035, 0.135])
    analytic = box_sdf(pts, half, torch.tensor([0.0, 0.0, 0.135]))
    err = (box.signed_distance(pts) - analytic).abs()
    assert err.max() < 2e-6, f"max error {err.max():.3g} m"  # float32 rounding only


def test_distance_matches_brute_force_reference():
    """Against trimesh's closest point on every triangle (no candidate search at all)."""
    obj = builtin_object("handle")
    surface = ObjectSurface.from_object(obj)
    pts = torch.cat([around(surface, 300, 0.03, seed=2), surface.samples[:300] + 0.002])
    tri = obj.vertices.astype(np.float64)[obj.faces]
    ref = []
    for p in pts.double().numpy():
        closest = trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), 0))
        ref.append(np.linalg.norm(closest - p, axis=1).min())
    err = (surface.nearest(pts).distances.double() - torch.tensor(ref)).abs()
    assert err.max() < 1e-6, f"max error {err.max():.3g} m"


def test_agrees_with_exact_on_the_mug(mug):
    pts = around(mug, 800, 0.02, seed=3)
    exact = mug.exact_signed_distance(pts)
    ours = mug.signed_distance(pts)
    # trimesh's own candidate search is off by up to ~2e-5 m now and then
    assert (ours - exact).abs().max() < 5e-5
    clear = exact.abs() > 1e-3
    assert (mug.contains(pts)[clear] == mug.exact_contains(pts)[clear]).all()
    assert mug.contains(pts).dtype == torch.bool


def test_nearest_points_lie_on_their_faces(mug):
    pts = around(mug, 500, 0.02, seed=4)
    res = mug.nearest(pts)
    tri = mug.vertices[mug.faces[res.face_index]].double().numpy()
    on = trimesh.triangles.closest_point(tri, res.points.double().numpy())
    np.testing.assert_allclose(on, res.points.double().numpy(), atol=1e-7)
    np.testing.assert_allclose(res.distances, (pts - res.points).norm(dim=-1), atol=1e-7)
    np.testing.assert_allclose(res.normals.norm(dim=-1), 1.0, atol=1e-5)
    np.testing.assert_allclose(res.signed_distances.abs(), res.distances, atol=0)


def test_sphere_normals_and_gradients_point_outwards(sphere):
    centre = torch.tensor([0.0, 0.0, SPHERE_R])
    pts = around(sphere, 400, 0.03, seed=5).requires_grad_(True)
    sd = sphere.signed_distance(pts)
    (grad,) = torch.autograd.grad(sd.sum(), pts)
    radial = (pts.detach() - centre) / (pts.detach() - centre).norm(dim=-1, keepdim=True)
    keep = sd.detach().abs() > 1e-4
    assert torch.isfinite(grad).all()
    np.testing.assert_allclose(grad[keep].norm(dim=-1), 1.0, atol=1e-4)
    assert ((grad * radial).sum(-1)[keep] > 0.99).all()
    normals = sphere.nearest(pts.detach()).normals
    assert ((normals * radial).sum(-1) > 0.99).all()


def test_gradcheck_float64():
    surface = ObjectSurface.from_object(builtin_object("mug")).to(torch.float64)
    assert surface.dtype == torch.float64 and surface.faces.dtype == torch.int64
    pts = around(surface, 6, 0.01, seed=6).double().requires_grad_(True)
    assert torch.autograd.gradcheck(surface.signed_distance, (pts,), eps=1e-7, atol=1e-5)
    # the gradient stays finite on the surface itself
    on = surface.samples[:20].clone().requires_grad_(True)
    surface.signed_distance(on).sum().backward()
    assert torch.isfinite(on.grad).all()


def test_leading_dimensions_and_dtypes(box):
    pts = around(box, 2 * 3 * 40, 0.02, seed=7)
    flat = box.nearest(pts)
    res = box.nearest(pts.reshape(2, 3, 40, 3))
    assert res.points.shape == (2, 3, 40, 3) and res.signed_distances.shape == (2, 3, 40)
    assert res.face_index.shape == (2, 3, 40) and res.face_index.dtype == torch.int64
    torch.testing.assert_close(res.signed_distances.reshape(-1), flat.signed_distances)
    # float64 queries on a float32 surface are computed in the surface's dtype
    assert box.signed_distance(pts.double()).dtype == torch.float32


def test_input_checks(box):
    with pytest.raises(ValueError, match=r"shape \(\.\.\., P, 3\), got \(10, 2\)"):
        box.signed_distance(torch.zeros(10, 2))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., P, 3\)"):
        box.signed_distance(torch.zeros(3))
    with pytest.raises(TypeError, match="torch.Tensor"):
        box.signed_distance(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="NaN or infinite"):
        box.signed_distance(torch.full((4, 3), float("nan")))
    with pytest.raises(TypeError, match="ObjectMesh or PlacedObject"):
        ObjectSurface.from_object("box")
    with pytest.raises(ValueError, match=r"shapes \(V, 3\) and \(F, 3\)"):
        ObjectSurface(np.zeros((4, 3)), np.zeros((0, 3), np.int64))


def test_dense_search_matches_kd_tree(mug):
    """The search used off the CPU (chunked distance matrices) finds the same neighbours."""
    pts = around(mug, 300, 0.02, seed=8)
    tree_idx = mug._knn(pts)
    dense_idx = _knn_dense(pts, mug.search_points, mug.k)
    d_tree = (mug.search_points[tree_idx] - pts[:, None]).norm(dim=-1).sort(1).values
    d_dense = (mug.search_points[dense_idx] - pts[:, None]).norm(dim=-1).sort(1).values
    torch.testing.assert_close(d_dense, d_tree, atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ["box", "bottle", "mug"])
def test_walked_faces_follow_points_that_move_a_little(name):
    """Walking on from a moment-ago triangle finds the searched one for points near the
    surface moving half a millimetre (on a thin wall, now and then not: the nearest point can
    jump to the other side); measuring to given faces is the searched distance there, a stale
    face only ever overestimates, and the walk gradient is the search's."""
    surface = ObjectSurface.from_object(builtin_object(name))
    pts = around(surface, 20_000, 0.01, seed=11)
    pts = pts[surface.signed_distance(pts).abs() < 0.005][:1000]  # where fingers are
    start = surface.nearest_faces(pts)
    assert torch.equal(start, surface.nearest(pts).face_index)
    gen = torch.Generator().manual_seed(12)
    moved = pts + 0.0005 * torch.randn(pts.shape, generator=gen)
    walked = surface.nearest_faces(moved, start)
    searched = surface.signed_distance(moved)
    error = (surface.signed_distance(moved, walked) - searched).abs()
    assert float((error > 1e-6).float().mean()) < 0.03 and float(error.max()) < 0.003
    stale = surface.signed_distance(moved, start)
    assert (stale.abs() >= searched.abs() - 1e-7).all()
    moved.requires_grad_(True)
    surface.signed_distance(moved, walked).sum().backward()
    torch.testing.assert_close(moved.grad.norm(dim=-1), torch.ones(len(moved)), atol=3e-3,
                               rtol=0)


def test_placed_object_queries_in_the_world_frame():
    obj = builtin_object("mug")
    placed = place_object(obj, (0.6, -0.2, 0.74), 1.1)
    world = ObjectSurface.from_object(placed)
    canonical = ObjectSurface.from_object(obj)
    pts = around(world, 500, 0.02, seed=9)
    pose = torch.from_numpy(placed.pose).float()
    local = (pts - pose[:3, 3]) @ pose[:3, :3]  # world -> object frame
    torch.testing.assert_close(
        world.signed_distance(pts), canonical.signed_distance(local), atol=2e-6, rtol=0
    )


def test_exact_versions_sign_and_shape(sphere):
    centre = torch.tensor([[0.0, 0.0, SPHERE_R], [0.0, 0.0, SPHERE_R + 0.1]])
    exact = sphere.exact_signed_distance(centre[None])
    assert exact.shape == (1, 2)
    assert exact[0, 0] == pytest.approx(-SPHERE_R, abs=SPHERE_MESH_TOL)
    assert exact[0, 1] == pytest.approx(0.1 - SPHERE_R, abs=SPHERE_MESH_TOL)
    assert sphere.exact_contains(centre).tolist() == [True, False]
    with pytest.raises(ValueError, match=r"\(\.\.\., P, 3\)"):
        sphere.exact_contains(torch.zeros(5))


def test_scanned_object_agrees_with_exact(gso_dir: Path):
    index = json.loads((gso_dir / "index.json").read_text())
    name = next(e["name"] for e in sorted(index, key=lambda e: e["name"]) if e["watertight"])
    surface = ObjectSurface.from_object(load_object(gso_dir / f"{name}.ply"))
    pts = around(surface, 800, 0.02, seed=10)
    exact = surface.exact_signed_distance(pts)
    assert (surface.signed_distance(pts) - exact).abs().max() < 5e-5
    clear = exact.abs() > 1e-3
    assert (surface.contains(pts)[clear] == surface.exact_contains(pts)[clear]).all()
