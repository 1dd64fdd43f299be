"""The Motion object and motion.npz: construction from parameters, exact round trips, atomic and
deterministic writes, one-line errors naming the bad key."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
import torch

from goalgrasp.motion import (
    MOTION_KEYS,
    OPTIONAL_KEYS,
    SCHEMA_VERSION,
    Motion,
    load_motion,
    save_motion,
)
from goalgrasp.objects import builtin_object, place_object
from tests.conftest import scripted_motion


@pytest.fixture(scope="module")
def motion(anny_body) -> Motion:
    return scripted_motion(anny_body, frames=12)


def test_from_parameters_matches_the_body_model(anny_body, motion):
    assert motion.num_frames == 12 and motion.num_vertices == anny_body.num_vertices
    assert motion.num_joints == anny_body.num_joints
    out = anny_body(torch.as_tensor(motion.rotations[5:6]), torch.as_tensor(
        motion.translation[5:6]), torch.as_tensor(motion.shape[None]))
    assert np.abs(out.vertices[0].numpy() - motion.vertices[5]).max() < 1e-5
    assert np.abs(out.joints[0].numpy() - motion.joints[5]).max() < 1e-5
    assert np.array_equal(motion.head_vertex_ids, anny_body.regions.head_pair.numpy())
    assert np.array_equal(motion.right_hand_vertex_ids, anny_body.regions.right_hand.numpy())
    assert motion.meta["object_name"] == "mug" and motion.meta["seed"] == 0
    assert motion.object_vertices.shape[0] > 0 and motion.object_pose[2, 3] == pytest.approx(0.8)
    # The scripted arm rises: the right wrist ends higher and more forward (+x) than it starts.
    wrist = anny_body.joint_index("wrist.R")
    assert motion.joints[-1, wrist, 2] > motion.joints[0, wrist, 2] + 0.3
    heads = motion.head_directions()
    assert np.allclose(np.linalg.norm(heads, axis=1), 1.0, atol=1e-5)
    assert heads[0, 0] > 0.9  # facing +x (heading 0)
    assert motion.heading(0) == pytest.approx(0.0, abs=1e-6)
    assert motion.duration == pytest.approx(11 / 30)


def test_from_parameters_places_a_canonical_object(anny_body, motion):
    obj = builtin_object("mug")
    pose = np.eye(4)
    pose[:3, 3] = [0.5, 0.1, 0.7]
    m = Motion.from_parameters(anny_body, motion.rotations[:2], motion.translation[:2],
                               motion.shape, obj, 1, object_pose=pose)
    assert np.allclose(m.object_vertices, obj.vertices + pose[:3, 3], atol=1e-6)
    with pytest.raises(ValueError, match="object_pose must be None for a PlacedObject"):
        Motion.from_parameters(anny_body, motion.rotations[:2], motion.translation[:2],
                               motion.shape, place_object(obj, [0, 0, 0]), 1, object_pose=pose)
    with pytest.raises(ValueError, match="grasp_frame 2 is outside 0..1"):
        Motion.from_parameters(anny_body, motion.rotations[:2], motion.translation[:2],
                               motion.shape, obj, 2)


def test_file_has_every_key_with_the_table_dtypes(tmp_path, motion):
    path = save_motion(tmp_path / "motion.npz", motion)
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    assert set(data) == set(MOTION_KEYS) | set(OPTIONAL_KEYS) | {"schema_version", "meta"}
    assert data["support_vertices"].dtype == np.float32 and data["support_vertices"].shape == (0, 3)
    assert data["support_faces"].dtype == np.int32 and data["support_faces"].shape == (0, 3)
    t, v, j = motion.num_frames, motion.num_vertices, motion.num_joints
    expected = {
        "fps": (np.float64, ()), "vertices": (np.float32, (t, v, 3)),
        "joints": (np.float32, (t, j, 3)), "parents": (np.int64, (j,)),
        "rotations": (np.float32, (t, j, 3, 3)), "translation": (np.float32, (t, 3)),
        "shape": (np.float32, (6,)), "object_pose": (np.float32, (4, 4)),
        "head_vertex_ids": (np.int64, (2,)), "grasp_frame": (np.int64, ()),
        "schema_version": (np.int64, ()),
    }
    for key, (dtype, shape) in expected.items():
        assert data[key].dtype == dtype and data[key].shape == shape, key
    assert data["faces"].dtype == np.int64 and data["faces"].shape[1] == 3
    assert data["object_vertices"].dtype == np.float32
    assert data["joint_names"].dtype.kind == "U" and data["joint_names"].shape == (j,)
    assert data["body_model"].dtype.kind == "U" and str(data["body_model"]) == "anny"
    assert int(data["schema_version"]) == SCHEMA_VERSION and float(data["fps"]) == 30.0


def test_round_trip_is_exact_and_deterministic(tmp_path, motion):
    a = save_motion(tmp_path / "a.npz", motion)
    b = save_motion(tmp_path / "b.npz", motion, compress=True)
    assert a.read_bytes() == b.read_bytes()
    back = load_motion(a)
    for key in MOTION_KEYS:
        x, y = getattr(motion, key), getattr(back, key)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), key
        else:
            assert x == y, key
    assert back.meta == motion.meta
    stored = save_motion(tmp_path / "c.npz", motion, compress=False)
    assert stored.stat().st_size > a.stat().st_size
    assert np.array_equal(load_motion(stored).vertices, motion.vertices)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_reads_a_file_with_only_the_table_keys(tmp_path, motion):
    arrays = {k: getattr(motion, k) for k in MOTION_KEYS}
    arrays["joint_names"] = np.array(motion.joint_names)
    np.savez(tmp_path / "plain.npz", **arrays)
    back = load_motion(tmp_path / "plain.npz")
    assert back.meta == {} and np.array_equal(back.vertices, motion.vertices)
    assert back.support_vertices.shape == (0, 3) and back.support_faces.shape == (0, 3)


def test_a_support_round_trips_and_bad_support_faces_are_named(tmp_path, motion):
    from goalgrasp.objects.support import box_support

    table = box_support((0.9, 0.0, 0.4), (0.8, 1.3, 0.8), 0.3, kind="table")
    with_table = dataclasses.replace(motion, support_vertices=table.vertices,
                                     support_faces=table.faces)
    back = load_motion(save_motion(tmp_path / "t.npz", with_table))
    assert np.array_equal(back.support_vertices, table.vertices)
    assert np.array_equal(back.support_faces, table.faces) and back.support_faces.dtype == np.int32
    broken = dataclasses.replace(with_table, support_faces=table.faces + 8)
    with pytest.raises(ValueError, match="support_faces index"):
        save_motion(tmp_path / "b.npz", broken)


def _write_broken(tmp_path, motion, **changes):
    arrays = {k: getattr(motion, k) for k in MOTION_KEYS}
    arrays["joint_names"] = np.array(motion.joint_names)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    np.savez(tmp_path / "bad.npz", **arrays)
    return tmp_path / "bad.npz"


@pytest.mark.parametrize("change, message", [
    ({"head_vertex_ids": None}, "missing key 'head_vertex_ids'"),
    ({"vertices": np.zeros((3, 5, 3), np.float32)}, "joints must have shape"),
    ({"faces": np.zeros((4, 3), np.float32)}, "key 'faces' must be integer"),
    ({"grasp_frame": np.array(99)}, "grasp_frame 99 is outside 0..11"),
    ({"head_vertex_ids": np.array([0, 10**7])}, "head_vertex_ids index vertices"),
    ({"rotations": np.zeros((12, 76, 3, 3), np.float32)}, "rotations are not rotation"),
    ({"joint_names": np.array(["a", "b"])}, "joints must have shape \\(12, 2, 3\\)"),
    ({"fps": np.array([30.0])}, "key 'fps' must be a scalar"),
    ({"object_pose": np.full((4, 4), np.nan)}, "object_pose holds 16 NaN"),
])
def test_load_names_the_bad_key(tmp_path, motion, change, message):
    path = _write_broken(tmp_path, motion, **change)
    with pytest.raises(ValueError, match=message) as info:
        load_motion(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_load_and_save_errors(tmp_path, motion):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_motion(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a motion file"):
        load_motion(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="folder .* does not exist"):
        save_motion(tmp_path / "no" / "m.npz", motion)
    import dataclasses
    bad = dataclasses.replace(motion, grasp_frame=-1)
    with pytest.raises(ValueError, match="grasp_frame -1 is outside"):
        save_motion(tmp_path / "m.npz", bad)
    assert not (tmp_path / "m.npz").exists()
