"""Mirroring a body: the vertex twin map, mirrored poses, reflections (goalgrasp.body.mirror)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body import standing_pose
from goalgrasp.body.mirror import (
    REST_MIRROR,
    Reflection,
    check_mirror_shape,
    hand_regions,
    mirror_pose,
    vertex_mirror_map,
)
from goalgrasp.body.smplx import SMPLXBody
from goalgrasp.body.smplx_file import load_smplx_file
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.objects import builtin_object, place_object
from goalgrasp.objects.mirror import (
    mirror_placed,
    mirror_placement,
    mirror_pose4,
    mirror_support,
)
from goalgrasp.objects.support import make_support


def test_anny_twin_map_is_a_one_to_one_involution_within_015_mm(anny_body):
    twin = vertex_mirror_map(anny_body)
    assert twin.shape == (anny_body.num_vertices,)
    assert np.array_equal(twin[twin], np.arange(len(twin)))
    v = anny_body.rest(anny_body.default_shape()).vertices[0].double().numpy()
    assert np.abs(v[twin] @ REST_MIRROR - v).max() < 0.15e-3
    assert vertex_mirror_map(anny_body) is twin  # cached
    # The twins of the right hand are the left hand; the head pair is on the centre line.
    ids, fingers = hand_regions(anny_body, "left")
    assert set(ids.tolist()) == set(anny_body.regions.left_hand.tolist())
    assert set(fingers) == set(anny_body.regions.right_fingers)
    assert set(fingers["thumb"].tolist()) <= set(ids.tolist())
    assert np.array_equal(twin[anny_body.regions.head_pair.numpy()],
                          anny_body.regions.head_pair.numpy())


def test_mirrored_pose_skins_to_the_mirrored_vertices_on_a_non_default_shape(anny_body):
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(4)
    shape = torch.rand(1, anny_body.shape_dim, generator=gen)
    check_mirror_shape(anny_body, shape)
    rot, trans = standing_pose(anny_body, shape, torch.tensor([[0.3, -0.2]]),
                               torch.tensor([0.7]))
    rot = roma.rotvec_to_rotmat(0.25 * torch.randn(2, anny_body.num_joints, 3,
                                                   generator=gen)) @ rot.expand(2, -1, -1, -1)
    trans = trans.expand(2, -1) + torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.2, -0.05]])
    reflection = Reflection.sagittal((0.3, -0.2), 0.7)
    m_rot, m_trans = mirror_pose(anny_body, rot, trans, reflection, shape)
    assert torch.allclose(m_rot.transpose(-1, -2) @ m_rot, torch.eye(3).expand_as(m_rot),
                          atol=1e-5)
    assert (torch.linalg.det(m_rot) > 0).all()
    with torch.no_grad():
        v = anny_body(rot, trans, shape).vertices.double().numpy()
        mv = anny_body(m_rot, m_trans, shape).vertices.double().numpy()
    twin = vertex_mirror_map(anny_body)
    gap = np.linalg.norm(mv[:, twin] - reflection.points(v), axis=-1)
    assert gap.max() < 1e-3, gap.max()
    # Twice is the identity.
    b_rot, b_trans = mirror_pose(anny_body, m_rot, m_trans, reflection, shape)
    assert torch.allclose(b_rot, rot, atol=1e-6) and torch.allclose(b_trans, trans, atol=1e-6)


def test_reflection_of_a_placed_object_is_a_rigid_placement_of_its_mirrored_mesh():
    mug = builtin_object("mug")
    placed = place_object(mug, [0.8, 0.3, 0.75], 0.9)
    reflection = Reflection.sagittal((-0.2, 0.1), 0.4)
    assert np.allclose(reflection.points(reflection.points(placed.vertices)), placed.vertices,
                       atol=1e-6)
    position, yaw = mirror_placement(reflection, placed.position, placed.yaw)
    mirrored = mirror_placed(reflection, placed)
    assert np.allclose(mirrored.vertices, reflection.points(placed.vertices), atol=1e-6)
    assert np.allclose(mirrored.pose, mirror_pose4(reflection, placed.pose), atol=1e-6)
    assert math.isclose(mirrored.yaw, yaw, abs_tol=1e-6)
    # The mirrored mesh still faces outwards (same signed volume).
    assert mirrored.to_trimesh().volume == pytest.approx(placed.to_trimesh().volume, rel=1e-5)
    # A table stays the table of the mirrored scene.
    table = make_support("table", placed, (-0.2, 0.1))
    again = make_support("table", mirrored, (-0.2, 0.1))
    assert np.allclose(mirror_support(reflection, table).signed_distance(
        torch.tensor([[0.7, 0.0, 0.5], [0.9, 0.5, 0.2]]).double()).numpy(),
        again.signed_distance(torch.tensor([[0.7, 0.0, 0.5], [0.9, 0.5, 0.2]]).double())
        .numpy(), atol=1e-6)


@pytest.fixture(scope="module")
def smplx_file(tmp_path_factory):
    return write_synthetic_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz", seed=3)


def test_smplx_twin_map_pairs_the_synthetic_model(smplx_file, monkeypatch, tmp_path):
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    body = SMPLXBody(smplx_file, dtype=torch.float64)
    twin = vertex_mirror_map(body)
    assert np.array_equal(twin[twin], np.arange(body.num_vertices))
    v = body.rest(body.default_shape()).vertices[0].numpy()
    assert np.abs(v[twin] @ REST_MIRROR - v).max() < 1e-6
    ids, _ = hand_regions(body, "left")
    assert set(ids.tolist()) == set(body.regions.left_hand.tolist())


def test_an_asymmetric_smplx_model_is_a_one_line_error(smplx_file):
    template = load_smplx_file(smplx_file).v_template.copy()
    template[template[:, 0] > 0.5, 1] += 0.004  # the left hand 4 mm up, in SMPL-X's y-up frame
    body = SMPLXBody(smplx_file, v_template=template)
    with pytest.raises(ValueError) as err:
        vertex_mirror_map(body)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("SMPL-X model SMPLX_NEUTRAL.npz is not mirror-symmetric: ")
    assert "vertices have no mirror within 1 mm; left-hand grasps need a symmetric model" in message
