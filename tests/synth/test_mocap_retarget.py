"""Retargeting CMU motion capture onto Anny (goalgrasp.synth.mocap_retarget).

The walk (CMU 02_01, Daz-friendly BVH) is measured with the same naturalness code before and
after; the clip's lengths and speeds are first scaled by the retarget's leg ratio (Anny is
taller than the Daz figure). Tolerances: stance width within 2 cm, peak knee flexion within
4 deg, walking speed within 3 %, cadence within 5 %; stance feet slide on < 2 % of their
frames; no body vertex below -1 cm. The tests skip when ../shared/data is absent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import roma
import torch

import goalgrasp.metrics.naturalness as nat
from goalgrasp.data.mocap import load_mocap
from goalgrasp.data.mocap.skeleton import (
    naturalness_roles,
    prepare_clip,
    read_cmu_bvh,
    skeleton_roles,
)
from goalgrasp.synth.mocap_retarget import RetargetConfig, retarget_clip, retarget_points

pytestmark = pytest.mark.usefixtures("one_thread")

SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
WALK = SHARED_DATA / "mocap" / "cmu_bvh" / "02_01.bvh"
ASF_WALK = SHARED_DATA / "mocap" / "cmu" / "02_01.amc"


def _need(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


def _measure(body, clip, result):
    """(source figures, retargeted figures, sole vertices, roles) with the same code."""
    roles = skeleton_roles(clip.joint_names)
    ready = prepare_clip(clip, 30.0, roles)
    source = nat.naturalness_figures(ready.positions * result.scale, naturalness_roles(roles),
                                     30.0)
    points, anny_roles, soles = retarget_points(body, result)
    return source, nat.naturalness_figures(points, anny_roles, 30.0, lowest=soles), soles


@pytest.fixture(scope="module")
def walk(anny_body):
    clip = read_cmu_bvh(_need(WALK))
    return clip, retarget_clip(clip, anny_body)


def test_result_layout(walk, anny_body):
    clip, res = walk
    t_count = res.num_frames
    assert res.fps == 30.0 and res.source == str(WALK)
    assert res.rotations.shape == (t_count, anny_body.num_joints, 3, 3)
    assert res.rotations.dtype == torch.float32 and res.translation.shape == (t_count, 3)
    assert res.shape.shape == (anny_body.shape_dim,) and res.contacts.shape == (t_count, 2)
    assert res.contacts.dtype == bool and res.contacts.any(axis=0).all()
    assert t_count == pytest.approx((clip.num_frames - res.lead_in - 1) / 4 + 1, abs=1)
    assert res.lead_in > 0  # the Daz files start with a T-pose blended into the walk
    rot = res.rotations.double()
    eye = torch.eye(3, dtype=torch.float64).expand_as(rot)
    assert float((rot @ rot.transpose(-1, -2) - eye).abs().max()) < 1e-4
    assert float((torch.linalg.det(rot) - 1).abs().max()) < 1e-4
    assert res.scale == pytest.approx(1.07, abs=0.05)  # Anny's default legs / the Daz figure's


def test_gait_follows_the_source(walk, anny_body):
    clip, res = walk
    source, anny, _ = _measure(anny_body, clip, res)
    assert anny["stance_width_m"] == pytest.approx(source["stance_width_m"], abs=0.02)
    assert 0.05 < anny["stance_width_m"] < 0.2  # under the body, not straddling
    assert anny["peak_knee_flexion_deg"] == pytest.approx(source["peak_knee_flexion_deg"],
                                                          abs=4.0)
    assert anny["walk_speed_m_s"] == pytest.approx(source["walk_speed_m_s"], rel=0.03)
    assert anny["cadence_steps_min"] == pytest.approx(source["cadence_steps_min"], rel=0.05)
    assert anny["alternation"] == 1.0
    assert anny["trunk_forward_lean_deg"] == pytest.approx(source["trunk_forward_lean_deg"],
                                                           abs=0.5)
    assert anny["arm_swing_m"] == pytest.approx(source["arm_swing_m"], rel=0.1)


def test_feet_planted_and_above_ground(walk, anny_body):
    _, res = walk
    _, anny, soles = _measure(anny_body, walk[0], res)
    n_left = len(anny_body.regions.left_sole)
    for k, part in enumerate((soles[:, :n_left], soles[:, n_left:])):
        assert nat.stance_sliding(part, res.contacts[:, k], 30.0) < 2.0
        low = part[..., 2].min(dim=1).values.numpy()[res.contacts[:, k]]
        assert np.abs(low).max() < 0.003  # planted soles touch the ground (1 mm unloading)
    assert anny["foot_sliding_pct"] < 5.0  # the paper's metric on the soles (source: ~30 %)
    with torch.no_grad():
        verts = anny_body(res.rotations, res.translation, res.shape[None]).vertices
    assert float(verts[..., 2].min()) > -0.01


def test_deterministic(walk, anny_body):
    clip, res = walk
    again = retarget_clip(clip, anny_body)
    assert torch.equal(again.rotations, res.rotations)
    assert torch.equal(again.translation, res.translation)
    assert np.array_equal(again.contacts, res.contacts)


def test_other_shapes_keep_the_gait(walk, anny_body):
    clip, res = walk
    short = torch.tensor([0.0, 0.7, 0.5, 0.5, 0.15, 0.5])  # a short adult man
    other = retarget_clip(clip, anny_body, short)
    assert other.scale < res.scale
    source, anny, soles = _measure(anny_body, clip, other)
    assert anny["stance_width_m"] == pytest.approx(source["stance_width_m"], abs=0.02)
    assert anny["peak_knee_flexion_deg"] == pytest.approx(source["peak_knee_flexion_deg"],
                                                          abs=4.0)
    assert anny["walk_speed_m_s"] == pytest.approx(source["walk_speed_m_s"], rel=0.03)
    assert anny["lowest_m"] > -0.01


def test_asf_clip(anny_body):
    clip = load_mocap(_need(ASF_WALK))
    res = retarget_clip(clip, anny_body)
    assert res.lead_in == 0
    source, anny, _ = _measure(anny_body, clip, res)
    assert anny["stance_width_m"] == pytest.approx(source["stance_width_m"], abs=0.02)
    assert anny["peak_knee_flexion_deg"] == pytest.approx(source["peak_knee_flexion_deg"],
                                                          abs=4.0)
    assert anny["trunk_lateral_lean_deg"] == pytest.approx(source["trunk_lateral_lean_deg"],
                                                           abs=0.5)


def test_head_follows_the_clip(walk, anny_body):
    clip, res = walk
    source, anny, _ = _measure(anny_body, clip, res)
    assert anny["head_roll_deg"] == pytest.approx(source["head_roll_deg"], abs=2.0)
    with torch.no_grad():
        out = anny_body(res.rotations, res.translation, res.shape[None])
    head = anny_body.joint_index("head")
    eyes = [anny_body.joint_index(n) for n in ("eye.L", "eye.R")]
    gaze = out.joints[:, eyes].mean(1) - out.joints[:, head]
    pitch = torch.rad2deg(torch.atan2(gaze[:, 2], gaze[:, :2].norm(dim=-1)))
    rest = anny_body(anny_body.identity_pose(1), torch.zeros(1, 3), res.shape[None]).joints[0]
    g0 = rest[eyes].mean(0) - rest[head]
    rest_pitch = float(torch.rad2deg(torch.atan2(g0[2], g0[:2].norm())))
    # no raised chin: the gaze keeps Anny's own inclination within the clip's nodding
    assert abs(float(pitch.median()) - rest_pitch) < 8.0


def test_config_and_errors(anny_body):
    with pytest.raises(ValueError, match="reach must be in"):
        RetargetConfig(reach=1.2)
    with pytest.raises(ValueError, match="fps must be > 0"):
        RetargetConfig(fps=0)
    clip = load_mocap(_need(ASF_WALK))
    with pytest.raises(ValueError, match="names joint 'nope'"):
        retarget_clip(clip, anny_body, roles={"left_knee": "nope"})
    assert roma.is_orthonormal_matrix(retarget_clip(clip, anny_body).rotations[0, :3],
                                      epsilon=1e-4)
