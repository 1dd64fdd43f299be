"""The motion-capture readers: tiny ASF/AMC and BVH files with known answers, the CMU clips
and their gait figures (the reference walks)."""

from __future__ import annotations

import numpy as np
import pytest

from goalgrasp.data.mocap import (
    CMU_UNIT_M,
    Y_UP_TO_Z_UP,
    MocapClip,
    cmu_reference,
    load_mocap,
    read_asf_amc,
    read_bvh,
)

ASF = """# tiny test skeleton
:version 1.10
:name TEST
:units
  mass 1.0
  length {length}
  angle deg
:root
   order {order}
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 -1 0
     length 10
     axis 0 0 0  XYZ
    dof rx ry rz
    limits (-180 180)
           (-180 180)
           (-180 180)
  end
  begin
     id 2
     name lower
     direction 0 -1 0
     length 5
     axis 0 0 0  XYZ
    dof {lower_dof}
  end
  begin
     id 3
     name side
     direction 1 0 0
     length 4
     axis 0 0 90  XYZ
    dof rx
  end
:hierarchy
  begin
    root upper side
    upper lower
  end
"""


def _asf_amc(tmp_path, frames, length=1.0, order="TX TY TZ RX RY RZ", lower_dof="rx"):
    """Write the tiny skeleton and an AMC with ``frames``: list of {bone: values}."""
    asf = tmp_path / "t.asf"
    asf.write_text(ASF.format(length=length, order=order, lower_dof=lower_dof))
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for i, frame in enumerate(frames, start=1):
        lines.append(str(i))
        for bone, values in frame.items():
            lines.append(bone + " " + " ".join(str(v) for v in values))
    amc = tmp_path / "t_01.amc"
    amc.write_text("\n".join(lines) + "\n")
    return asf, amc


def _frame(root=(0, 20, 0, 0, 0, 0), upper=(0, 0, 0), lower=(0,), side=(0,)):
    return {"root": root, "upper": upper, "lower": lower, "side": side}


def _rel(clip: MocapClip, name: str) -> np.ndarray:
    """(T, 3) position of ``name`` relative to the root, in file units before the axis turn."""
    return (clip.joint(name) - clip.joint("root")) @ Y_UP_TO_Z_UP


def test_asf_chain_rest_and_rotations(tmp_path):
    frames = [
        _frame(),
        _frame(upper=(0, 0, 90)),  # the chain swings about z: down (0,-1,0) -> +x
        _frame(lower=(90,)),  # the lower bone about x: down -> -z (backwards in y-up)
        _frame(side=(90,)),  # side's local x is world y (axis 0 0 90): +x -> -z
    ]
    clip = read_asf_amc(*_asf_amc(tmp_path, frames), scale=1.0, up="y")
    assert clip.joint_names == ("root", "upper", "lower", "lower_end", "side", "side_end")
    assert list(clip.parents) == [-1, 0, 1, 2, 0, 4]
    knee, foot, tip = _rel(clip, "lower"), _rel(clip, "lower_end"), _rel(clip, "side_end")
    np.testing.assert_allclose(knee[0], [0, -10, 0], atol=1e-9)
    np.testing.assert_allclose(foot[0], [0, -15, 0], atol=1e-9)
    np.testing.assert_allclose(tip[0], [4, 0, 0], atol=1e-9)
    np.testing.assert_allclose(knee[1], [10, 0, 0], atol=1e-9)
    np.testing.assert_allclose(foot[1], [15, 0, 0], atol=1e-9)
    np.testing.assert_allclose(foot[2], [0, -10, -5], atol=1e-9)
    np.testing.assert_allclose(tip[3], [0, 0, -4], atol=1e-9)


def test_asf_dof_order_is_the_rotation_order(tmp_path):
    # "rz rx" applies z first: down -> +x, then x leaves +x; "rx rz": down -> -z, z leaves -z.
    for dof, expected in (("rz rx", [5, -10, 0]), ("rx rz", [0, -10, -5])):
        asf, amc = _asf_amc(tmp_path, [_frame(lower=(90, 90))], lower_dof=dof)
        foot = _rel(read_asf_amc(asf, amc, scale=1.0), "lower_end")
        np.testing.assert_allclose(foot[0], expected, atol=1e-9, err_msg=dof)


def test_asf_root_order_units_and_z_up(tmp_path):
    # Root channels in another order; the root turned 90 degrees about y (y-up vertical).
    frames = [{"root": (0, 90, 0, 3, 20, 7), "upper": (0, 0, 0), "lower": (0,), "side": (0,)}]
    asf, amc = _asf_amc(tmp_path, frames, length=0.45, order="RX RY RZ TX TY TZ")
    clip = read_asf_amc(asf, amc)
    u = CMU_UNIT_M
    assert abs(u - 0.05644) < 1e-5
    # y-up (3, 20, 7) -> z-up (3, -7, 20), in meters; ground = lowest point (chain tip, 15 below).
    np.testing.assert_allclose(clip.joint("root")[0, :2], [3 * u, -7 * u], atol=1e-9)
    np.testing.assert_allclose(clip.joint("root")[0, 2], 15 * u, atol=1e-9)
    assert abs(clip.positions[..., 2].min()) < 1e-12
    # The side bone points +x; turned 90 degrees about the vertical it points -z (y-up) = +y.
    side = clip.joint("side_end")[0] - clip.joint("root")[0]
    np.testing.assert_allclose(side, [0, 4 * u, 0], atol=1e-9)
    # An explicit scale wins over the header.
    assert np.allclose(read_asf_amc(asf, amc, scale=2.0).joint("root")[0, 0], 6.0)


def test_y_up_to_z_up_is_a_proper_rotation():
    assert np.allclose(Y_UP_TO_Z_UP @ Y_UP_TO_Z_UP.T, np.eye(3))
    assert np.isclose(np.linalg.det(Y_UP_TO_Z_UP), 1.0)
    np.testing.assert_allclose(Y_UP_TO_Z_UP @ [0, 1, 0], [0, 0, 1])  # up stays up
    np.testing.assert_allclose(Y_UP_TO_Z_UP @ [0, 0, 1], [0, -1, 0])  # CMU forward -> -y


BVH = """HIERARCHY
ROOT Hips
{{
  OFFSET 0 0 0
  CHANNELS 6 Zposition Xposition Yposition Zrotation Xrotation Yrotation
  JOINT LeftHip
  {{
    OFFSET 2 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT LeftKnee
    {{
      OFFSET 0 -10 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {{
        OFFSET 0 -5 0
      }}
    }}
  }}
}}
MOTION
Frames: {frames}
Frame Time: 0.0333333
{rows}
"""


def _bvh(tmp_path, rows, frames=None):
    path = tmp_path / "t.bvh"
    text = "\n".join(" ".join(str(v) for v in r) for r in rows)
    path.write_text(BVH.format(frames=len(rows) if frames is None else frames, rows=text))
    return path


def test_bvh_chain_channels_and_units(tmp_path):
    rest = [7, 3, 20, 0, 0, 0, 0, 0, 0, 0, 0, 0]  # root at x=3, y=20, z=7 (Z X Y order)
    knee90 = [7, 3, 20, 0, 0, 0, 0, 0, 0, 90, 0, 0]  # knee Zrotation 90: down -> +x
    both = [0, 0, 20, 90, 90, 0, 0, 0, 0, 0, 0, 0]  # root R = Rz(90) Rx(90) (listed order)
    clip = read_bvh(_bvh(tmp_path, [rest, knee90, both]), scale=0.01, up="y")
    assert clip.fps == 30.0 and clip.num_frames == 3
    assert clip.joint_names == ("Hips", "LeftHip", "LeftKnee", "LeftKnee_end")
    rel = (clip.positions - clip.positions[:, :1]) @ Y_UP_TO_Z_UP / 0.01  # file units, y-up
    np.testing.assert_allclose(rel[0, 3], [2, -15, 0], atol=1e-9)
    np.testing.assert_allclose(rel[1, 2], [2, -10, 0], atol=1e-9)
    np.testing.assert_allclose(rel[1, 3], [7, -10, 0], atol=1e-9)
    rz = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])
    np.testing.assert_allclose(rel[2, 3], rz @ rx @ [2, -15, 0], atol=1e-9)
    # z-up meters: file (x, y, z) = (3, 20, 7) cm -> (0.03, -0.07, .)
    np.testing.assert_allclose(clip.joint("Hips")[0, :2], [0.03, -0.07], atol=1e-12)


def test_resample_subsamples_or_interpolates():
    t = np.arange(9, dtype=np.float64)
    positions = np.stack([t, 2 * t, 0 * t], axis=-1)[:, None, :]  # (9, 1, 3), 1 unit/frame
    clip = MocapClip(120.0, ("root",), np.array([-1]), positions)
    sub = clip.resample(30.0)
    assert sub.fps == 30.0 and sub.num_frames == 3
    np.testing.assert_allclose(sub.positions[:, 0, 0], [0, 4, 8])
    inter = clip.resample(50.0)  # 120/50 = 2.4 frames per output frame
    np.testing.assert_allclose(inter.positions[:, 0, 0], [0, 2.4, 4.8, 7.2])
    with pytest.raises(ValueError, match="fps must be > 0"):
        clip.resample(0.0)


def test_errors_name_the_file_and_line(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        read_bvh(tmp_path / "missing.bvh")
    asf, amc = _asf_amc(tmp_path, [_frame()])
    amc.write_text("1\nroot 0 20 0 0 0 0\nupper 0 0\nlower 0\nside 0\n")
    with pytest.raises(ValueError, match=r"t_01\.amc:3: bone 'upper' has 2 values"):
        read_asf_amc(asf, amc)
    amc.write_text("1\nroot 0 20 0 0 0 0\nupper 0 0 0\nlower 0\nside 0\nknee 0\n")
    with pytest.raises(ValueError, match=r":6: bone 'knee' is not in the ASF"):
        read_asf_amc(asf, amc)
    amc.write_text("1\nroot 0 20 0 0 0 0\nupper 0 x 0\nlower 0\nside 0\n")
    with pytest.raises(ValueError, match=r":3: expected numbers"):
        read_asf_amc(asf, amc)
    amc.write_text("1\nroot 0 20 0 0 0 0\nupper 0 0 0\n2\nroot 0 20 0 0 0 0\n")
    with pytest.raises(ValueError, match="lacks"):
        read_asf_amc(asf, amc)
    rows = [[0] * 12, [0] * 11]
    with pytest.raises(ValueError, match=r"t\.bvh:\d+: 11 values, the HIERARCHY has 12"):
        read_bvh(_bvh(tmp_path, rows))
    with pytest.raises(ValueError, match=r"'Frames: 3' but 1 frame lines"):
        read_bvh(_bvh(tmp_path, [[0] * 12], frames=3))
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\n")
    with pytest.raises(ValueError, match=r"bad\.bvh:5: unknown channel 'Wrotation'"):
        read_bvh(bad)
    with pytest.raises(ValueError, match="suffix '.c3d'"):
        load_mocap(tmp_path / "x.c3d")


def test_load_mocap_finds_the_subject_asf(tmp_path):
    _asf_amc(tmp_path, [_frame(), _frame(upper=(0, 0, 90))])  # t.asf beside t_01.amc
    clip = load_mocap(tmp_path / "t_01.amc", scale=1.0)
    assert clip.num_frames == 2
    (tmp_path / "t.asf").rename(tmp_path / "skeleton.asf")  # the folder's only ASF
    clip = load_mocap(tmp_path / "t_01.amc", scale=1.0)
    assert clip.num_frames == 2 and clip.fps == 120.0
    (tmp_path / "other.asf").write_text("")
    with pytest.raises(FileNotFoundError, match="pass asf=PATH"):
        load_mocap(tmp_path / "t_01.amc")


def test_cmu_clips(cmu_dir):
    clip = load_mocap(cmu_dir / "02_01.amc")
    assert clip.fps == 120.0 and clip.num_frames == 343
    for name in ("pelvis", "left_ankle", "right_ankle", "left_toe", "right_toe", "head"):
        assert name in clip.roles
    femur = np.linalg.norm(clip.joint("left_hip") - clip.joint("left_knee"), axis=-1)
    assert abs(np.median(femur) - 7.59371 * CMU_UNIT_M) < 1e-6  # 0.43 m: the unit is right
    for name in ("02_02.amc", "03_01.amc", "131_01.bvh", "131_02.bvh"):
        other = load_mocap(cmu_dir / name)
        assert 1.5 < other.stature() < 1.9, name
        # On the ground: the lowest foot point is near z = 0 in most frames (not in all: the
        # floor of 02 is tilted, subject 3 walks over blocks, 131's swinging toes dip).
        lowest = other.foot_points()[..., 2].min(axis=1)
        assert -0.01 < np.percentile(lowest, 10) < 0.04, name
    bvh = load_mocap(cmu_dir / "131_01.bvh")
    assert bvh.fps == 120.0 and bvh.num_frames == 994
    hip = np.median(0.5 * (bvh.joint("left_hip") + bvh.joint("right_hip"))[:, 2])
    assert 0.75 < hip < 0.95  # hip joint to floor: the BVH unit is the ASF one, not inches
    # z up and walking along the ground: the pelvis stays ~1 m up while it travels metres.
    pelvis = clip.joint("pelvis")
    assert 0.8 < np.median(pelvis[:, 2]) < 1.1
    assert np.linalg.norm(pelvis[-1, :2] - pelvis[0, :2]) > 2.0


def test_cmu_reference(cmu_dir):
    table = cmu_reference(cmu_dir)
    assert {"02_01", "02_02", "03_01", "03_02", "131_01", "131_02", "median",
            "median_level"} == set(table)
    for clip in ("02_01", "02_02"):  # subject 2's ordinary walks
        fig = table[clip]
        assert 0.8 < fig["walk_speed_m_s"] < 1.8, (clip, fig)
        assert 0.5 < fig["step_length_m"] < 0.9, (clip, fig)
        assert 90 < fig["cadence_steps_min"] < 135, (clip, fig)
        assert 0.01 < fig["pelvis_vertical_range_m"] < 0.06, (clip, fig)
        assert fig["n_steps"] >= 4
        # speed ~ step length x cadence
        assert abs(fig["step_length_m"] * fig["cadence_steps_min"] / 60
                   / fig["walk_speed_m_s"] - 1) < 0.15
    assert 0.8 < table["median_level"]["walk_speed_m_s"] < 1.8
