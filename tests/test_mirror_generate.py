"""Left-hand generate(): the mirror of the right-hand motion of the mirrored scene (issue 17)."""

from __future__ import annotations

import numpy as np
import pytest

from goalgrasp.body.mirror import Reflection, mirror_pose, vertex_mirror_map
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.hands import choose_hand, handle_direction
from goalgrasp.motion_mirror import mirror_motion
from goalgrasp.objects import builtin_object, place_object
from goalgrasp.objects.mirror import mirror_object, mirror_placement, mirror_support
from goalgrasp.objects.support import make_support
from goalgrasp.pipeline import generate, resolve_start
from goalgrasp.rollout import MotionModel

pytestmark = pytest.mark.usefixtures("one_thread")


def test_left_hand_of_the_mirrored_scene_is_the_mirror_of_the_right_hand(anny_body):
    """The pipeline amplifies tiny differences (a 2e-7 change of the start pose moves the
    final hand by centimetres), so the right-hand run is given exactly the start the left-hand
    run mirrors into (the mirror of the standing pose) and the support as a box; the scene is
    mirrored across the plane y = 0, which mirrors exactly in floating point."""
    start, position, yaw = (-0.4, 0.0), np.array([0.6, 0.08, 0.8]), 0.6
    mug = builtin_object("mug")
    placed = place_object(mug, position, yaw)
    shape = anny_body.default_shape()
    legs = MotionModel.load(body=anny_body).start_legs  # the start generate() builds
    rot, trans = resolve_start(anny_body, shape, placed.centre, start, 0.0, legs=legs)
    reflection = Reflection.sagittal(start, 0.0)
    m_rot, m_trans = mirror_pose(anny_body, rot[None], trans[None], reflection, shape)
    table = make_support("table", placed, start)
    right = generate(mug, position, yaw, start_pose=(m_rot[0], m_trans[0]), support=table,
                     body=anny_body, progress=False)[0]
    m_position, m_yaw = mirror_placement(reflection, position, yaw)
    left = generate(mirror_object(mug), m_position, m_yaw, start_position=start,
                    start_heading=0.0, support=mirror_support(reflection, table),
                    body=anny_body, progress=False, hand="left")[0]
    expected = mirror_motion(right, anny_body, reflection)
    assert left.hand == "left" and left.meta["hand"] == "left"
    assert left.meta["hand_choice"] == {"hand": "left", "mode": "left", "reason": "given"}
    assert right.meta["hand"] == "right" and right.hand == "right"
    assert left.num_frames == expected.num_frames
    for name in ("vertices", "joints", "translation", "object_vertices", "support_vertices"):
        gap = np.abs(getattr(left, name) - getattr(expected, name)).max()
        assert gap < 1e-4, (name, gap)
    assert np.abs(left.rotations - expected.rotations).max() < 1e-4
    twin = vertex_mirror_map(anny_body)
    assert np.array_equal(left.hand_vertex_ids, twin[anny_body.regions.right_hand.numpy()])
    # The left hand ends on the mug, on the body's left.
    hand = left.vertices[-1, left.hand_vertex_ids]
    gaps = np.linalg.norm(hand[:, None] - left.object_vertices[None], axis=-1).min(axis=1)
    assert gaps.min() < 0.01
    # On the body's own left, measured across its heading at the grasp (it may have turned).
    assert motion_metrics(left, anny_body)["hand_side_cm"] > 0


def test_auto_picks_the_side_the_object_is_on_then_the_handle():
    mug = builtin_object("mug")
    handle = handle_direction(mug)
    assert handle is not None and handle[0] > 0.9  # the built-in mug's handle points +x
    assert handle_direction(builtin_object("cup")) is None  # no loop, no handle
    left = choose_hand(place_object(mug, [0.6, 0.4, 0.8], 0.0), (-0.4, 0.0), 0.0)
    assert (left.hand, left.reason) == ("left", "object side") and left.lateral_m > 0.3
    right = choose_hand(place_object(mug, [0.6, -0.4, 0.8], 0.0), (-0.4, 0.0), 0.0)
    assert (right.hand, right.reason) == ("right", "object side")
    # In line with the walk: the handle decides (+90 deg yaw: it points +y, the left).
    by_handle = choose_hand(place_object(mug, [0.6, 0.0, 0.8], np.pi / 2), (-0.4, 0.0), 0.0)
    assert (by_handle.hand, by_handle.reason) == ("left", "handle")
    towards = choose_hand(place_object(mug, [0.6, 0.0, 0.8], np.pi), (-0.4, 0.0), 0.0)
    assert (towards.hand, towards.reason) == ("right", "default")
    assert towards.meta()["mode"] == "auto"


def test_a_bad_hand_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"^hand must be 'right', 'left' or 'auto', got 'both'"):
        generate("mug", (0.6, 0.0, 0.8), hand="both")
