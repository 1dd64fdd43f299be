"""Per-stage speed of the whole pipeline at batch 1 and 16, against the body-model limit.

    python benchmarks/bench_stages.py [--repeats 5] [--threads N] [--quick] [--json OUT]
        [--object mug] [--distance 1.5] [--height 0.75] [--out DIR]

Scene: one object (default the built-in ``mug``) standing at the origin on a ``--height`` m
table, the default Anny body starting ``--distance`` m away on its -x side, facing it.
Batch B is ``generate(..., samples=B)``: B GNet samples of the same scene (same seed every
repeat, so every repeat does the same work). After one warm-up call at batch 1, each repeat
times, with ``time.perf_counter``:

* ``generate()`` end to end, and its stages as it records them in
  ``motion.meta["stage_seconds"]`` (GNet with refinement, MNet roll-out, grounding and MNet
  refinement, foot planting, head look-at, building the :class:`~goalgrasp.motion.Motion`
  objects, i.e. full-mesh skinning); what is left of the end-to-end time is "other" (start
  pose, goal context);
* GNet's forward alone (``GoalGraspModel.sample(..., refine=False)``, same call); the GNet
  refinement is the repeat's GNet time minus this forward (paired per repeat);
* export of one motion of the batch (npz, glb, bvh, html viewer) and its mp4 render at
  640x480 (exports are per motion; their share is of the end-to-end time per motion);
* the limit: one batched body-model forward (full mesh, no grad) over all output frames of
  the batch (batch 1: the motion's T frames; batch B: all sum(T) frames).

Prints the machine (CPU count, torch version and threads, load average: the figures are
wall-clock, so a busy machine slows them), a Markdown table of medians (and minima) per
stage, motions per second, end-to-end / limit, and the target check: at most 2 s for one
motion of about 3 s (DESIGN). ``--quick``: 1 repeat, batch 1 and 4. ``--json OUT`` writes
every figure (each repeat's values included).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalgrasp.body import BodyModel, create_body
from goalgrasp.export.bvh import write_bvh
from goalgrasp.export.gltf import write_glb
from goalgrasp.export.video import find_ffmpeg, write_video
from goalgrasp.export.viewer import write_viewer
from goalgrasp.goal_grasp import GoalGraspModel
from goalgrasp.motion import Motion, save_motion
from goalgrasp.objects import ObjectMesh
from goalgrasp.objects.catalogue import load_source
from goalgrasp.pipeline import generate
from goalgrasp.rollout import MotionModel

#: End-to-end target (DESIGN): seconds for one motion of about :data:`TARGET_MOTION_S`.
TARGET_S, TARGET_MOTION_S = 2.0, 3.0
#: Render size of the mp4 preview (width, height), pixels.
RENDER_SIZE = (640, 480)
#: generate()'s stage timers, in pipeline order: (meta key, row label).
PIPELINE_STAGES = [("rollout_s", "MNet roll-out"),
                   ("mnet_refine_s", "grounding + MNet refinement"),
                   ("foot_planting_s", "foot planting"), ("look_at_s", "head look-at"),
                   ("motions_s", "Motion objects (full-mesh skinning)")]
#: Per-motion exports: (key, row label).
EXPORTS = [("npz", "export npz"), ("glb", "export glb"), ("bvh", "export bvh"),
           ("html", "export html viewer"), ("mp4", "render mp4 640x480")]


def _stats(values: list[float]) -> dict[str, Any]:
    return {"median": statistics.median(values), "min": min(values), "values": values}


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def machine_facts() -> dict[str, Any]:
    """CPU count, torch version and threads, load averages (1, 5, 15 min)."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(), "load_average": list(load)}


def export_times(motion: Motion, body: BodyModel, folder: Path) -> dict[str, float]:
    """Seconds to write ``motion`` in each format of :data:`EXPORTS` into ``folder``."""
    writers: dict[str, Callable[[], Any]] = {
        "npz": lambda: save_motion(folder / "motion.npz", motion),
        "glb": lambda: write_glb(folder / "motion.glb", motion, body),
        "bvh": lambda: write_bvh(folder / "motion.bvh", motion, body),
        "html": lambda: write_viewer(folder / "motion.html", motion),
        "mp4": lambda: write_video(folder / "motion.mp4", motion, size=RENDER_SIZE,
                                   progress=False),
    }
    return {key: _timed(fn)[1] for key, fn in writers.items()}


def limit_seconds(body: BodyModel, motions: list[Motion]) -> float:
    """Seconds of one full-mesh body-model forward (no grad) over every frame of ``motions``
    (one shape, as ``generate()`` gives all samples the same body)."""
    rot = torch.as_tensor(np.concatenate([m.rotations for m in motions]), dtype=body.dtype)
    trans = torch.as_tensor(np.concatenate([m.translation for m in motions]), dtype=body.dtype)
    shape = torch.as_tensor(motions[0].shape, dtype=body.dtype).reshape(1, -1)
    with torch.no_grad():
        return _timed(lambda: body(rot, trans, shape))[1]


def bench_batch(batch: int, repeats: int, gnet: GoalGraspModel, mnet: MotionModel,
                body: BodyModel, obj: ObjectMesh, position: tuple[float, float, float],
                start: tuple[float, float], folder: Path) -> dict[str, Any]:
    """Every figure of one batch size (seconds per call unless said), ``repeats`` times."""
    runs: dict[str, list[float]] = {}

    def add(key: str, seconds: float) -> None:
        runs.setdefault(key, []).append(seconds)

    for _ in range(repeats):
        motions, e2e = _timed(lambda: generate(obj, position, start_position=start,
                                               samples=batch, body=body, gnet=gnet, mnet=mnet,
                                               progress=False))
        stages = motions[0].meta["stage_seconds"]
        _, forward = _timed(lambda: gnet.sample(obj, position, start_position=start, n=batch,
                                                refine=False))
        add("end_to_end", e2e)
        add("gnet_forward", forward)
        add("gnet_refine", stages["gnet_s"] - forward)
        for key, _label in PIPELINE_STAGES:
            add(key, stages.get(key, 0.0))
        add("other", e2e - sum(stages.values()))
        for key, seconds in export_times(motions[0], body, folder).items():
            add(key, seconds)
        add("limit", limit_seconds(body, motions))
    frames = [m.num_frames for m in motions]
    out: dict[str, Any] = {"batch": batch, "frames": frames,
                           "duration_s": [f / mnet.fps for f in frames],
                           "exported_frames": frames[0],
                           "stages": {k: _stats(v) for k, v in runs.items()}}
    e2e = out["stages"]["end_to_end"]["median"]
    out["motions_per_s"] = batch / e2e
    out["s_per_motion"] = e2e / batch
    out["end_to_end_over_limit"] = e2e / out["stages"]["limit"]["median"]
    out["render_ms_per_frame"] = 1e3 * out["stages"]["mp4"]["median"] / frames[0]
    return out


def _rows() -> list[tuple[str, str, bool]]:
    """(key, label, per-motion export) in table order."""
    rows = [("gnet_forward", "GNet forward", False), ("gnet_refine", "GNet refinement", False)]
    rows += [(k, label, False) for k, label in PIPELINE_STAGES]
    rows += [("other", "other (start pose, goal context)", False),
             ("end_to_end", "**generate() end to end**", False)]
    rows += [(k, f"{label} (1 motion)", True) for k, label in EXPORTS]
    rows.append(("limit", "limit: 1 body forward, all frames", False))
    return rows


def table(small: dict[str, Any], large: dict[str, Any]) -> str:
    """Markdown table: medians (minima) per stage at both batch sizes, per motion at the large
    one, and the share of the end-to-end time (exports: of the end-to-end time per motion,
    marked +, as they come after generate())."""
    b = large["batch"]

    def cell(res: dict[str, Any], key: str) -> str:
        s = res["stages"][key]
        return f"{s['median']:.3f} ({s['min']:.3f})"

    def share(res: dict[str, Any], key: str, export: bool) -> str:
        e2e = res["stages"]["end_to_end"]["median"] / (res["batch"] if export else 1)
        return f"{'+' if export else ''}{100 * res['stages'][key]['median'] / e2e:.1f}%"

    lines = [f"| stage | batch {small['batch']} median (min) s | batch {b} median (min) s "
             f"| per motion at {b} s | share of end-to-end (b{small['batch']} / b{b}) |",
             "|---|---:|---:|---:|---:|"]
    for key, label, export in _rows():
        per = large["stages"][key]["median"] / (1 if export else b)
        lines.append(f"| {label} | {cell(small, key)} | {cell(large, key)} | {per:.3f} "
                     f"| {share(small, key, export)} / {share(large, key, export)} |")
    return "\n".join(lines)


def summary(small: dict[str, Any], large: dict[str, Any]) -> list[str]:
    """The ratio lines and the target check."""
    lines = []
    for res in (small, large):
        st = res["stages"]
        lines.append(
            f"batch {res['batch']:2d}: {res['motions_per_s']:.3f} motions/s, "
            f"{res['s_per_motion']:.2f} s/motion; frames {res['frames']} "
            f"(mean {np.mean(res['duration_s']):.2f} s of motion); end-to-end / limit = "
            f"{st['end_to_end']['median']:.2f} s / {st['limit']['median']:.3f} s = "
            f"{res['end_to_end_over_limit']:.0f}x ({sum(res['frames'])} frames); render "
            f"{res['render_ms_per_frame']:.0f} ms/frame at {RENDER_SIZE[0]}x{RENDER_SIZE[1]}")
    gain = small["s_per_motion"] / large["s_per_motion"]
    lines.append(f"batching gain (s/motion, batch {small['batch']} / batch {large['batch']}): "
                 f"{gain:.2f}x")
    e2e, duration = small["stages"]["end_to_end"]["median"], small["duration_s"][0]
    verdict = ("target met" if e2e <= TARGET_S else f"missed by {e2e - TARGET_S:.2f} s")
    scaled = e2e * TARGET_MOTION_S / duration
    lines.append(f"target <= {TARGET_S:.0f} s for one ~{TARGET_MOTION_S:.0f} s motion: "
                 f"{e2e:.2f} s for one {duration:.2f} s motion ({scaled:.2f} s scaled to "
                 f"{TARGET_MOTION_S:.0f} s of motion): {verdict}")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed repeats per batch size")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.add_argument("--quick", action="store_true", help="1 repeat, batch 1 and 4")
    p.add_argument("--json", type=Path, default=None, help="write every figure here")
    p.add_argument("--object", default="mug", help="built-in name or mesh path")
    p.add_argument("--distance", type=float, default=1.5, help="start distance, meters")
    p.add_argument("--height", type=float, default=0.75, help="table height, meters")
    p.add_argument("--out", type=Path, default=None, help="keep the exported files here")
    args = p.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    repeats, batches = (1, (1, 4)) if args.quick else (max(1, args.repeats), (1, 16))
    facts = machine_facts()
    print(f"machine: {facts['cpu_count']} CPUs ({facts['processor']}), python {facts['python']},"
          f" torch {facts['torch']}, {facts['torch_threads']} torch threads; load average "
          + " / ".join(f"{x:.2f}" for x in facts["load_average"]) + " (1 / 5 / 15 min)")
    body = create_body("anny")
    gnet, mnet = GoalGraspModel.load(body=body), MotionModel.load(None, body=body)
    obj = load_source(args.object)
    position, start = (0.0, 0.0, args.height), (-args.distance, 0.0)
    print(f"scene: {obj.name} at {position}, start {start} facing it; {repeats} repeat(s), "
          f"batches {batches}; ffmpeg {'found' if find_ffmpeg() else 'missing (PNG frames)'}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.out or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        _, warm = _timed(lambda: bench_batch(1, 1, gnet, mnet, body, obj, position, start,
                                             folder))
        print(f"warm-up (batch 1, every stage once): {warm:.1f} s")
        results = [bench_batch(b, repeats, gnet, mnet, body, obj, position, start, folder)
                   for b in batches]
    facts_after = machine_facts()["load_average"]
    small, large = results
    print()
    print(table(small, large))
    print()
    for line in summary(small, large):
        print(line)
    print("load average after: " + " / ".join(f"{x:.2f}" for x in facts_after))
    if args.json:
        payload = {"machine": facts, "load_average_after": facts_after,
                   "scene": {"object": obj.name, "position": position, "start": start},
                   "repeats": repeats, "target_s": TARGET_S, "target_motion_s": TARGET_MOTION_S,
                   "batches": {str(r["batch"]): r for r in results}}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
