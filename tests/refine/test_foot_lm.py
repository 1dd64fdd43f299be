"""Foot planting's Levenberg-Marquardt solver: its pieces are exact and it beats Adam's loss."""

import pytest
import torch

import goalgrasp.refine.foot_lm as foot_lm
from goalgrasp.refine.foot_contact import (
    FootPlantConfig,
    _plant_adam,
    plant_feet,
    plant_loss,
)
from goalgrasp.refine.gnet_lm import skinning_influence
from tests.conftest import standing_frames

pytestmark = pytest.mark.usefixtures("one_thread")


def _wall(points: torch.Tensor) -> torch.Tensor:
    """Signed distance to a wall whose face is the plane x = 0.25 m (inside beyond it): the
    gliding toes cross it."""
    return 0.25 - points[..., 0]


def _problem(body, monkeypatch, support=None):
    """The PlantProblem plant_feet builds for a body gliding 8 cm forwards on rigid legs."""
    frames = 20
    shape, rot, trans = standing_frames(body, frames)
    trans[:, 0] += torch.linspace(0.0, 0.08, frames)
    seen = {}

    def capture(problem, iterations):
        seen["problem"] = problem
        return torch.zeros_like(problem.angles0)

    monkeypatch.setattr(foot_lm, "plant_levenberg_marquardt", capture)
    plant_feet(body, rot, trans, shape, config=FootPlantConfig(solver="lm"), support=support)
    monkeypatch.undo()
    return seen["problem"]


@pytest.mark.parametrize("support", [None, _wall], ids=["no support", "a wall at the toes"])
def test_the_gauss_newton_gradient_is_the_loss_gradient(anny_body, monkeypatch, support):
    pb = _problem(anny_body, monkeypatch, support)
    influence, share = skinning_influence(anny_body, pb.rest.vertex_ids, pb.legs)
    torch.manual_seed(0)
    delta = 0.03 * torch.randn_like(pb.angles0)
    leaf = delta.clone().requires_grad_(True)
    plant_loss(pb, leaf)[0].sum().backward()
    state = foot_lm._Linearised(pb, influence, share, delta)
    expected = leaf.grad.reshape(state.grad.shape)
    # Residuals r with loss |r|^2: its gradient is 2 J^T r (the support's reweighted majoriser
    # has the L1 term's gradient at the current depth).
    assert torch.allclose(2 * state.grad, expected, rtol=1e-3, atol=1e-3 * expected.abs().max())
    if support is not None:
        assert float(plant_loss(pb, delta)[0]) > 0


def test_a_few_steps_reach_a_lower_loss_than_adam(anny_body, monkeypatch):
    pb = _problem(anny_body, monkeypatch, _wall)
    start = float(plant_loss(pb, torch.zeros_like(pb.angles0))[0])
    losses = [float(plant_loss(pb, foot_lm.plant_levenberg_marquardt(pb, k))[0])
              for k in (1, 2, 4, 8)]
    adam = float(plant_loss(pb, _plant_adam(pb))[0])
    assert all(b <= a for a, b in zip([start, *losses], losses, strict=False))  # never rises
    assert losses[-1] < 0.1 * start
    assert losses[-1] <= adam


def test_an_unknown_solver_is_a_one_line_error(anny_body):
    shape, rot, trans = standing_frames(anny_body, 6)
    with pytest.raises(ValueError, match="'lm' or 'adam'"):
        plant_feet(anny_body, rot, trans, shape, config=FootPlantConfig(solver="newton"))
