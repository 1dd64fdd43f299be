"""The picture at the top of the README: generated motions on several objects and start
distances, the default table under each object, five frames and a close-up of the hand at the
grasp per row (issue 15, item 4).

    PYTHONPATH=. python benchmarks/readme_picture.py [--out docs/images/motions.png]
        [--gnet PATH] [--mnet PATH] [--seed 0] [--sheet]

``--sheet`` adds six more rows (the other built-ins, near starts of 0.7-0.9 m, tables of
0.6 and 1.0 m): the dozen-motion contact sheet looked at before a change to motions lands.

Every row is ``goalgrasp.generate`` with the default model (or the given weights) and the
default table; the object's bottom is 0.7-0.9 m high. Prints one line per motion (frames,
holds, hand penetration) so that the picture's motions can be checked against the numbers.
"""
import argparse
import math
import time
from pathlib import Path

import numpy as np
import torch

from goalgrasp.evaluate.motion_eval import motion_metrics
from goalgrasp.export import frame_points, image_grid, save_png
from goalgrasp.export.video import hand_camera, render_frames
from goalgrasp.pipeline import generate

# (object, bottom height m, object yaw deg, start distance m, start bearing deg)
SCENES = [("mug", 0.80, 0, 1.0, 180), ("bottle", 0.85, 0, 1.8, 200),
          ("box", 0.75, 20, 2.6, 170), ("bowl", 0.80, 0, 1.3, 160),
          ("cup", 0.70, 0, 2.2, 190), ("wineglass", 0.90, 30, 2.8, 180)]
SHEET_SCENES = [("sphere", 0.80, 0, 0.7, 180), ("cylinder", 0.60, 0, 1.6, 150),
                ("handle", 0.80, 90, 0.9, 200), ("banana", 0.75, 40, 2.4, 180),
                ("mug", 1.00, 120, 2.9, 210), ("box", 0.60, 0, 0.8, 180)]
CELL = (220, 180)


def row_images(motion) -> list[np.ndarray]:
    """Five frames from the body's right side, then the hand at the grasp."""
    v = motion.vertices
    travel = motion.translation[-1, :2] - motion.translation[0, :2]
    side = math.degrees(math.atan2(travel[1], travel[0])) - 90.0
    camera = frame_points(np.concatenate([v[0], v[-1], motion.object_vertices]), side, 10,
                          width=CELL[0], height=CELL[1], margin=0.1)
    shown = np.linspace(0, motion.num_frames - 1, 5).round().astype(int).tolist()
    images = list(render_frames(motion, camera, frames=shown))
    images += render_frames(motion, hand_camera(motion, size=CELL), frames=[motion.grasp_frame])
    return images


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images/motions.png"))
    parser.add_argument("--gnet", default=None, help="GNet weights (default: the shipped)")
    parser.add_argument("--mnet", default=None, help="MNet weights (default: the shipped)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sheet", action="store_true",
                        help="twelve rows: add six more objects, distances and table heights")
    args = parser.parse_args()
    torch.set_num_threads(1)
    images = []
    for name, z, yaw, dist, bearing in SCENES + (SHEET_SCENES if args.sheet else []):
        b = math.radians(bearing)
        pos = (0.6, 0.0, z)
        start = (pos[0] + dist * math.cos(b), pos[1] + dist * math.sin(b))
        began = time.perf_counter()
        motion = generate(name, pos, math.radians(yaw), start_position=start, seed=args.seed,
                          gnet=args.gnet, mnet=args.mnet, progress=False)[0]
        m = motion_metrics(motion)
        print(f"{name:10s} start {dist:.1f} m: {motion.num_frames} frames, holds "
              f"{m['holds']}, hand penetration {m['penetration_mm']:.1f} mm, support "
              f"{m['support_penetration_mm']:.1f} mm, steps {m['n_steps']} "
              f"({time.perf_counter() - began:.1f} s)", flush=True)
        images.extend(row_images(motion))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_png(args.out, image_grid(images, 6))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
