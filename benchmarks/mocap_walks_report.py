"""Approach walks before (hand-made gait) and after (real CMU steps): naturalness figures.

    python benchmarks/mocap_walks_report.py [--goals 2] [--distances 0.7 1.0 1.5 2.0 2.5 3.0]
        [--modes before after] [--render DIR]

Goal grasps on built-in objects (the grasp corpus's code, small search); for each goal and start
distance one sequence with ``MotionConfig(mocap_walks=False)`` and one with ``True`` from the
same start and seed. Prints per sequence: steps, alternation, stance width while walking,
smallest knee angle, walking speed, foot sliding, stance width at the grasp, the gate (run with
sliding unchecked, so a sequence that slides is still measured; the gate column applies the
2 % limit), CPU seconds; then medians and the targets' summary. ``--render`` writes a strip of 8
frames per sequence (side view).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

import goalgrasp.metrics.naturalness as nat
from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.synth.mocap_retarget import RetargetResult, retarget_points
from goalgrasp.synth.motions import MotionConfig, sample_start, synthesize_motion


def goals(body, count: int):
    from goalgrasp.objects import builtin_pool
    from goalgrasp.synth.grasp_search import GraspSearchConfig
    from goalgrasp.synth.grasps import GraspSynthConfig, ObjectCache, synthesize_scene
    from goalgrasp.synth.scenes import scene_at

    pool = builtin_pool()
    cache = ObjectCache(pool)
    cfg = GraspSynthConfig(search=GraspSearchConfig(sites=6, rolls=3, keep=3), per_scene=1)
    out = []
    for index in range(40):
        result = synthesize_scene(scene_at(pool, 3, index, body), body, cache, cfg)
        out += result.sequences[:1]
        if len(out) == count:
            break
    return out


def figures(body, seq) -> dict[str, float]:
    res = RetargetResult(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                         torch.as_tensor(seq.shape), np.zeros((seq.num_frames, 2), bool))
    points, roles, soles = retarget_points(body, res)
    return nat.naturalness_figures(points, roles, seq.fps, frame=seq.grasp_frame, lowest=soles)


def render(body, seq, path: Path) -> None:
    from goalgrasp.export.camera import look_at_camera
    from goalgrasp.export.png import image_grid, save_png
    from goalgrasp.export.render import Ground, MeshItem
    from goalgrasp.export.render import render as draw

    faces = body.faces.cpu().numpy()
    shape = torch.as_tensor(seq.shape)[None]
    with torch.no_grad():
        v_all = body(torch.as_tensor(seq.rotations), torch.as_tensor(seq.translation),
                     shape).vertices.numpy()
    travel = seq.translation[-1, :2] - seq.translation[0, :2]
    heading = np.degrees(np.arctan2(travel[1], travel[0]))
    images = []
    for t in np.linspace(0, seq.num_frames - 1, 8).astype(int):
        v = v_all[t]
        target = v.mean(0)
        target[2] = 0.9
        camera = look_at_camera(target, 3.2, heading - 90.0, 8.0, width=220, height=300)
        images.append(draw([MeshItem(v, faces, color=(0.75, 0.7, 0.65))], camera,
                           ground=Ground()))
    save_png(path, image_grid(images, cols=8, pad=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=2)
    parser.add_argument("--distances", type=float, nargs="*",
                        default=[0.7, 1.0, 1.5, 2.0, 2.5, 3.0])
    parser.add_argument("--modes", nargs="*", default=["before", "after"])
    parser.add_argument("--render", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    body = AnnyBody()
    from goalgrasp.data import resolve_object

    keys = ("steps", "alternation", "stance_width_m", "min_knee_angle_deg", "peak_knee_flexion_deg",
            "walk_speed_m_s", "foot_sliding", "stance_width_at_frame_m")
    print("| mode | goal | d m | clip | " + " | ".join(keys) + " | gate | s |")
    rows: dict[str, list[dict]] = {m: [] for m in args.modes}
    for gi, goal in enumerate(goals(body, args.goals)):
        obj = resolve_object(goal)
        for di, d in enumerate(args.distances):
            start = sample_start(goal, np.random.default_rng(100 * gi + di), distance=d)
            for mode in args.modes:
                cfg = MotionConfig(mocap_walks=mode == "after", max_sliding=float("inf"))
                t0 = time.process_time()
                res = synthesize_motion(body, goal, start, obj,
                                        np.random.default_rng(7 + 100 * gi + di), cfg)
                seconds = time.process_time() - t0
                seq = res.sequence
                passed = res.passed and res.metrics["foot_sliding"] <= 2.0
                if seq is None:
                    print(f"| {mode} | {gi} | {d} | - | gate failed: {res.reasons} |")
                    rows[mode].append({"gate": 0.0, "cpu_s": seconds, "distance": d})
                    continue
                fig = figures(body, seq)
                fig["steps"] = res.metrics["steps"]
                fig["foot_sliding"] = res.metrics["foot_sliding"]
                fig.update(gate=float(passed), cpu_s=seconds, distance=d)
                rows[mode].append(fig)
                clip = seq.meta["plan"].get("walk_clip", "")
                print(f"| {mode} | {gi} | {d} | {clip or '-'} | " + " | ".join(
                    f"{float(fig.get(k, float('nan'))):.3g}" for k in keys)
                    + f" | {passed} | {seconds:.1f} |", flush=True)
                if args.render:
                    args.render.mkdir(parents=True, exist_ok=True)
                    render(body, seq, args.render / f"{mode}_g{gi}_d{d}.png")
    for mode, part in rows.items():
        if part:
            print(f"median {mode}: " + ", ".join(
                f"{k} {np.nanmedian([float(r.get(k, np.nan)) for r in part]):.3g}"
                for k in keys))
            summary(mode, part)


def summary(mode: str, part: list[dict]) -> None:
    """The issue's targets, measured over ``part`` (one dict of figures per sequence)."""
    get = lambda k, rows=part: np.array([float(r.get(k, np.nan)) for r in rows])  # noqa: E731
    far = [r for r in part if r["distance"] >= 2.0]
    one = [r for r in part if r["distance"] >= 1.0]
    steps_ok = sum(r.get("steps", 0) >= 2 and r.get("alternation", 0) >= 1.0 for r in one)
    print(f"targets {mode} ({len(part)} sequences): gate {int(get('gate').sum())}/{len(part)}; "
          f"stance width walking median {np.nanmedian(get('stance_width_m')):.3g} m "
          f"(0.06-0.20); at the grasp p95 "
          f"{np.nanpercentile(get('stance_width_at_frame_m'), 95):.3g}"
          f" m (<= 0.35); smallest knee angle median {np.nanmedian(get('min_knee_angle_deg')):.3g}"
          f" deg (CMU ~101-106); starts >= 1 m with >= 2 clip steps and alternating "
          f"{steps_ok}/{len(one)}; speed on >= 2 m starts "
          f"{np.nanmin(get('walk_speed_m_s', far)):.3g}-{np.nanmax(get('walk_speed_m_s', far)):.3g}"
          f" m/s (0.8-1.4); CPU s per sequence median {np.median(get('cpu_s')):.3g}, "
          f"max {np.max(get('cpu_s')):.3g}")


if __name__ == "__main__":
    main()
