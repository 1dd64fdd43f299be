"""Finger settling: a hand sunk into an object comes out, its touching fingers stay on it."""

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.body import standing_pose
from goalgrasp.objects import ObjectSurface
from goalgrasp.refine.hand_contact import FingerSettleConfig, settle_fingers

pytestmark = pytest.mark.usefixtures("one_thread")


def sunk_hand(body, sink: float = 0.004):
    """The hanging right hand of the standing default body and a block under it whose top is
    ``sink`` (m) above the lowest fingertip: (rotations, translation, shape, surface)."""
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    with torch.no_grad():
        v = body(rot, trans, shape, vertex_ids=body.regions.right_hand).vertices[0]
    lowest = v[v[:, 2].argmin()].numpy().astype(np.float64)
    box = trimesh.creation.box(extents=(0.3, 0.3, 0.3))
    box.apply_translation(lowest + np.array([0.0, 0.0, sink - 0.15]))
    return rot, trans, shape, ObjectSurface(np.asarray(box.vertices), np.asarray(box.faces))


def test_a_sunk_hand_comes_out_and_keeps_touching(anny_body):
    body = anny_body
    rot, trans, shape, surface = sunk_hand(body)
    hand = body.regions.right_hand
    depth = lambda r: float(torch.relu(-surface.signed_distance(  # noqa: E731
        body(r, trans, shape, vertex_ids=hand).vertices[0].double())).max())
    with torch.no_grad():
        before = depth(rot)
    settled = settle_fingers(body, rot, trans, shape, surface,
                             config=FingerSettleConfig(iterations=40))
    with torch.no_grad():
        after = depth(settled)
        gap = float(surface.signed_distance(
            body(settled, trans, shape, vertex_ids=hand).vertices[0].double()).min())
    assert before > 0.003 and after < 0.5 * before          # out of the object
    assert gap < 0.005                                      # ... and still touching it
    others = torch.ones(body.num_joints, dtype=torch.bool)
    others[body.roles.ids("hand", "right")] = False
    assert torch.equal(settled[:, others], rot[:, others])  # only the hand moved
    # On a flat face Adam's walks to the nearest triangles find what searching does.
    walked = settle_fingers(body, rot, trans, shape, surface,
                            config=FingerSettleConfig(solver="adam", iterations=40))
    searched = settle_fingers(body, rot, trans, shape, surface,
                              config=FingerSettleConfig(solver="adam", iterations=40,
                                                        search_every=1))
    torch.testing.assert_close(walked, searched, atol=1e-5, rtol=0)


def test_a_hand_away_from_the_object_is_left_alone(anny_body):
    body = anny_body
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.apply_translation((2.0, 2.0, 0.05))
    surface = ObjectSurface(np.asarray(box.vertices), np.asarray(box.faces))
    assert torch.equal(settle_fingers(body, rot, trans, shape, surface), rot)


def test_hand_vertices_in_the_support_come_out_though_far_from_the_object(anny_body):
    """The front of the hanging hand 4 mm into a wall, 12 cm above the block the fingertips
    sink into: only the vertices near the object used to take part, so it stayed in."""
    body = anny_body
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    hand = body.regions.right_hand
    with torch.no_grad():
        v = body(rot, trans, shape, vertex_ids=hand).vertices[0]
    lowest = v[v[:, 2].argmin()].numpy().astype(np.float64)
    box = trimesh.creation.box(extents=(0.3, 0.3, 0.3))
    box.apply_translation(lowest + np.array([0.0, 0.0, 0.004 - 0.15]))
    surface = ObjectSurface(np.asarray(box.vertices), np.asarray(box.faces))
    front = int(v[:, 0].argmax())
    assert float(v[front, 2]) - lowest[2] > 0.05     # far from the block's top
    x_wall = float(v[front, 0]) - 0.004

    def wall(points: torch.Tensor) -> torch.Tensor:  # inside beyond x = x_wall
        return x_wall - points[..., 0]

    def depth(r: torch.Tensor) -> float:
        with torch.no_grad():
            return float(torch.relu(-wall(body(r, trans, shape, vertex_ids=hand).vertices)).max())

    settled = settle_fingers(body, rot, trans, shape, surface, support=wall)
    assert depth(rot) > 0.0035 and depth(settled) < 0.25 * depth(rot)
