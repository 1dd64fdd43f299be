"""Retargeting Anny -> SMPL-X (issue 18): joint errors, grasps, penetration, sliding, speed.

    python benchmarks/retarget_smplx.py [--smplx-model PATH] [--betas B ...] [--scenarios 12]
        [--objects builtin] [--cache DIR] [--cached-only] [--threads 1] [--render DIR] [--json OUT]

The SMPL-X body is the user's model file, or (default) the synthetic one of
``goalgrasp.body.smplx_synthetic`` (no licensed file needed). Anny's shape is fitted to its
proportions once; then for ``--scenarios`` evaluation scenarios (``goalgrasp.evaluate.
scenarios``: built-in objects on tables, starts 0.5-3 m away, spread over the objects) the
shipped networks generate one Anny motion each (kept in ``--cache`` so reruns only retarget),
which is retargeted onto SMPL-X (``goalgrasp.retarget.retarget_motion``) and both motions are
measured with ``goalgrasp.evaluate.motion_eval.motion_metrics``.

Printed per scenario and summarised: the mean joint errors after the fit (body and fingers,
against the targets, i.e. Anny's motion on SMPL-X's proportions, and against the Anny joints
themselves), whether the grasp holds on each body, the hand penetration (mm), foot sliding
(the paper's metric, %) on each body, and the retargeting time as CPU seconds per second of
motion (``time.process_time`` with ``--threads`` torch threads; on a shared machine wall
time is noisier and is printed beside it). ``--render DIR`` writes a PNG strip of six frames
of the first scenario: Anny on the top row, SMPL-X below.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.body.smplx import SMPLXBody
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.evaluate.scenarios import list_objects, make_scenarios
from goalgrasp.motion import load_motion, save_motion
from goalgrasp.pipeline import generate
from goalgrasp.retarget import fit_anny_shape, retarget_motion


def render_strip(anny_motion, smplx_motion, path: Path) -> None:
    from goalgrasp.export.camera import look_at_camera
    from goalgrasp.export.png import image_grid, save_png
    from goalgrasp.export.render import Ground, MeshItem, render

    frames = np.linspace(0, anny_motion.num_frames - 1, 6).astype(int)
    images = []
    for m, colour in ((anny_motion, (0.75, 0.7, 0.65)), (smplx_motion, (0.55, 0.65, 0.8))):
        for t in frames:
            v = m.vertices[t]
            target = 0.5 * (v.mean(0) + m.object_vertices.mean(0))
            target[2] = 0.9
            camera = look_at_camera(target, 3.2, -60.0, 12.0, width=320, height=400)
            items = [MeshItem(v, m.faces, color=colour),
                     MeshItem(m.object_vertices, m.object_faces, color=(0.8, 0.3, 0.25))]
            if len(m.support_faces):
                items.append(MeshItem(m.support_vertices, m.support_faces,
                                      color=(0.6, 0.5, 0.4)))
            images.append(render(items, camera, ground=Ground()))
    save_png(path, image_grid(images, cols=len(frames), pad=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smplx-model", type=Path, default=None)
    parser.add_argument("--betas", type=float, nargs="+", default=None)
    parser.add_argument("--scenarios", type=int, default=12)
    parser.add_argument("--objects", default="builtin")
    parser.add_argument("--cache", type=Path, default=Path("retarget_smplx_cache"))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--cached-only", action="store_true",
                        help="only the scenarios whose Anny motion is in --cache")
    parser.add_argument("--render", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model = args.smplx_model or write_synthetic_smplx(Path(tempfile.mkdtemp()))
    betas = None if args.betas is None else torch.tensor(args.betas)
    smplx = SMPLXBody(model, num_betas=10 if betas is None else len(betas))
    betas = smplx.default_shape()[0] if betas is None else betas.to(smplx.dtype)
    anny = AnnyBody()
    shape = fit_anny_shape(anny, smplx, betas)
    objects, _ = list_objects(args.objects)
    pool = make_scenarios(objects, seed=0)
    step = max(1, len(pool) // max(args.scenarios, 1))
    scenarios = pool[::step][: args.scenarios]
    args.cache.mkdir(parents=True, exist_ok=True)
    print(f"SMPL-X {Path(model).name} ({smplx.num_vertices} vertices); Anny shape "
          f"{[round(float(x), 3) for x in shape]}; {len(scenarios)} scenarios")
    header = ("scenario", "body cm", "body raw", "fing cm", "fing raw", "holds A/S", "pen mm",
              "slide A", "slide S", "cpu s/s", "wall s/s")
    print(" | ".join(header))
    rows = []
    for sc in scenarios:
        key = f"{sc.id.replace('#', '_')}-{'_'.join(f'{x:.3f}' for x in shape.tolist())}.npz"
        path = args.cache / key
        if path.is_file():
            motion = load_motion(path)
        elif args.cached_only:
            continue
        else:
            motion = generate(objects[[o.key for o in objects].index(sc.object_key)].mesh,
                              sc.object_position, sc.object_yaw, shape=shape,
                              start_position=sc.start_position, start_heading=sc.start_heading,
                              seed=sc.seed, body=anny, progress=False)[0]
            save_motion(path, motion)
        cpu, wall = time.process_time(), time.perf_counter()
        result = retarget_motion(motion, smplx, betas, anny=anny)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        a, s = motion_metrics(motion, anny), motion_metrics(result.motion, smplx)
        r = result.report
        row = {"scenario": sc.id, **{k: v for k, v in r.items() if k.startswith(("fit", "final"))},
               "holds_anny": a["holds"], "holds_smplx": s["holds"],
               "penetration_mm_anny": a["penetration_mm"], "penetration_mm": s["penetration_mm"],
               "sliding_anny_pct": a["foot_sliding_pct"],
               "sliding_smplx_pct": s["foot_sliding_pct"],
               "cpu_s_per_s": cpu / motion.duration, "wall_s_per_s": wall / motion.duration,
               "stage_seconds": r["stage_seconds"]}
        rows.append(row)
        print(f"{sc.id} | {row['fit_body_target_cm']:.2f} | {row['fit_body_anny_cm']:.1f} | "
              f"{row['fit_fingers_target_cm']:.2f} | {row['fit_fingers_anny_cm']:.1f} | "
              f"{int(a['holds'])}/{int(s['holds'])} | {s['penetration_mm']:.1f} | "
              f"{a['foot_sliding_pct']:.1f} | {s['foot_sliding_pct']:.1f} | "
              f"{row['cpu_s_per_s']:.2f} | {row['wall_s_per_s']:.2f}", flush=True)
        if args.render and len(rows) == 1:
            args.render.mkdir(parents=True, exist_ok=True)
            render_strip(motion, result.motion, args.render / f"{key[:-4]}.png")

    def mean(k):
        return float(np.mean([r[k] for r in rows]))

    summary = {
        "scenarios": len(rows),
        "body_joint_error_cm": mean("fit_body_target_cm"),
        "finger_joint_error_cm": mean("fit_fingers_target_cm"),
        "body_joint_error_raw_cm": mean("fit_body_anny_cm"),
        "finger_joint_error_raw_cm": mean("fit_fingers_anny_cm"),
        "holds_anny_pct": 100 * mean("holds_anny"), "holds_smplx_pct": 100 * mean("holds_smplx"),
        "holds_kept_pct": 100 * float(np.mean([r["holds_smplx"] for r in rows
                                               if r["holds_anny"]] or [np.nan])),
        "penetration_median_mm": float(np.median([r["penetration_mm"] for r in rows])),
        "sliding_anny_pct": mean("sliding_anny_pct"),
        "sliding_smplx_pct": mean("sliding_smplx_pct"),
        "cpu_s_per_s_median": float(np.median([r["cpu_s_per_s"] for r in rows])),
        "wall_s_per_s_median": float(np.median([r["wall_s_per_s"] for r in rows])),
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
