"""Finger settling's Levenberg-Marquardt solver: its gradient is exact and it beats Adam's loss."""

import pytest
import torch

import goalgrasp.refine.hand_lm as hand_lm
from goalgrasp.refine.gnet_lm import skinning_influence
from goalgrasp.refine.hand_contact import (
    FingerSettleConfig,
    _settle_adam,
    settle_fingers,
    settle_loss,
    settle_pose,
)
from goalgrasp.refine.support_term import SUPPORT_MARGIN_M
from tests.refine.test_hand_contact import sunk_hand

pytestmark = pytest.mark.usefixtures("one_thread")


def _problem(body, monkeypatch, sink=0.004, wall=False):
    """The SettleProblem (and the near vertices' nearest triangles) that settle_fingers builds
    for the sunk hand of test_hand_contact; with ``wall``, a support whose face, a plane
    x = const, cuts 4 mm into the side of the hand's part near the block."""
    rot, trans, shape, surface = sunk_hand(body, sink)
    support = None
    if wall:
        with torch.no_grad():
            v = body(rot, trans, shape, vertex_ids=body.regions.right_hand).vertices[0]
        low = v[v[:, 2] < float(v[:, 2].min()) + sink + 0.01]
        face = float(low[:, 0].min()) + 0.004

        def support(points):
            return points[..., 0] - face
    seen = {}

    def capture(problem, faces, iterations, damping):
        seen.update(problem=problem, faces=faces)
        return torch.zeros_like(problem.angles0)

    monkeypatch.setattr(hand_lm, "settle_levenberg_marquardt", capture)
    settle_fingers(body, rot, trans, shape, surface, support=support)
    monkeypatch.undo()
    return seen["problem"], seen["faces"]


@pytest.mark.parametrize("wall", [False, True], ids=["no support", "a wall at the hand"])
def test_the_gauss_newton_gradient_is_the_loss_gradient(anny_body, monkeypatch, wall):
    pb, _ = _problem(anny_body, monkeypatch, wall=wall)
    # The contact term's Jacobian is then its closest vertex's alone (its own gradient).
    monkeypatch.setattr(hand_lm, "CONTACT_SOFT", 1e-9)
    influence, share = skinning_influence(anny_body, pb.poser.rest.vertex_ids, pb.joints)
    torch.manual_seed(0)
    delta = 0.03 * torch.randn_like(pb.angles0)
    leaf = delta.clone().requires_grad_(True)
    loss = settle_loss(pb, leaf)[0]
    loss.sum().backward()
    state = hand_lm._Linearised(pb, influence, share, delta)
    _, grad = state.system(torch.zeros_like(state.delta))
    expected = leaf.grad.reshape(grad.shape)
    # Residuals r with loss |r|^2: its gradient is 2 J^T r.
    assert torch.allclose(2 * grad, expected, rtol=1e-3, atol=1e-3 * expected.abs().max())
    assert torch.allclose(state.loss, loss.detach())
    prior = float((pb.prior * delta.square()).sum())
    assert float(loss.detach()) > 10 * prior  # the penetration (and support) terms take part
    if wall:  # some near vertices are past the support's margin
        with torch.no_grad():
            verts = pb.poser.vertices(settle_pose(pb, delta)[0])
        assert bool((pb.support(verts) < SUPPORT_MARGIN_M).any())


@pytest.mark.parametrize("sink", [0.004, 0.012], ids=["4 mm", "12 mm"])
def test_a_few_steps_reach_adams_loss_and_the_loss_never_rises(anny_body, monkeypatch, sink):
    pb, faces = _problem(anny_body, monkeypatch, sink)
    steps = FingerSettleConfig().lm_iterations
    with torch.no_grad():
        start = float(settle_loss(pb, torch.zeros_like(pb.angles0))[0])
        losses = [float(settle_loss(pb, hand_lm.settle_levenberg_marquardt(pb, faces, k))[0])
                  for k in range(1, steps + 1)]
    adam = _settle_adam(pb)
    with torch.no_grad():
        adam_loss = float(settle_loss(pb, adam)[0])
    assert all(b <= a for a, b in zip([start, *losses], losses, strict=False))  # never rises
    assert losses[-1] < 0.01 * start
    assert losses[-1] <= adam_loss


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"solver": "newton"}, "'lm' or 'adam'"),
    ({"lm_iterations": 0}, "lm_iterations must be a positive int"),
    ({"iterations": -1}, "iterations must be a positive int"),
    ({"lm_damping": 0.0}, "lm_damping must be > 0"),
])
def test_config_errors_are_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message) as info:
        FingerSettleConfig(**kwargs)
    assert "\n" not in str(info.value)
