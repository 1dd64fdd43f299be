"""The standing-pose helper: soles on the ground, position, heading, relaxed arms."""

import math

import pytest
import torch

from goalgrasp.body.standing import standing_pose


def _shapes(body):
    shapes = body.default_shape(4)
    shapes[:, 0] = torch.tensor([0.0, 1.0, 0.3, 0.8])
    shapes[:, 4] = torch.tensor([0.2, 0.6, 0.5, 0.35])
    shapes[:, 3] = torch.tensor([0.2, 0.8, 0.5, 0.5])
    return shapes


def test_soles_touch_ground_at_position_and_heading(anny_body):
    shapes = _shapes(anny_body)
    position = torch.tensor([[0.0, 0.0], [1.0, 2.0], [-0.5, 0.3], [2.0, -1.0]])
    heading = torch.tensor([0.0, math.pi / 2, -2.0, 3.0])
    rot, trans = standing_pose(anny_body, shapes, position, heading)
    out = anny_body(rot, trans, shapes)
    v = out.vertices
    assert torch.allclose(v[..., 2].min(1).values, torch.zeros(4), atol=1e-5)
    sole = v[:, anny_body.regions.soles]
    assert float(sole[..., 2].min(1).values.abs().max()) < 1e-5  # the soles are the lowest
    assert torch.allclose(out.joints[:, 0, :2], position, atol=1e-6)
    back, front = v[:, anny_body.regions.head_pair[0]], v[:, anny_body.regions.head_pair[1]]
    facing = torch.atan2(front[:, 1] - back[:, 1], front[:, 0] - back[:, 0])
    diff = torch.remainder(facing - heading + math.pi, 2 * math.pi) - math.pi
    assert float(diff.abs().max()) < math.radians(5)


def test_arms_hang_beside_the_body(anny_body):
    shapes = _shapes(anny_body)
    rot, trans = standing_pose(anny_body, shapes, heading=torch.full((4,), -math.pi / 2))
    j = anny_body(rot, trans, shapes).joints
    for side in ("R", "L"):
        shoulder = j[:, anny_body.joint_index(f"upperarm01.{side}")]
        wrist = j[:, anny_body.joint_index(f"wrist.{side}")]
        hip = j[:, anny_body.joint_index(f"upperleg01.{side}")]
        arm = wrist - shoulder
        assert bool((arm[:, 2] < -0.4).all())                        # well below the shoulder
        assert bool((arm[:, :2].norm(dim=-1) < 0.2).all())            # nearly vertical
        assert bool(((wrist[:, 2] - hip[:, 2]).abs() < 0.2).all())    # hands near the hips
        lateral = wrist[:, 0] - hip[:, 0]
        assert bool((lateral * (1 if side == "L" else -1) > 0).all())  # outside the thigh


def test_bad_position_shape(anny_body):
    with pytest.raises(ValueError, match=r"position must have shape \(1, 2\)"):
        standing_pose(anny_body, anny_body.default_shape(), torch.zeros(1, 3))
