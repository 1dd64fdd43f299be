"""Ray's overhead on `generate --batch`, and the figures per scene that project a cluster.

    nice -n 15 python benchmarks/bench_ray.py                 # 20 scenes, 2 workers, fast
    nice -n 15 python benchmarks/bench_ray.py --full          # the default generate settings

Runs the same scenes twice on this machine: local processes (``--workers``), then tasks on a
local Ray cluster of as many CPUs (started here, loopback only), and checks that both runs
wrote the same bytes; then once more on the same, warm cluster. Prints the wall times, Ray's
overhead (its wall time over the local one, minus 1; the cluster's start is reported apart, a
real cluster runs for many jobs), the seconds each worker spent inside its scenes, the
CPU seconds and bytes per scene, and the throughput they project for a cluster of
``--nodes`` nodes of ``--cores`` cores (docs/cluster.md). The default settings are the tests'
fast ones (no refinement, roll-outs of at most 2 s): ``--full`` measures real scenes.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def scenes(count: int, seed: int = 0) -> list[dict]:
    """``count`` varied scenes: built-in objects on table-height spots, starts 0.8-1.6 m away."""
    rng = np.random.default_rng(seed)
    names = ["mug", "bowl", "mug", "bowl"]
    out = []
    for i in range(count):
        x, y, z = 0.6, float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.7, 0.9))
        angle, distance = float(rng.uniform(-0.5, 0.5)), float(rng.uniform(0.8, 1.6))
        out.append({"object": names[i % len(names)], "object_position": [x, y, z],
                    "object_yaw": float(rng.uniform(0, 360)), "seed": i,
                    "start_position": [x - distance * np.cos(angle),
                                       y - distance * np.sin(angle)]})
    return out


def files_of(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.glob("scene_*/*"))}


def index_of(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "index.jsonl").read_text().splitlines()]


def busy(out: Path) -> list[float]:
    """Seconds each worker process spent inside its scenes (the rest of the run's wall time
    is its start, the models' loading and waiting)."""
    per: dict[int, float] = {}
    for r in index_of(out):
        per[r["pid"]] = per.get(r["pid"], 0.0) + r["wall_s"]
    return sorted(round(v, 1) for v in per.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--formats", default="npz,glb,html")
    parser.add_argument("--full", action="store_true", help="the default generate settings")
    parser.add_argument("--nodes", type=int, default=100)
    parser.add_argument("--cores", type=int, default=16, help="cores per node of the cluster")
    parser.add_argument("--out", type=Path, default=None, help="default: a temporary folder")
    args = parser.parse_args()

    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # loopback only
    os.environ.setdefault("RAY_worker_niceness", "0")  # the local workers' priority (Ray: +15)
    import ray

    from goalgrasp.batch import generate_batch
    from goalgrasp.rollout import RolloutConfig

    options = {} if args.full else {"refine": False,
                                    "rollout_config": RolloutConfig(max_seconds=2.0)}
    work = scenes(args.scenes)
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_ray_"))
    common = dict(defaults={"formats": args.formats}, progress=False, options=options)

    clock = time.perf_counter()
    local = generate_batch(work, root / "local", workers=args.workers, **common)
    local_wall = time.perf_counter() - clock

    clock = time.perf_counter()
    ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False,
             object_store_memory=200 * 2**20)
    start_wall = time.perf_counter() - clock
    clock = time.perf_counter()
    on_ray = generate_batch(work, root / "ray", ray="auto", **common)
    ray_wall = time.perf_counter() - clock
    # Again on the same cluster: its workers have imported torch and goalgrasp already (a
    # cluster that runs job after job); each loads the models once more for the new run.
    clock = time.perf_counter()
    generate_batch(work, root / "ray_warm", ray="auto", **common)
    warm_wall = time.perf_counter() - clock
    ray.shutdown()

    assert local["ok"] == on_ray["ok"], (local, on_ray)
    same = (files_of(root / "local") == files_of(root / "ray")
            == files_of(root / "ray_warm"))
    records = [r for r in index_of(root / "local") if r["status"] == "ok"]
    ray_records = [r for r in index_of(root / "ray") if r["status"] == "ok"]
    cpu = float(np.mean([r["cpu_s"] for r in records]))
    ray_cpu = float(np.mean([r["cpu_s"] for r in ray_records]))
    size = float(np.mean([r["bytes"] for r in records]))
    frames = float(np.mean([sum(r["frames"]) for r in records]))
    cores = args.nodes * args.cores
    per_hour = cores * 3600.0 / cpu
    figures = {
        "scenes": args.scenes, "ok": local["ok"], "workers": args.workers,
        "settings": "full" if args.full else "fast (no refinement, roll-outs <= 2 s)",
        "formats": args.formats, "same_bytes": same,
        "local_wall_s": round(local_wall, 2), "ray_wall_s": round(ray_wall, 2),
        "ray_cluster_start_s": round(start_wall, 2),
        "ray_overhead_pct": round(100 * (ray_wall / local_wall - 1), 1),
        "ray_warm_wall_s": round(warm_wall, 2),
        "ray_warm_overhead_pct": round(100 * (warm_wall / local_wall - 1), 1),
        "busy_s_per_worker": {run: busy(root / run) for run in ("local", "ray", "ray_warm")},
        "cpu_s_per_scene_local": round(cpu, 3), "cpu_s_per_scene_ray": round(ray_cpu, 3),
        "bytes_per_scene": int(size), "frames_per_scene": round(frames, 1),
        "projection": {"nodes": args.nodes, "cores_per_node": args.cores,
                       "scenes_per_hour": int(per_hour),
                       "write_MB_per_s": round(per_hour * size / 3600 / 1e6, 1)},
        "worker_max_rss_MB": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
                                   / 1024, 1),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }
    print(json.dumps(figures, indent=1))
    print(f"\nlocal {local_wall:.1f} s, Ray {ray_wall:.1f} s (+{start_wall:.1f} s cluster start): "
          f"overhead {figures['ray_overhead_pct']:+.1f} %, warm cluster {warm_wall:.1f} s "
          f"({figures['ray_warm_overhead_pct']:+.1f} %); {cpu:.2f} CPU s and "
          f"{size / 1e6:.2f} MB per scene; same bytes: {same}; a {args.nodes}-node cluster of "
          f"{args.cores} cores: {int(per_hour)} scenes/hour, "
          f"{figures['projection']['write_MB_per_s']} MB/s to storage")


if __name__ == "__main__":
    main()
