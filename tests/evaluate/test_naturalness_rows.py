"""`goalgrasp evaluate`'s naturalness figures: the row keys of a body-model motion and of the
CMU clips (ASF/AMC and BVH by subject group), the per-band tables with the CMU rows."""

from __future__ import annotations

import math

import pytest

from goalgrasp.data.mocap import CORPUS_GROUP, HELD_OUT_GROUP
from goalgrasp.evaluate.references import cmu_jobs, measure_reference, reference_jobs
from goalgrasp.evaluate.report import CMU_LABEL, build_summaries, results_markdown
from goalgrasp.evaluate.rows import NATURALNESS_KEYS, motion_row
from goalgrasp.evaluate.run import add_evaluate_parser
from tests.conftest import SHARED_DATA, scripted_motion

BANDS = ((0.5, 1.5), (1.5, 3.0))
AT_GRASP = ("stance_width_grasp_m", "trunk_lateral_lean_grasp_deg",
            "trunk_forward_lean_grasp_deg", "head_roll_grasp_deg")


@pytest.fixture(scope="module")
def bvh_dir():
    path = SHARED_DATA / "mocap" / "cmu_bvh"
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (lay ../shared beside the checkout)")
    return path


def test_motion_row_has_the_naturalness_figures(anny_body):
    # 0.3 m in 20 frames (0.45 m/s): the pelvis walks, so the walking figures exist too.
    row = motion_row(scripted_motion(anny_body, frames=20), anny_body)
    assert set(NATURALNESS_KEYS) | {"alternating_pairs"} <= set(row)
    for key in (*AT_GRASP, "stance_width_walk_m", "peak_knee_flexion_deg",
                "trunk_lateral_lean_walk_deg", "head_roll_walk_deg", "walking_speed_m_s",
                "double_support_share", "arm_swing_m"):
        assert row[key] is not None and math.isfinite(row[key]), key
    assert 0.0 < row["stance_width_grasp_m"] < 0.6
    assert 0.0 <= row["trunk_lateral_lean_grasp_deg"] < 5.0       # the body stands upright
    assert 0.3 < row["walking_speed_m_s"] < 0.7


def test_cmu_bvh_folder_gives_rows_by_subject_group(cmu_dir, bvh_dir):
    jobs = cmu_jobs(bvh_dir)
    labels = {label for _, label, _ in jobs}
    assert labels == {CORPUS_GROUP, HELD_OUT_GROUP} and len(jobs) == 29
    held = [p for _, label, p in jobs if label == HELD_OUT_GROUP]
    assert sorted(p.stem for p in held) == ["05_01", "06_01"]
    # Old invocations keep working: one ASF folder as a string; several folders as a list.
    assert {lab for _, lab, _ in reference_jobs((), str(cmu_dir))} == {CMU_LABEL}
    assert len(reference_jobs((), [str(cmu_dir), str(bvh_dir)])) == 6 + 29
    args = add_evaluate_parser(_subparsers()).parse_args(
        ["--out", "x", "--cmu", str(cmu_dir), "--cmu", str(bvh_dir)])
    assert args.cmu == [str(cmu_dir), str(bvh_dir)]
    row = measure_reference(HELD_OUT_GROUP, held[0], bodies=None)[0]
    assert row["source"] == HELD_OUT_GROUP and row["clip"] == "05_01"
    assert 0.06 < row["stance_width_walk_m"] < 0.2 and row["alternation"] == 1.0
    assert all(row[k] is None for k in AT_GRASP)                   # a walk has no grasp
    asf = measure_reference(CMU_LABEL, cmu_dir / "02_01.amc", bodies=None)[0]
    assert 60 < asf["peak_knee_flexion_deg"] < 100
    rows = [{**row, "file": "05_01.bvh"}, {**asf, "file": "02_01.amc"}]
    md = results_markdown({"config": {"bands": [list(b) for b in BANDS]},
                           "summaries": build_summaries(rows, BANDS), "rows": rows})
    for band in ("0.5-1.5 m", "1.5-3 m"):
        assert f"### Naturalness, start distance {band}" in md
    lines = [x for x in md.splitlines() if x.startswith(f"| {HELD_OUT_GROUP} | 1 |")
             and f"{row['peak_knee_flexion_deg']:.0f} deg" in x]
    assert len(lines) == 3                # the naturalness table of each band and of all
    assert "Targets (issue 14)" in md and "0.06-0.20 m" in md


def _subparsers():
    import argparse

    return argparse.ArgumentParser().add_subparsers()
