"""The head look-at pass turns the neck and head toward a target and nothing else."""

import math

import numpy as np
import pytest
import torch

from goalgrasp.metrics import head_orientation_error
from goalgrasp.refine.look_at import LookAtConfig, look_at
from tests.conftest import standing_frames

pytestmark = pytest.mark.usefixtures("one_thread")

FRAMES = 30


def _scene(body, target_xyz):
    shape, rot, trans = standing_frames(body, FRAMES)
    target = torch.tensor([target_xyz], dtype=rot.dtype)
    return shape, rot[None], trans[None], target


def _head_error(body, rot, trans, shape, target) -> np.ndarray:
    v = body(rot[0], trans[0], shape, body.regions.head_pair).vertices
    return np.asarray(head_orientation_error(v, target[0], torch.tensor([0, 1])))


def test_after_the_onset_the_head_points_at_the_target(anny_body):
    # A cup on a shelf 0.6 m ahead and 0.4 m to the left of a body facing +x.
    shape, rot, trans, target = _scene(anny_body, (0.6, 0.4, 1.1))
    cfg = LookAtConfig(onset_s=0.3, share=1.0)
    before = _head_error(anny_body, rot, trans, shape, target)
    out = look_at(anny_body, rot, trans, shape, target, cfg)
    after = _head_error(anny_body, out, trans, shape, target)
    assert before.min() > 25.0
    assert after[0] == pytest.approx(before[0], abs=1e-3)  # the start pose is kept
    assert after[15:].max() < 1.0  # 0.3 s = 9 frames of onset, 2 of smoothing
    assert np.all(np.diff(after[:10]) <= 1e-3)  # the turn rises with the onset


def test_a_share_below_one_leaves_that_share_of_the_error(anny_body):
    shape, rot, trans, target = _scene(anny_body, (0.8, -0.3, 0.9))
    before = _head_error(anny_body, rot, trans, shape, target)
    out = look_at(anny_body, rot, trans, shape, target, LookAtConfig(onset_s=0.1, share=0.8))
    after = _head_error(anny_body, out, trans, shape, target)
    assert after[-1] == pytest.approx(0.2 * before[-1], rel=0.15)


def test_only_the_neck_and_head_turn_and_the_roll_stays(anny_body):
    shape, rot, trans, target = _scene(anny_body, (0.5, 0.5, 0.8))
    out = look_at(anny_body, rot, trans, shape, target, LookAtConfig(onset_s=0.1))
    turned = (out - rot).abs().flatten(-2).amax(-1)[0].amax(0) > 1e-6  # (J,)
    chain = torch.cat([anny_body.roles.ids("neck"), anny_body.roles.ids("head")])
    expected = torch.zeros_like(turned)
    expected[chain] = True
    assert torch.equal(turned, expected)
    # The line through the two eyes stays level: a yaw and a pitch, no roll.
    eyes = [anny_body.roles.index("eye", side) for side in ("left", "right")]
    joints = anny_body(out[0], trans[0], shape).joints[-1, eyes]
    across = joints[0] - joints[1]
    assert math.degrees(math.asin(abs(float(across[2])) / float(across.norm()))) < 1.0


def _azimuth_deg(body, rot, trans, shape) -> float:
    v = body(rot[0, -1:], trans[0, -1:], shape, body.regions.head_pair).vertices[0]
    d = v[1] - v[0]
    return math.degrees(math.atan2(float(d[1]), float(d[0])))


def test_a_target_behind_turns_the_head_only_as_far_as_the_limit(anny_body):
    shape, rot, trans, target = _scene(anny_body, (-1.0, 0.1, 1.5))
    out = look_at(anny_body, rot, trans, shape, target,
                  LookAtConfig(onset_s=0.1, share=1.0, max_yaw_deg=60.0))
    turn = _azimuth_deg(anny_body, out, trans, shape) - _azimuth_deg(anny_body, rot, trans,
                                                                       shape)
    assert turn == pytest.approx(60.0, abs=1.0)  # toward +y, the target's side


def test_a_target_right_below_the_head_only_pitches_it(anny_body):
    # The target's azimuth is 70° off, but it lies almost straight below the head's midpoint.
    shape, rot, trans, _ = _scene(anny_body, (0.0, 0.0, 0.0))
    head = anny_body(rot[0, :1], trans[0, :1], shape, anny_body.regions.head_pair).vertices[0]
    mid = head.mean(0)
    target = (mid + torch.tensor([0.02 * math.cos(1.2), 0.02 * math.sin(1.2), -1.0]))[None]
    out = look_at(anny_body, rot, trans, shape, target, LookAtConfig(onset_s=0.1))
    turn = _azimuth_deg(anny_body, out, trans, shape) - _azimuth_deg(anny_body, rot, trans,
                                                                       shape)
    assert abs(turn) < 0.5
    v = anny_body(out[0, -1:], trans[0, -1:], shape, anny_body.regions.head_pair).vertices[0]
    assert float(v[1, 2] - v[0, 2]) < -0.05  # it looks down
