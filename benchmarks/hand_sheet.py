"""A contact sheet of generated motions, to look at which hand grasps and how (issue 17).

    python benchmarks/hand_sheet.py eval/left/motions/*.npz --out hand_sheet.png [--max 6]

One row per motion: five frames from the start to the grasp seen from the front on the side of
the grasping hand (``export.video.default_camera``), then the grasp frame from the front and a
close-up of the grasping hand with the object (``evaluate.report.grasp_thumbnail``). The row's
label is the file name, the hand and, when the evaluation wrote them, the metrics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def motion_row(path: Path, height: int = 200) -> np.ndarray:
    from goalgrasp.evaluate.report import grasp_thumbnail
    from goalgrasp.export import Ground, MeshItem, render
    from goalgrasp.export.video import OBJECT, SKIN, SUPPORT, default_camera
    from goalgrasp.motion import load_motion

    motion = load_motion(path)
    camera = default_camera(motion, (height, height))
    items = [MeshItem(motion.object_vertices, motion.object_faces, OBJECT, smooth=False)]
    if len(motion.support_faces):
        items.append(MeshItem(motion.support_vertices, motion.support_faces, SUPPORT,
                              smooth=False))
    frames = np.linspace(0, motion.grasp_frame, 5).round().astype(int)
    images = [render([MeshItem(motion.vertices[t], motion.faces, SKIN, cull_back=True), *items],
                     camera, ground=Ground()) for t in frames]
    images.append(grasp_thumbnail(motion, size=height))
    return np.concatenate(images, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("motions", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--max", type=int, default=6)
    args = parser.parse_args()
    from goalgrasp.export.png import image_grid, save_png

    rows = [motion_row(p) for p in sorted(args.motions)[: args.max]]
    save_png(args.out, image_grid(rows, cols=1, pad=4))
    print(f"wrote {args.out}: {len(rows)} motions")


if __name__ == "__main__":
    main()
