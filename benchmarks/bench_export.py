"""Write times and file sizes of every motion format, for a scripted Anny motion.

    python benchmarks/bench_export.py [OUT_DIR] [--frames 90] [--size 640x480]

The motion: the default Anny body standing, walking 0.3 m forward while raising the right arm
and swinging the left leg, before a mug (the same script as ``tests/test_motion.py``). Prints one
line per format (seconds, bytes) and the GLB / BVH fidelity figures; leaves the files in
OUT_DIR (default /tmp/goalgrasp_export_bench).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import roma
import torch

from goalgrasp.body import create_body, standing_pose
from goalgrasp.export.bvh import write_bvh
from goalgrasp.export.gltf import write_glb
from goalgrasp.export.video import find_ffmpeg, write_video
from goalgrasp.export.viewer import write_viewer
from goalgrasp.motion import Motion, load_motion, save_motion
from goalgrasp.objects import builtin_object, place_object


def scripted_motion(body, frames: int) -> Motion:
    shape = body.default_shape()
    rot, trans = standing_pose(body, shape)
    rot, trans = rot.repeat(frames, 1, 1, 1), trans.repeat(frames, 1)
    s = torch.linspace(0.0, 1.0, frames)
    ax = torch.zeros(frames, 3)
    ax[:, 0] = -1.3 * s
    shoulder = body.roles.index("shoulder", "right")
    rot[:, shoulder] = roma.rotvec_to_rotmat(ax) @ rot[:, shoulder]
    ax = torch.zeros(frames, 3)
    ax[:, 0] = 0.4 * torch.sin(2 * math.pi * s)
    hip = body.roles.index("hip", "left")
    rot[:, hip] = roma.rotvec_to_rotmat(ax) @ rot[:, hip]
    trans[:, 0] += 0.3 * s
    placed = place_object(builtin_object("mug"), [0.75, -0.2, 0.8], 0.4)
    return Motion.from_parameters(body, rot, trans, shape[0], placed, grasp_frame=frames - 1)


def timed(label: str, fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    seconds = time.perf_counter() - start
    path = Path(out)
    size = (sum(p.stat().st_size for p in path.iterdir()) if path.is_dir()
            else path.stat().st_size)
    print(f"{label:<22} {seconds:7.2f} s {size / 1e6:9.2f} MB  {path.name}")
    return out, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=Path("/tmp/goalgrasp_export_bench"))
    parser.add_argument("--frames", type=int, default=90)
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    width, height = (int(x) for x in args.size.split("x"))
    body = create_body("anny")
    start = time.perf_counter()
    motion = scripted_motion(body, args.frames)
    print(f"{args.frames} frames, {motion.num_vertices} vertices; Motion.from_parameters "
          f"{time.perf_counter() - start:.2f} s")
    out = args.out
    path, _ = timed("npz (deflated)", save_motion, out / "motion.npz", motion)
    timed("npz (stored)", save_motion, out / "motion_stored.npz", motion, compress=False)
    start = time.perf_counter()
    load_motion(path)
    print(f"{'load_motion':<22} {time.perf_counter() - start:7.2f} s")
    timed("glb (8 influences)", write_glb, out / "motion.glb", motion, body)
    timed("glb (4 influences)", write_glb, out / "motion4.glb", motion, body, max_influences=4)
    timed("bvh (y-up, m)", write_bvh, out / "motion.bvh", motion, body)
    timed("html viewer", write_viewer, out / "motion.html", motion)
    timed("html viewer (raw)", write_viewer, out / "motion_raw.html", motion, compress=False)
    label = "mp4" if find_ffmpeg() else "png frames (no ffmpeg)"
    _, seconds = timed(f"{label} {width}x{height}", write_video, out / "motion.mp4", motion,
                       size=(width, height), progress=False)
    print(f"{'':<22} {1000 * seconds / args.frames:7.1f} ms per frame")
    step = np.ptp(motion.vertices.reshape(-1, 3), axis=0).max() / 65535
    print(f"viewer quantisation step {step * 1000:.3f} mm")


if __name__ == "__main__":
    main()
