"""Mocap retargeting helpers: contacts, offsets, leg IK, transfer rotations, skeleton roles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from goalgrasp.data.mocap import MocapClip
from goalgrasp.data.mocap.skeleton import (
    OPTIONAL_ROLES,
    SKELETON_ROLES,
    is_daz_skeleton,
    lead_in_frames,
    prepare_clip,
    skeleton_roles,
)
from goalgrasp.synth import mocap_plant as plant
from goalgrasp.synth import mocap_transfer as xfer

DAZ = ("hip", "abdomen", "chest", "neck", "head", "leftEye", "rightEye", "lCollar", "lShldr",
       "lForeArm", "lHand", "rCollar", "rShldr", "rForeArm", "rHand", "lThigh", "lShin", "lFoot",
       "lFoot_end", "rThigh", "rShin", "rFoot", "rFoot_end")


def test_contact_runs():
    assert plant.contact_runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]
    assert plant.contact_runs(np.zeros(3, bool)) == []
    assert plant.contact_runs(np.ones(3, bool)) == [(0, 2)]


def test_clip_contacts_still_then_moving():
    t = np.arange(30) / 30.0
    ankle = np.zeros((30, 3))
    ankle[:, 2] = 0.08
    ankle[15:, 1] = -2.0 * (t[15:] - t[15])  # leaves at 2 m/s from frame 15
    ankle[15:, 2] += 0.05
    toe = ankle + [0.0, -0.15, -0.06]
    contact = plant.clip_contacts(ankle, toe, 30.0)
    assert contact[:14].all() and not contact[16:].any()
    with pytest.raises(ValueError, match="ankle and toe must both be"):
        plant.clip_contacts(ankle, toe[:, :2], 30.0)


def test_close_flight_and_unloading():
    c = np.zeros((8, 2), bool)
    c[:3, 0] = True    # left down 0-2
    c[5:, 1] = True    # right down from 5: frames 3-4 nobody
    out = plant.close_flight(c, max_gap=3)
    assert out[2:, 1].all() and not out[:2, 1].any()  # right starts at left's last frame
    assert np.array_equal(out[:, 0], c[:, 0])
    assert np.array_equal(plant.close_flight(c, max_gap=1), c)  # gap too long: left alone
    same = np.zeros((8, 2), bool)
    same[:3, 0] = same[5:, 0] = True  # the same foot re-placed: no double support invented
    assert np.array_equal(plant.close_flight(same, 3), same)
    lift = plant.unloading(out, 0.001)
    assert lift[2, 0] == 0.001 and lift[2, 1] == 0.0  # the leaving foot stands 1 mm up
    assert (lift[3:] == 0).all()


def test_fill_offsets():
    v = torch.tensor([1.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0])
    known = np.array([1, 0, 0, 0, 0, 1, 0], bool)
    out = plant.fill_offsets(v, known)
    assert out[0] == 1 and out[5] == 3 and out[6] == 3
    assert torch.all(torch.diff(out[:6]) > 0)  # a smooth rise across the gap
    zero = plant.fill_offsets(v, known, through_zero=True)
    assert float(zero[2:4].abs().min()) < 0.2 and zero[0] == 1 and zero[5] == 3
    assert torch.equal(plant.fill_offsets(v, np.zeros(7, bool)), v)


def test_two_bone_ik_reaches_and_clamps():
    hip = torch.zeros(3, 3)
    target = torch.tensor([[0.0, 0.0, -0.7], [0.0, -0.3, -0.6], [0.0, 0.0, -1.5]])
    pole = torch.tensor([0.0, -1.0, 0.0]).expand(3, 3)
    knee, axis = plant.two_bone_ik(hip, target, pole, 0.45, 0.45)
    assert torch.allclose((knee - hip).norm(dim=-1), torch.full((3,), 0.45), atol=1e-5)
    assert torch.allclose((target[:2] - knee[:2]).norm(dim=-1), torch.full((2,), 0.45),
                          atol=1e-5)
    assert float(knee[0, 1]) < 0  # the knee points along the pole (forward, -y)
    assert torch.allclose(axis[0], torch.tensor([1.0, 0.0, 0.0]), atol=1e-5)
    assert float((knee[2] - hip[2]).norm() + 0.45) <= 0.9  # out of reach: straight, no NaN


def test_frame_align_and_rotation_helpers():
    g = torch.Generator().manual_seed(0)
    d, e = torch.randn(5, 3, generator=g), torch.randn(5, 3, generator=g)
    u, w = torch.randn(5, 3, generator=g), torch.randn(5, 3, generator=g)
    r = plant.align(d, e, u, w)
    assert roma.is_rotation_matrix(r, epsilon=1e-5)
    assert torch.allclose(xfer.apply(r, plant.unit(u)), plant.unit(d), atol=1e-5)
    half = xfer.power(r, 0.5)
    assert torch.allclose(half @ half, r, atol=1e-5)
    between = xfer.rotation_between(plant.unit(u), plant.unit(d))
    assert torch.allclose(xfer.apply(between, plant.unit(u)), plant.unit(d), atol=1e-5)
    # the pitch part of the mean relative rotation
    pitch = roma.rotvec_to_rotmat(torch.tensor([[0.0, 0.3, 0.0], [0.1, 0.3, 0.0]]))
    twist = xfer.neutral_pitch(pitch)
    assert torch.allclose(roma.rotmat_to_rotvec(twist), torch.tensor([0.0, 0.3, 0.0]),
                          atol=0.01)


def test_hinge_axis_blends_when_straight():
    a = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    b = torch.zeros(2, 3)
    c = torch.tensor([[0.0, 0.5, -0.5], [0.0, 1e-4, -1.0]])  # bent 45 deg; straight
    fallback = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    axis = xfer.hinge_axis(a, b, c, fallback, math.radians(20.0))
    assert torch.allclose(axis[0], torch.tensor([1.0, 0.0, 0.0]), atol=1e-6)
    assert torch.allclose(axis[1], torch.tensor([0.0, 1.0, 0.0]), atol=1e-3)


def test_skeleton_roles():
    roles = skeleton_roles(DAZ)
    assert DAZ[roles["left_hip"]] == "lThigh" and DAZ[roles["left_wrist"]] == "lHand"
    assert DAZ[roles["left_toe"]] == "lFoot_end" and DAZ[roles["neck_base"]] == "neck"
    assert set(roles) == set(SKELETON_ROLES) and is_daz_skeleton(DAZ)
    asf = ("root", "lfemur", "ltibia", "lfoot", "ltoes", "rfemur", "rtibia", "rfoot", "rtoes",
           "lowerneck", "lhumerus", "lradius", "lwrist", "lhand", "rhumerus", "rradius",
           "rwrist", "rhand")
    found = skeleton_roles(asf)
    assert asf[found["left_wrist"]] == "lwrist" and not set(OPTIONAL_ROLES) & set(found)
    assert not is_daz_skeleton(asf)
    with pytest.raises(ValueError, match=r"no joint found for roles \['left_knee'\]"):
        skeleton_roles([n for n in DAZ if n != "lShin"])
    with pytest.raises(ValueError, match="unknown role 'tail'"):
        skeleton_roles(DAZ, {"tail": "hip"})
    assert DAZ[skeleton_roles(DAZ, {"left_toe": "lFoot"})["left_toe"]] == "lFoot"


def _clip(t_count: int, lead: int) -> MocapClip:
    """A standing Daz-named skeleton at 120 fps, its first ``lead`` frames in a T-pose."""
    p = np.zeros((t_count, len(DAZ), 3))
    for name, xyz in {"hip": (0, 0, 0.95), "neck": (0, 0, 1.45), "head": (0, 0, 1.55),
                      "lShldr": (0.18, 0, 1.4), "rShldr": (-0.18, 0, 1.4),
                      "lThigh": (0.09, 0, 0.92), "rThigh": (-0.09, 0, 0.92),
                      "lShin": (0.09, 0, 0.5), "rShin": (-0.09, 0, 0.5),
                      "lFoot": (0.09, 0, 0.08), "rFoot": (-0.09, 0, 0.08),
                      "lFoot_end": (0.09, -0.15, 0.02), "rFoot_end": (-0.09, -0.15, 0.02)}.items():
        p[:, DAZ.index(name)] = xyz
    for side, x in (("l", 1.0), ("r", -1.0)):  # arms hanging ...
        p[:, DAZ.index(f"{side}ForeArm")] = (0.2 * x, 0, 1.1)
        p[:, DAZ.index(f"{side}Hand")] = (0.2 * x, -0.05, 0.85)
        p[:lead, DAZ.index(f"{side}ForeArm")] = (0.45 * x, 0, 1.4)  # ... or out in a T-pose
        p[:lead, DAZ.index(f"{side}Hand")] = (0.7 * x, 0, 1.4)
    parents = np.full(len(DAZ), 0)
    parents[0] = -1
    return MocapClip(120.0, DAZ, parents, p, source="synthetic")


def test_lead_in_found_and_dropped():
    clip = _clip(60, lead=3)
    assert lead_in_frames(clip) == 4  # 3 T-pose frames and the one the arms jump down into
    assert lead_in_frames(_clip(60, lead=0)) == 0
    ready = prepare_clip(clip, 30.0)
    assert ready.fps == 30.0 and ready.num_frames == len(range(0, 56, 4))
    assert ready.joint("lFoot_end")[:, 2].min() == pytest.approx(0.0)  # lowest foot point
    with pytest.raises(ValueError, match="at least 2 more are needed"):
        prepare_clip(_clip(5, lead=3), 30.0)
