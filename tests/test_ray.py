"""Batch generation on a local Ray cluster (issue 19): the same bytes as the local run, and a
worker killed in the middle of a run has its task rerun, leaving nothing half-written and
nothing written twice. Skipped without Ray (``pip install -e '.[ray]'``)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pytest

# Before Ray is imported: its nodes then bind the loopback address, never a network interface.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
# Workers at the test's own priority (Ray's default adds 15: starved on a busy machine).
os.environ.setdefault("RAY_worker_niceness", "0")
ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install -e '.[ray]'")

from goalgrasp.batch import INDEX_FILE, generate_batch  # noqa: E402
from goalgrasp.parallel import run_tasks  # noqa: E402
from goalgrasp.rollout import RolloutConfig  # noqa: E402

FAST = {"refine": False, "rollout_config": RolloutConfig(max_seconds=0.5)}
SCENES = [{"object": "mug", "start_position": [-0.1, 0.0], "seed": s, "formats": "npz,glb"}
          for s in range(3)] + [
    {"object": "bowl", "object_position": [0.6, 0.3, 0.75], "start_position": [-0.2, 0.2],
     "seed": 3, "formats": "npz"}]
LIMIT_S = 300  # each test's bound (the first Ray workers import torch and load the models)


@pytest.fixture(scope="module")
def cluster():
    """A two-CPU Ray cluster on this machine, on the loopback interface only."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=100 * 2**20)
    assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}
    yield
    ray.shutdown()


@pytest.fixture
def deadline():
    """Fail a test that runs past ``LIMIT_S`` (a hung cluster) instead of hanging the suite."""
    def expire(*_):
        raise TimeoutError(f"a Ray test ran past {LIMIT_S} s")

    before = signal.signal(signal.SIGALRM, expire)
    signal.alarm(LIMIT_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, before)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, anny_body):
    """The reference: the scenes made in this process."""
    out = tmp_path_factory.mktemp("local")
    report = generate_batch(SCENES, out, progress=False, options=FAST)
    assert report["ok"] == len(SCENES)
    return out


def files_of(out):
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for p in sorted(out.glob("scene_*/*"))}


def index_of(out):
    return [json.loads(line) for line in (out / INDEX_FILE).read_text().splitlines()]


def _fail_on_two(x: int) -> int:
    if x == 2:
        raise ValueError("two is refused")
    return x * x


def test_ray_tasks_give_every_result_and_the_task_own_errors(cluster, deadline):
    assert sorted(run_tasks(abs, [-3, 1, -2], ray="auto")) == [1, 2, 3]
    with pytest.raises(ValueError, match="two is refused"):
        list(run_tasks(_fail_on_two, [1, 2, 3], ray="auto"))


def test_ray_batch_writes_the_same_bytes_as_the_local_run(cluster, deadline, local_run,
                                                           tmp_path):
    report = generate_batch(SCENES[:3], tmp_path, progress=False, options=FAST, ray="auto")
    assert report["ok"] == 3
    ray_files, local_files = files_of(tmp_path), files_of(local_run)
    assert sorted(ray_files) == [k for k in sorted(local_files) if "scene_000004" not in k]
    for name, data in ray_files.items():
        assert data == local_files[name], f"{name} differs between Ray and the local run"
    pids = {r["pid"] for r in index_of(tmp_path)}
    assert os.getpid() not in pids  # made by the cluster's workers


def test_a_killed_worker_has_its_scene_made_again_once(cluster, deadline, local_run, tmp_path):
    result: dict = {}
    run = threading.Thread(target=lambda: result.update(generate_batch(
        SCENES, tmp_path, progress=False, options=FAST, ray="auto")))
    run.start()
    killed = None
    while run.is_alive() and killed is None:  # a worker writing a scene: kill it there
        for stage in tmp_path.glob(".scene_*.tmp"):
            killed = int(stage.name.split(".")[2])
            os.kill(killed, signal.SIGKILL)
            break
        time.sleep(0.005)
    run.join(LIMIT_S)
    assert killed is not None, "no worker was caught in the middle of a scene"
    assert result["ok"] == len(SCENES) and result["failed"] == []
    assert not list(tmp_path.glob(".*")), "a half-written folder was left"
    records = index_of(tmp_path)
    assert sorted(r["name"] for r in records) == [f"scene_{i:06d}" for i in range(1, 5)]
    assert killed not in {r["pid"] for r in records}  # its scene was made by another worker
    assert files_of(tmp_path) == files_of(local_run)


TIMINGS = {"metrics_s", "seconds_per_motion", "gnet_s", "rollout_s", "mnet_refine_s",
           "foot_planting_s", "look_at_s", "motions_s"}


def test_evaluate_on_ray_measures_what_the_local_run_measures(cluster, deadline, tmp_path):
    import torch

    from goalgrasp.evaluate.run import EvaluateConfig, run_evaluation

    def rows(**backend):
        cfg = EvaluateConfig(out=tmp_path / str(backend), objects="mug", heights=(0.8,),
                             distances=(0.5, 1.5), refine=False, grid_max=0, progress=False,
                             **backend)
        return [{k: v for k, v in r.items() if k not in TIMINGS}
                for r in run_evaluation(cfg)["rows"]]

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the workers' arithmetic
    try:
        local = rows()
    finally:
        torch.set_num_threads(threads)
    assert local and rows(ray="auto") == local


def test_the_grasp_corpus_on_ray_is_the_local_corpus(cluster, deadline, anny_body, tmp_path):
    from goalgrasp.synth.corpus_grasps import run_grasp_corpus
    from goalgrasp.synth.grasp_search import GraspSearchConfig
    from goalgrasp.synth.grasps import GraspSynthConfig
    from goalgrasp.synth.wholebody import WholeBodyConfig

    fast = GraspSynthConfig(search=GraspSearchConfig(sites=6, rolls=3, keep=3),
                            wholebody=WholeBodyConfig(iterations=250, lr=0.05))

    def corpus(out, **backend):
        report = run_grasp_corpus("builtin", 1, out, seed=5, per_scene=1, progress=False,
                                  config=fast, scenes_per_batch=1, **backend)
        assert report["scenes"] == 1
        return {p.relative_to(out).as_posix(): p.read_bytes()
                for p in sorted((out / "grasps").rglob("*.npz"))}

    local = corpus(tmp_path / "local", workers=1)
    assert corpus(tmp_path / "ray", ray="auto") == local
