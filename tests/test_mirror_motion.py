"""Mirror images of motions (goalgrasp.motion_mirror) and left-hand motion files (issue 17)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from goalgrasp.body.mirror import Reflection, vertex_mirror_map
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.export.video import default_camera, hand_camera
from goalgrasp.export.viewer import viewer_data
from goalgrasp.motion import load_motion, save_motion
from goalgrasp.motion_mirror import mirror_motion
from goalgrasp.objects.support import box_support
from tests.conftest import scripted_motion


@pytest.fixture(scope="module")
def motion(anny_body):
    m = scripted_motion(anny_body, frames=12)
    table = box_support([0.95, -0.2, 0.4], [0.6, 1.0, 0.8], 0.4, kind="table")
    m.support_vertices, m.support_faces = table.vertices, table.faces
    return m


@pytest.fixture(scope="module")
def reflection():
    return Reflection.sagittal((0.1, -0.3), 0.35)


def test_mirroring_twice_gives_the_motion_back(anny_body, motion, reflection):
    once = mirror_motion(motion, anny_body, reflection)
    twice = mirror_motion(once, anny_body, reflection)
    assert once.hand == "left" and twice.hand == "right"
    for name in ("vertices", "joints", "translation", "object_vertices", "support_vertices",
                 "rotations", "object_pose"):
        assert np.abs(getattr(twice, name) - getattr(motion, name)).max() < 2e-6, name
    for name in ("faces", "object_faces", "support_faces", "hand_vertex_ids",
                 "right_hand_vertex_ids", "head_vertex_ids"):
        assert np.array_equal(getattr(twice, name), getattr(motion, name)), name
    assert twice.meta == motion.meta and twice.grasp_frame == motion.grasp_frame


def test_the_mirror_is_the_reflected_scene_with_the_other_hand(anny_body, motion, reflection):
    m = mirror_motion(motion, anny_body, reflection)
    twin = vertex_mirror_map(anny_body)
    # Skinned again from the mirrored pose: the reflected vertices, within Anny's neck joints'
    # asymmetry (up to 1 mm off the centre line).
    assert np.abs(m.vertices[:, twin] - reflection.points(motion.vertices)).max() < 1e-3
    assert set(m.hand_vertex_ids.tolist()) == set(anny_body.regions.left_hand.tolist())
    assert np.array_equal(m.right_hand_vertex_ids, motion.right_hand_vertex_ids)
    # The mirrored object pose places the mirrored canonical mesh: a rigid transform.
    rot = m.object_pose[:3, :3]
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-5) and np.linalg.det(rot) > 0
    # Headings mirror; the heading's side flips the default and hand cameras.
    assert math.isclose(m.heading(3), reflection.heading(motion.heading(3)), abs_tol=1e-4)
    for make in (default_camera, hand_camera):
        r_cam, l_cam = make(motion), make(m)
        r_dir = np.asarray(r_cam.position) - np.asarray(r_cam.target)
        l_dir = np.asarray(l_cam.position) - np.asarray(l_cam.target)
        r_dir, l_dir = r_dir / np.linalg.norm(r_dir), l_dir / np.linalg.norm(l_dir)
        assert np.allclose(reflection.linear @ r_dir, l_dir, atol=1e-3)
    right_view, left_view = viewer_data(motion)["view"], viewer_data(m)["view"]
    assert viewer_data(m)["hand"] == "left"
    assert math.isclose(left_view["azimuth_deg"] - math.degrees(m.heading(m.grasp_frame)), 45.0,
                        abs_tol=1e-6)
    assert math.isclose(right_view["azimuth_deg"]
                        - math.degrees(motion.heading(motion.grasp_frame)), -45.0, abs_tol=1e-6)


def test_metrics_of_the_mirror_are_measured_on_the_left_hand(anny_body, motion, reflection):
    right = motion_metrics(motion, anny_body)
    left = motion_metrics(mirror_motion(motion, anny_body, reflection), anny_body)
    for key in ("holds", "penetration_mm", "inside_pct", "foot_sliding_pct", "ground_min_cm",
                "support_penetration_mm", "n_steps", "hand_side_cm"):
        assert left[key] == pytest.approx(right[key], abs=0.05), key


def test_left_hand_files_round_trip_and_old_files_read_as_right_hand(anny_body, motion,
                                                                     reflection, tmp_path):
    m = mirror_motion(motion, anny_body, reflection)
    back = load_motion(save_motion(tmp_path / "left.npz", m))
    assert back.hand == "left" and np.array_equal(back.hand_vertex_ids, m.hand_vertex_ids)
    with np.load(tmp_path / "left.npz") as data:
        old = {k: data[k] for k in data.files if k not in ("hand", "hand_vertex_ids")}
    np.savez(tmp_path / "old.npz", **old)
    legacy = load_motion(tmp_path / "old.npz")
    assert legacy.hand == "right"
    assert np.array_equal(legacy.hand_vertex_ids, legacy.right_hand_vertex_ids)
    bad = dict(old, hand=np.array("both"))
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(ValueError, match="hand must be 'right' or 'left', got 'both'"):
        load_motion(tmp_path / "bad.npz")


def test_the_hand_gap_says_how_far_the_hand_stops_short(anny_body, motion):
    from dataclasses import replace

    hand = motion.vertices[motion.grasp_frame, motion.hand_vertex_ids]
    centre = hand.mean(0)
    gaps = {}
    for lift in (0.0, 1.0):  # a 40 cm box around the hand, then the same box 1 m above it
        box = trimesh.creation.box((0.4, 0.4, 0.4))
        verts = np.asarray(box.vertices, np.float32) + centre + np.array([0.0, 0.0, lift])
        moved = replace(motion, object_vertices=verts.astype(np.float32),
                        object_faces=np.asarray(box.faces, np.int32))
        gaps[lift] = motion_metrics(moved, anny_body)["hand_gap_mm"]
    top = float(hand[:, 2].max())
    assert gaps[0.0] == 0.0
    assert gaps[1.0] == pytest.approx(1000 * (centre[2] + 0.8 - top), abs=1.0)
