"""The CMU clips' naturalness points: one alias table for every skeleton, the clip made ready,
the BVH walks split into corpus and held-out subjects (needs ../shared)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalgrasp.data.mocap import (
    HELD_OUT_SUBJECTS,
    clip_naturalness,
    clip_naturalness_points,
    cmu_bvh_walks,
    load_cmu_clip,
    skeleton_roles,
)
from goalgrasp.metrics.naturalness import REQUIRED_ROLES

from ..conftest import SHARED_DATA


@pytest.fixture(scope="module")
def bvh_dir():
    path = SHARED_DATA / "mocap" / "cmu_bvh"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


def test_one_alias_table_names_the_same_points_for_readers_and_retargeting(cmu_dir, bvh_dir):
    expected = {"02_01.amc": ("lfemur", "lwrist", "lowerneck", "ltoes"),
                "131_01.bvh": ("LeftHip", "LeftWrist", "lowerneck", "LeftToe"),
                "05_01.bvh": ("lThigh", "lHand", "neck", "lFoot_end")}
    for name, (hip, wrist, neck, toe) in expected.items():
        clip = load_cmu_clip((bvh_dir if name == "05_01.bvh" else cmu_dir) / name)
        roles = skeleton_roles(clip.joint_names)
        named = {r: clip.joint_names[i] for r, i in roles.items()}
        assert (named["left_hip"], named["left_wrist"], named["neck_base"],
                named["left_toe"]) == (hip, wrist, neck, toe), name
        # The reader's roles (MocapClip.roles) come from the same table.
        assert all(clip.roles[r] == i for r, i in roles.items() if r in clip.roles), name
        assert {"left_hip", "left_wrist", "left_toe"} <= set(clip.roles), name


def test_clip_points_are_ready_and_walks_measure_like_people(cmu_dir, bvh_dir):
    daz = load_cmu_clip(bvh_dir / "05_01.bvh")
    positions, roles, fps = clip_naturalness_points(daz)
    assert fps == 30.0 and set(REQUIRED_ROLES) <= set(roles) and "left_eye" in roles
    assert len(positions) < daz.num_frames / 4 + 1                 # lead-in dropped, 30 fps
    feet = [roles[f"{s}_{j}"] for s in ("left", "right") for j in ("ankle", "toe")]
    assert positions[:, feet, 2].min() == pytest.approx(0.0, abs=1e-9)
    for path in (bvh_dir / "05_01.bvh", cmu_dir / "02_01.amc"):
        fig = clip_naturalness(path)
        assert 0.06 < fig["stance_width_m"] < 0.2, path
        assert 60 < fig["peak_knee_flexion_deg"] < 100, path
        assert fig["trunk_lateral_lean_deg"] < 5 and fig["alternation"] == 1.0, path
        assert 0.7 < fig["walk_speed_m_s"] < 1.5, path
    assert math.isnan(clip_naturalness(cmu_dir / "02_01.amc")["head_roll_deg"])  # no eyes
    assert np.isfinite(clip_naturalness(daz)["head_roll_deg"])


def test_bvh_walks_split_into_corpus_and_held_out_subjects(bvh_dir):
    walks = cmu_bvh_walks(bvh_dir)
    subjects = {s for _, s in walks}
    assert set(HELD_OUT_SUBJECTS) < subjects and len(HELD_OUT_SUBJECTS) == 2
    assert len(walks) == 29 and not {"13_10", "14_07", "14_08"} & {c for c, _ in walks}
    with pytest.raises(FileNotFoundError, match="index.json"):
        cmu_bvh_walks(bvh_dir.parent)
