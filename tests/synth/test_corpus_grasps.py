"""The grasp-corpus command: files, report, determinism and resumption after an interruption."""

import json

import pytest

from goalgrasp.data import load_sequence
from goalgrasp.synth.corpus_grasps import object_pool, run_grasp_corpus
from goalgrasp.synth.grasp_search import GraspSearchConfig
from goalgrasp.synth.grasps import GraspSynthConfig
from goalgrasp.synth.wholebody import WholeBodyConfig

FAST = GraspSynthConfig(search=GraspSearchConfig(sites=6, rolls=3, keep=3),
                        wholebody=WholeBodyConfig(iterations=250, lr=0.05))


def _run(out, n, **kw):
    return run_grasp_corpus("builtin", n, out, seed=5, workers=1, per_scene=1,
                            progress=False, config=FAST, scenes_per_batch=2, **kw)


def test_corpus_is_resumable_and_deterministic(anny_body, tmp_path):
    first = tmp_path / "a"
    report = _run(first, 3)
    assert report["scenes"] == 3
    assert (first / "report" / "report.md").exists() and (first / "config.json").exists()
    files = sorted((first / "grasps").rglob("*.npz"))
    assert len(files) == report["accepted"]
    for f in files:
        seq = load_sequence(f)
        assert seq.num_frames == 1 and seq.meta["metrics"]["holds"]
    # Interrupt: scene 1's record vanished (the run was killed before it finished); its
    # batch (scenes 0 and 1) is solved again and gives the same bytes.
    (first / "scenes" / "scene_000001.json").unlink()
    kept = {f.name: f.read_bytes() for f in files}
    report = _run(first, 3)
    assert report["scenes"] == 3 and report["this_run"]["new_scenes"] == 1
    again = {f.name: f.read_bytes() for f in (first / "grasps").rglob("*.npz")}
    assert all(again[name] == data for name, data in kept.items())  # same bytes: deterministic
    record = json.loads((first / "scenes" / "scene_000001.json").read_text())
    assert record["index"] == 1


def test_resume_with_other_settings_is_refused(anny_body, tmp_path):
    _run(tmp_path, 1)
    with pytest.raises(ValueError, match="other settings"):
        run_grasp_corpus("builtin", 1, tmp_path, seed=6, workers=1, per_scene=1,
                         progress=False, config=FAST)


def test_object_pool_errors(tmp_path):
    with pytest.raises(ValueError, match="neither 'builtin' nor a folder"):
        object_pool(str(tmp_path / "missing"))
    with pytest.raises(ValueError, match="no mesh files"):
        object_pool(str(tmp_path))
    assert len(object_pool("builtin")) >= 8
