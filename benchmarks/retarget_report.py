"""Retargeting report: every CMU walk (Daz-friendly BVH) onto Anny, three body shapes.

    python benchmarks/retarget_report.py [--bvh ../shared/data/mocap/cmu_bvh] [--clips 02_01 ...]
        [--threads 1] [--render DIR] [--render-clip 07_01]

For each walk of ``index.json`` (description containing "walk") and each shape (the default
Anny, a tall man of 1.95 m and a short woman of 1.55 m: the height phenotype solved by
bisection on ``body.heights``), it retargets the clip (``goalgrasp.synth.mocap_retarget``) and
prints one row: source -> retargeted stance width, peak knee flexion, walking speed, cadence
(``goalgrasp.metrics.naturalness``, the same code on both), foot sliding (the paper's metric:
the source on its foot joints, Anny on her sole vertices), the stance feet's own sliding, the
lowest body vertex, and the seconds the retarget took. The source's lengths and speeds are
multiplied by the retarget's leg ratio ``s`` (Anny's hip-to-ankle length over the clip's), so
equal figures mean the gait was kept; ``s`` is printed. Medians per shape follow, leaving out
clips in which no foot is ever still ("no stance found": 07_12's file holds no walk).

``--render DIR`` writes ``DIR/<clip>_<shape>.png``: six frames of ``--render-clip`` seen from
the side and from behind (the CPU renderer of ``goalgrasp.export.render``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

import goalgrasp.metrics.naturalness as nat
from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.data.mocap.skeleton import (
    naturalness_roles,
    prepare_clip,
    read_cmu_bvh,
    skeleton_roles,
)
from goalgrasp.synth.mocap_retarget import retarget_clip, retarget_points

COLUMNS = (
    ("stance_width_m", "stance width m", "{:.3f}"),
    ("peak_knee_flexion_deg", "knee flex deg", "{:.1f}"),
    ("walk_speed_m_s", "speed m/s", "{:.2f}"),
    ("cadence_steps_min", "cadence /min", "{:.0f}"),
    ("foot_sliding_pct", "sliding %", "{:.1f}"),
)


def solve_height(body: AnnyBody, phenotype: list[float], stature: float) -> torch.Tensor:
    """(6,) phenotype with its height value set so that ``body.heights`` is ``stature`` m."""
    lo, hi = 0.0, 1.0
    shape = torch.tensor(phenotype, dtype=body.dtype)
    for _ in range(20):
        shape[4] = 0.5 * (lo + hi)
        if float(body.heights(shape[None])) < stature:
            lo = float(shape[4])
        else:
            hi = float(shape[4])
    return shape


def measure(body: AnnyBody, clip, shape: torch.Tensor) -> dict[str, float]:
    start = time.perf_counter()
    result = retarget_clip(clip, body, shape)
    seconds = time.perf_counter() - start
    roles = skeleton_roles(clip.joint_names)
    ready = prepare_clip(clip, result.fps, roles)
    source = nat.naturalness_figures(ready.positions * result.scale, naturalness_roles(roles),
                                     result.fps)
    points, anny_roles, soles = retarget_points(body, result)
    anny = nat.naturalness_figures(points, anny_roles, result.fps, lowest=soles)
    n_left = len(body.regions.left_sole)
    stance = [nat.stance_sliding(part, result.contacts[:, k], result.fps)
              for k, part in enumerate((soles[:, :n_left], soles[:, n_left:]))]
    with torch.no_grad():
        verts = body(result.rotations, result.translation, result.shape[None]).vertices
    row = {"scale": result.scale, "seconds": seconds, "frames": float(result.num_frames),
           "stance_sliding_pct": float(np.nanmax(stance)) if not all(map(math.isnan, stance))
           else float("nan"), "lowest_m": float(verts[..., 2].min()),
           "contact_share": float(result.contacts.mean())}
    for key, _, _ in COLUMNS:
        row[f"src_{key}"], row[key] = source[key], anny[key]
    return row


def render_strip(body: AnnyBody, clip, shape: torch.Tensor, path: Path) -> None:
    from goalgrasp.export.camera import look_at_camera
    from goalgrasp.export.png import image_grid, save_png
    from goalgrasp.export.render import Ground, MeshItem, render

    result = retarget_clip(clip, body, shape)
    frames = np.linspace(result.num_frames * 0.3, result.num_frames * 0.7, 6).astype(int)
    faces = body.faces.cpu().numpy()
    images = []
    for azimuth in (0.0, 90.0):  # from the body's left side, then from behind (+y)
        for t in frames:
            with torch.no_grad():
                out = body(result.rotations[t:t + 1], result.translation[t:t + 1],
                           result.shape[None])
            v = out.vertices[0].numpy()
            target = v.mean(0)
            target[2] = 0.5 * float(v[:, 2].max())
            camera = look_at_camera(target, 1.8 * float(v[:, 2].max()), azimuth, 8.0,
                                    width=300, height=360)
            images.append(render([MeshItem(v, faces, color=(0.75, 0.7, 0.65))], camera,
                                 ground=Ground()))
    save_png(path, image_grid(images, cols=len(frames), pad=2))


def main() -> None:
    default = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "cmu_bvh"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=default, help="folder of the CMU BVH clips")
    parser.add_argument("--clips", nargs="*", help="clip ids (default: every walk)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--render", type=Path, help="write PNG strips to this folder")
    parser.add_argument("--render-clip", default="07_01", help="clip id to render")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    index = json.loads((args.bvh / "index.json").read_text())
    clips = args.clips or [e["clip"] for e in index if "walk" in e["description"]]
    body = AnnyBody()
    shapes = {
        "default": body.default_shape()[0],
        "tall 1.95": solve_height(body, [0.0, 0.72, 0.5, 0.5, 0.5, 0.5], 1.95),
        "short 1.55": solve_height(body, [1.0, 0.72, 0.5, 0.5, 0.5, 0.5], 1.55),
    }
    header = ("| shape | clip | s | " + " | ".join(label for _, label, _ in COLUMNS)
              + " | stance slide % | lowest cm | s/clip |")
    print(header)
    print("|" + " --- |" * (len(COLUMNS) + 6))
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in shapes}
    for name, shape in shapes.items():
        for clip_id in clips:
            clip = read_cmu_bvh(args.bvh / f"{clip_id}.bvh")
            row = measure(body, clip, shape)
            rows[name].append(row)
            cells = [f"{fmt.format(row['src_' + key])} -> {fmt.format(row[key])}"
                     for key, _, fmt in COLUMNS]
            note = " (no stance found)" if row["contact_share"] == 0 else ""
            print(f"| {name} | {clip_id}{note} | {row['scale']:.3f} | " + " | ".join(cells)
                  + f" | {row['stance_sliding_pct']:.1f} | {100 * row['lowest_m']:.2f} | "
                  f"{row['seconds']:.2f} |", flush=True)
    print()
    for name, part in rows.items():
        part = [r for r in part if r["contact_share"] > 0]  # a clip with no stance is no walk
        med = {k: float(np.nanmedian([r[k] for r in part])) for k in part[0]}
        cells = [f"{fmt.format(med['src_' + key])} -> {fmt.format(med[key])}"
                 for key, _, fmt in COLUMNS]
        worst = max(abs(r["stance_width_m"] - r["src_stance_width_m"]) for r in part
                    if not math.isnan(r["stance_width_m"]))
        print(f"median {name}: s {med['scale']:.3f}; " + "; ".join(
            f"{label} {cell}" for (_, label, _), cell in zip(COLUMNS, cells, strict=True))
            + f"; worst stance-width change {worst:.3f} m; {med['seconds']:.2f} s per clip "
            f"of {med['frames']:.0f} frames")
    if args.render:
        args.render.mkdir(parents=True, exist_ok=True)
        clip = read_cmu_bvh(args.bvh / f"{args.render_clip}.bvh")
        for name, shape in shapes.items():
            path = args.render / f"{args.render_clip}_{name.split()[0]}.png"
            render_strip(body, clip, shape, path)
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
