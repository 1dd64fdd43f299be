"""`goalgrasp generate --body smplx` and `goalgrasp retarget` through the command line, on the
synthetic SMPL-X model file (no licensed file needed) and the shipped Anny weights."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalgrasp.body.smplx import SMPLXBody, smplx_params_to_pose
from goalgrasp.body.smplx_synthetic import synthetic_smplx_arrays, write_synthetic_smplx
from goalgrasp.cli import main
from goalgrasp.motion import load_motion, save_motion
from tests.conftest import scripted_motion

pytestmark = pytest.mark.usefixtures("isolated_cache")


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    return write_synthetic_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_FEMALE.npz")


@pytest.fixture(scope="module")
def anny_file(anny_body, tmp_path_factory):
    path = tmp_path_factory.mktemp("anny") / "motion.npz"
    save_motion(path, scripted_motion(anny_body, frames=8))
    return path


def _check_smplx_outputs(out, model_file, frames=None):
    motion = load_motion(out / "motion.npz")
    assert motion.body_model == "smplx" and motion.num_joints == 55
    assert frames is None or motion.num_frames == frames
    with np.load(out / "motion.npz") as npz:  # the parameters beside the vertices
        assert npz["poses"].shape == (motion.num_frames, 165)
        assert str(npz["gender"]) == "female" and float(npz["mocap_framerate"]) == 30.0
        poses, trans, betas = npz["poses"], npz["trans"], npz["betas"]
    with np.load(out / "motion_amass.npz") as amass:
        np.testing.assert_allclose(amass["poses"], poses)
        assert amass["betas"].shape == (10,)
    body = SMPLXBody(model_file)
    rot, tr = smplx_params_to_pose(body, poses[:, :3], poses[:, 3:66], trans, betas,
                                   poses[:, 66:69], poses[:, 69:72], poses[:, 72:75],
                                   poses[:, 75:120], poses[:, 120:])
    with torch.no_grad():
        v = body(rot, tr, torch.as_tensor(betas, dtype=body.dtype)[None]).vertices.numpy()
    np.testing.assert_allclose(v, motion.vertices, atol=1e-4)
    bvh = (out / "motion.bvh").read_text()
    assert "ROOT pelvis" in bvh and "JOINT right_index3" in bvh
    assert (out / "motion.glb").stat().st_size > 10_000
    return motion


def test_generate_smplx_end_to_end_on_the_shipped_weights(model_file, tmp_path):
    out = tmp_path / "out"
    assert main(["generate", "--object", "mug", "--object-position", "0.6", "0.0", "0.8",
                 "--start-position", "-0.4", "0.0", "--body", "smplx", "--smplx-model",
                 str(model_file), "--betas", *(["0.5"] + ["0"] * 9), "--formats",
                 "npz,amass,glb,bvh,html", "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "motion.bvh", "motion.glb", "motion.html", "motion.npz", "motion_amass.npz"]
    motion = _check_smplx_outputs(out, model_file)
    assert motion.shape[0] == pytest.approx(0.5) and motion.meta["smplx_gender"] == "female"
    r = motion.meta["retarget"]
    assert r["fit_body_target_cm"] < 2.0 and r["fit_fingers_target_cm"] < 1.0
    # It starts where it was told, ends with the right hand on the mug, feet on the ground.
    assert np.linalg.norm(motion.translation[0, :2] - [-0.4, 0.0]) < 0.1
    hand = motion.vertices[-1, motion.right_hand_vertex_ids]
    gaps = np.linalg.norm(hand[:, None] - motion.object_vertices[None], axis=-1).min(axis=1)
    assert gaps.min() < 0.01
    assert motion.vertices[:, :, 2].min() > -0.03


def test_retarget_command_writes_every_format(model_file, anny_file, tmp_path):
    out = tmp_path / "r"
    assert main(["retarget", str(anny_file), "--smplx-model", str(model_file), "--formats",
                 "npz,amass,glb,bvh,html,mp4", "--out", str(out), "--quiet"]) == 0
    _check_smplx_outputs(out, model_file, frames=8)
    assert (out / "motion.mp4").stat().st_size > 1000 and (out / "motion.html").is_file()


@pytest.mark.parametrize("case, message", [
    ("missing", "smpl-x.is.tue.mpg.de"),
    ("corrupt", "not a readable .npz"),
    ("wrong_kind", "not a SMPL-X model file"),
    ("smplh", "52 joints (an SMPL+H model)"),
    ("betas", "pass at most 10 betas"),
    ("not_anny", "Anny motions"),
])
def test_bad_inputs_are_one_line_errors_naming_the_fix(case, message, model_file, anny_file,
                                                       tmp_path, capsys):
    model, motion, extra = tmp_path / "SMPLX_NEUTRAL.npz", anny_file, []
    if case == "corrupt":
        model.write_bytes(b"PK\x03\x04 not really a zip")
    elif case == "wrong_kind":
        model = anny_file
    elif case == "smplh":
        arrays = synthetic_smplx_arrays()
        arrays["J_regressor"] = arrays["J_regressor"][:52]
        np.savez(model, **arrays)
    elif case == "betas":
        arrays = synthetic_smplx_arrays()
        arrays["shapedirs"] = arrays["shapedirs"][:, :, :20]   # a v1.0 file: 10 shape betas
        np.savez(model, **arrays)
        extra = ["--betas", *["0"] * 11]
    elif case == "not_anny":
        model = model_file
        assert main(["retarget", str(anny_file), "--smplx-model", str(model_file),
                     "--formats", "npz", "--out", str(tmp_path / "first"), "--quiet"]) == 0
        motion = tmp_path / "first" / "motion.npz"
    out = tmp_path / "out"
    assert main(["retarget", str(motion), "--smplx-model", str(model), *extra,
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and err.startswith("goalgrasp: error:")
    assert not out.exists()
