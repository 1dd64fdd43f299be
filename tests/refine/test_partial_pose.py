"""PartialPose gives body.pose's vertices when only some joints move, and their gradients."""

import pytest
import torch

from goalgrasp.refine.foot_contact import leg_joint_ids
from goalgrasp.refine.partial_pose import PartialPose, depends_on, subtree_mask

pytestmark = pytest.mark.usefixtures("one_thread")


def _poses(body, n, seed):
    g = torch.Generator().manual_seed(seed)
    vec = 0.3 * torch.randn(n, body.num_joints, 3, generator=g, dtype=torch.float64)
    import roma
    rot = roma.rotvec_to_rotmat(vec).to(body.dtype)
    trans = torch.randn(n, 3, generator=g).to(body.dtype)
    return rot, trans


@pytest.mark.parametrize("part", ["hand", "leg"])
def test_partial_pose_matches_full_pose(anny_body, part):
    body = anny_body
    moving = (body.roles.ids("hand", "right") if part == "hand" else leg_joint_ids(body))
    ids = torch.arange(0, body.num_vertices, 7)
    shape = torch.zeros(1, body.shape_dim, dtype=body.dtype)
    rest = body.rest(shape, ids)
    rot, trans = _poses(body, 3, 0)
    poser = PartialPose(body, rest, rot, trans, moving)
    new, _ = _poses(body, 3, 1)
    changed = rot.clone()
    changed[:, moving] = new[:, moving]
    changed.requires_grad_(True)
    got = poser.vertices(changed)
    want = body.pose(rest, changed.detach(), trans).vertices
    assert torch.allclose(got, want, atol=1e-5), float((got - want).abs().max())
    got.square().sum().backward()
    assert changed.grad[:, moving].abs().sum() > 0
    fixed = ~subtree_mask(body, moving)
    assert changed.grad[:, fixed].abs().sum() == 0


def test_depends_on_marks_the_moving_vertices(anny_body):
    body = anny_body
    legs = leg_joint_ids(body)
    soles, hand = body.regions.soles[:20], body.regions.right_hand_sample[:20]
    assert bool(depends_on(body, soles, legs).all())
    assert not bool(depends_on(body, hand, legs).any())
