"""The Anny backend: agreement with anny's own forward pass, subsets, gradients, errors."""

import subprocess
import sys

import pytest
import roma
import torch

from tests.conftest import assert_close


def _random_pose(body, batch, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    rot = roma.rotvec_to_rotmat(0.3 * torch.randn(batch, body.num_joints, 3, generator=g,
                                                  dtype=dtype))
    trans = torch.randn(batch, 3, generator=g, dtype=dtype)
    shape = torch.rand(batch, body.shape_dim, generator=g, dtype=dtype)
    return rot, trans, shape


def test_sizes_and_rig(anny_body):
    assert anny_body.name == "anny"
    assert anny_body.num_joints == 76 and len(anny_body.parents) == 76
    assert anny_body.num_vertices == 13718
    assert tuple(anny_body.faces.shape) == (27420, 3)
    assert anny_body.shape_dim == 6
    assert not any("toe" in n for n in anny_body.joint_names)
    assert anny_body.dtype == torch.float32


def test_matches_anny_forward(anny_body64):
    """Our FK + LBS equals anny's own local-ref forward (an independent implementation)."""
    from goalgrasp.body.anny_body import load_anny_model

    model = load_anny_model()
    rot, trans, shape = _random_pose(anny_body64, 3)
    pose = torch.eye(4, dtype=torch.float64).repeat(3, 76, 1, 1)
    pose[..., :3, :3] = rot
    pose[:, 0, :3, 3] = trans
    ref = model(pose, phenotype_kwargs=shape)
    out = anny_body64(rot, trans, shape)
    assert_close(out.vertices, ref["vertices"], 1e-9, "vertices")
    assert_close(out.joints, ref["bone_poses"][..., :3, 3], 1e-9, "joints")


def test_translation_is_root_joint_position(anny_body):
    rot, trans, shape = _random_pose(anny_body, 2, dtype=torch.float32)
    out = anny_body(rot, trans, shape)
    assert_close(out.joints[:, 0], trans, 1e-6, "root joint")


def test_vertex_subset_equals_full_rows(anny_body):
    rot, trans, shape = _random_pose(anny_body, 2, seed=1, dtype=torch.float32)
    ids = anny_body.regions.body_sample
    full = anny_body(rot, trans, shape).vertices
    sub = anny_body(rot, trans, shape, vertex_ids=ids).vertices
    assert_close(sub, full[:, ids], 1e-5, "subset vertices")


def test_float32_agrees_with_float64(anny_body, anny_body64):
    rot, trans, shape = _random_pose(anny_body64, 2, seed=2)
    v64 = anny_body64(rot, trans, shape).vertices
    v32 = anny_body(rot.float(), trans.float(), shape.float()).vertices
    assert_close(v32.double(), v64, 2e-5, "float32 vs float64")


def test_shape_batch_one_broadcasts(anny_body):
    rot, trans, shape = _random_pose(anny_body, 3, seed=3, dtype=torch.float32)
    one = anny_body(rot, trans, shape[:1]).vertices
    each = anny_body(rot, trans, shape[:1].expand(3, -1)).vertices
    assert_close(one, each, 1e-6, "broadcast shape")


def test_gradients_are_correct(anny_body64):
    """float64 gradcheck through rotations, translation and phenotypes on a few vertices."""
    rot, trans, shape = _random_pose(anny_body64, 1, seed=4)
    shape = shape.clamp(0.2, 0.8)
    ids = anny_body64.regions.right_hand_sample[:4]

    def f(r, t, s):
        return anny_body64(r, t, s, vertex_ids=ids).vertices

    inputs = (rot.requires_grad_(), trans.requires_grad_(), shape.requires_grad_())
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5)


def test_bad_inputs_say_what_is_wrong(anny_body):
    rot = anny_body.identity_pose(1)
    with pytest.raises(ValueError, match=r"rotations must have shape \(B, 76, 3, 3\)"):
        anny_body(rot[:, :10], torch.zeros(1, 3), anny_body.default_shape())
    with pytest.raises(ValueError, match=r"translation must have shape \(1, 3\)"):
        anny_body(rot, torch.zeros(2, 3), anny_body.default_shape())
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        anny_body(rot, torch.zeros(1, 3), torch.full((1, 6), 1.5))
    with pytest.raises(ValueError, match=r"shape must have shape \(\*, 6\)"):
        anny_body(rot, torch.zeros(1, 3), torch.zeros(1, 10))
    with pytest.raises(ValueError, match="Unknown joint 'elbow'"):
        anny_body.joint_index("elbow")


def test_loading_is_quiet_and_never_imports_warp(tmp_path):
    """Nothing on stdout (warp prints on start-up), and warp stays unimported."""
    code = (
        "import sys, torch\n"
        "from goalgrasp.body.anny_body import AnnyBody\n"
        "b = AnnyBody()\n"
        "b(b.identity_pose(1), torch.zeros(1, 3), b.default_shape())\n"
        "sys.stderr.write('warp' if 'warp' in sys.modules else 'no-warp')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    assert done.stderr.endswith("no-warp")


def test_adult_heights_span_the_corpus_range(anny_body):
    """Phenotype 'height' covers adults of about 1.5 to 1.95 m (both genders, young adult)."""
    shapes = anny_body.default_shape(4)
    shapes[:, 0] = torch.tensor([0.0, 0.0, 1.0, 1.0])  # male, male, female, female
    shapes[:, 4] = torch.tensor([0.2, 0.55, 0.25, 0.6])
    heights = anny_body.heights(shapes)
    assert 1.45 < float(heights.min()) < 1.65
    assert 1.85 < float(heights.max()) < 2.05
