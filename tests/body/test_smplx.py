"""SMPL-X backend on a synthetic model file (no licensed data).

References below are written from the published SMPL / SMPL-X formulas in plain numpy float64
(Rodrigues, blend shapes, 4x4 forward kinematics, dense LBS), independent of the backend.
"""

from __future__ import annotations

import numpy as np
import pytest
import roma
import torch

from goalgrasp.body.regions import compute_regions
from goalgrasp.body.smplx import SMPLXBody, pose_to_smplx_params, smplx_params_to_pose
from goalgrasp.body.smplx_file import (
    SMPLX_JOINT_NAMES,
    SMPLX_PARENTS,
    SMPLX_ROLES,
    find_smplx_model,
)
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from tests.conftest import assert_close, dense_lbs, fk_4x4, rodrigues, smplx_reference

# Rx(+90 deg): SMPL-X's y-up, +z-facing frame -> goalgrasp's z-up, -y-facing frame.
C = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(np.pi / 2), -np.sin(np.pi / 2)],
              [0.0, np.sin(np.pi / 2), np.cos(np.pi / 2)]]).round(12)


def random_rotations(gen: torch.Generator, shape, scale: float = 0.5) -> torch.Tensor:
    rotvec = torch.randn(*shape, 3, generator=gen, dtype=torch.float64) * scale
    return roma.rotvec_to_rotmat(rotvec)


pytestmark = pytest.mark.usefixtures("isolated_cache")


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    return write_synthetic_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz", seed=3)


@pytest.fixture(scope="module")
def arrays(model_file):
    with np.load(model_file) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def body(model_file):
    return SMPLXBody(model_file, num_betas=10, dtype=torch.float64)


def test_file_layout_is_smplx(arrays):
    """The synthetic file holds every SMPL-X key with the official shapes and dtypes."""
    v = arrays["v_template"].shape[0]
    expected = {"v_template": (v, 3), "J_regressor": (55, v), "weights": (v, 55),
                "kintree_table": (2, 55), "shapedirs": (v, 3, 400), "posedirs": (v, 3, 486),
                "hands_componentsl": (45, 45), "hands_componentsr": (45, 45),
                "hands_meanl": (45,), "hands_meanr": (45,)}
    for key, shape in expected.items():
        assert arrays[key].shape == shape, key
    assert 1000 < v < 6000
    assert arrays["f"].dtype == np.uint32 and arrays["v_template"].dtype == np.float64
    assert arrays["kintree_table"][0, 0] == 2**32 - 1
    comps = arrays["hands_componentsr"]
    assert_close(comps @ comps.T, np.eye(45), 1e-12, "PCA basis orthonormal")


def test_rest_pose_is_canonical_template(body, arrays):
    """Zero betas, identity pose, translation = the canonical pelvis: C v_template exactly."""
    template = arrays["v_template"]
    joints = arrays["J_regressor"] @ template
    j0 = torch.tensor(C @ joints[0])[None]
    out = body(body.identity_pose(), j0, body.default_shape())
    assert_close(out.vertices[0], template @ C.T, 1e-12, "vertices")
    assert_close(out.joints[0], joints @ C.T, 1e-12, "joints")
    assert body.default_shape(2).shape == (2, 10) and body.shape_dim == 10


def test_canonical_frame_is_z_up_facing_minus_y(body):
    """Head above the pelvis (+z), eyes in front of the head (-y), left wrist at +x."""
    j = body.rest_joints(body.default_shape())[0]
    name = body.joint_index
    assert j[name("head"), 2] > j[name("pelvis"), 2] + 0.5
    assert j[name("left_eye_smplhf"), 1] < j[name("head"), 1] - 0.05
    assert j[name("left_wrist"), 0] > 0.5 > -0.5 > j[name("right_wrist"), 0]
    assert body.joint_names == SMPLX_JOINT_NAMES and len(body.joint_names) == 55
    assert body.joint_names[23:25] == ["left_eye_smplhf", "right_eye_smplhf"]
    assert body.joint_names[40] == "right_index1" and body.joint_names[54] == "right_thumb3"


def test_elbow_rotation_moves_forearm_rigidly(model_file, arrays):
    """Vertices weighted only to the right elbow turn rigidly about the elbow joint
    (pose correctives switched off), with the root turned and moved as well."""
    body = SMPLXBody(model_file, dtype=torch.float64)
    body.posedirs.zero_()
    elbow = body.joint_index("right_elbow")
    forearm = np.flatnonzero(arrays["weights"][:, elbow] == 1.0)
    pelvis_only = np.flatnonzero(arrays["weights"][:, 0] == 1.0)
    assert len(forearm) > 20 and len(pelvis_only) > 20
    r_elbow, r_root = rodrigues(np.array([[0.3, -0.5, 0.9], [0.2, 0.1, -0.4]]))
    rotations = body.identity_pose()
    rotations[0, elbow] = torch.tensor(r_elbow)
    rotations[0, 0] = torch.tensor(r_root)
    t = np.array([0.4, -1.0, 0.9])
    out = body(rotations, torch.tensor(t)[None], body.default_shape())
    rest = body.rest(body.default_shape())
    v, h = rest.vertices[0].numpy(), rest.joints[0].numpy()
    elbow_world = t + r_root @ (h[elbow] - h[0])
    expected = elbow_world + (v[forearm] - h[elbow]) @ (r_root @ r_elbow).T
    assert_close(out.vertices[0, forearm], expected, 1e-12, "forearm")
    assert_close(out.joints[0, elbow], elbow_world, 1e-12, "elbow joint")
    assert_close(out.vertices[0, pelvis_only], t + (v[pelvis_only] - h[0]) @ r_root.T, 1e-12,
                 "pelvis vertices")


def test_shape_blend_shapes_are_linear(body, arrays):
    """rest(b) - rest(0) is linear in the betas and equals C (shapedirs b), joints likewise."""
    gen = torch.Generator().manual_seed(0)
    b1, b2 = torch.randn(2, 1, 10, generator=gen, dtype=torch.float64)
    zero = body.rest(body.default_shape())

    def delta(b):
        r = body.rest(b)
        return r.vertices - zero.vertices, r.joints - zero.joints

    dv1, dj1 = delta(b1)
    dv2, dj2 = delta(b2)
    dv12, dj12 = delta(b1 - 2.5 * b2)
    assert_close(dv12, dv1 - 2.5 * dv2, 1e-12, "vertices")
    assert_close(dj12, dj1 - 2.5 * dj2, 1e-12, "joints")
    assert dv1.abs().max() > 1e-3
    offsets = arrays["shapedirs"][:, :, :10] @ b1[0].numpy()
    assert_close(dv1[0], offsets @ C.T, 1e-12, "against the file's shapedirs")
    assert_close(dj1[0], arrays["J_regressor"] @ offsets @ C.T, 1e-12, "joints vs regressor")


def test_pose_correctives_vanish_at_rest_and_match_dense(body, arrays):
    """Correctives are 0 at identity and equal P vec(C^T R' C - I) turned by C."""
    rest = body.rest(body.default_shape())
    assert torch.equal(body.pose_correctives(body.identity_pose(2), rest),
                       torch.zeros(2, body.num_vertices, 3, dtype=torch.float64))
    gen = torch.Generator().manual_seed(1)
    rot = random_rotations(gen, (2, 55))
    smplx_frame = np.einsum("ab,tjbc,cd->tjad", C.T, rot.numpy(), C)
    feature = (smplx_frame[:, 1:] - np.eye(3)).reshape(2, -1)
    expected = np.einsum("vck,tk->tvc", arrays["posedirs"], feature) @ C.T
    assert np.abs(expected).max() > 1e-3
    assert_close(body.pose_correctives(rot, rest), expected, 1e-12, "correctives")
    ids = torch.tensor([5, 17, 900, 2000])
    sub = body.pose_correctives(rot, body.rest(body.default_shape(), ids))
    assert_close(sub, expected[:, ids.numpy()], 1e-12, "subset correctives")


def test_sparse_skinning_equals_dense_lbs(body, arrays):
    """The backend's sparse skinning equals dense LBS over all 55 joints (float64)."""
    gen = torch.Generator().manual_seed(2)
    rot = random_rotations(gen, (3, 55))
    trans = torch.randn(3, 3, generator=gen, dtype=torch.float64)
    betas = torch.randn(3, 10, generator=gen, dtype=torch.float64)
    out = body(rot, trans, betas)
    rest = body.rest(betas)
    posed_rest = (rest.vertices + body.pose_correctives(rot, rest)).numpy()
    g = fk_4x4(rot.numpy(), rest.joints.numpy(), trans.numpy())
    expected = dense_lbs(g, rest.joints.numpy(), arrays["weights"], posed_rest)
    assert_close(out.vertices, expected, 1e-12, "vertices")
    assert_close(out.joints, g[..., :3, 3], 1e-12, "joints")
    k = int((arrays["weights"] != 0).sum(axis=1).max())
    assert body.skin_weights.shape == body.skin_indices.shape == (body.num_vertices, k)
    assert k >= 3


def test_vertex_subset_equals_full_rows(body):
    """Skinning a subset gives the same rows as the full forward, and the same joints."""
    gen = torch.Generator().manual_seed(3)
    rot = random_rotations(gen, (2, 55))
    trans = torch.randn(2, 3, generator=gen, dtype=torch.float64)
    betas = torch.randn(1, 10, generator=gen, dtype=torch.float64)
    ids = torch.randperm(body.num_vertices, generator=gen)[:57]
    full = body(rot, trans, betas)
    sub = body(rot, trans, betas, vertex_ids=ids)
    assert sub.vertices.shape == (2, 57, 3)
    assert_close(sub.vertices, full.vertices[:, ids], 1e-12, "subset vertices")
    assert_close(sub.joints, full.joints, 1e-12, "joints")


def _random_params(seed: int, frames: int, n_pca: int | bool):
    rng = np.random.default_rng(seed)
    width = 45 if n_pca is False else n_pca
    return dict(
        global_orient=rng.normal(size=(frames, 3)) * 1.5,
        body_pose=rng.normal(size=(frames, 63)) * 0.4,
        transl=rng.normal(size=(frames, 3)),
        betas=rng.normal(size=10),
        jaw_pose=rng.normal(size=(frames, 3)) * 0.2,
        leye_pose=rng.normal(size=(frames, 3)) * 0.2,
        reye_pose=rng.normal(size=(frames, 3)) * 0.2,
        left_hand_pose=rng.normal(size=(frames, width)) * 0.5,
        right_hand_pose=rng.normal(size=(frames, width)) * 0.5,
    )


@pytest.mark.parametrize("n_pca,flat", [(12, True), (24, False), (False, False), (False, True)])
def test_params_to_pose_reproduces_standard_smplx(body, arrays, n_pca, flat):
    """smplx_params_to_pose + the backend == the standard SMPL-X forward (file's frame)."""
    p = _random_params(4, 3, n_pca)
    hands = []
    for side, key in (("left", "l"), ("right", "r")):
        pose = p[f"{side}_hand_pose"]
        if n_pca is not False:
            pose = pose @ arrays[f"hands_components{key}"][:n_pca]
        hands.append(pose + (0.0 if flat else arrays[f"hands_mean{key}"]))
    full = np.concatenate([p["global_orient"], p["body_pose"], p["jaw_pose"], p["leye_pose"],
                           p["reye_pose"], *hands], axis=1).reshape(3, 55, 3)
    verts, joints = smplx_reference(arrays, p["betas"], full, p["transl"])
    rotations, translation = smplx_params_to_pose(body, hand_pca=n_pca, flat_hand_mean=flat,
                                                  **p)
    assert rotations.shape == (3, 55, 3, 3) and translation.shape == (3, 3)
    out = body(rotations, translation, torch.tensor(p["betas"])[None])
    assert_close(out.vertices, verts, 1e-10, "vertices")
    assert_close(out.joints, joints, 1e-10, "joints")


def test_pose_to_params_round_trips(body):
    """pose -> SMPL-X params -> pose is the identity, and params -> pose -> params too."""
    gen = torch.Generator().manual_seed(5)
    rot = random_rotations(gen, (4, 55), scale=0.8)
    trans = torch.randn(4, 3, generator=gen, dtype=torch.float64)
    betas = torch.randn(10, generator=gen, dtype=torch.float64)
    for flat in (True, False):
        params = pose_to_smplx_params(body, rot, trans, betas, flat_hand_mean=flat)
        assert params["poses"].shape == (4, 165) and params["trans"].shape == (4, 3)
        poses = params["poses"]
        back_rot, back_trans = smplx_params_to_pose(
            body, poses[:, :3], poses[:, 3:66], params["trans"], params["betas"],
            jaw_pose=poses[:, 66:69], leye_pose=poses[:, 69:72], reye_pose=poses[:, 72:75],
            left_hand_pose=poses[:, 75:120], right_hand_pose=poses[:, 120:],
            flat_hand_mean=flat)
        assert_close(back_rot, rot, 1e-12, "rotations")
        assert_close(back_trans, trans, 1e-12, "translation")
    p = _random_params(6, 2, False)
    p["global_orient"] *= 0.4  # keep every angle below pi, where axis-angle is unique
    rotations, translation = smplx_params_to_pose(body, **p)
    again = pose_to_smplx_params(body, rotations, translation, p["betas"])
    full = np.concatenate([p[k] for k in ("global_orient", "body_pose", "jaw_pose",
                                          "leye_pose", "reye_pose", "left_hand_pose",
                                          "right_hand_pose")], axis=1)
    assert float(np.linalg.norm(full.reshape(2, 55, 3), axis=-1).max()) < np.pi
    assert_close(again["poses"], full, 1e-10, "poses")
    assert_close(again["trans"], p["transl"], 1e-12, "trans")


def test_translation_is_pelvis_position(body):
    """translation = transl + the unrotated SMPL-X rest pelvis (and the output joint 0)."""
    p = _random_params(7, 2, False)
    _, translation = smplx_params_to_pose(body, **p)
    pelvis = body.rest_joints(torch.tensor(p["betas"])[None])[0, 0].numpy()
    assert_close(translation, p["transl"] + C.T @ pelvis, 1e-12, "translation")
    assert np.linalg.norm(pelvis) > 0.3  # the synthetic pelvis sits off the origin


def test_gradients_reach_all_inputs(model_file):
    """float64 gradcheck of vertices and joints w.r.t. rotations, translation and betas."""
    body = SMPLXBody(model_file, num_betas=4, dtype=torch.float64)
    gen = torch.Generator().manual_seed(8)
    rot = random_rotations(gen, (1, 55)).requires_grad_()
    trans = torch.randn(1, 3, generator=gen, dtype=torch.float64, requires_grad=True)
    betas = torch.randn(1, 4, generator=gen, dtype=torch.float64, requires_grad=True)
    multi = torch.nonzero((body.skin_weights > 0).sum(1) >= 3)[:2, 0]
    ids = torch.cat([multi, torch.tensor([0, body.num_vertices - 1])])

    def f(r, t, b):
        out = body(r, t, b, vertex_ids=ids)
        return out.vertices, out.joints[:, 40:]

    assert torch.autograd.gradcheck(f, (rot, trans, betas), eps=1e-6, atol=1e-6)


def test_missing_file_says_where_to_get_it(tmp_path, monkeypatch):
    """A missing model fails in one line naming the site, the licence and where to put it."""
    monkeypatch.setenv("GOALGRASP_SMPLX_DIR", str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError) as err:
        SMPLXBody()
    msg = str(err.value)
    assert "\n" not in msg
    for text in ("https://smpl-x.is.tue.mpg.de", "non-commercial", "--smplx-model",
                 "$GOALGRASP_SMPLX_DIR", "SMPLX_NEUTRAL.npz", str(tmp_path / "nowhere")):
        assert text in msg, text
    with pytest.raises(FileNotFoundError, match="SMPLX_MALE.npz"):
        find_smplx_model(tmp_path, gender="male")
    with pytest.raises(ValueError, match="gender"):
        find_smplx_model(gender="other")


def test_find_model_resolution(tmp_path, monkeypatch, model_file):
    """Explicit file, a folder, then $GOALGRASP_SMPLX_DIR, then the cache folder."""
    monkeypatch.setenv("GOALGRASP_SMPLX_DIR", str(model_file.parent))
    assert find_smplx_model() == model_file
    assert find_smplx_model(model_file.parent) == model_file
    assert find_smplx_model(str(model_file)) == model_file
    monkeypatch.delenv("GOALGRASP_SMPLX_DIR")
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    (tmp_path / "smplx").mkdir()
    cached = tmp_path / "smplx" / "SMPLX_FEMALE.npz"
    cached.write_bytes(b"")
    assert find_smplx_model(gender="female") == cached


def test_bad_files_and_arguments_are_named(tmp_path, arrays, model_file):
    """Missing keys, wrong shapes, bad trees and bad arguments raise ValueError naming them."""
    broken = {k: v for k, v in arrays.items() if k not in ("posedirs", "hands_meanr")}
    np.savez(tmp_path / "missing.npz", **broken)
    with pytest.raises(ValueError, match=r"posedirs.*hands_meanr|hands_meanr.*posedirs"):
        SMPLXBody(tmp_path / "missing.npz")
    bad = dict(arrays, J_regressor=arrays["J_regressor"][:54], hands_meanl=np.zeros(44))
    np.savez(tmp_path / "shapes.npz", **bad)
    with pytest.raises(ValueError, match=r"J_regressor \(54, \d+\).*hands_meanl \(44,\)"):
        SMPLXBody(tmp_path / "shapes.npz")
    tree = arrays["kintree_table"].copy()
    tree[0, 5] = 1
    np.savez(tmp_path / "tree.npz", **dict(arrays, kintree_table=tree))
    with pytest.raises(ValueError, match="kintree_table"):
        SMPLXBody(tmp_path / "tree.npz")
    with pytest.raises(ValueError, match="num_betas"):
        SMPLXBody(model_file, num_betas=301)
    tree[0, 5] = SMPLX_PARENTS[5]
    tree[0, 0] = -1  # the other spelling of the root's missing parent
    legacy = dict(arrays, kintree_table=tree, shapedirs=arrays["shapedirs"][:, :, :20])
    np.savez(tmp_path / "legacy.npz", **legacy)  # v1.0 layout: 10 shape + 10 expression
    assert SMPLXBody(tmp_path / "legacy.npz").parents == SMPLX_PARENTS
    with pytest.raises(ValueError, match=r"num_betas must be in \[0, 10\]"):
        SMPLXBody(tmp_path / "legacy.npz", num_betas=11)
    with pytest.raises(ValueError, match="v_template"):
        SMPLXBody(model_file, v_template=np.zeros((10, 3)))
    body = SMPLXBody(model_file, num_betas=300)
    assert body.shapedirs.shape[0] == 300
    with pytest.raises(TypeError, match="dtype"):
        body.rest(torch.zeros(1, 300, dtype=torch.float64))
    with pytest.raises(ValueError, match="rotations"):
        body(torch.eye(3).expand(1, 54, 3, 3), torch.zeros(1, 3), body.default_shape())
    with pytest.raises(ValueError, match="body_pose"):
        smplx_params_to_pose(body, np.zeros((2, 3)), np.zeros((2, 60)), np.zeros((2, 3)),
                             np.zeros(300))


def test_per_subject_template(model_file, arrays, body):
    """v_template (SMPL-X frame) replaces the file's template; regions keep the file's ids."""
    rng = np.random.default_rng(9)
    template = arrays["v_template"] + rng.normal(scale=0.005, size=arrays["v_template"].shape)
    subject = SMPLXBody(model_file, v_template=torch.tensor(template), dtype=torch.float64)
    rest = subject.rest(subject.default_shape())
    assert_close(rest.vertices[0], template @ C.T, 1e-12, "vertices")
    assert_close(rest.joints[0], arrays["J_regressor"] @ template @ C.T, 1e-12, "joints")
    assert subject.regions.same_as(body.regions)


def test_regions_sizes_and_determinism(body, arrays):
    """Regions have the documented sizes, lie where they should and are reproducible."""
    r = body.regions
    assert r.body_sample.shape == (400,) and len(set(r.body_sample.tolist())) == 400
    assert r.right_hand_sample.shape == (99,) and r.head_pair.shape == (2,)
    assert set(r.right_hand_sample.tolist()) <= set(r.right_hand.tolist())
    rest = (arrays["v_template"] @ C.T)
    back, front = rest[r.head_pair.numpy()]
    assert front[1] < back[1] and abs(front[0]) < 0.01 and abs(back[0]) < 0.01
    assert len(r.right_sole) > 10 and rest[r.right_sole.numpy(), 2].max() < -0.8
    assert rest[r.right_hand.numpy(), 0].max() < -0.6  # the right hand is at -x
    again = compute_regions(rest, arrays["f"].astype(np.int64),
                            body.skin_weights.numpy(), body.skin_indices.numpy(),
                            body.joint_names, SMPLX_ROLES.region_parts())
    assert again.same_as(r)


def test_buffers_follow_dtype(model_file):
    """.to(dtype) moves every float buffer; float32 and float64 forwards agree."""
    body = SMPLXBody(model_file)
    assert body.dtype == torch.float32 and body.faces.dtype == torch.long
    gen = torch.Generator().manual_seed(10)
    rot = random_rotations(gen, (2, 55))
    trans = torch.randn(2, 3, generator=gen, dtype=torch.float64)
    out32 = body(rot.float(), trans.float(), body.default_shape())
    body.to(torch.float64)
    for name in ("v_template", "shapedirs", "posedirs", "skin_weights", "joint_template",
                 "hands_components_right", "canonical_from_smplx"):
        assert getattr(body, name).dtype == torch.float64, name
    assert body.skin_indices.dtype == torch.long and body.faces.dtype == torch.long
    out64 = body(rot, trans, body.default_shape())
    assert_close(out32.vertices.double(), out64.vertices, 1e-5, "float32 vs float64")
