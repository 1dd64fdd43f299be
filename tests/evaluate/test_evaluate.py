"""`goalgrasp evaluate`: scenarios, summaries, writers, end to end, the reference mode."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch
import trimesh

from goalgrasp.evaluate.report import (
    build_summaries,
    results_markdown,
    write_json,
    write_plots,
)
from goalgrasp.evaluate.run import EvaluateConfig, add_evaluate_parser, run_evaluate, run_evaluation
from goalgrasp.evaluate.scenarios import (
    EvalObject,
    ScenarioConfig,
    list_objects,
    make_scenarios,
)
from goalgrasp.evaluate.summary import band_of, summarise
from goalgrasp.evaluate.svg import Series, chart_svg, histogram_svg
from goalgrasp.export import read_png

BANDS = ((0.5, 1.5), (1.5, 3.0))


pytestmark = pytest.mark.usefixtures("one_thread")


def _facing(sc) -> float:
    """Signed degrees between the start heading and the direction to the object."""
    to = math.atan2(sc.object_position[1] - sc.start_position[1],
                    sc.object_position[0] - sc.start_position[0])
    return math.degrees((sc.start_heading - to + math.pi) % (2 * math.pi) - math.pi)


# --- scenarios ----------------------------------------------------------------------------------
def test_scenarios_are_deterministic_in_bands_and_face_the_object():
    objects, skipped = list_objects("mug,bowl")
    assert [o.key for o in objects] == ["builtin:mug", "builtin:bowl"] and skipped == []
    a, b = make_scenarios(objects, seed=3), make_scenarios(objects, seed=3)
    assert a == b
    assert a != make_scenarios(objects, seed=4)
    assert len(a) == 2 * 3 * 2 and len({s.id for s in a}) == len(a)
    # An object's scenarios do not depend on the other objects evaluated.
    assert make_scenarios(objects[1:], seed=3) == a[6:]
    for s in a:
        lo, hi = s.band
        assert lo <= s.start_distance_m <= hi
        assert math.hypot(s.start_position[0] - s.object_position[0],
                          s.start_position[1] - s.object_position[1]) == pytest.approx(
            s.start_distance_m, abs=1e-9)
        assert s.object_position[2] == s.table_height_m and s.table_height_m in (0.6, 0.8, 1.0)
        assert _facing(s) == pytest.approx(s.heading_offset_deg, abs=1e-6)
        if s.heading_kind == "narrow":
            assert abs(s.heading_offset_deg) <= 10.0
        else:
            assert 10.0 <= abs(s.heading_offset_deg) <= 30.0
        assert -math.pi <= s.object_yaw < math.pi and 0 <= s.seed < 2**31
    for obj in ("mug", "bowl"):  # every object: each band, each height, a wide start per band
        own = [s for s in a if s.object_name == obj]
        assert {s.band for s in own} == set(BANDS)
        assert {s.table_height_m for s in own} == {0.6, 0.8, 1.0}
        assert {s.band for s in own if s.heading_kind == "wide"} == set(BANDS)


def test_corpus_objects_keep_their_placement_and_approach_side():
    mug = list_objects("mug")[0][0]
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 0.75]
    shape = np.full(6, 0.4)
    obj = EvalObject("gso:thing", "thing", mug.mesh, {"pose": pose, "shape": shape,
                                                      "approach": np.array([0.0, -1.0])})
    for s in make_scenarios([obj], seed=0):
        assert s.object_position == (1.0, 2.0, 0.75) and s.object_yaw == 0.0
        assert s.shape == tuple(shape)
        side = math.degrees(math.atan2(s.start_position[1] - 2.0, s.start_position[0] - 1.0))
        assert abs(side + 90.0) <= 20.0 + 1e-9  # within 20 deg of the corpus body's side


def test_gso_and_grasp_corpus_folders(anny_body, gso_dir, tmp_path):
    from goalgrasp.data import save_sequence
    from goalgrasp.synth.scenes import object_split

    objects, _ = list_objects(str(gso_dir), max_objects=2)      # default: held-out objects
    assert len(objects) == 2 and all(o.key.startswith("gso:") for o in objects)
    assert all(object_split(o.key) == "validation" for o in objects)
    # A grasp corpus: the first validation grasp per object, its placement and body kept.
    grasp = _walking_sequence(anny_body, frames=1)
    grasp.grasp_frame = 0
    (tmp_path / "grasps" / "validation").mkdir(parents=True)
    save_sequence(tmp_path / "grasps" / "validation" / "g.npz", grasp)
    [obj], _ = list_objects(str(tmp_path))
    assert obj.key == "builtin:mug" and np.allclose(obj.placement["pose"], grasp.object_pose[0])
    assert np.allclose(obj.placement["approach"], [-1.0, 0.0])   # the body stood on -x
    assert np.allclose(obj.placement["shape"], grasp.shape)


def test_scenario_config_errors_say_what_was_given():
    assert ScenarioConfig.from_edges([0.5, 1, 2, 3]).bands == ((0.5, 1), (1, 2), (2, 3))
    with pytest.raises(ValueError, match="increasing"):
        ScenarioConfig.from_edges([1.5, 0.5])
    with pytest.raises(ValueError, match="0.3 <= low < high <= 6"):
        ScenarioConfig(bands=((0.1, 1.0),))
    with pytest.raises(ValueError, match="table tops"):
        ScenarioConfig(heights=(2.5,))


def test_object_folders_skip_unreadable_meshes_and_refuse_empty_ones(tmp_path):
    with pytest.raises(ValueError, match="no mesh files"):
        list_objects(str(tmp_path))
    (tmp_path / "broken.ply").write_text("not a mesh")
    with pytest.raises(ValueError, match="no readable object"), pytest.warns(UserWarning):
        list_objects(str(tmp_path))
    trimesh.creation.box((0.06, 0.06, 0.1)).export(tmp_path / "block.obj")
    with pytest.warns(UserWarning, match="broken.ply"):
        objects, skipped = list_objects(str(tmp_path))
    assert [o.name for o in objects] == ["block"]
    assert len(skipped) == 1 and skipped[0]["object"].endswith("broken.ply")
    with pytest.raises(ValueError, match="teapot not built-in; built-ins: mug"):
        list_objects("mug,teapot")


# --- summaries and writers ----------------------------------------------------------------------
def _rows():
    base = dict(source="generated", holds=True, fingers_touch=True, reached=False,
                penetration_mm=1.0, support_ok=True,
                head_error_last_s_deg=10.0, n_steps=3.0, ground_min_cm=-0.5,
                max_vertex_speed_m_s=4.0, seconds_per_motion=6.0, table_height_m=0.8,
                heading_kind="narrow")
    rows = []
    for i, (slide, holds, d) in enumerate([(1.0, True, 0.7), (2.0, False, 1.0),
                                           (3.0, True, 2.0), (10.0, True, 2.5)]):
        rows.append(dict(base, foot_sliding_pct=slide, holds=holds, scenario_distance_m=d,
                         band="0.5-1.5 m" if d < 1.5 else "1.5-3 m", ground_min_cm=-0.5 * i,
                         penetration_mm=None if i == 3 else float(i)))
    rows.append(dict(source="corpus", holds=True, foot_sliding_pct=0.0, start_distance_m=2.2,
                     penetration_mm=0.5))
    rows.append(dict(source="CMU mocap", foot_sliding_pct=20.0, foot_sliding_joints_pct=20.0,
                     walk_speed_m_s=1.2))
    return rows


def test_summaries_of_constructed_rows():
    rows = _rows()
    s = summarise([r for r in rows if r["source"] == "generated"])
    assert s["motions"] == 4 and s["holds_pct"] == 75.0 and s["reached_pct"] == 0.0
    assert s["foot_sliding_median_pct"] == 2.5 and s["foot_sliding_mean_pct"] == 4.0
    assert s["ground_min_worst_cm"] == -1.5 and s["ground_min_median_cm"] == -0.75
    assert s["penetration_median_mm"] == 1.0          # the None is skipped: median of 0, 1, 2
    assert s["walk_speed_median_m_s"] is None          # no row has it
    empty = summarise([])
    assert empty["motions"] == 0 and all(v is None for k, v in empty.items() if k != "motions")
    assert band_of(1.5, BANDS) == "1.5-3 m" and band_of(3.0, BANDS) == "1.5-3 m"
    assert band_of(0.2, BANDS) is None and band_of(None, BANDS) is None
    summ = build_summaries(rows, BANDS)
    gen = summ["generated"]
    assert gen["by_band"]["0.5-1.5 m"]["motions"] == 2
    assert gen["by_band"]["0.5-1.5 m"]["holds_pct"] == 50.0
    assert gen["by_band"]["1.5-3 m"]["foot_sliding_mean_pct"] == 6.5
    assert list(gen["by_height"]) == ["0.8 m"] and list(gen["by_heading"]) == ["narrow"]
    refs = summ["references"]
    assert refs["corpus"]["by_band"]["1.5-3 m"]["motions"] == 1       # by its own distance
    assert refs["corpus"]["by_band"]["0.5-1.5 m"]["motions"] == 0
    assert refs["CMU mocap"]["all"]["holds_pct"] is None


def _results(rows):
    return {"config": {"objects": "mug", "samples": 1, "seed": 0, "refine": True, "gnet": None,
                       "mnet": None, "bands": [list(b) for b in BANDS]},
            "counts": {"objects": 1, "scenarios": 4, "rows": len(rows), "failed_scenarios": 0},
            "summaries": build_summaries(rows, BANDS), "rows": rows, "grid": None,
            "skipped_objects": []}


def test_markdown_json_and_plots_are_written(tmp_path):
    rows = _rows()
    md = results_markdown(_results(rows))
    assert "## Start distance 0.5-1.5 m" in md and "## Start distance 1.5-3 m" in md
    line = next(x for x in md.splitlines() if x.startswith("| GOAL (generated) | 4 |"))
    # holds by issue 15's test, the fingers-touch share in brackets; support within 1 cm
    assert "| 75 (100) % | 0 % | 2.5 / 4.0 % |" in line and "-0.8 (-1.5) cm" in line
    assert "| 1.0 mm | 100 % |" in line
    cmu = next(x for x in md.splitlines() if x.startswith("| CMU mocap |"))
    assert cmu.count("| - |") >= 3                      # no hand or head metric for mocap
    assert "| corpus | 1 |" in md and "6.7 %" in md
    cells = None
    for x in md.splitlines():  # every table row has its header's number of cells
        if x.startswith("| data |"):
            cells = x.count("|")
        elif x.startswith("|"):
            assert x.count("|") == cells, x
    path = write_json(tmp_path / "r.json", _results(rows))
    assert json.loads(path.read_text())["counts"]["rows"] == 6
    with pytest.raises(ValueError):
        write_json(tmp_path / "bad.json", {"x": float("nan")})
    files = write_plots(tmp_path, rows, BANDS)
    assert len(files) == 4
    titles = ("Grasp success vs start distance", "Foot sliding vs start distance",
              "Hand penetration at the grasp frame", "Head orientation error")
    for name, title in zip(files, titles, strict=True):
        root = ET.fromstring((tmp_path / name).read_text())
        assert root.tag.endswith("svg") and root.get("width") == "480pt"  # 640 px
        assert title in "".join(root.itertext())
        assert len(list(root.iter())) > 50


def test_svg_charts_are_reproducible_and_need_no_pyplot():
    series = [Series("a", [0.0, 1.0, 2.0], [1.0, np.nan, 3.0]),
              Series("b", [0.5], [2.0], "points", opacity=0.5), Series("empty", [], [], "bars")]
    one = chart_svg(series, "A <chart>", "x (m)", "y (%)", hlines=[(2.5, "paper")])
    assert one == chart_svg(series, "A <chart>", "x (m)", "y (%)", hlines=[(2.5, "paper")])
    assert "A &lt;chart&gt;" in one and "<dc:date>" not in one
    legend = "".join(ET.fromstring(one).itertext())
    assert all(label in legend for label in ("a", "b", "empty", "paper"))
    hist = histogram_svg({"g": [0.1, 0.2, float("inf")], "none": []}, "H", "mm", bins=4)
    assert "g (n=2)" in hist and "none (n=0)" in hist
    with pytest.raises(ValueError, match="x and y must have the same length"):
        chart_svg([Series("bad", [0.0], [1.0, 2.0])], "t", "x", "y")
    with pytest.raises(ValueError, match="size must leave room"):
        chart_svg(series, "t", "x", "y", size=(200, 400))
    # Drawing a chart never imports pyplot, and importing goalgrasp not even matplotlib.
    assert "matplotlib.pyplot" not in sys.modules
    code = "import sys, goalgrasp, goalgrasp.evaluate; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.split()[-1] == "False"


# --- end to end ---------------------------------------------------------------------------------
def _finite_metrics(row, keys):
    for k in keys:
        assert row[k] is not None and math.isfinite(row[k]), (k, row[k])


def test_evaluate_end_to_end_resumes_and_refuses_another_config(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_evaluate_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "eval"
    argv = ["evaluate", "--objects", "mug", "--heights", "0.8", "--samples", "1",
            "--out", str(out), "--quiet"]
    torch.manual_seed(0)
    assert run_evaluate(parser.parse_args(argv)) == 0
    assert "evaluated 2 generated motions" in capsys.readouterr().out
    names = {p.name for p in out.iterdir()}
    assert {"results.json", "results.md", "rows.jsonl", "grasps.png", "success_vs_distance.svg",
            "foot_sliding_vs_distance.svg", "penetration_hist.svg",
            "head_error_hist.svg"} <= names
    res = json.loads((out / "results.json").read_text())
    rows = res["rows"]
    assert len(rows) == 2 and {r["band"] for r in rows} == {"0.5-1.5 m", "1.5-3 m"}
    for r in rows:
        _finite_metrics(r, ("penetration_mm", "foot_sliding_pct", "ground_min_cm",
                            "head_error_last_s_deg", "max_vertex_speed_m_s", "n_steps",
                            "seconds_per_motion", "gnet_s", "rollout_s"))
        assert isinstance(r["holds"], bool) and r["source"] == "generated"
        assert r["support_ok"] and r["support_penetration_mm"] <= 10.0  # the default table
        assert abs(r["start_distance_m"] - r["scenario_distance_m"]) < 0.05
    assert res["summaries"]["generated"]["all"]["motions"] == 2
    assert "| GOAL (generated) | 2 |" in (out / "results.md").read_text()
    assert read_png(out / "grasps.png").shape[0] > 100
    # A rerun resumes: nothing is generated again and the rows are the same.
    lines = (out / "rows.jsonl").read_text()
    again = run_evaluation(EvaluateConfig(out=out, objects="mug", heights=(0.8,), progress=False))
    assert (out / "rows.jsonl").read_text() == lines
    assert again["rows"] == rows
    # Deterministic: a fresh run with the same seed gives the same motions (timings aside).
    fresh = run_evaluation(EvaluateConfig(out=tmp_path / "again", objects="mug", heights=(0.8,),
                                          grid_max=0, progress=False))["rows"]
    timing = {"seconds_per_motion", "metrics_s", "gnet_s", "rollout_s", "mnet_refine_s",
              "foot_planting_s", "look_at_s", "motions_s", "thumbnail"}
    assert [{k: v for k, v in r.items() if k not in timing} for r in fresh] == [
        {k: v for k, v in r.items() if k not in timing} for r in rows]
    with pytest.raises(ValueError, match="another configuration"):
        run_evaluation(EvaluateConfig(out=out, objects="mug", heights=(0.8,), seed=1,
                                      progress=False))
    with pytest.raises(ValueError, match="another configuration"):  # the solver is part of it
        run_evaluation(EvaluateConfig(out=out, objects="mug", heights=(0.8,), gnet_solver="adam",
                                      progress=False))


def test_the_gnet_solver_reaches_the_refinement(tmp_path):
    from goalgrasp.evaluate.run import _Generator

    gen = _Generator(EvaluateConfig(out=tmp_path / "o", objects="mug", gnet_solver="adam"), {})
    assert gen.gnet.refine_config.solver == "adam"
    assert _Generator(EvaluateConfig(out=tmp_path / "o"), {}).gnet.refine_config.solver == "lm"


def _walking_sequence(body, frames: int = 24):
    """The default body gliding 0.6 m towards a mug on a 0.8 m table, in the sequence format."""
    from goalgrasp.body import standing_pose
    from goalgrasp.data import Sequence

    shape = body.default_shape().expand(frames, -1).contiguous()
    xy = torch.stack([torch.linspace(0.0, 0.6, frames), torch.zeros(frames)], 1)
    rot, trans = standing_pose(body, shape, xy, torch.zeros(frames))
    pose = np.tile(np.eye(4, dtype=np.float32), (frames, 1, 1))
    pose[:, :3, 3] = [1.0, 0.0, 0.8]
    return Sequence(fps=30.0, body_model="anny", shape=shape[0].numpy(),
                    rotations=rot.numpy(), translation=trans.numpy(),
                    object_source="builtin:mug", object_name="mug", object_pose=pose,
                    grasp_frame=frames - 1, split="validation", meta={"generator": "test"})


def test_reference_mode_measures_sequences_and_mocap(anny_body, cmu_dir, tmp_path):
    from goalgrasp.data import save_sequence

    refs = tmp_path / "refs"
    refs.mkdir()
    save_sequence(refs / "walk.npz", _walking_sequence(anny_body))
    out = tmp_path / "ref_eval"
    res = run_evaluation(EvaluateConfig(out=out, references=(f"tiny={refs}",),
                                        cmu=str(cmu_dir), progress=False))
    assert res["summaries"]["generated"] is None
    by_source = {}
    for r in res["rows"]:
        by_source.setdefault(r["source"], []).append(r)
    assert len(by_source["tiny"]) == 1 and len(by_source["CMU mocap"]) == 6
    seq = by_source["tiny"][0]
    _finite_metrics(seq, ("penetration_mm", "foot_sliding_pct", "foot_sliding_joints_pct",
                          "ground_min_cm", "head_error_last_s_deg", "max_vertex_speed_m_s"))
    assert seq["holds"] is False and seq["foot_sliding_pct"] > 50    # it glides, never grasps
    assert abs(seq["ground_min_cm"]) < 0.5
    assert seq["start_distance_m"] == pytest.approx(1.0, abs=0.05)
    for r in by_source["CMU mocap"]:
        _finite_metrics(r, ("foot_sliding_pct", "walk_speed_m_s", "ground_min_cm"))
        assert "holds" not in r
    md = (out / "results.md").read_text()
    assert "| tiny | 1 |" in md and "| CMU mocap | 6 |" in md
    assert {"results.json", "results.md", "rows.jsonl"} <= {p.name for p in out.iterdir()}


def test_evaluate_errors_are_one_line(tmp_path):
    with pytest.raises(ValueError, match="nothing to evaluate"):
        run_evaluation(EvaluateConfig(out=tmp_path / "o"))
    with pytest.raises(ValueError, match="--gnet-solver must be adam or lm, got 'sgd'"):
        run_evaluation(EvaluateConfig(out=tmp_path / "o", objects="mug", gnet_solver="sgd"))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError, match="cannot write to output folder"):
        run_evaluation(EvaluateConfig(out=blocker / "sub", objects="mug", progress=False))
    with pytest.raises(FileNotFoundError, match="no folder"):
        run_evaluation(EvaluateConfig(out=tmp_path / "o", references=(str(tmp_path / "nope"),)))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no .npz sequence files"):
        run_evaluation(EvaluateConfig(out=tmp_path / "o", references=(str(tmp_path / "empty"),)))


def test_rows_file_survives_a_run_killed_mid_line(tmp_path):
    from goalgrasp.evaluate.run import _load_rows

    path = tmp_path / "rows.jsonl"
    path.write_text('{"job": "gen:a#0", "rows": []}\n{"job": "gen:a#1", "ro')
    assert list(_load_rows(path)) == ["gen:a#0"]
    assert path.read_text() == '{"job": "gen:a#0", "rows": []}\n'    # ready to append
