"""The pose prior: EM recovers a mixture, the NLL is differentiable and prefers upright poses,
files round-trip and refuse other schemas, and the whole-body solve runs with the prior term."""

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.synth.pose_prior import (
    DEFAULT_PRIOR_PATH,
    SCHEMA,
    PosePrior,
    fit_gmm,
    fit_pose_prior,
    load_default_prior,
    posture_features,
    posture_joints,
    root_tilt,
)


def _rot_z(angle: float) -> torch.Tensor:
    return roma.rotvec_to_rotmat(torch.tensor([0.0, 0.0, angle], dtype=torch.float64))


def test_em_recovers_two_clusters():
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(600, 3, generator=gen, dtype=torch.float64) * 0.1 + torch.tensor(
        [1.0, 0.0, 0.0], dtype=torch.float64)
    b = torch.randn(300, 3, generator=gen, dtype=torch.float64) * 0.3 + torch.tensor(
        [-1.0, 2.0, 0.0], dtype=torch.float64)
    mix, means, cov = fit_gmm(torch.cat([a, b]), 2, variance_floor=1e-6, seed=1)
    first = int(means[:, 0].argmax())
    assert abs(float(mix[first]) - 2 / 3) < 0.03
    assert torch.allclose(means[first], a.mean(0), atol=0.02)
    assert torch.allclose(means[1 - first], b.mean(0), atol=0.05)
    assert torch.allclose(torch.diagonal(cov[first]), torch.full((3,), 0.01,
                          dtype=torch.float64), atol=0.004)
    assert torch.allclose(torch.diagonal(cov[1 - first]), torch.full((3,), 0.09,
                          dtype=torch.float64), atol=0.03)


def test_em_sample_weights_act_as_repeats():
    x = torch.tensor([[0.0], [1.0], [3.0]], dtype=torch.float64)
    _, means, _ = fit_gmm(x, 1, sample_weight=torch.tensor([1.0, 1.0, 2.0]))
    assert math.isclose(float(means[0, 0]), 7 / 4, rel_tol=1e-9)
    with pytest.raises(ValueError, match="sample_weight"):
        fit_gmm(x, 1, sample_weight=torch.tensor([1.0, -1.0, 2.0]))


def test_root_tilt_removes_the_heading():
    tilt = roma.rotvec_to_rotmat(torch.tensor([0.1, 0.05, 0.0], dtype=torch.float64))
    turned = _rot_z(1.3) @ tilt
    assert torch.allclose(root_tilt(turned), root_tilt(tilt), atol=1e-9)


def _bent(body, n: int, lateral: float) -> torch.Tensor:
    """(n, J, 3, 3) standing-like poses, the spine bent sideways by ``lateral`` rad in total,
    with a little noise per pose."""
    gen = torch.Generator().manual_seed(3)
    rot = torch.eye(3, dtype=torch.float64).expand(n, body.num_joints, 3, 3).clone()
    omega = torch.randn(n, body.num_joints, 3, generator=gen, dtype=torch.float64) * 0.03
    spine = body.roles.ids("spine")
    omega[:, spine, 1] += lateral / len(spine)  # about the rest frame's y: sideways
    rot = roma.rotvec_to_rotmat(omega) @ rot
    rot[:, 0] = _rot_z(0.7) @ rot[:, 0]  # any heading
    return rot


@pytest.fixture(scope="module")
def toy_prior(anny_body):
    return fit_pose_prior(anny_body, _bent(anny_body, 400, 0.0), components=2,
                          variance_floor=1e-3, meta={"what": "test"})


def test_nll_is_differentiable_and_prefers_upright(anny_body, toy_prior):
    upright = _bent(anny_body, 4, 0.0)[:, None].float().squeeze(1).requires_grad_(True)
    nll = toy_prior.nll(upright)
    assert nll.shape == (4,)
    nll.sum().backward()
    assert upright.grad is not None and bool(torch.isfinite(upright.grad).all())
    assert float(upright.grad.abs().sum()) > 0
    bent = toy_prior.nll(_bent(anny_body, 4, 0.8))
    assert bool((bent > nll.detach().double() + 10).all())
    # The features leave out the right arm: moving it does not change the NLL.
    moved = upright.detach().clone()
    moved[:, anny_body.roles.index("shoulder", "right")] = _rot_z(1.0).float()
    assert torch.allclose(toy_prior.nll(moved), nll.detach(), atol=1e-3)
    assert len(posture_joints(anny_body)) * 6 + 6 == posture_features(moved, posture_joints(
        anny_body)).shape[1] == toy_prior.dim


def test_save_load_round_trip(tmp_path, anny_body, toy_prior):
    path = tmp_path / "prior.npz"
    toy_prior.save(path)
    back = PosePrior.load(path)
    poses = _bent(anny_body, 3, 0.2)
    assert torch.allclose(back.nll(poses), toy_prior.nll(poses), rtol=1e-4, atol=1e-2)
    assert back.joint_names == toy_prior.joint_names and back.meta == {"what": "test"}
    back.check_body(anny_body)


def test_wrong_version_is_a_one_line_error(tmp_path, toy_prior):
    path = tmp_path / "old.npz"
    toy_prior.save(path)
    with np.load(path) as z:
        members = {k: z[k] for k in z.files}
    members["schema"] = np.array("goalgrasp.pose_prior/0")
    np.savez(path, **members)
    with pytest.raises(ValueError, match="schema") as err:
        PosePrior.load(path)
    assert "\n" not in str(err.value) and SCHEMA in str(err.value)


def test_shipped_prior_is_small_and_loads(anny_body):
    assert DEFAULT_PRIOR_PATH.stat().st_size < 1_000_000
    prior = load_default_prior(anny_body)
    assert prior.meta["held_out_subjects"] == [5, 6]


def test_shipped_prior_scores_a_sideways_bend_and_a_flung_arm_as_less_likely(anny_body):
    from goalgrasp.body.standing import standing_pose

    prior = load_default_prior(anny_body)
    shape = anny_body.default_shape()
    rot, _ = standing_pose(anny_body, shape, torch.zeros(1, 2), torch.tensor([0.4]))
    bent, flung = rot.clone(), rot.clone()
    lateral = roma.rotvec_to_rotmat(torch.tensor([0.0, 0.12, 0.0]))
    for j in anny_body.roles.ids("spine"):
        bent[:, j] = lateral @ bent[:, j]
    shoulder = anny_body.roles.index("shoulder", "left")
    flung[:, shoulder] = roma.rotvec_to_rotmat(torch.tensor([0.0, -0.9, 0.0])) @ rot[:, shoulder]
    upright = float(prior.nll(rot))
    assert float(prior.nll(bent)) > upright + 5
    assert float(prior.nll(flung)) > upright + 5


def test_whole_body_solve_with_the_prior_runs_on_a_tiny_batch(anny_body):
    from goalgrasp.objects import PosedSurfaces, SDFGrid, builtin_object, place_object
    from goalgrasp.synth.wholebody import WholeBodyConfig, WholeBodyTarget, solve_whole_body

    placed = place_object(builtin_object("bottle"), (0.12, 0.0, 0.8), 0.0)
    sdf = PosedSurfaces(SDFGrid.from_object(placed.object), placed.pose)
    shape = anny_body.default_shape()
    hand = anny_body.regions.right_hand
    with torch.no_grad():
        standing = anny_body(torch.eye(3).expand(1, anny_body.num_joints, 3, 3), torch.zeros(1, 3),
                             shape, vertex_ids=hand).vertices
    goal = standing - standing.mean(1, keepdim=True) + torch.tensor([0.05, 0.0, 0.85])
    target = WholeBodyTarget(
        shape=shape, hand_rotations=torch.eye(3).expand(1, anny_body.num_joints, 3, 3),
        hand_vertices=goal, approach=torch.tensor([[1.0, 0.0, 0.0]]),
        look_at=torch.tensor([[0.12, 0.0, 0.9]]),
        support_centre=torch.tensor([[0.3, 0.0, 0.4]]),
        support_size=torch.tensor([[0.6, 1.2, 0.8]]))
    out = solve_whole_body(anny_body, target, sdf, WholeBodyConfig(iterations=5,
                                                                   pose_prior=0.05))
    assert "pose_prior" in out.terms and bool(torch.isfinite(out.terms["pose_prior"]).all())
    assert out.rotations.shape == (1, anny_body.num_joints, 3, 3)
