"""Objects: loading and its checks, built-in objects, placement, surface sampling."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from goalgrasp.objects import (
    BUILTIN_OBJECTS,
    ObjectMesh,
    PlacedObject,
    builtin_object,
    is_builtin,
    load_object,
    make_object,
    place_object,
    sample_surface,
)

# Expected longest side (meters) of each built-in, +-15 %.
BUILTIN_SIZES = {
    "mug": 0.115,
    "cup": 0.09,
    "bottle": 0.25,
    "bowl": 0.15,
    "box": 0.27,
    "sphere": 0.07,
    "cylinder": 0.12,
    "handle": 0.30,
    "wineglass": 0.19,
    "banana": 0.21,
}


def write_obj(path: Path, vertices, faces) -> Path:
    lines = [f"v {x} {y} {z}" for x, y, z in np.asarray(vertices, float)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces)]
    path.write_text("\n".join(lines) + "\n")
    return path


def box_arrays(extents=(0.1, 0.06, 0.04), offset=(0.0, 0.0, 0.0)):
    mesh = trimesh.creation.box(extents=extents)
    return mesh.vertices + np.asarray(offset), mesh.faces


# ------------------------------------------------------------------ loader errors
def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_object(tmp_path / "nope.obj")


def test_empty_obj_is_rejected(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# nothing here\n")
    with pytest.raises(ValueError, match=r"empty \(no faces\)"):
        load_object(path)


def test_unreadable_file_is_rejected(tmp_path):
    path = tmp_path / "broken.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nend_header\n\x01")
    with pytest.raises(ValueError, match="cannot read object mesh"):
        load_object(path)


def test_nan_vertex_is_rejected(tmp_path):
    v, f = box_arrays()
    v = v.copy()
    v[3, 1] = np.nan
    with pytest.raises(ValueError, match="1 vertices are NaN or infinite"):
        load_object(write_obj(tmp_path / "nan.obj", v, f))


def test_millimetre_mesh_names_the_unit(tmp_path):
    v, f = box_arrays((80.0, 80.0, 120.0))
    path = write_obj(tmp_path / "mug_mm.obj", v, f)
    with pytest.raises(ValueError) as info:
        load_object(path)
    message = str(info.value)
    assert "longest side 120 units: this looks like millimetres" in message
    assert "units='mm' (CLI: --object-units mm)" in message
    obj = load_object(path, units="mm")
    np.testing.assert_allclose(obj.extents, [0.08, 0.08, 0.12], atol=1e-6)


def test_centimetre_mesh_suggests_cm(tmp_path):
    v, f = box_arrays((8.0, 8.0, 12.0))
    with pytest.raises(ValueError, match="this looks like centimetres; pass units='cm'"):
        load_object(write_obj(tmp_path / "mug_cm.obj", v, f))


def test_absurd_size_with_explicit_units(tmp_path):
    v, f = box_arrays((3.0, 2.0, 2.0))
    with pytest.raises(ValueError, match=r"longest side 3 m \(units='m'\) is outside"):
        load_object(write_obj(tmp_path / "car.obj", v, f), units="m")
    v, f = box_arrays((0.004, 0.004, 0.004))
    with pytest.raises(ValueError, match="outside the graspable range"):
        load_object(write_obj(tmp_path / "grain.obj", v, f))


def test_invalid_units_value(tmp_path):
    v, f = box_arrays()
    with pytest.raises(ValueError, match="units must be one of"):
        load_object(write_obj(tmp_path / "b.obj", v, f), units="inch")


def test_flat_mesh_is_degenerate(tmp_path):
    v = [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]
    with pytest.raises(ValueError, match="degenerate mesh, flat"):
        load_object(write_obj(tmp_path / "plane.obj", v, [[0, 1, 2], [0, 2, 3]]))


def test_zero_area_faces_are_degenerate(tmp_path):
    v = [[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [0.02, 0, 0]]
    with pytest.raises(ValueError, match="all 2 faces have zero area"):
        load_object(write_obj(tmp_path / "line.obj", v, [[0, 1, 2], [0, 3, 2]]))


def test_open_mesh_warns_but_loads(tmp_path):
    v, f = box_arrays()
    with pytest.warns(UserWarning, match="not watertight"):
        obj = load_object(write_obj(tmp_path / "open.obj", v, f[:-1]))
    assert not obj.watertight


# -------------------------------------------------------------- loader behaviour
def test_triangle_soup_is_merged_and_normalised(tmp_path):
    v, f = box_arrays((0.1, 0.06, 0.04), offset=(0.5, -0.2, 0.3))
    soup = v[f].reshape(-1, 3)  # 36 separate vertices
    path = write_obj(tmp_path / "soup.obj", soup, np.arange(len(soup)).reshape(-1, 3))
    obj = load_object(path)
    assert isinstance(obj, ObjectMesh) and obj.name == "soup" and obj.source == str(path)
    assert obj.vertices.dtype == np.float32 and obj.faces.dtype == np.int64
    assert len(obj.vertices) == 8 and obj.watertight
    lo, hi = obj.vertices.min(0), obj.vertices.max(0)
    np.testing.assert_allclose([lo[2], (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2], 0.0, atol=1e-7)
    np.testing.assert_allclose(obj.extents, [0.1, 0.06, 0.04], atol=1e-6)


def test_unreferenced_vertices_removed_and_winding_fixed():
    v, f = box_arrays()
    v = np.concatenate([v, [[1.0, 1.0, 1.0]]])  # stray vertex far away
    obj = make_object(v, f[:, ::-1], "inverted")  # inside-out winding
    assert len(obj.vertices) == 8
    assert obj.to_trimesh().volume == pytest.approx(0.1 * 0.06 * 0.04, rel=1e-5)


def test_scene_is_merged(tmp_path):
    a = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    b = trimesh.creation.box(extents=(0.02, 0.02, 0.1))
    b.apply_translation((0.1, 0.0, 0.0))
    path = tmp_path / "scene.glb"
    trimesh.Scene([a, b]).export(path)
    obj = load_object(path)
    assert len(obj.faces) == 24
    np.testing.assert_allclose(obj.extents, [0.135, 0.05, 0.1], atol=1e-6)


def test_y_up_file_is_rotated():
    v, f = box_arrays((0.05, 0.2, 0.03))
    obj = make_object(v, f, "tall", up="y")
    np.testing.assert_allclose(obj.extents, [0.05, 0.03, 0.2], atol=1e-6)
    assert obj.to_trimesh().volume > 0


# ------------------------------------------------------------------ built-ins
def test_unknown_builtin_lists_the_builtins():
    assert is_builtin("mug") and not is_builtin("teapot") and not is_builtin("mug.obj")
    with pytest.raises(ValueError, match="unknown built-in object 'teapot'; available: mug, cup"):
        builtin_object("teapot")


@pytest.mark.parametrize("name", BUILTIN_OBJECTS)
def test_builtin_is_watertight_sized_and_at_origin(name):
    obj = builtin_object(name)
    mesh = obj.to_trimesh()
    assert obj.watertight and mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.body_count == 1 and mesh.volume > 0
    assert obj.source == f"builtin:{name}"
    lo, hi = obj.vertices.min(0), obj.vertices.max(0)
    assert lo[2] == 0.0
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-7)
    assert obj.extents.max() == pytest.approx(BUILTIN_SIZES[name], rel=0.15)


def test_builtins_pass_the_loader(tmp_path):
    for name in ("mug", "handle"):
        obj = builtin_object(name)
        path = tmp_path / f"{name}.ply"
        obj.to_trimesh().export(path)
        loaded = load_object(path)  # units="auto": meters accepted
        assert len(loaded.faces) == len(obj.faces) and loaded.watertight
        np.testing.assert_allclose(loaded.extents, obj.extents, atol=1e-6)


def test_builtins_are_deterministic_copies():
    a = builtin_object("mug")
    a.vertices[:] = 0.0
    b, c = builtin_object("mug"), builtin_object("mug")
    assert b.vertices.max() > 0.05
    np.testing.assert_array_equal(b.vertices, c.vertices)
    np.testing.assert_array_equal(b.faces, c.faces)


def test_mug_has_a_handle_hole():
    mug, cup = builtin_object("mug").to_trimesh(), builtin_object("cup").to_trimesh()
    assert mug.euler_number == 0  # genus 1: the handle's hole
    assert cup.euler_number == 2  # genus 0
    lo, hi = mug.bounds
    wall = lo[0] + 0.08  # body diameter 8 cm, the handle on the +x side
    gap_x, mid_z = (wall + hi[0] - 0.011) / 2, 0.05
    # A ray along +y through the gap between body and handle meets nothing...
    assert not mug.ray.intersects_any([[gap_x, -0.2, mid_z]], [[0.0, 1.0, 0.0]])[0]
    # ... one through the handle's centre line hits it ...
    assert mug.ray.intersects_any([[hi[0] - 0.0055, -0.2, mid_z]], [[0.0, 1.0, 0.0]])[0]
    # ... and the gap is closed above and below by the handle's arms.
    hits = mug.ray.intersects_location([[gap_x, 0.0, -0.1]], [[0.0, 0.0, 1.0]])[0][:, 2]
    assert (hits < mid_z).sum() == 2 and (hits > mid_z).sum() == 2


# ------------------------------------------------------------------ placement
def test_placement_pose_maps_canonical_to_world():
    obj = builtin_object("mug")
    placed = place_object(obj, (0.4, -0.3, 0.75), math.pi / 2)
    assert isinstance(placed, PlacedObject) and placed.pose.shape == (4, 4)
    homog = np.concatenate([obj.vertices, np.ones((len(obj.vertices), 1), np.float32)], 1)
    np.testing.assert_allclose(placed.vertices, (homog @ placed.pose.T)[:, :3], atol=1e-6)
    np.testing.assert_allclose(placed.pose[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-7)  # +x -> +y
    np.testing.assert_allclose(placed.position, [0.4, -0.3, 0.75], atol=1e-7)
    assert placed.yaw == pytest.approx(math.pi / 2)
    assert placed.vertices[:, 2].min() == pytest.approx(0.75, abs=1e-6)
    np.testing.assert_allclose(
        placed.centre, placed.vertices.min(0) / 2 + placed.vertices.max(0) / 2, atol=1e-6
    )
    np.testing.assert_array_equal(placed.faces, obj.faces)


def test_placement_rejects_under_floor_and_bad_input():
    obj = builtin_object("sphere")
    with pytest.raises(ValueError, match=r"z = -0.1 m puts the object's bottom under the floor"):
        place_object(obj, (0.0, 0.0, -0.1), 0.0)
    with pytest.raises(ValueError, match=r"position must have shape \(3,\)"):
        place_object(obj, (0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        place_object(obj, (0.0, np.nan, 0.0), 0.0)
    with pytest.raises(TypeError, match="ObjectMesh"):
        place_object("mug", (0.0, 0.0, 0.0), 0.0)


# ------------------------------------------------------------------ sampling
def test_sampling_is_deterministic_and_on_the_surface():
    obj = builtin_object("box")
    p1, n1 = sample_surface(obj, 4000, seed=3)
    p2, n2 = sample_surface(obj, 4000, seed=3)
    p3, _ = sample_surface(obj, 4000, seed=4)
    np.testing.assert_array_equal(p1, p2)
    np.testing.assert_array_equal(n1, n2)
    assert not np.allclose(p1, p3)
    assert p1.shape == (4000, 3) and p1.dtype == np.float32
    half = obj.extents / 2
    centred = p1 - [0.0, 0.0, half[2]]
    # every sample lies on one of the faces, its normal is that face's outward axis
    on_face = np.isclose(np.abs(centred), half, atol=1e-6)
    assert on_face.any(1).all()
    np.testing.assert_allclose(np.linalg.norm(n1, axis=1), 1.0, atol=1e-6)
    axis = np.abs(n1).argmax(1)
    assert np.all(np.sign(n1[np.arange(4000), axis]) == np.sign(centred[np.arange(4000), axis]))


def test_sampling_is_area_weighted():
    obj = builtin_object("box")  # 19 x 7 x 27 cm
    _, normals = sample_surface(obj, 20000, seed=0)
    x, y, z = obj.extents
    areas = np.array([y * z, x * z, x * y])
    share = np.bincount(np.abs(normals).argmax(1), minlength=3) / 20000
    np.testing.assert_allclose(share, areas / areas.sum(), atol=0.015)


def test_sampling_accepts_placed_objects_and_arrays():
    placed = place_object(builtin_object("sphere"), (1.0, 2.0, 0.5), 0.3)
    points, _ = sample_surface(placed, 500, seed=0)
    np.testing.assert_allclose(np.linalg.norm(points - [1.0, 2.0, 0.535], axis=1), 0.035, atol=2e-4)
    points2, _ = sample_surface((placed.vertices, placed.faces), 500, seed=0)
    np.testing.assert_allclose(points, points2, atol=1e-7)
    with pytest.raises(ValueError, match="n must be a positive int"):
        sample_surface(placed, 0)
    with pytest.raises(TypeError, match="ObjectMesh, a PlacedObject or a"):
        sample_surface("sphere", 10)


# ------------------------------------------------------------------ scanned objects
def test_gso_object_loads(gso_dir: Path):
    index = {e["name"]: e for e in json.loads((gso_dir / "index.json").read_text())}
    name = next(n for n, e in sorted(index.items()) if e["watertight"])
    obj = load_object(gso_dir / f"{name}.ply")
    assert obj.name == name and obj.watertight
    assert obj.vertices[:, 2].min() == 0.0
    np.testing.assert_allclose(obj.extents, index[name]["extents"], atol=2e-4)


def test_is_watertight_agrees_with_trimesh():
    from goalgrasp.objects.mesh import is_watertight

    box, mug = trimesh.creation.box(), builtin_object("mug")
    cases = [(box.vertices, box.faces, True), (box.vertices, box.faces[1:], False),
             (box.vertices, np.concatenate([box.faces, box.faces[:1]]), False),
             (mug.vertices, mug.faces, True)]
    for vertices, faces, expected in cases:
        assert trimesh.Trimesh(vertices, faces, process=False).is_watertight == expected
        assert is_watertight(faces) == expected
    assert not is_watertight(np.zeros((0, 3), np.int64))


def test_builtins_are_read_back_from_the_cache(tmp_path, monkeypatch):
    from goalgrasp.objects import builtins

    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    builtins._build.cache_clear()
    try:
        first = builtin_object("cup")
        path = builtins._cache_path("cup")
        assert path.is_file()
        builtins._build.cache_clear()

        def no_rebuild():
            raise AssertionError("rebuilt although the cache holds it")

        monkeypatch.setitem(builtins._BUILDERS, "cup", no_rebuild)
        again = builtin_object("cup")
        np.testing.assert_array_equal(again.vertices, first.vertices)
        np.testing.assert_array_equal(again.faces, first.faces)
        assert again.watertight == first.watertight and again.source == "builtin:cup"
        monkeypatch.undo()
        monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
        path.write_bytes(b"damaged")
        builtins._build.cache_clear()
        np.testing.assert_array_equal(builtin_object("cup").vertices, first.vertices)
    finally:
        builtins._build.cache_clear()
