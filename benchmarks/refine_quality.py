"""Quality and time of ``generate()`` on a fixed set of scenes, to compare refinement changes.

    python benchmarks/refine_quality.py [--threads 1] [--seed 0] [--only 0,3]
        [--tolerance 0.01 [--full-iterations gnet,mnet]] [--gnet-solver adam|lm] [--json OUT]
    python benchmarks/refine_quality.py --compare BEFORE.json AFTER.json

Twelve fixed scenes (:data:`SCENES`: built-in objects, starts 0.8-2.8 m from the object from
several directions, table tops 0.6-1.0 m, object yaws), one motion each with the default
support (``"table"``), GNet seed ``--seed`` + the scene's index. Each motion is measured by
:func:`goalgrasp.evaluate.motion_eval.motion_metrics` (what ``goalgrasp evaluate`` reports):
``holds`` (the hold test of :func:`goalgrasp.metrics.grasp_holds`), hand penetration (mm),
the paper's foot sliding (%), body-support penetration (mm), the lowest vertex (cm), the
fastest vertex (m/s), and the wall-clock seconds of ``generate()`` and of its stages.
Prints a per-scene table and the medians (holds: count); ``--json`` writes every row;
``--compare`` prints two such files' medians side by side and the per-scene differences.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

#: (object, start distance m, start direction deg around the object, table height m, yaw deg).
SCENES: list[tuple[str, float, float, float, float]] = [
    ("mug", 0.8, 180.0, 0.75, 0.0),
    ("bottle", 1.0, 150.0, 0.6, 30.0),
    ("box", 1.2, 210.0, 0.9, -45.0),
    ("bowl", 1.4, 120.0, 0.8, 90.0),
    ("cup", 1.6, 240.0, 1.0, 10.0),
    ("wineglass", 1.8, 180.0, 0.7, -20.0),
    ("cylinder", 2.0, 90.0, 0.85, 60.0),
    ("handle", 2.2, 270.0, 0.75, 0.0),
    ("sphere", 2.4, 160.0, 0.95, 0.0),
    ("banana", 2.6, 200.0, 0.65, 120.0),
    ("mug", 2.8, 135.0, 0.9, -90.0),
    ("bottle", 1.5, 225.0, 1.0, 45.0),
]
#: motion_metrics keys reported: (key, column label, format).
FIGURES = [("holds", "holds", "{:d}"), ("penetration_mm", "hand pen mm", "{:.1f}"),
           ("foot_sliding_pct", "foot slide %", "{:.2f}"),
           ("support_penetration_mm", "support pen mm", "{:.1f}"),
           ("ground_min_cm", "lowest cm", "{:.2f}"),
           ("max_vertex_speed_m_s", "max speed m/s", "{:.2f}"),
           ("duration_s", "motion s", "{:.2f}"), ("seconds", "generate s", "{:.2f}")]
STAGES = ["cpu_s", "cpu_refine_grasps", "cpu_settle_fingers", "cpu_refine_motions",
          "cpu_plant_feet", "gnet_s", "rollout_s", "mnet_refine_s", "foot_planting_s",
          "look_at_s", "motions_s"]
#: The refinements, timed in CPU seconds (``time.process_time``: robust to a busy machine):
#: (module, function) as generate() calls them.
CPU_STAGES = [("goalgrasp.goal_grasp", "refine_grasps"), ("goalgrasp.goal_grasp", "settle_fingers"),
              ("goalgrasp.pipeline", "refine_motions"), ("goalgrasp.pipeline", "plant_feet")]


def _cpu_timers() -> dict[str, float]:
    """Wrap the refinements with CPU-second accumulators (name -> seconds, reset per scene)."""
    import importlib

    spent: dict[str, float] = {}
    for module, name in CPU_STAGES:
        mod = importlib.import_module(module)
        inner = getattr(mod, name)

        def timed(*a, _inner=inner, _name=name, **k):
            clock = time.process_time()
            out = _inner(*a, **k)
            spent[_name] = spent.get(_name, 0.0) + time.process_time() - clock
            return out

        setattr(mod, name, timed)
    return spent


def run_scenes(seed: int, only: list[int] | None = None, tolerance: float | None = None,
               full_iterations: Sequence[str] = (), gnet_solver: str | None = None
               ) -> list[dict[str, Any]]:
    """One row per scene (``only``: those indices): the scene, motion_metrics' figures,
    generate()'s wall and CPU seconds, the refinements' CPU seconds (``cpu_*``).
    ``tolerance``: the refinements' early-stopping tolerance (None: their defaults), except
    in the ``full_iterations`` ones (gnet, settle, mnet, foot), which run every step.
    ``gnet_solver``: the GNet refinement's solver ("adam" or "lm"; None: its default)."""
    from goalgrasp.body import create_body
    from goalgrasp.evaluate.motion_eval import motion_metrics
    from goalgrasp.goal_grasp import GoalGraspModel
    from goalgrasp.pipeline import generate
    from goalgrasp.rollout import MotionModel

    body = create_body("anny")
    gnet, mnet = GoalGraspModel.load(body=body), MotionModel.load(None, body=body)
    configs: dict[str, Any] = {}
    if tolerance is not None:  # early stopping, but every Adam step in ``full_iterations``
        from goalgrasp.refine.foot_contact import FootPlantConfig
        from goalgrasp.refine.gnet_refine import GNetRefineConfig
        from goalgrasp.refine.hand_contact import FingerSettleConfig
        from goalgrasp.refine.mnet_refine import MNetRefineConfig
        kinds = {"gnet": ("gnet_refine_config", GNetRefineConfig),
                 "mnet": ("refine_config", MNetRefineConfig),
                 "foot": ("plant_config", FootPlantConfig)}
        for stage in ("gnet", "settle", "mnet", "foot"):
            tol = 0.0 if stage in full_iterations else tolerance
            if stage == "settle":
                gnet.settle_config = FingerSettleConfig(tolerance=tol)
            else:
                configs[kinds[stage][0]] = kinds[stage][1](tolerance=tol)
    if gnet_solver is not None:
        import dataclasses

        from goalgrasp.refine.gnet_refine import GNetRefineConfig
        base = configs.get("gnet_refine_config", GNetRefineConfig())
        configs["gnet_refine_config"] = dataclasses.replace(base, solver=gnet_solver)
    spent = _cpu_timers()
    generate("mug", (0.0, 0.0, 0.75), start_position=(-1.0, 0.0), body=body, gnet=gnet,
             mnet=mnet, progress=False)  # warm-up
    rows = []
    for i, (name, dist, direction, height, yaw) in enumerate(SCENES):
        if only is not None and i not in only:
            continue
        a = math.radians(direction)
        start = (dist * math.cos(a), dist * math.sin(a))
        spent.clear()
        clock, cpu = time.perf_counter(), time.process_time()
        motion = generate(name, (0.0, 0.0, height), math.radians(yaw), start_position=start,
                          seed=seed + i, body=body, gnet=gnet, mnet=mnet, progress=False,
                          **configs)[0]
        seconds, cpu = time.perf_counter() - clock, time.process_time() - cpu
        row: dict[str, Any] = {"scene": i, "object": name, "distance": dist, "height": height,
                               "seconds": seconds, "cpu_s": cpu, **motion.meta["stage_seconds"],
                               **{f"cpu_{k}": v for k, v in spent.items()}}
        row.update({k: v for k, v in motion_metrics(motion, body).items()
                    if isinstance(v, bool | int | float)})
        row["holds"] = int(row["holds"])
        rows.append(row)
    return rows


def medians(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Median of every figure (``holds``: the count that hold)."""
    out: dict[str, float] = {}
    for key, _, _ in FIGURES + [(s, s, "") for s in STAGES]:
        values = [r[key] for r in rows if key in r]
        out[key] = sum(values) if key == "holds" else statistics.median(values)
    return out


def print_rows(rows: list[dict[str, Any]]) -> None:
    print("| scene | object | dist m | table m | " + " | ".join(f[1] for f in FIGURES) + " |")
    print("|---" * (4 + len(FIGURES)) + "|")
    for r in rows:
        cells = [fmt.format(r[k]) for k, _, fmt in FIGURES]
        print(f"| {r['scene']} | {r['object']} | {r['distance']:.1f} | {r['height']:.2f} | "
              + " | ".join(cells) + " |")
    med = medians(rows)
    print("| **median** (holds: count) | | | | "
          + " | ".join(fmt.format(int(med[k]) if k == "holds" else med[k])
                       for k, _, fmt in FIGURES) + " |")
    print("stage medians s: " + ", ".join(f"{s} {med[s]:.2f}" for s in STAGES))


def compare(a: dict[str, Any], b: dict[str, Any]) -> None:
    ma, mb = medians(a["rows"]), medians(b["rows"])
    print("| figure | before | after |\n|---|---:|---:|")
    for key, label, _ in FIGURES + [(s, s, "") for s in STAGES]:
        print(f"| {label} | {ma[key]:.3f} | {mb[key]:.3f} |")
    print("\nper scene (after - before):")
    print("| scene | object | " + " | ".join(f[1] for f in FIGURES) + " |")
    print("|---" * (2 + len(FIGURES)) + "|")
    for ra, rb in zip(a["rows"], b["rows"], strict=True):
        print(f"| {ra['scene']} | {ra['object']} | "
              + " | ".join(f"{rb[k] - ra[k]:+.2f}" for k, _, _ in FIGURES) + " |")


def _load(path: Path) -> dict[str, Any]:
    """One --json file, or several (comma-separated, e.g. split runs) merged by scene."""
    parts = [json.loads(Path(p).read_text()) for p in str(path).split(",")]
    rows = sorted((r for part in parts for r in part["rows"]), key=lambda r: r["scene"])
    return {**parts[0], "rows": rows}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=None, help="torch threads")
    p.add_argument("--seed", type=int, default=0, help="GNet seed of scene 0 (+ index)")
    p.add_argument("--only", default=None, help="comma-separated scene indices (default all)")
    p.add_argument("--tolerance", type=float, default=None,
                   help="early-stopping tolerance of the refinements (default: theirs)")
    p.add_argument("--full-iterations", default="",
                   help="with --tolerance: these refinements run every step anyway "
                        "(comma-separated from gnet, settle, mnet, foot)")
    p.add_argument("--gnet-solver", choices=("adam", "lm"), default=None,
                   help="the GNet refinement's solver (default: its config's)")
    p.add_argument("--json", type=Path, default=None, help="write every row here")
    p.add_argument("--compare", type=Path, nargs=2, default=None, metavar=("BEFORE", "AFTER"))
    args = p.parse_args(argv)
    if args.compare:
        compare(*(_load(f) for f in args.compare))
        return 0
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    load = os.getloadavg()
    only = None if args.only is None else [int(x) for x in args.only.split(",")]
    full = [x for x in args.full_iterations.split(",") if x]
    rows = run_scenes(args.seed, only, args.tolerance, full, args.gnet_solver)
    print(f"load average before {load[0]:.2f}, after {os.getloadavg()[0]:.2f}; "
          f"{torch.get_num_threads()} torch threads; seed {args.seed}")
    print_rows(rows)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"seed": args.seed, "load": load, "rows": rows},
                                        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
