"""`goalgrasp generate --batch`: one folder per scene, the index, bad lines, resuming (issue 19).

Generation is made cheap with unrefined, half-second roll-outs of the shipped weights."""

from __future__ import annotations

import json

import pytest

from goalgrasp.batch import INDEX_FILE, generate_batch, read_scenes
from goalgrasp.cli import main
from goalgrasp.motion import load_motion
from goalgrasp.rollout import RolloutConfig

pytestmark = pytest.mark.usefixtures("one_thread")

FAST = {"refine": False, "rollout_config": RolloutConfig(max_seconds=0.5)}
SCENES = [
    {"object": "mug", "start_position": [-0.1, 0.0], "seed": 1, "formats": "npz,glb"},
    '{"object": "mug", "samples": 0}',  # a bad line, reported with its number
    {"object": "bowl", "object_position": [0.6, 0.3, 0.75], "start_position": [-0.2, 0.2],
     "object_yaw": 30, "formats": ["npz"]},
]


def write_scenes(path, scenes=SCENES):
    path.write_text("\n".join(s if isinstance(s, str) else json.dumps(s) for s in scenes)
                    + "\n\n", encoding="utf-8")
    return path


def index_lines(out):
    return [json.loads(line) for line in (out / INDEX_FILE).read_text().splitlines()]


def files_of(out):
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for p in sorted(out.glob("scene_*/*"))}


def test_scene_lines_are_checked_with_their_line_numbers(tmp_path):
    path = write_scenes(tmp_path / "s.jsonl", [
        {"object": "mug"}, "not json", '{"colour": "red"}', '{"object_position": [1, 2]}',
        '{"hand": "both"}', '{"formats": "npz,avi"}', "[1, 2]", '{"seed": 2.5}'])
    good, bad = read_scenes(path, defaults={"formats": "npz"})
    assert [g["line"] for g in good] == [1] and good[0]["name"] == "scene_000001"
    scene = good[0]["scene"]
    assert scene["object_position"] == [0.6, 0.0, 0.8] and scene["formats"] == ["npz"]
    assert scene["samples"] == 1 and scene["seed"] == 0 and scene["start_yaw"] is None
    errors = {b["line"]: b["error"] for b in bad}
    assert sorted(errors) == [2, 3, 4, 5, 6, 7, 8]
    assert errors[2].startswith("line 2: not JSON")
    assert "unknown key(s) colour" in errors[3] and "object_position must be a list of 3" in (
        errors[4])
    assert "hand must be one of" in errors[5] and "unknown avi" in errors[6]
    assert "must be a JSON object" in errors[7] and "seed must be an integer" in errors[8]
    with pytest.raises(FileNotFoundError, match="no scenes file"):
        read_scenes(tmp_path / "missing.jsonl")


def test_batch_writes_each_scene_and_an_index_and_resumes(anny_body, tmp_path):
    scenes, out = write_scenes(tmp_path / "scenes.jsonl"), tmp_path / "out"
    report = generate_batch(scenes, out, progress=False, options=FAST)
    assert report["ok"] == 2 and report["failed"] == [2] and report["new"] == 2
    assert sorted(p.name for p in out.iterdir()) == [INDEX_FILE, "scene_000001",
                                                     "scene_000003"]
    assert sorted(p.name for p in (out / "scene_000001").iterdir()) == [
        "motion.glb", "motion.npz", "scene.json"]
    lines = index_lines(out)
    assert sorted(r["line"] for r in lines) == [1, 2, 3]
    by_line = {r["line"]: r for r in lines}
    assert by_line[2]["status"] == "error" and "line 2: samples must be" in by_line[2]["error"]
    assert by_line[1]["status"] == by_line[3]["status"] == "ok"
    assert by_line[3]["files"] == ["motion.npz", "scene.json"]
    assert by_line[1]["bytes"] == sum(len(b) for k, b in files_of(out).items()
                                      if k.startswith("scene_000001/"))
    assert by_line[1]["cpu_s"] > 0 and "gnet_s" in by_line[1]["stage_seconds"]
    motion = load_motion(out / "scene_000003" / "motion.npz")
    assert motion.meta["object_name"] == "bowl" and "stage_seconds" not in motion.meta
    first = files_of(out)

    # A rerun does nothing and writes no new index line.
    index = (out / INDEX_FILE).read_bytes()
    again = generate_batch(scenes, out, progress=False, options=FAST)
    assert again["new"] == 0 and again["skipped"] == 3
    assert (out / INDEX_FILE).read_bytes() == index

    # A removed folder and a killed worker's half-written one: made again, the same bytes.
    for p in (out / "scene_000003").iterdir():
        p.unlink()
    (out / "scene_000003").rmdir()
    (out / ".scene_000001.999.abc.tmp").mkdir()
    (out / ".scene_000001.999.abc.tmp" / "motion.npz").write_bytes(b"half")
    redo = generate_batch(scenes, out, progress=False, options=FAST)
    assert redo["new"] == 1 and redo["ok"] == 2
    assert files_of(out) == first
    assert not list(out.glob(".*"))
    names = [r["name"] for r in index_lines(out)]
    assert len(names) == len(set(names)) == 3

    # A driver killed after a scene's rename, before its index line: the line comes back.
    kept = [r for r in index_lines(out) if r["name"] != "scene_000001"]
    (out / INDEX_FILE).write_text("".join(json.dumps(r) + "\n" for r in kept)
                                  + '{"name": "scene_0000', encoding="utf-8")  # a cut line
    resumed = generate_batch(scenes, out, progress=False, options=FAST)
    assert resumed["new"] == 0 and resumed["ok"] == 2
    lines = index_lines(out)
    assert sorted(r["name"] for r in lines) == ["scene_000001", "scene_000002", "scene_000003"]
    assert [r.get("recovered") for r in lines if r["name"] == "scene_000001"] == [True]
    assert files_of(out) == first

    # A line changed under a finished folder is refused.
    changed = SCENES[:2] + [{**SCENES[2], "seed": 5}]
    with pytest.raises(ValueError, match="line 3 of the scenes file differs"):
        generate_batch(write_scenes(tmp_path / "scenes.jsonl", changed), out, progress=False,
                       options=FAST)


def test_generate_batch_command_reports_bad_lines(tmp_path, capsys):
    scenes = write_scenes(tmp_path / "s.jsonl", ['{"object": "mug", "seed": "x"}', "{"])
    assert main(["generate", "--batch", str(scenes), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "0 of 2 scenes written" in captured.out and "failed: line 1, 2" in captured.out
    assert main(["generate", "--batch", str(scenes), "--out", str(tmp_path / "o"),
                 "--ray", "", "--quiet"]) == 2
    assert "--ray must be" in capsys.readouterr().err


def test_generate_batch_command_passes_the_gnet_solver(monkeypatch, tmp_path):
    import goalgrasp.batch

    seen = {}

    def stand_in(*args, **kwargs):
        seen.update(kwargs)
        return {"failed": [], "ok": 0, "scenes": 0, "new": 0, "index": "index.jsonl"}

    monkeypatch.setattr(goalgrasp.batch, "generate_batch", stand_in)
    scenes = write_scenes(tmp_path / "s.jsonl", ['{"object": "mug"}'])
    assert main(["generate", "--batch", str(scenes), "--gnet-solver", "adam", "--out",
                 str(tmp_path / "o"), "--quiet"]) == 0
    assert seen["options"]["gnet_refine_config"].solver == "adam"


def test_the_models_are_loaded_once_per_process(anny_body):
    from goalgrasp.model_cache import cached_models
    from goalgrasp.pipeline import _models

    gnet, mnet, body = cached_models("anny")
    assert cached_models("anny") == (gnet, mnet, body)
    assert _models("anny", None, None) == (gnet, mnet, body)
    assert mnet.body is body and gnet.body is body
