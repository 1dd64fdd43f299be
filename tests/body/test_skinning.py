"""The shared FK and LBS against naive per-joint / per-vertex reference implementations."""

import pytest
import roma
import torch

from goalgrasp.body.skinning import (
    forward_kinematics,
    kinematic_levels,
    linear_blend_skinning,
    reference_offsets,
    skinning_rotations,
)
from tests.conftest import assert_close

PARENTS = [-1, 0, 1, 2, 1, 4, 0, 6]


def _random_case(batch=2, verts=30, k=3, seed=0):
    joints = len(PARENTS)
    g = torch.Generator().manual_seed(seed)
    rot = roma.rotvec_to_rotmat(torch.randn(batch, joints, 3, generator=g, dtype=torch.float64))
    trans = torch.randn(batch, 3, generator=g, dtype=torch.float64)
    rest_j = torch.randn(batch, joints, 3, generator=g, dtype=torch.float64)
    orient = roma.rotvec_to_rotmat(0.3 * torch.randn(batch, joints, 3, generator=g,
                                                     dtype=torch.float64))
    rest_v = torch.randn(batch, verts, 3, generator=g, dtype=torch.float64)
    idx = torch.stack([torch.randperm(joints, generator=g)[:k] for _ in range(verts)])
    w = torch.rand(verts, k, generator=g, dtype=torch.float64)
    w = w / w.sum(1, keepdim=True)
    return rot, trans, rest_j, orient, rest_v, idx, w


def _naive_fk(rot, trans, rest_j, orient):
    """Recursive reference: F_j = F_p R_j, p_j = p_p + F_p A_p (h_j - h_p)."""
    batch, joints = rot.shape[:2]
    F = [None] * joints
    P = [None] * joints
    for j in range(joints):
        p = PARENTS[j]
        if p < 0:
            F[j], P[j] = rot[:, 0], trans
        else:
            F[j] = F[p] @ rot[:, j]
            P[j] = P[p] + (F[p] @ orient[:, p] @ (rest_j[:, j] - rest_j[:, p])[..., None])[..., 0]
    return torch.stack(F, 1), torch.stack(P, 1)


def test_levels_group_joints_by_depth():
    levels = kinematic_levels(PARENTS)
    assert [lv.tolist() for lv in levels] == [[1, 6], [2, 4, 7], [3, 5]]


@pytest.mark.parametrize("parents, message", [
    ([0, 0], "root at index 0"),
    ([-1, 2, 0], "before its children"),
    ([-1, -1], "one root only"),
])
def test_levels_reject_bad_trees(parents, message):
    with pytest.raises(ValueError, match=message):
        kinematic_levels(parents)


def test_fk_matches_naive_recursion():
    rot, trans, rest_j, orient, *_ = _random_case()
    parents = torch.tensor(PARENTS)
    offsets = reference_offsets(rest_j, parents, orient)
    F, P = forward_kinematics(rot, trans, offsets, parents, kinematic_levels(PARENTS))
    F_ref, P_ref = _naive_fk(rot, trans, rest_j, orient)
    assert_close(F, F_ref, 1e-12, "chained rotations")
    assert_close(P, P_ref, 1e-12, "joint positions")


def test_lbs_matches_per_vertex_loop():
    rot, trans, rest_j, orient, rest_v, idx, w = _random_case()
    parents = torch.tensor(PARENTS)
    F, P = forward_kinematics(rot, trans, reference_offsets(rest_j, parents, orient), parents,
                              kinematic_levels(PARENTS))
    G = skinning_rotations(F, orient)
    out = linear_blend_skinning(rest_v, w, idx, G, P, rest_j)
    ref = torch.zeros_like(rest_v)
    for v in range(rest_v.shape[1]):
        for k in range(idx.shape[1]):
            j = idx[v, k]
            moved = (G[:, j] @ (rest_v[:, v] - rest_j[:, j])[..., None])[..., 0] + P[:, j]
            ref[:, v] += w[v, k] * moved
    assert_close(out, ref, 1e-12, "skinned vertices")


def test_identity_pose_without_orientations_is_rest_pose_moved_to_translation():
    _, trans, rest_j, _, rest_v, idx, w = _random_case()
    parents = torch.tensor(PARENTS)
    eye = torch.eye(3, dtype=torch.float64).expand(2, len(PARENTS), 3, 3)
    F, P = forward_kinematics(eye, trans, reference_offsets(rest_j, parents, None), parents,
                              kinematic_levels(PARENTS))
    out = linear_blend_skinning(rest_v, w, idx, F, P, rest_j)
    assert_close(out, rest_v - rest_j[:, :1] + trans[:, None], 1e-12, "rest pose")
