"""Retargeting Anny motions onto SMPL-X (issue 18), on the synthetic SMPL-X model file."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalgrasp.body.smplx import SMPLXBody, smplx_params_to_pose
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.export.amass import amass_arrays
from goalgrasp.retarget import correspondence as corr
from goalgrasp.retarget.fit import FitConfig
from goalgrasp.retarget.joint_map import build_joint_map
from goalgrasp.retarget.proportions import body_lengths, fit_anny_shape
from goalgrasp.retarget.smoothing import smooth_rotations, smooth_translation
from goalgrasp.retarget.transfer import RetargetConfig, retarget_motion
from tests.conftest import scripted_motion

pytestmark = pytest.mark.usefixtures("isolated_cache")


@pytest.fixture(scope="module")
def smplx(tmp_path_factory):
    return SMPLXBody(write_synthetic_smplx(tmp_path_factory.mktemp("smplx") / "SMPLX_NEUTRAL.npz"))


@pytest.fixture(scope="module")
def anny_motion(anny_body):
    return scripted_motion(anny_body, frames=24)


@pytest.fixture(scope="module")
def result(smplx, anny_body, anny_motion):
    return retarget_motion(anny_motion, smplx, anny=anny_body)


def test_joint_map_pairs_counterparts_by_role(smplx, anny_body):
    with torch.no_grad():
        jmap = build_joint_map(smplx, anny_body, smplx.rest_joints(smplx.default_shape())[0]
                               .numpy(), anny_body.rest(anny_body.default_shape()).joints[0]
                               .numpy())
    name = {j: anny_body.joint_names[int(jmap.base[j])] for j in range(smplx.num_joints)}
    assert name[smplx.joint_index("right_wrist")] == "wrist.R"
    assert name[smplx.joint_index("left_knee")] == "lowerleg01.L"
    assert name[smplx.joint_index("right_thumb3")] == "finger1-3.R"
    assert name[smplx.joint_index("right_foot")] == "foot.R"   # Anny has no toe joint
    assert not jmap.mapped[smplx.joint_index("right_foot")]
    assert jmap.neutral.sum() == 3 and len(jmap.body) == 22 and len(jmap.fingers) == 30


def test_anny_shape_fits_the_smplx_lengths_better_than_the_average(smplx, anny_body):
    shape = fit_anny_shape(anny_body, smplx, smplx.default_shape()[0])
    assert shape.shape == (6,) and bool(((shape >= 0) & (shape <= 1)).all())
    want = body_lengths(smplx, smplx.default_shape()).as_dict()
    with torch.no_grad():
        got = body_lengths(anny_body, shape[None]).as_dict()
        avg = body_lengths(anny_body, anny_body.default_shape()).as_dict()
    assert abs(got["stature"] - want["stature"]) < 0.06
    assert abs(got["stature"] - want["stature"]) < abs(avg["stature"] - want["stature"])
    assert abs(got["arm"] - want["arm"]) < 0.03


def test_retargeted_motion_follows_the_anny_motion(result, anny_motion, smplx):
    m = result.motion
    assert m.body_model == "smplx" and m.num_frames == anny_motion.num_frames
    assert m.num_joints == 55 and m.num_vertices == smplx.num_vertices
    assert m.grasp_frame == anny_motion.grasp_frame and m.fps == anny_motion.fps
    np.testing.assert_allclose(m.object_vertices, anny_motion.object_vertices, atol=1e-6)
    r = result.report
    # Joint errors after the fit (the targets are Anny's joints plus the calibrated offsets).
    assert r["fit_body_target_cm"] < 2.0 and r["fit_fingers_target_cm"] < 1.0
    # The pelvis walks with Anny's, the raised right hand rises with Anny's.
    pelvis = m.joints[:, 0]
    assert np.abs((pelvis[-1] - pelvis[0])[:2] - (anny_motion.joints[-1, 0]
                                                  - anny_motion.joints[0, 0])[:2]).max() < 0.03
    wrist = m.joints[:, smplx.joint_index("right_wrist")]
    anny_wrist = anny_motion.joints[:, 50]
    assert np.linalg.norm(wrist[-1] - anny_wrist[-1]) < 0.08
    # Jaw and eyes neutral; the feet stay on the ground.
    for name in ("jaw", "left_eye_smplhf", "right_eye_smplhf"):
        np.testing.assert_allclose(m.rotations[:, smplx.joint_index(name)],
                                   np.broadcast_to(np.eye(3), (m.num_frames, 3, 3)), atol=1e-5)
    assert m.vertices[:, :, 2].min() > -0.03


def test_amass_parameters_reproduce_the_vertices(result, smplx):
    m = result.motion
    arrays = amass_arrays(m, smplx)
    p = arrays["poses"]
    rot, trans = smplx_params_to_pose(smplx, p[:, :3], p[:, 3:66], arrays["trans"],
                                      arrays["betas"], p[:, 66:69], p[:, 69:72], p[:, 72:75],
                                      p[:, 75:120], p[:, 120:])
    with torch.no_grad():
        v = smplx(rot, trans, torch.as_tensor(arrays["betas"], dtype=smplx.dtype)[None]).vertices
    np.testing.assert_allclose(v.numpy(), m.vertices, atol=1e-4)


def test_correspondence_is_cached_and_a_damaged_entry_recomputed(smplx, anny_body, monkeypatch,
                                                                 tmp_path):
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    with torch.no_grad():
        jmap = build_joint_map(smplx, anny_body, smplx.rest_joints(smplx.default_shape())[0]
                               .numpy(), anny_body.rest(anny_body.default_shape()).joints[0]
                               .numpy())
    s_ids, a_ids = corr.load_or_compute_correspondence(smplx, anny_body, jmap)
    path = corr.correspondence_path(smplx, anny_body)
    assert path.is_file() and path.parent == tmp_path / "retarget"
    assert len(s_ids) == len(a_ids) >= corr.BODY_POINTS
    assert s_ids.max() < smplx.num_vertices and a_ids.max() < anny_body.num_vertices

    def fail(*args):
        raise AssertionError("recomputed although cached")

    monkeypatch.setattr(corr, "compute_correspondence", fail)
    again = corr.load_or_compute_correspondence(smplx, anny_body, jmap)
    assert torch.equal(again[0], s_ids) and torch.equal(again[1], a_ids)
    monkeypatch.undo()
    monkeypatch.setenv("GOALGRASP_CACHE_DIR", str(tmp_path))
    path.write_bytes(b"not a zip")
    fixed = corr.load_or_compute_correspondence(smplx, anny_body, jmap)
    assert torch.equal(fixed[0], s_ids) and path.stat().st_size > 100


def test_start_pose_meets_the_body_targets_and_the_fit_stays_on_them(smplx, anny_body,
                                                                    anny_motion):
    cfg = dict(settle=False, plant=False, reach=False, smooth_sigma=0.0)
    none = retarget_motion(anny_motion, smplx, anny=anny_body,
                           config=RetargetConfig(fit=FitConfig(iterations=0), **cfg)).report
    some = retarget_motion(anny_motion, smplx, anny=anny_body,
                           config=RetargetConfig(fit=FitConfig(iterations=30), **cfg)).report
    assert none["fit_body_target_cm"] < 0.1   # the carried, swung bones meet the targets
    assert some["fit_body_target_cm"] < 0.5 and some["fit_fingers_target_cm"] < 0.5


def test_smoothing_keeps_still_and_uniform_motion():
    rot = torch.linalg.matrix_exp(torch.tensor([[0.0, -0.3, 0.0], [0.3, 0.0, 0.0],
                                                [0.0, 0.0, 0.0]])).expand(10, 2, 3, 3)
    torch.testing.assert_close(smooth_rotations(rot, 1.5), rot, atol=1e-5, rtol=0)
    line = torch.linspace(0, 1, 10)[:, None].expand(10, 3)
    out = smooth_translation(line, 1.0)
    torch.testing.assert_close(out[3:-3], line[3:-3], atol=1e-5, rtol=0)


def test_bad_inputs_are_one_line_errors(smplx, anny_body, result):
    with pytest.raises(ValueError, match="Anny motions"):
        retarget_motion(result.motion, smplx, anny=anny_body)
    with pytest.raises(ValueError, match="pass 10 betas"):
        retarget_motion(scripted_motion(anny_body, frames=3), smplx, torch.zeros(11),
                        anny=anny_body)


def test_a_left_hand_motion_retargets_with_the_left_hand(smplx, anny_body, anny_motion):
    """The mirror image of the scripted right-hand motion grasps with the left hand: its
    SMPL-X motion keeps the hand, names SMPL-X's left-hand vertices and its left wrist
    follows Anny's (as the right one does for a right-hand motion)."""
    from goalgrasp.body.mirror import Reflection, hand_regions
    from goalgrasp.motion_mirror import mirror_motion

    left = mirror_motion(anny_motion, anny_body, Reflection((0.0, 1.0, 0.0), (0.0, 0.0, 0.0)))
    assert left.hand == "left"
    m = retarget_motion(left, smplx, anny=anny_body).motion
    assert m.hand == "left"
    np.testing.assert_array_equal(m.hand_vertex_ids,
                                  hand_regions(smplx, "left")[0].cpu().numpy())
    wrist = m.joints[:, smplx.joint_index("left_wrist")]
    anny_wrist = left.joints[:, anny_body.joint_index("wrist.L")]
    assert np.linalg.norm(wrist[-1] - anny_wrist[-1]) < 0.08
