"""The MNet refinement's Levenberg-Marquardt solver: its pieces are exact and it beats Adam."""


import pytest
import roma
import torch

import goalgrasp.refine.mnet_lm as mnet_lm
import goalgrasp.refine.mnet_refine as mnet_refine
from goalgrasp.refine.mnet_problem import mnet_loss, mnet_terms
from goalgrasp.refine.mnet_refine import MNetRefineConfig, _refine_adam, refine_motions
from goalgrasp.rotations import rot6d_to_rotmat, rotmat_to_6d
from tests.conftest import arm_lift_motion

pytestmark = pytest.mark.usefixtures("one_thread")


def _shelf(points: torch.Tensor) -> torch.Tensor:
    """Signed distance to a slab whose top is at z = 1.3 m, in front of the body (x > 0.55 m):
    the goal hand lies on it, and the path from below grazes its edge."""
    return torch.maximum(points[..., 2] - 1.3, 0.55 - points[..., 0])


def _motion(body):
    """tests/conftest.py's arm-lift motion with the left arm swinging too (so that the passive
    joints move), and the goal 5 cm further forward."""
    shape, motion_r, motion_t, goal_r, goal_t = arm_lift_motion(body)
    u = torch.linspace(0, 1, len(motion_r))
    left = body.joint_index("upperarm01.L")
    swing = roma.rotvec_to_rotmat(torch.tensor([0.6, 0.0, 0.0]) * torch.sin(3 * u)[:, None])
    motion_r[:, left] = swing @ motion_r[:, left]
    goal_t = goal_t + torch.tensor([[0.05, 0.0, 0.0]])
    return motion_r[None], motion_t[None], torch.tensor([len(motion_r)]), shape, goal_r, goal_t


def _problem(body, monkeypatch, support=None):
    """The MNetProblem refine_motions builds for :func:`_motion`."""
    seen = {}

    def capture(problem, iterations, damping):
        seen["problem"] = problem
        return mnet_lm.mnet_levenberg_marquardt(problem, 1, damping)

    monkeypatch.setattr(mnet_refine, "mnet_levenberg_marquardt", capture)
    refine_motions(body, *_motion(body), MNetRefineConfig(radius=0.3), support=support)
    monkeypatch.undo()
    return seen["problem"]


def _turned(pb, st, rot, trans, turn, tau):
    """The state after world-frame increments turn (B, K, A, 3) and tau (B, K, 3), as the
    solver applies them; the loss there (B,)."""
    state = mnet_lm._Linearised(pb, st, rot, trans)
    parent = state.chained[:, :, st.parents].detach()
    local = (parent.transpose(-1, -2) @ turn[..., None])[..., 0]
    local = torch.where(st.is_root[:, None], turn, local)
    new = rot.clone()
    new[:, :, st.active] = roma.rotvec_to_rotmat(local) @ rot[:, :, st.active]
    six = pb.target6.clone()
    six[:, :, st.active] = rotmat_to_6d(new[:, :, st.active])
    return mnet_loss(pb, mnet_terms(pb, six, trans + tau, new))


@pytest.mark.parametrize("support", [None, _shelf], ids=["no support", "a shelf"])
def test_the_gauss_newton_gradient_is_the_loss_gradient(anny_body, monkeypatch, support):
    pb = _problem(anny_body, monkeypatch, support)
    pb.factors["ground"] = 0.0  # its model blends the lowest soles (tested below)
    st = mnet_lm._Static(pb)
    torch.manual_seed(0)
    free = pb.active[..., None, None]
    rot = roma.rotvec_to_rotmat(0.05 * torch.randn(*pb.target6.shape[:3], 3)) @ (
        rot6d_to_rotmat(pb.target6))
    rot = torch.where(free[..., None], rot, pb.goal_r[:, None].expand_as(rot))
    trans = pb.target_t + 0.01 * torch.randn_like(pb.target_t)
    state = mnet_lm._Linearised(pb, st, rot, trans)
    turn = torch.zeros(*pb.active.shape, len(st.active), 3, requires_grad=True)
    tau = torch.zeros_like(pb.target_t, requires_grad=True)
    _turned(pb, st, rot, trans, turn, tau).sum().backward()
    expected = torch.cat([turn.grad.flatten(2), tau.grad], -1) * pb.active[..., None]
    # Residuals r with loss |r|^2: its gradient is 2 J^T r.
    got = 2 * state.grad
    assert torch.allclose(got, expected, rtol=1e-3, atol=2e-3 * float(expected.abs().max()))
    if support is not None:
        assert state.hinge is not None and len(st.rows) > pb.n_hand


def test_the_passive_joints_are_solved_exactly(anny_body, monkeypatch):
    pb = _problem(anny_body, monkeypatch)
    st = mnet_lm._Static(pb)
    passive = torch.nonzero(~torch.isin(torch.arange(anny_body.num_joints), st.active))[:, 0]
    assert anny_body.joint_index("finger2-1.L") in passive.tolist()
    six = pb.target6.clone()
    six[:, :, passive] = mnet_lm._passive_solve(pb, passive)
    leaf = six.detach().requires_grad_(True)
    mnet_loss(pb, mnet_terms(pb, leaf, pb.target_t)).sum().backward()
    grad = leaf.grad[:, :, passive]
    assert float(grad.abs().max()) < 1e-5
    # Moved off the targets by the smoothness (a minimum, not the start).
    assert float((six - pb.target6)[:, :, passive][pb.active].abs().max()) > 1e-4


def test_a_few_steps_reach_a_lower_loss_than_adam(anny_body, monkeypatch):
    pb = _problem(anny_body, monkeypatch, _shelf)

    def loss(rot, trans):
        return float(mnet_loss(pb, mnet_terms(pb, rotmat_to_6d(rot), trans, rot))[0])

    losses = [loss(*mnet_lm.mnet_levenberg_marquardt(pb, k)) for k in (1, 2, 4, 8)]
    start = float(mnet_loss(pb, mnet_terms(pb, pb.target6, pb.target_t))[0])
    adam = loss(*_refine_adam(pb, MNetRefineConfig()))
    assert all(b <= a for a, b in zip([start, *losses], losses, strict=False))  # never rises
    assert losses[-1] < 0.5 * start
    assert losses[-1] <= adam


@pytest.mark.parametrize("kwargs, message", [
    ({"solver": "newton"}, "solver must be 'lm' or 'adam', got 'newton'."),
    ({"lm_iterations": 0}, "lm_iterations must be a positive int, got 0."),
    ({"lm_damping": 0.0}, "lm_damping must be > 0, got 0.0; pass 1e-3, say."),
])
def test_config_errors_are_one_line(kwargs, message):
    with pytest.raises(ValueError) as err:
        MNetRefineConfig(**kwargs)
    assert str(err.value) == message
