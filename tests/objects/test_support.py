"""Supports: the default table, boxes, meshes, none, and their one-line errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.objects import ObjectSurface, builtin_object, make_object, place_object
from goalgrasp.objects.grasp_limits import min_width
from goalgrasp.objects.support import (
    EDGE_INSET_M,
    TABLE_SIZE_M,
    box_support,
    make_support,
    mesh_support,
    support_depth,
)


def _inside_top(support, points: np.ndarray) -> bool:
    """All points (N, 2) lie inside the support's top footprint."""
    sd = support.signed_distance(torch.as_tensor(
        np.c_[points, np.full(len(points), support.top - 0.005)], dtype=torch.float32))
    return bool((sd < 0).all())


def test_the_default_table_stands_under_the_object_away_from_the_start():
    placed = place_object(builtin_object("mug"), (0.6, 0.2, 0.8), 0.7)
    start = np.array([-0.6, 0.2])
    table = make_support("table", placed, start)
    assert table.kind == "table" and table.top == pytest.approx(0.8, abs=1e-6)
    assert table.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-6)
    assert sorted(table.box_size[:2]) == pytest.approx(sorted(TABLE_SIZE_M))
    assert _inside_top(table, placed.vertices[:, :2])  # the whole footprint rests on it
    # The start is outside it, and the person's edge is EDGE_INSET_M before the object.
    start_sd = table.signed_distance(torch.tensor([[*start, 0.5]], dtype=torch.float32))
    assert float(start_sd) > 0.5
    edge = torch.tensor([[0.6 - EDGE_INSET_M - 0.01, 0.2, 0.4],
                         [0.6 - EDGE_INSET_M + 0.01, 0.2, 0.4]], dtype=torch.float32)
    assert (table.signed_distance(edge).sign() == torch.tensor([1.0, -1.0])).all()
    # Boxes: outward faces, so the mesh's exact distance agrees with the analytic one, for the
    # table going on down into the ground (below).
    pts = torch.rand(200, 3) * torch.tensor([2.0, 2.0, 1.2]) + torch.tensor([-0.4, -0.8, 0.0])
    deep = box_support(table.box_centre - np.array([0.0, 0.0, 5.0]),
                       table.box_size + np.array([0.0, 0.0, 10.0]), table.box_yaw)
    exact = ObjectSurface(deep.vertices, deep.faces).signed_distance(pts)
    assert torch.allclose(table.signed_distance(pts), exact, atol=1e-5)


@pytest.mark.parametrize("kind", ["box", "mesh"])
def test_a_support_on_the_ground_goes_on_down_into_it(kind):
    box = box_support((0.0, 0.0, 0.4), (0.8, 1.2, 0.8))
    support = box if kind == "box" else mesh_support(box.vertices, box.faces)
    # Under the table: inside at the floor and below it, 5 cm from the nearest side ...
    under = torch.tensor([[0.35, 0.0, 0.0], [0.35, 0.0, -0.05]], requires_grad=True)
    sd = support.signed_distance(under)
    assert sd.detach().numpy() == pytest.approx([-0.05, -0.05], abs=1e-5)
    # ... and the way out is sideways, never down through the bottom into the floor.
    (grad,) = torch.autograd.grad(sd.sum(), under)
    assert grad[:, 2].abs().max() < 1e-6 and (grad[:, 0] > 0.99).all()
    # A floating box keeps its bottom face.
    floating = box_support((0.0, 0.0, 1.0), (0.8, 1.2, 0.8))
    assert float(floating.signed_distance(torch.tensor([0.0, 0.0, 0.55]))) == pytest.approx(
        0.05, abs=1e-5)


def test_on_the_ground_no_table_and_none_is_empty():
    placed = place_object(builtin_object("bottle"), (0.6, 0.0, 0.0))
    assert make_support("table", placed, (0.0, 0.0)).empty
    none = make_support("none", place_object(builtin_object("bottle"), (0.6, 0.0, 0.8)),
                        (0.0, 0.0))
    assert none.empty and none.vertices.shape == (0, 3) and none.faces.shape == (0, 3)
    assert support_depth(none, np.zeros((3, 5, 3))).tolist() == [0.0, 0.0, 0.0]


def test_a_box_and_a_mesh_file(tmp_path):
    placed = place_object(builtin_object("box"), (1.0, -0.5, 0.7), math.pi / 2)
    box = make_support("box:1.0,0.6,0.7", placed, (1.0, -2.0))
    assert box.kind == "box" and box.top == pytest.approx(0.7)
    assert box.box_size.tolist() == pytest.approx([0.6, 1.0, 0.7])
    assert _inside_top(box, placed.vertices[:, :2])
    # A mesh: read like an object, bottom centre on the ground under the object, its yaw.
    slab = trimesh.creation.box((1.2, 0.4, 0.7))
    path = tmp_path / "bench.obj"
    slab.export(path)
    mesh = make_support(str(path), placed, (1.0, -2.0))
    assert mesh.kind == "mesh" and mesh.top == pytest.approx(0.7, abs=1e-5)
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    assert (lo[:2] + hi[:2]) / 2 == pytest.approx([1.0, -0.5], abs=1e-5)
    assert hi[1] - lo[1] == pytest.approx(1.2, abs=1e-5)  # turned by the object's yaw
    inside = mesh.signed_distance(torch.tensor([[1.0, -0.5, 0.35]]))
    assert float(inside) == pytest.approx(-0.2, abs=2e-3)


@pytest.mark.parametrize("spec, message", [
    ("box:1,2", "three sizes"), ("box:a,b,c", "three sizes"), ("box:1,0.5,-1", "three sizes"),
    ("box:1,0.6,0.5", "pass the object position's z"), ("shelf", "unknown support"),
])
def test_bad_supports_are_one_line_errors_naming_the_forms(spec, message):
    placed = place_object(builtin_object("mug"), (0.6, 0.0, 0.8))
    with pytest.raises(ValueError, match=message) as err:
        make_support(spec, placed, (0.0, 0.0))
    assert "\n" not in str(err.value)
    if message != "pass the object position's z":
        assert "box:W,D,H" in str(err.value) and "'none'" in str(err.value)
    with pytest.raises(FileNotFoundError, match="box:W,D,H"):
        make_support("missing/table.obj", placed, (0.0, 0.0))


def test_support_depth_is_the_deepest_vertex_per_frame():
    table = box_support((0.0, 0.0, 0.4), (1.0, 1.0, 0.8))
    frames = np.array([[[2.0, 0.0, 0.5], [0.0, 0.0, 0.85]],      # outside
                       [[0.0, 0.0, 0.79], [0.0, 0.0, 0.9]],      # 1 cm under the top
                       [[0.49, 0.0, 0.3], [0.0, 0.0, 0.75]]])    # 5 cm under the top
    assert support_depth(table, frames) == pytest.approx([0.0, 0.01, 0.05], abs=1e-6)
    assert support_depth(mesh_support(table.vertices, table.faces), frames) == pytest.approx(
        [0.0, 0.01, 0.05], abs=1e-5)


def test_min_width_moved_below_synth_is_the_gate_s():
    from goalgrasp.synth import gate

    assert gate.min_width is min_width
    cube = make_object(trimesh.creation.box((0.3, 0.3, 0.3)).vertices,
                       trimesh.creation.box((0.3, 0.3, 0.3)).faces, "cube")
    assert min_width(cube.vertices) == pytest.approx(0.3, abs=1e-6)
