"""The approach-and-grasp sequences: the plan, planted feet, the ending, the corpus command."""

import json

import numpy as np
import pytest
import torch

from goalgrasp.data import load_sequence, save_sequence
from goalgrasp.synth.walk_plan import PlanConfig, plan_motion, reach_profile


def _feet(x):
    """Standing footprints (2, 3) around (x, 0) facing +x, 20 cm apart."""
    return np.array([[x, 0.1, 0.0], [x, -0.1, 0.0]])


def test_plan_steps_grow_with_distance_and_stance_feet_stay_put():
    counts = []
    for dist in (0.3, 1.0, 2.0, 3.0):
        plan = plan_motion(_feet(0.0), _feet(dist), np.array([0, 0, 0.95]),
                           np.array([dist, 0, 0.95]), 0.0, 0.0, 1.75, 0.5,
                           np.random.default_rng(0), PlanConfig())
        counts.append(len(plan.footfalls))
        for f in (0, 1):
            planted = plan.stance[f]
            moves = np.linalg.norm(np.diff(plan.foot_xy[f], axis=0), axis=1)
            assert moves[planted[1:] & planted[:-1]].max(initial=0) < 1e-9
            assert plan.foot_lift[f][planted].max(initial=0) == 0
        assert np.allclose(plan.foot_xy[:, -1], _feet(dist)[:, :2])       # ends on the goal
        assert 0.0 < plan.reach_start < plan.frames - 1
    assert counts == sorted(counts) and counts[-1] >= counts[0] + 3


def test_reach_profile_is_bell_shaped_with_an_early_peak():
    u = np.linspace(0, 1, 1001)
    s = reach_profile(u, 0.4)
    assert s[0] == 0 and abs(s[-1] - 1) < 1e-12 and np.all(np.diff(s) >= 0)
    assert abs(u[np.argmax(np.gradient(s, u))] - 0.4) < 0.01


def test_sequence_walks_planted_and_ends_at_the_goal(anny_body, goal_grasp):
    from goalgrasp.data import resolve_object
    from goalgrasp.metrics import foot_sliding
    from goalgrasp.synth.motions import sample_start, synthesize_motion

    obj = resolve_object(goal_grasp)
    rng = np.random.default_rng(1)
    near = synthesize_motion(anny_body, goal_grasp, sample_start(goal_grasp, rng, distance=1.0),
                             obj, rng)
    start = sample_start(goal_grasp, rng, distance=2.5)
    far = synthesize_motion(anny_body, goal_grasp, start, obj, rng)
    assert far.metrics["steps"] > near.metrics["steps"]
    seq = far.sequence
    assert far.passed, far.reasons
    g = goal_grasp.grasp_frame
    assert seq.grasp_frame == seq.num_frames - 1
    assert np.array_equal(seq.rotations[-1], goal_grasp.rotations[g])     # ends exactly there
    assert np.array_equal(seq.translation[-1], goal_grasp.translation[g])
    assert np.linalg.norm(seq.translation[0, :2] - start.position) < 0.05
    with torch.no_grad():
        v = anny_body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                      torch.as_tensor(seq.shape)[None]).vertices
    assert foot_sliding(v) <= 2.0
    # A foot on the ground stays put: inside each run of frames where its sole is down
    # (within 3 mm; not at the landing or lift-off frame), its least-moving vertex moves under 6 mm
    # (the real walks' feet pivot on the toes before they lift: a few mm, under the 1 cm a frame
    # that counts as sliding).
    for sole in (anny_body.regions.left_sole, anny_body.regions.right_sole):
        s = v[:, sole]
        down = s[..., 2].min(dim=1).values < 0.003
        inside = down[:-3] & down[1:-2] & down[2:-1] & down[3:]          # steps t+1 -> t+2
        step = (s[2:-1] - s[1:-2]).norm(dim=-1).min(dim=1).values
        assert int(inside.sum()) > 10
        assert float(step[inside].max()) < 0.006
    # The body keeps out of the table; the gate refuses a sequence walking through one.
    assert far.metrics["support_penetration_mm"] <= 10.0
    import copy

    from goalgrasp.synth.motions import motion_gate

    blocked = copy.copy(seq)
    mid = seq.translation[seq.num_frames // 2]
    blocked.support = {**seq.support, "centre": [float(mid[0]), float(mid[1]), 0.4],
                       "size": [0.4, 0.4, 0.8]}
    passed, reasons, metrics = motion_gate(anny_body, blocked, obj)
    assert not passed and "body inside the support" in reasons
    assert metrics["support_penetration_mm"] > 100.0


def test_motion_corpus_resumes_and_is_deterministic(anny_body, goal_grasp, tmp_path):
    from goalgrasp.synth.corpus_motions import run_motion_corpus
    from goalgrasp.synth.motions import MotionConfig

    grasps = tmp_path / "grasps"
    (grasps / "grasps" / "train").mkdir(parents=True)
    save_sequence(grasps / "grasps" / "train" / "scene_000000_0.npz", goal_grasp)
    cfg = MotionConfig()
    cfg.solve.iterations = 60
    cfg.distance = (0.6, 1.2)
    out = tmp_path / "motions"
    report = run_motion_corpus(grasps, 2, out, seed=3, progress=False, config=cfg, report=False)
    assert report["sequences"] == 2
    record = json.loads((out / "records" / "seq_000001.json").read_text())
    (out / "records" / "seq_000001.json").unlink()                    # killed mid-sequence
    files = {p.name: p.read_bytes() for p in (out / "motions").rglob("*.npz")}
    report = run_motion_corpus(grasps, 2, out, seed=3, progress=False, config=cfg, report=False)
    assert report["this_run"]["new"] == 1
    again = json.loads((out / "records" / "seq_000001.json").read_text())
    assert again["metrics"] == record["metrics"]
    if report["passed"]:  # the report lists the naturalness figures beside CMU and the targets
        nat = report["realism"]["naturalness"]
        assert nat["corpus"]["stance_width_grasp_m"]["n"] == report["passed"]
        assert len(nat["targets"]) == 7 and all("met" in t for t in nat["targets"])
        md = (out / "report" / "report.md").read_text()
        assert "## Naturalness" in md and "stance width at the grasp (m)" in md
        assert "head roll at the grasp (median, p95)" in md and "0.8-1.4 m/s" in md
    assert {p.name: p.read_bytes() for p in (out / "motions").rglob("*.npz")} == files
    for p in (out / "motions").rglob("*.npz"):
        assert load_sequence(p).grasp_frame == load_sequence(p).num_frames - 1
    with pytest.raises(ValueError, match="other settings"):
        run_motion_corpus(grasps, 2, out, seed=4, progress=False, config=cfg, report=False)
    with pytest.raises(ValueError, match="no grasps"):
        run_motion_corpus(tmp_path / "nothing", 2, out, progress=False)


def test_goal_order_gives_validation_grasps_their_share_and_cycles_both_splits():
    from goalgrasp.synth.corpus_motions import goal_order

    splits = ["train"] * 18 + ["validation"] * 2
    goals = goal_order(splits, 200, seed=3, validation_share=0.1)
    val = [g for g in goals if splits[g] == "validation"]
    assert len(val) == 20                              # 10 % although they are 10 % of grasps
    assert sorted(set(val)) == [18, 19] and abs(val.count(18) - val.count(19)) <= 1
    train = [g for g in goals if splits[g] == "train"]
    assert sorted(set(train)) == list(range(18))       # every training grasp, cycled evenly
    assert max(map(train.count, set(train))) - min(map(train.count, set(train))) <= 1
    assert goal_order(splits, 50, seed=3) == goals[:50]  # a longer run extends a shorter one
    assert len({g for g in goal_order(splits, 20, validation_share=None)}) == 20
    with pytest.raises(ValueError, match="validation-share"):
        goal_order(splits, 5, validation_share=1.0)
