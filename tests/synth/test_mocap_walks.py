"""Approach walks from real people (goalgrasp.synth.mocap_walks, MotionConfig.mocap_walks).

The CMU walks are retargeted onto the sequence's body; their footprints, timing and joint angles
drive the approach. A 1.5 m start walks at least two alternating steps with the feet about a
hand apart (stance width while walking, from the first landing to the last walking step's,
before the closing step onto the goal stance, < 0.25 m), bends the knees like a person
(smallest knee angle < 150 deg), keeps the feet planted (sliding <= 2 %) and is the same for
the same seed; the corpus default (real walks, relaxed standing start) walks at least two
alternating steps from 2 m, planted. The tests skip without ../shared/data; the corpus then
walks with the hand-made gait plan and warns (the last test, which runs without it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import goalgrasp.metrics.naturalness as nat
from goalgrasp.synth.mocap_walks import (
    EXCLUDED_CLIPS,
    HELD_OUT_SUBJECTS,
    WalkLibrary,
    gait_track,
    walk_steps,
)

pytestmark = pytest.mark.usefixtures("one_thread")

WALKS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mocap" / "cmu_bvh"


@pytest.fixture(scope="module")
def library(anny_body):
    if not (WALKS / "index.json").is_file():
        pytest.skip(f"shared data not found at {WALKS} (lay ../shared beside the checkout); "
                    "the corpus falls back to the hand-made gait plan with a warning")
    return WalkLibrary(anny_body, WALKS)


def _feet(x: float, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """Standing footprints (2, 3) around (x, y) facing ``yaw``, 20 cm apart."""
    side = 0.1 * np.array([-np.sin(yaw), np.cos(yaw)])
    return np.array([[x + side[0], y + side[1], yaw], [x - side[0], y - side[1], yaw]])


def test_library_leaves_out_the_held_out_subjects_and_broken_clips(library):
    assert library.clips
    assert not {"07_04", "07_05", "08_04", "08_11", "03_01"} & set(library.clips)  # slow, uneven
    subjects = {int(c.split("_")[0]) for c in library.clips}
    assert not subjects & set(HELD_OUT_SUBJECTS)
    assert not set(library.clips) & set(EXCLUDED_CLIPS)
    with pytest.raises(ValueError, match="not in the walk library"):
        library.cycle("05_01", torch.zeros(6))


def test_steps_alternate_turn_gently_and_end_on_the_goal_stance(library, anny_body):
    cycle = library.cycle("02_01", anny_body.default_shape()[0])
    assert library.cycle("02_01", anny_body.default_shape()[0]) is cycle       # cached
    for dist in (0.6, 1.0, 2.0, 3.0):
        goal = _feet(dist, 0.4 * dist, 0.3)            # off the start heading: a gentle turn
        steps = walk_steps(cycle, _feet(0.0), goal, np.random.default_rng(0), 0.3)
        feet = [f for f, _ in steps.sequence]
        assert all(a != b for a, b in zip(feet[:-1], feet[1:], strict=True))
        assert len(feet) >= (2 if dist >= 1.0 else 1)
        for f, fp in steps.sequence[-2:]:
            assert np.allclose(fp, goal[f])
        assert np.all(np.diff(steps.plan_knots) > 0)
        assert all(a < b for a, b in zip(steps.lift_offs, steps.landings, strict=True))
        lengths = [np.linalg.norm(b[1][:2] - a[1][:2]) for a, b in
                   zip(steps.sequence[:-1], steps.sequence[1:], strict=True)]
        assert max(lengths, default=0.0) < 1.0                        # no giant strides
        angles, root_z = gait_track(steps, 90)
        assert angles.shape == (90, anny_body.num_joints, 3) and np.isfinite(angles).all()
        assert 0.7 < root_z.min() and root_z.max() < 1.2


def test_a_start_of_one_and_a_half_meters_walks_like_a_person(library, anny_body, goal_grasp):
    from goalgrasp.data import resolve_object
    from goalgrasp.synth.mocap_retarget import RetargetResult, retarget_points
    from goalgrasp.synth.motions import MotionConfig, sample_start, synthesize_motion

    obj = resolve_object(goal_grasp)
    cfg = MotionConfig(mocap_walks=True, walk_folder=str(WALKS))
    start = sample_start(goal_grasp, np.random.default_rng(3), distance=1.5)
    runs = [synthesize_motion(anny_body, goal_grasp, start, obj, np.random.default_rng(5), cfg)
            for _ in range(2)]
    res = runs[0]
    assert res.passed, res.reasons
    assert res.metrics["foot_sliding"] <= 2.0
    seq = res.sequence
    assert seq.meta["plan"]["walk_clip"] in library.clips
    assert np.array_equal(seq.rotations, runs[1].sequence.rotations)         # deterministic
    assert np.array_equal(seq.translation, runs[1].sequence.translation)
    body_motion = RetargetResult(torch.as_tensor(seq.rotations),
                                 torch.as_tensor(seq.translation), torch.as_tensor(seq.shape),
                                 np.zeros((seq.num_frames, 2), bool))
    points, roles, soles = retarget_points(anny_body, body_motion)
    p = points.numpy()
    fig = nat.naturalness_figures(p, roles, seq.fps, lowest=soles)
    assert seq.meta["plan"]["steps"] >= 2 and fig["alternation"] == 1.0
    assert fig["min_knee_angle_deg"] < 150.0
    falls = seq.meta["plan"]["footfalls"]  # from the first landing to the last walking step's
    span = slice(falls[0][0], falls[-2][0] + 1)
    walking = nat.walking_frames(p, roles, seq.fps)[span]
    assert walking.any()
    assert float(np.median(nat.stance_width(p, roles)[span][walking])) < 0.25


def test_without_the_data_the_corpus_keeps_the_hand_made_gait(anny_body, goal_grasp, tmp_path):
    from goalgrasp.data import resolve_object
    from goalgrasp.synth.motions import MotionConfig, _library, sample_start, synthesize_motion

    with pytest.warns(UserWarning, match="hand-made gait"):
        assert _library(anny_body, str(tmp_path)) is None
    cfg = MotionConfig(walk_folder=str(tmp_path))          # the default: real walks wanted
    start = sample_start(goal_grasp, np.random.default_rng(3), distance=1.5)
    res = synthesize_motion(anny_body, goal_grasp, start, resolve_object(goal_grasp),
                            np.random.default_rng(5), cfg)
    assert res.passed, res.reasons
    assert res.sequence.meta["plan"]["walk_clip"] == "" and res.metrics["steps"] >= 2


def test_the_corpus_default_walks_two_real_steps_from_two_meters(library, anny_body, goal_grasp):
    """The default corpus settings walk real steps from a relaxed standing start: from 2 m at
    least two alternating steps, the feet planted (sliding <= 2 %, the paper's definition)."""
    from goalgrasp.body.standing import standing_pose
    from goalgrasp.data import resolve_object
    from goalgrasp.metrics import foot_sliding
    from goalgrasp.synth.motions import MotionConfig, sample_start, synthesize_motion

    cfg = MotionConfig(walk_folder=str(WALKS))
    assert cfg.mocap_walks
    start = sample_start(goal_grasp, np.random.default_rng(4), distance=2.0)
    res = synthesize_motion(anny_body, goal_grasp, start, resolve_object(goal_grasp),
                            np.random.default_rng(6), cfg)
    assert res.passed, res.reasons
    seq = res.sequence
    assert seq.meta["plan"]["walk_clip"] in library.clips
    feet = [f for _, f in seq.meta["plan"]["footfalls"]]
    assert len(feet) >= 2 and all(a != b for a, b in zip(feet[:-1], feet[1:], strict=True))
    shape = torch.as_tensor(seq.shape, dtype=anny_body.dtype)[None]
    rot, trans = standing_pose(anny_body, shape, torch.as_tensor(start.position,
                                                                 dtype=anny_body.dtype)[None],
                               torch.tensor([start.heading], dtype=anny_body.dtype),
                               legs="relaxed")
    assert torch.allclose(torch.as_tensor(seq.rotations[0]), rot[0].to(torch.float32), atol=1e-5)
    with torch.no_grad():
        v = anny_body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                      shape.to(torch.float32)).vertices
    assert foot_sliding(v) <= 2.0
