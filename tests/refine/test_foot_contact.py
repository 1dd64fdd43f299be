"""Foot planting: standing feet that drift are pinned by the legs, the rest is untouched."""

import torch

from goalgrasp.body import standing_pose
from goalgrasp.refine.foot_contact import plant_feet
from tests.conftest import standing_frames


def test_drifting_feet_are_pinned_and_the_upper_body_kept(anny_body):
    body = anny_body
    frames = 24
    shape, rot, trans = standing_frames(body, frames)
    # The whole body glides 6 cm forwards (+x) with rigid legs: both feet slide.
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
    assert torch.equal(planted[0], rot[0])                             # the start pose kept
    upper = [j for j, n in enumerate(body.joint_names) if "leg" not in n and "foot" not in n]
    assert torch.equal(planted[:, upper], rot[:, upper])              # only the legs moved


def test_a_padded_batch_plants_each_motion_as_alone(anny_body):
    body = anny_body
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape, torch.zeros(1, 2), torch.zeros(1))
    motions = []
    for frames, glide in ((16, 0.05), (12, -0.04)):
        r = rot.expand(frames, -1, -1, -1).clone()
        t = trans.expand(frames, -1).clone()
        t[:, 1] += torch.linspace(0.0, glide, frames)
        motions.append((r, t))
    alone = [plant_feet(body, r, t, shape)[0] for r, t in motions]
    pad = lambda x, n: torch.cat([x, x[-1:].expand(n - len(x), *x.shape[1:])])  # noqa: E731
    batch_r = torch.stack([pad(r, 16) for r, _ in motions])
    batch_t = torch.stack([pad(t, 16) for _, t in motions])
    together, _ = plant_feet(body, batch_r, batch_t, shape.expand(2, -1),
                             lengths=torch.tensor([16, 12]))
    # Adam amplifies float noise along directions with no gradient: 0.01 is half a degree.
    assert (together[0] - alone[0]).abs().max() < 1e-2
    assert (together[1, :12] - alone[1]).abs().max() < 1e-2
    assert torch.equal(together[1, 12:], batch_r[1, 12:])             # padding untouched
