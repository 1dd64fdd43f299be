"""Foot planting: standing feet that drift are pinned by the legs, the rest is untouched."""

import torch

from goalgrasp.body import standing_pose
from goalgrasp.refine.foot_contact import plant_feet


def test_drifting_feet_are_pinned_and_the_upper_body_kept(anny_body):
    body = anny_body
    shape = body.default_shape()
    frames = 24
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    rot = rot.expand(frames, -1, -1, -1).clone()
    # The whole body glides 6 cm forwards (+x) with rigid legs: both feet slide.
    trans = trans.expand(frames, -1).clone()
    trans[:, 0] += torch.linspace(0.0, 0.06, frames)
    soles = torch.cat([body.regions.left_sole, body.regions.right_sole])
    with torch.no_grad():
        before = body(rot, trans, shape, vertex_ids=soles).vertices
    planted, same_trans = plant_feet(body, rot, trans, shape)
    with torch.no_grad():
        after = body(planted, trans, shape, vertex_ids=soles).vertices
    drift = lambda v: float((v[1:-1, :, :2] - v[1:2, :, :2]).norm(dim=-1).mean(-1).max())  # noqa: E731
    assert drift(before) > 0.05
    assert drift(after) < 0.5 * drift(before)                        # the feet stay far more
    assert float(after[..., 2].min()) > -0.01                        # not into the ground
    assert torch.equal(same_trans, trans)
    assert torch.equal(planted[0], rot[0]) and torch.equal(planted[-1], rot[-1])
    upper = [j for j, n in enumerate(body.joint_names) if "leg" not in n and "foot" not in n]
    assert torch.equal(planted[:, upper], rot[:, upper])              # only the legs moved
