"""The GNet refinement's Levenberg-Marquardt solver (goalgrasp/refine/gnet_lm.py)."""

from __future__ import annotations

import pytest
import roma
import torch

from goalgrasp.refine import GNetRefineConfig, refine_grasps
from goalgrasp.refine.gnet_lm import (
    active_joints,
    skinning_influence,
    skinning_levers,
    vertex_jacobian,
)
from tests.conftest import tiny_refine_scene

pytestmark = pytest.mark.usefixtures("one_thread")


def test_the_vertex_jacobian_matches_finite_differences(anny_body64):
    body = anny_body64
    gen = torch.Generator().manual_seed(0)
    rot = roma.rotvec_to_rotmat(0.3 * torch.randn(1, body.num_joints, 3, generator=gen,
                                                  dtype=torch.float64))
    trans = torch.randn(1, 3, generator=gen, dtype=torch.float64)
    ids = torch.cat([body.regions.right_hand_sample[:20], body.regions.soles[:10]])
    rest = body.rest(body.default_shape().to(torch.float64), ids)
    active = active_joints(body, ids)
    influence = skinning_influence(body, ids, active)
    out, jac = vertex_jacobian(body, rest, rot, trans, active, *influence)
    chained = out.global_rotations @ rest.orientations.transpose(-1, -2) if (
        rest.orientations is not None) else out.global_rotations
    eps, worst = 1e-6, 0.0
    for i in range(0, len(active), 5):  # every fifth joint, each axis
        a = int(active[i])
        parent = body.parents[a]
        frame = chained[0, parent] if parent >= 0 else torch.eye(3, dtype=torch.float64)
        for k in range(3):
            turn = torch.zeros(3, dtype=torch.float64)
            turn[k] = eps
            moved = rot.clone()
            moved[0, a] = roma.rotvec_to_rotmat(frame.T @ turn) @ rot[0, a]
            fd = (body.pose(rest, moved, trans).vertices - out.vertices)[0] / eps
            worst = max(worst, float((fd - jac[0, :, :, 3 * i + k]).abs().max()))
    shifted = body.pose(rest, rot, trans + torch.tensor([[0.0, 0.0, eps]], dtype=torch.float64))
    fd_t = (shifted.vertices - out.vertices)[0] / eps
    assert worst < 1e-5
    assert float((fd_t - jac[0, :, :, -1]).abs().max()) < 1e-6
    # The left hand's fingers move none of these vertices: not variables.
    assert body.joint_index("finger2-1.L") not in active.tolist()


def _total(res, cfg: GNetRefineConfig, which: str = "after") -> float:
    """The weighted loss of a result's terms (``after`` or ``before``)."""
    w = {"offsets": cfg.offsets, "head": cfg.head, "pose": 1.0, "translation": cfg.translation,
         "ground": cfg.ground, "penetration": cfg.penetration, "support": cfg.support}
    return sum(w[k] * float(v.sum()) for k, v in getattr(res, which).items())


def test_lm_lowers_the_loss_and_matches_adam_on_a_tiny_scene(anny_body):
    args, _ = tiny_refine_scene(anny_body)
    adam_cfg, lm_cfg = GNetRefineConfig(iterations=200), GNetRefineConfig(solver="lm")
    adam = refine_grasps(anny_body, *args, config=adam_cfg)
    lm = refine_grasps(anny_body, *args, config=lm_cfg)
    assert _total(lm, lm_cfg) < 0.5 * _total(lm, lm_cfg, "before")
    assert float(lm.after["offsets"]) < 0.5 * float(lm.before["offsets"])
    assert _total(lm, lm_cfg) < 1.1 * _total(adam, adam_cfg)
    # Proper rotations out (the steps are exponentials of axis-angle increments).
    eye = torch.eye(3).expand_as(lm.rotations)
    assert float((lm.rotations @ lm.rotations.transpose(-1, -2) - eye).abs().max()) < 1e-5
    # Deterministic.
    again = refine_grasps(anny_body, *args, config=lm_cfg)
    assert torch.equal(again.rotations, lm.rotations)


def test_lm_grasps_of_a_batch_are_independent(anny_body):
    (rot, trans, shape, target, head, surface, pose), _ = tiny_refine_scene(anny_body)
    cfg = GNetRefineConfig(solver="lm", lm_iterations=4)
    one = refine_grasps(anny_body, rot, trans, shape, target, head, surface, pose, cfg)
    two = refine_grasps(anny_body, rot.expand(2, -1, -1, -1), trans.expand(2, -1),
                        shape.expand(2, -1), target.expand(2, -1, -1), head.expand(2, -1),
                        surface, pose.expand(2, -1, -1), cfg)
    # The same to float32 rounding of the batched solves (amplified by the damping's choices).
    assert float((two.rotations[1] - one.rotations[0]).abs().max()) < 2e-3
    assert abs(float(two.after["offsets"][1]) - float(one.after["offsets"][0])) < 1e-5


@pytest.mark.parametrize("kwargs, message", [
    ({"solver": "newton"}, "solver must be 'adam' or 'lm', got 'newton'."),
    ({"lm_iterations": 0}, "lm_iterations must be a positive int, got 0."),
    ({"lm_damping": -1.0}, "lm_damping must be > 0, got -1.0; pass 1e-2, say."),
])
def test_config_errors_are_one_line(kwargs, message):
    with pytest.raises(ValueError) as err:
        GNetRefineConfig(**kwargs)
    assert str(err.value) == message


def test_levers_of_other_vertices_per_pose_are_those_of_the_shared_ones(anny_body):
    body = anny_body
    gen = torch.Generator().manual_seed(3)
    rot = roma.rotvec_to_rotmat(0.3 * torch.randn(2, body.num_joints, 3, generator=gen))
    trans = torch.randn(2, 3, generator=gen)
    ids = torch.cat([body.regions.right_hand_sample[:20], body.regions.soles[:10]])
    rest = body.rest(body.default_shape(), ids)
    active = active_joints(body, ids)
    influence, share = skinning_influence(body, ids, active)
    out = body.pose(rest, rot, trans)
    indices = body.skin_indices[ids]
    shared = skinning_levers(out.global_rotations, out.joints, rest.joints, rest.vertices,
                             indices, influence, share, active)             # (2, V, A, 3)
    rows = torch.tensor([[3, 25, 7], [0, 29, 12]])                          # other per pose
    x = rest.vertices.expand(2, -1, -1).gather(1, rows[..., None].expand(-1, -1, 3))
    each = skinning_levers(out.global_rotations, out.joints, rest.joints, x, indices[rows],
                           influence[rows], share[rows], active)
    expected = shared.gather(1, rows[..., None, None].expand(-1, -1, *shared.shape[2:]))
    torch.testing.assert_close(each, expected)
