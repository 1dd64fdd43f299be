"""Grounding the roll-out: a body that drifts up or sinks stands on the floor again."""

import pytest
import torch

from goalgrasp.refine.grounding import ground_motions
from tests.conftest import standing_frames

pytestmark = pytest.mark.usefixtures("one_thread")


def _lowest(body, rot, trans, shape) -> torch.Tensor:
    return body(rot, trans, shape).vertices[..., 2].min(-1).values


def test_a_rising_and_a_sinking_body_are_put_back_on_the_floor(anny_body):
    frames = 30
    shape, rot, trans = standing_frames(anny_body, frames)
    rising, sinking = trans.clone(), trans.clone()
    rising[:, 2] += torch.linspace(0.0, 0.3, frames)   # MNet's drift: 30 cm up
    sinking[:, 2] -= torch.linspace(0.0, 0.1, frames)  # or 10 cm down
    rot2, trans2 = torch.stack([rot, rot]), torch.stack([rising, sinking])
    out = ground_motions(anny_body, rot2, trans2, shape.expand(2, -1), torch.tensor([30, 30]))
    assert torch.equal(out[:, 0], trans2[:, 0])                   # the start pose is kept
    assert torch.equal(out[..., :2], trans2[..., :2])             # only the height moves
    for b in range(2):
        before = _lowest(anny_body, rot, trans2[b], shape)
        after = _lowest(anny_body, rot, out[b], shape)
        assert before[10:].abs().min() > 0.03
        assert after[10:-10].abs().max() < 0.005                  # smoothing aside
        assert after[-1].abs() < 0.02


def test_a_standing_body_stays_put_and_the_padding_takes_the_last_frames_shift(anny_body):
    shape, rot, trans = standing_frames(anny_body, 12)
    trans[8:, 2] += 1.0  # padding past the motion's 8 frames: whatever it holds is not read
    out = ground_motions(anny_body, rot[None], trans[None], shape, torch.tensor([8]))
    lowest = _lowest(anny_body, rot[:1], trans[:1], shape)
    assert (out[0, :8, 2] - (trans[:8, 2] - lowest)).abs()[5:].max() < 1e-5
    shift = out[0, :, 2] - trans[:, 2]
    assert torch.allclose(shift[8:], shift[7].expand(4), atol=1e-6)
