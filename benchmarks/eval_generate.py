"""End-to-end evaluation of ``generate()`` on validation objects and starts it never saw.

    python benchmarks/eval_generate.py --grasps corpus/grasps [--objects 20] [--mnet CKPT]
                                       [--gso-dir ../shared/data/objects/gso] [--out FILE.json]

For the first ``--objects`` validation grasps of a grasp corpus (one per object: its mesh and
its placement on its table), one motion is generated from a start 0.5-1.5 m from the object
and one from 1.5-3 m (facing it within +-10 deg; seeded), and measured with
``goalgrasp.evaluate.motion_eval.motion_metrics``. Prints, per distance band: the share of
final grasps that hold, median foot sliding, lowest vertex, median hand penetration at the
grasp, median head error over the last second, the steps taken and the fastest vertex.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from goalgrasp.data.sequence import load_sequence, resolve_object
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.pipeline import generate

BANDS = ((0.5, 1.5), (1.5, 3.0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", type=Path, required=True)
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--mnet", default=None)
    parser.add_argument("--gso-dir", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    files = sorted((args.grasps / "grasps" / "validation").glob("*.npz"))
    picked, seen = [], set()
    for f in files:
        seq = load_sequence(f)
        if seq.object_name not in seen:
            seen.add(seq.object_name)
            picked.append(seq)
        if len(picked) == args.objects:
            break
    rng = np.random.default_rng(args.seed)
    rows = []
    started = time.perf_counter()
    for seq in picked:
        obj = resolve_object(seq, gso_dir=args.gso_dir)
        pose = seq.object_pose[seq.grasp_frame]
        yaw = math.atan2(pose[1, 0], pose[0, 0])
        # Approach from the side the corpus grasp came from (the table's open side).
        centre = pose[:3, 3]
        back = seq.translation[seq.grasp_frame, :2] - centre[:2]
        base = math.atan2(back[1], back[0])
        for lo, hi in BANDS:
            d = rng.uniform(lo, hi)
            angle = base + math.radians(rng.uniform(-20, 20))
            start = centre[:2] + d * np.array([math.cos(angle), math.sin(angle)])
            heading = math.atan2(-math.sin(angle), -math.cos(angle)) + math.radians(
                rng.uniform(-10, 10))
            t = time.perf_counter()
            motion = generate(obj, pose[:3, 3], yaw, shape=seq.shape, start_position=start,
                              start_heading=heading, samples=1, seed=args.seed,
                              mnet=args.mnet, progress=False)[0]
            m = motion_metrics(motion)
            m.update(band=f"{lo}-{hi} m", object=seq.object_name,
                     seconds=time.perf_counter() - t)
            rows.append(m)
            print(f"{seq.object_name[:28]:28s} d={d:.2f} holds={m['holds']} "
                  f"slide={m['foot_sliding_pct']:.1f}% steps={m['n_steps']} "
                  f"pen={m['penetration_mm']:.1f}mm head={m['head_error_last_s_deg']:.1f} "
                  f"reached={m.get('reached')} {m['seconds']:.1f}s", flush=True)
    print(f"\n{len(rows)} motions in {time.perf_counter() - started:.0f} s")
    print("| start distance | motions | grasp holds | reached by MNet alone | foot sliding, "
          "median | lowest vertex, min | hand penetration, median | head error last 1 s, "
          "median | steps, median | fastest vertex |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for lo, hi in BANDS:
        band = [r for r in rows if r["band"] == f"{lo}-{hi} m"]
        med = lambda k, band=band: float(np.median([r[k] for r in band]))  # noqa: E731
        print(f"| {lo}-{hi} m | {len(band)} | {100 * np.mean([r['holds'] for r in band]):.0f} % "
              f"| {100 * np.mean([bool(r.get('reached')) for r in band]):.0f} % "
              f"| {med('foot_sliding_pct'):.1f} % | {min(r['ground_min_cm'] for r in band):.1f} cm "
              f"| {med('penetration_mm'):.1f} mm | {med('head_error_last_s_deg'):.1f}° "
              f"| {med('n_steps'):.0f} | {max(r['max_vertex_speed_m_s'] for r in band):.1f} m/s |")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
