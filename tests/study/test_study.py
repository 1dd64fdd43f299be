"""The perceptual study kit: the site (anonymised clips, catch clips, per-rater orders), the
aggregation of rater CSVs, the commands, and a whole study answered in headless Chromium."""

from __future__ import annotations

import argparse
import csv
import json
import re
import statistics

import numpy as np
import pytest

from goalgrasp.data.sequence import Sequence, save_sequence
from goalgrasp.export.video import find_ffmpeg
from goalgrasp.motion import save_motion
from goalgrasp.study import (
    CSV_COLUMNS,
    FEATURES,
    aggregate,
    make_study,
    rater_order,
    results_table,
    study_order,
    write_results,
)
from goalgrasp.study.cli import add_study_parser, run_study
from goalgrasp.study.design import catch_motion, clip_ids
from tests.conftest import find_chromium, scripted_motion

FRAMES, SIZE = 6, (160, 120)
pytestmark = pytest.mark.skipif(find_ffmpeg() is None, reason="no ffmpeg: pip install "
                                "imageio-ffmpeg")


@pytest.fixture(scope="module")
def inputs(anny_body, tmp_path_factory):
    """Two generated motions (one folder, plus an npz to skip), a reference motion and a
    reference sequence file, all FRAMES frames."""
    root = tmp_path_factory.mktemp("study_inputs")
    for name, obj in (("a", "mug"), ("b", "bottle")):
        (root / "gen" / name).mkdir(parents=True)
        save_motion(root / "gen" / name / "motion.npz", scripted_motion(anny_body, FRAMES, obj))
    np.savez(root / "gen" / "b" / "motion_amass.npz", poses=np.zeros((FRAMES, 3)))
    (root / "ref").mkdir()
    ref = scripted_motion(anny_body, FRAMES, "box")
    save_motion(root / "ref" / "motion.npz", ref)
    seq = Sequence(fps=30.0, body_model="anny", shape=ref.shape, rotations=ref.rotations,
                   translation=ref.translation, object_source="builtin:bowl",
                   object_name="bowl", object_pose=np.repeat(ref.object_pose[None], FRAMES, 0),
                   grasp_frame=FRAMES - 1, split="test")
    save_sequence(root / "ref" / "seq_000000.npz", seq)
    return {"root": root, "gen": root / "gen", "ref_motion": root / "ref" / "motion.npz",
            "ref_seq": root / "ref" / "seq_000000.npz", "motion": ref}


def _make(inputs, out, body, **kwargs):
    return make_study([inputs["gen"]], [inputs["ref_motion"], inputs["ref_seq"]], out,
                      seed=3, catch_trials=2, size=SIZE, body=body, progress=False, **kwargs)


@pytest.fixture(scope="module")
def site(inputs, anny_body, tmp_path_factory):
    out = tmp_path_factory.mktemp("study_site") / "site"
    study = _make(inputs, out, anny_body)
    return out, study


def _json(path):
    return json.loads(path.read_text())


# --- the site ----------------------------------------------------------------------------------
def test_site_is_written_and_anonymised(site):
    out, study = site
    assert (study.generated, study.reference, study.catch) == (2, 2, 2)
    assert [p.name for p in study.skipped] == ["motion_amass.npz"]
    assert sorted(p.name for p in out.iterdir()) == ["clips", "index.html", "key.json",
                                                     "manifest.json"]
    clips = sorted(p.name for p in (out / "clips").iterdir())
    assert len(clips) == 6 and all(re.fullmatch(r"[0-9a-f]{8}\.mp4", c) for c in clips)
    assert all((out / "clips" / c).read_bytes()[4:8] == b"ftyp" for c in clips)
    manifest, key = _json(out / "manifest.json"), _json(out / "key.json")
    html = (out / "index.html").read_text()
    kinds = sorted(v["kind"] for v in key["clips"].values())
    assert kinds == ["catch", "catch", "generated", "generated", "reference", "reference"]
    assert sorted(v.get("base_kind") for v in key["clips"].values() if v["kind"] == "catch") \
        == ["generated", "reference"]
    assert {v["format"] for v in key["clips"].values()} == {"motion", "sequence"}
    assert [c["file"] for c in manifest["clips"]] == [f"clips/{c}" for c in clips]
    assert manifest["seed"] == 3 and manifest["catch"]["count"] == 2
    assert [q["id"] for q in manifest["questions"]] == list(FEATURES)
    assert manifest["catch"]["rule"]["question"] == "overall"
    for public in (json.dumps(manifest), html):  # nothing says which clip is which
        assert not re.search(r"generated|reference|motion\.npz|seq_0|study_inputs", public)
        assert "key.json" not in public
    assert not re.search(r"https?://|<link|@import|<script src", html)
    assert study.study in html and study.study == manifest["study"] == key["study"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(out / "clips" / clips[0]))
    assert next(reader)["size"] == SIZE and len(list(reader)) == FRAMES


def test_make_study_is_deterministic(inputs, site, anny_body, tmp_path):
    out, _ = site
    again = _make(inputs, tmp_path / "again", anny_body)
    for name in ("manifest.json", "key.json", "index.html"):
        assert (tmp_path / "again" / name).read_bytes() == (out / name).read_bytes(), name
    assert again.study == site[1].study
    assert clip_ids(6, 3) != clip_ids(6, 4)


def test_catch_clip_teleports_the_body(inputs):
    m = inputs["motion"]
    broken = catch_motion(m)
    shift = broken.vertices - m.vertices
    # 6 frames at 30 fps: blocks of 2 frames; block 1 (frames 2, 3) is shifted, the last not.
    moved = np.abs(shift).max(axis=(1, 2)) > 1e-6
    assert moved.tolist() == [False, False, True, True, False, False]
    offset = shift[2, 0]
    assert np.allclose(shift[2], offset, atol=1e-6)
    assert np.hypot(offset[0], offset[1]) == pytest.approx(0.5, abs=1e-5)
    assert offset[2] == pytest.approx(0.3, abs=1e-6)
    # Sideways: perpendicular to the heading, on the body's right.
    h = m.heading(m.grasp_frame)
    assert np.cos(h) * offset[0] + np.sin(h) * offset[1] == pytest.approx(0.0, abs=1e-5)
    assert np.sin(h) * offset[0] - np.cos(h) * offset[1] == pytest.approx(0.5, abs=1e-5)
    assert np.allclose(broken.object_vertices, m.object_vertices)
    broken.validate()


def test_orders_differ_between_raters_and_are_stable(site):
    out, _ = site
    manifest = _json(out / "manifest.json")
    ids = sorted(c["id"] for c in manifest["clips"])
    orders = {r: study_order(out, r) for r in ("alice", "bob", "carol", "dan")}
    assert all(sorted(o) == ids for o in orders.values())
    assert len({tuple(o) for o in orders.values()}) == 4
    assert study_order(manifest, " alice ") == orders["alice"]
    assert study_order(out, "alice") == orders["alice"]
    # A subset per rater: always the catch clips, and different subsets.
    clips, always = [f"c{i}" for i in range(20)], ["x1", "x2"]
    subsets = {r: rater_order(r, clips, always, 0, per_rater=5) for r in ("r1", "r2", "r3")}
    assert all(len(s) == 7 and {"x1", "x2"} <= set(s) for s in subsets.values())
    assert len({frozenset(s) for s in subsets.values()}) == 3
    assert rater_order("r1", clips, always, 0, per_rater=5) == subsets["r1"]
    assert rater_order("r1", clips, always, 1, per_rater=5) != subsets["r1"]
    with pytest.raises(ValueError, match="rater id 'a b'"):
        rater_order("a b", clips, always, 0)


def test_bad_inputs_give_one_line_errors_and_leave_nothing(inputs, anny_body, tmp_path,
                                                           monkeypatch):
    out = tmp_path / "site"
    ref = [inputs["ref_motion"]]

    def fails(generated, reference, match, error=ValueError, where=out):
        with pytest.raises(error, match=match) as info:
            make_study(generated, reference, where, size=SIZE, body=anny_body, progress=False)
        assert "\n" not in str(info.value)

    fails([], ref, "no generated motions found in \\(nothing given\\)")
    (tmp_path / "empty").mkdir()
    np.savez(tmp_path / "empty" / "other.npz", x=np.zeros(3))
    fails([tmp_path / "empty"], ref, "no generated motions found in")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    fails([tmp_path / "bad.npz"], ref, "bad.npz: not a readable .npz file")
    fails([tmp_path / "missing.npz"], ref, "does not exist", FileNotFoundError)
    fails([inputs["ref_seq"]], ref, "generated inputs must be motion files; this is a sequence")
    fails([inputs["gen"]], [inputs["gen"] / "a" / "motion.npz"], "is given twice")
    (tmp_path / "file").write_text("x")
    fails([inputs["gen"]], ref, "cannot write the study site", OSError,
          tmp_path / "file" / "site")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    fails([inputs["gen"]], ref, "is not empty", ValueError, tmp_path / "full")
    with pytest.raises(ValueError, match="catch_trials must be an integer >= 0"):
        make_study([inputs["gen"]], ref, out, catch_trials=-1)

    import goalgrasp.export.video as video

    real, calls = video.write_video, []

    def broken_after_one(*args, **kwargs):
        calls.append(1)
        if len(calls) > 1:
            raise OSError("ffmpeg failed writing x.mp4: disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(video, "write_video", broken_after_one)
    fails([inputs["gen"]], ref, "disk full", OSError)
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# --- aggregation -------------------------------------------------------------------------------
KEY = {"schema_version": 1, "study": "s1", "seed": 0,
       "catch_rule": {"kind": "teleport", "question": "overall", "max": 2},
       "clips": {"g1": {"kind": "generated"}, "g2": {"kind": "generated"},
                 "r1": {"kind": "reference"}, "r2": {"kind": "reference"},
                 "x1": {"kind": "catch"}}}
RATINGS = {  # rater -> clip -> (overall, foot_contact, grasp, head)
    "alice": {"g1": (3, 4, 2, 5), "g2": (4, 4, 3, 5), "r1": (5, 5, 4, 4), "r2": (4, 5, 5, 5),
              "x1": (1, 3, 3, 3)},
    "bob": {"g1": (2, 3, 3, 4), "g2": (3, 3, 2, 4), "r1": (4, 4, 5, 5), "r2": (5, 4, 4, 5),
            "x1": (2, 1, 1, 1)},
    "carol": {"g1": (5, 5, 5, 5), "g2": (5, 5, 5, 5), "r1": (1, 1, 1, 1), "r2": (1, 1, 1, 1),
              "x1": (4, 5, 5, 5)},  # fails the catch trial
}


def _write_csv(path, raters, extra=()):
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for rater in raters:
            for i, (clip, values) in enumerate(RATINGS[rater].items(), start=1):
                w.writerow([rater, clip, i, *values, 12.5, "s1"])
        for row in extra:
            w.writerow(row)
    return path


def test_aggregate_drops_catch_failures_and_computes_the_table(tmp_path):
    key = tmp_path / "key.json"
    key.write_text(json.dumps(KEY))
    files = [_write_csv(tmp_path / "ab.csv", ["alice", "bob"]),
             _write_csv(tmp_path / "c.csv", ["carol"],
                        extra=[["bob", "g1", 9, 1, 1, 1, 1, 3.0, "s1"]])]  # a repeat: ignored
    result = aggregate(files, key)
    assert result["raters"] == {"answered": 3, "kept": 2, "dropped": 1, "dropped_raters": {
        "carol": "failed 1 of 1 catch trials (overall > 2)"}}
    assert result["ratings"] == {"total": 15, "used": 8, "repeats_ignored": 1}
    for f, feature in enumerate(FEATURES):
        for kind, clips in (("generated", ("g1", "g2")), ("reference", ("r1", "r2"))):
            values = [RATINGS[r][c][f] for r in ("alice", "bob") for c in clips]
            stats = result["features"][feature][kind]
            assert stats["n"] == 4
            assert stats["mean"] == pytest.approx(np.mean(values))
            assert stats["std"] == pytest.approx(np.std(values, ddof=1))
    assert result["features"]["overall"]["generated"]["mean"] == pytest.approx(3.0)
    assert result["features"]["overall"]["generated"]["std"] == pytest.approx(
        statistics.stdev([3, 4, 2, 3]))
    items = result["items"]
    assert (items["count"], items["min"], items["median"], items["max"]) == (4, 2, 2, 2)
    assert items["per_item"]["g1"]["mean"]["overall"] == pytest.approx(2.5)
    assert any("carol" in w for w in result["warnings"])
    assert any("4 of 4 items have fewer than 10 ratings" in w for w in result["warnings"])
    assert not any("fewer than" in w for w in aggregate(files, key, min_raters=2)["warnings"])
    assert aggregate(files, key, max_catch_failures=1)["raters"]["kept"] == 3
    table = results_table(result)
    assert "| Generated (2 clips, 4 ratings) | 3.00 ± 0.82 | 3.50 ± 0.58 | 2.50 ± 0.58 |" \
        in table
    assert "| Reference (2 clips, 4 ratings) | 4.50 ± 0.58 |" in table
    assert "3 answered, 1 dropped by the catch trials, 2 kept" in table
    json_path, md_path = write_results(result, tmp_path / "results")
    assert json.loads(json_path.read_text())["raters"]["kept"] == 2
    assert md_path.read_text() == table


def test_aggregate_rejects_bad_files(tmp_path):
    key = tmp_path / "key.json"
    key.write_text(json.dumps(KEY))
    cases = [
        ([["alice", "g1", 1, 6, 1, 1, 1, 1.0, "s1"]], "line 2: overall must be an integer 1-5"),
        ([["alice", "zz", 1, 1, 1, 1, 1, 1.0, "s1"]], "clip 'zz' is not in the study key"),
        ([["alice", "g1", 1, 1, 1, 1, 1, 1.0, "s2"]], "study 's2', but the key is for study"),
    ]
    for rows, match in cases:
        path = tmp_path / "bad.csv"
        with path.open("w", newline="") as fh:
            csv.writer(fh).writerows([CSV_COLUMNS, *rows])
        with pytest.raises(ValueError, match=match):
            aggregate([path], key)
    (tmp_path / "cols.csv").write_text("rater,clip,overall\nalice,g1,3\n")
    with pytest.raises(ValueError, match="missing column 'foot_contact'"):
        aggregate([tmp_path / "cols.csv"], key)
    with pytest.raises(FileNotFoundError, match="study key"):
        aggregate([path], tmp_path / "nokey.json")
    (tmp_path / "notkey.json").write_text("[1]")
    with pytest.raises(ValueError, match="not a study key.json"):
        aggregate([path], tmp_path / "notkey.json")


# --- the commands ------------------------------------------------------------------------------
def test_study_commands(inputs, tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="goalgrasp")
    add_study_parser(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "site"
    args = parser.parse_args(["study", "make", "--generated", str(inputs["gen"] / "a"),
                              "--reference", str(inputs["ref_motion"]), "--out", str(out),
                              "--catch", "0", "--size", "96x72", "--seed", "5", "--quiet"])
    run_study(args)
    assert "wrote study" in capsys.readouterr().out
    manifest = _json(out / "manifest.json")
    assert len(manifest["clips"]) == 2 and manifest["video"]["width"] == 96
    ratings = tmp_path / "r.csv"
    with ratings.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for i, clip in enumerate(study_order(out, "ann"), start=1):
            w.writerow(["ann", clip, i, 3, 3, 3, 3, 4.0, manifest["study"]])
    run_study(parser.parse_args(["study", "aggregate", str(ratings), "--key",
                                 str(out / "key.json"), "--out", str(tmp_path / "res")]))
    shown = capsys.readouterr().out
    assert "| Generated (1 clips, 1 ratings) | 3.00 |" in shown and "results.md" in shown
    assert "no rater could be checked" in (tmp_path / "res" / "results.md").read_text()
    with pytest.raises(ValueError, match="--size must be WIDTHxHEIGHT"):
        run_study(parser.parse_args(["study", "make", "--generated", "x", "--reference", "y",
                                     "--out", str(tmp_path / "o"), "--size", "12"]))


# --- a study answered in a browser -------------------------------------------------------------


def test_study_answered_in_headless_chromium(site, tmp_path):
    """Runs where playwright (PyPI) and a Chromium are installed; skips otherwise."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed "
                                   "(pip install playwright)")
    browser_path = find_chromium()
    if browser_path is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set GOALGRASP_CHROMIUM)")
    out, study = site
    kinds = {c: v["kind"] for c, v in _json(out / "key.json")["clips"].items()}
    answers = {"alice": {"generated": 3, "reference": 4, "catch": 1},   # passes the catch
               "bob": {"generated": 2, "reference": 2, "catch": 5}}     # fails it
    args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run",
            "--autoplay-policy=no-user-gesture-required"]
    errors, requests, files = [], [], []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=browser_path, args=args)
        try:
            page = browser.new_page(viewport={"width": 800, "height": 900},
                                    accept_downloads=True)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("request", lambda r: requests.append(r.url))
            for rater, rule in answers.items():
                page.goto((out / "index.html").as_uri())
                page.fill("#rater", rater)
                page.click("#start")
                order = page.evaluate("window.goalgraspStudy.state.order")
                assert order == study_order(out, rater)
                for k, clip in enumerate(order):
                    page.wait_for_function(f"window.goalgraspStudy.state.index === {k}")
                    assert page.evaluate("window.goalgraspStudy.clip") == clip
                    assert page.is_disabled("#next")  # nothing answered yet
                    for feature in FEATURES[:-1]:
                        page.check(f'input[name="{feature}"][value="{rule[kinds[clip]]}"]')
                    assert page.is_disabled("#next")  # one question left
                    page.check(f'input[name="{FEATURES[-1]}"][value="{rule[kinds[clip]]}"]')
                    page.wait_for_selector("#next:not([disabled])", timeout=20000)  # clip ended
                    page.click("#next")
                page.wait_for_function("window.goalgraspStudy.finished")
                with page.expect_download() as info:
                    page.click("#download")
                download = info.value
                assert download.suggested_filename == f"ratings_{study.study}_{rater}.csv"
                files.append(tmp_path / download.suggested_filename)
                download.save_as(files[-1])
        finally:
            browser.close()
    assert errors == []
    assert all(u.startswith((out.as_uri(), "blob:")) for u in requests), requests
    rows = list(csv.DictReader(files[0].open()))
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert [r["clip"] for r in rows] == study_order(out, "alice")
    assert [int(r["trial_index"]) for r in rows] == list(range(1, 7))
    assert all(float(r["seconds"]) > 0 and r["study"] == study.study for r in rows)
    result = aggregate(files, out / "key.json")
    assert result["raters"]["kept"] == 1 and list(result["raters"]["dropped_raters"]) == ["bob"]
    for feature in FEATURES:
        assert result["features"][feature]["generated"] == {"n": 2, "mean": 3.0, "std": 0.0}
        assert result["features"][feature]["reference"] == {"n": 2, "mean": 4.0, "std": 0.0}
