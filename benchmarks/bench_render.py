"""Renderer timings: a synthetic 27k-triangle body + a 5k-triangle object + table + ground.

    python benchmarks/bench_render.py [OUT_DIR] [--frames 20] [--size 640x480] [--anny]
                                      [--hand-view]

Prints median and best wall-clock milliseconds per frame, and median CPU milliseconds of the
rendering thread, for several settings and writes
``render_bench.png`` (and ``render_views.png``, a two-view grid) to OUT_DIR (default /tmp).
``--hand-view`` also times video frames as ``write_video`` renders them (body, object and
ground through ``render_frames``) without and with the hand close-up inset, and writes one such
frame as ``render_hand_view.png``.
The "body" is built from trimesh primitives (head, torso, limbs: watertight, so it is drawn with
back-face culling like the real body); ``--anny`` renders the real Anny body standing instead
(needs a built Anny cache; see the README).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from goalgrasp.export import (
    Ground,
    MeshItem,
    box_item,
    frame_points,
    image_grid,
    render,
    save_png,
)
from goalgrasp.export.video import default_camera, hand_camera, inset_size, render_frames
from goalgrasp.motion import Motion

SKIN, OBJECT = (0.85, 0.66, 0.55), (0.25, 0.45, 0.8)


def synthetic_body() -> trimesh.Trimesh:
    """27,712 triangles standing on z = 0, facing -y, the right arm reaching forward."""
    def capsule(a, b, radius, sections):  # 2 * sections^2 faces from a to b
        a, b = np.asarray(a, float), np.asarray(b, float)
        cap = trimesh.creation.capsule(height=np.linalg.norm(b - a), radius=radius,
                                       count=[sections, sections])
        cap.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], b - a))
        cap.apply_translation((a + b) / 2 - cap.bounds.mean(0))
        return cap

    head = trimesh.creation.icosphere(subdivisions=4, radius=0.11)  # 5,120 faces
    head.apply_translation([0, 0, 1.62])
    parts = [head,
             capsule([0, 0, 0.95], [0, 0, 1.42], 0.16, 64),
             capsule([-0.09, 0, 0.08], [-0.1, 0, 0.92], 0.07, 48),
             capsule([0.09, 0, 0.08], [0.1, 0, 0.92], 0.07, 48),
             capsule([-0.2, 0, 1.4], [-0.26, -0.45, 1.2], 0.045, 36),
             capsule([0.2, 0, 1.4], [0.3, -0.1, 0.9], 0.045, 36)]
    return trimesh.util.concatenate(parts)


def anny_body() -> tuple[np.ndarray, np.ndarray]:
    import torch

    from goalgrasp.body.anny_body import AnnyBody
    from goalgrasp.body.standing import standing_pose

    body = AnnyBody()
    shape = body.default_shape(1)
    heading = torch.full((1,), -math.pi / 2, dtype=shape.dtype)  # face -y like the synthetic one
    rot, transl = standing_pose(body, shape, heading=heading)
    with torch.no_grad():
        verts = body(rot, transl, shape).vertices[0].numpy()
    return verts, body.numpy_faces()


def scene(use_anny: bool) -> tuple[list[MeshItem], np.ndarray]:
    if use_anny:
        verts, faces = anny_body()
    else:
        mesh = synthetic_body()
        verts, faces = mesh.vertices, mesh.faces
    body = MeshItem(verts, faces, SKIN, smooth=True, cull_back=True)
    obj = trimesh.creation.torus(major_radius=0.07, minor_radius=0.025, major_sections=64,
                                 minor_sections=40)  # 5,120 faces
    obj.apply_transform(trimesh.transformations.rotation_matrix(1.2, [1, 0, 0]))
    obj.apply_translation([-0.25, -0.55, 0.85])
    table = box_item((-0.25, -0.6, 0.375), (0.6, 0.4, 0.75))
    items = [body, MeshItem(obj.vertices, obj.faces, OBJECT), table]
    return items, np.concatenate([verts, obj.vertices])


def still_motion(items: list[MeshItem]) -> Motion:
    """One-frame Motion of the scene's body and object (no table; the body faces -y, so an
    identity root rotation is its heading); the right hand: vertices within 10 cm of the most
    forward one."""
    body, obj = items[0], items[1]
    verts = np.asarray(body.vertices, np.float32)
    tip = verts[np.argmin(verts[:, 1])]
    hand = np.nonzero(np.linalg.norm(verts - tip, axis=1) < 0.10)[0]
    top = np.nonzero(verts[:, 2] > verts[:, 2].max() - 0.15)[0]
    head = [top[np.argmax(verts[top, 1])], top[np.argmin(verts[top, 1])]]  # back, front
    return Motion(fps=30.0, vertices=verts[None], faces=body.faces, joints=np.zeros((1, 1, 3)),
                  joint_names=["root"], parents=[-1], rotations=np.eye(3)[None, None],
                  translation=np.zeros((1, 3)), shape=np.zeros(1), body_model="anny",
                  object_vertices=obj.vertices, object_faces=obj.faces, object_pose=np.eye(4),
                  right_hand_vertex_ids=hand, head_vertex_ids=head, grasp_frame=0)


def time_frames(fn, frames: int) -> tuple[float, float, float]:
    """Median and best wall-clock ms per frame, and median CPU ms of this thread (less sensitive
    to other processes sharing the cores)."""
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(frames):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
    return statistics.median(wall), min(wall), statistics.median(cpu)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", nargs="?", default="/tmp")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--anny", action="store_true", help="render the real Anny body")
    parser.add_argument("--hand-view", action="store_true",
                        help="also time video frames without and with the hand close-up inset")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    items, points = scene(args.anny)
    n_tri = [len(m.faces) for m in items]
    cam = frame_points(points, azimuth_deg=-60.0, elevation_deg=15.0, width=width, height=height)
    ground = Ground()
    print(f"triangles: body {n_tri[0]}, object {n_tri[1]}, table {n_tri[2]}; "
          f"{width}x{height}, {args.frames} frames")
    uncull = [MeshItem(m.vertices, m.faces, m.color, m.smooth, False) for m in items]
    cases = [
        ("body + object + table + ground", lambda: render(items, cam, ground=ground)),
        ("body + object (no ground, no table)", lambda: render(items[:2], cam)),
        ("same as first, no back-face culling", lambda: render(uncull, cam, ground=ground)),
        ("same as first, 2x supersampling", lambda: render(items, cam, ground=ground,
                                                           supersample=2)),
    ]
    if args.hand_view:
        motion = still_motion(items)
        video_cam = default_camera(motion, (width, height))
        hand_cam = hand_camera(motion, inset_size((width, height)))
        cases += [
            ("video frame (render_frames)", lambda: next(render_frames(motion, video_cam))),
            ("video frame + hand-view inset", lambda: next(render_frames(motion, video_cam,
                                                                         hand=hand_cam))),
        ]
    for name, fn in cases:
        frames = args.frames if "2x" not in name else max(3, args.frames // 4)
        median, best, cpu = time_frames(fn, frames)
        print(f"{name:38s} median {median:6.1f} ms  best {best:6.1f} ms  cpu {cpu:6.1f} ms")
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = save_png(out / "render_bench.png", render(items, cam, ground=ground, supersample=2))
    views = [render(items, frame_points(points, az, el, width=width // 2, height=height),
                    ground=ground) for az, el in ((-90.0, 10.0), (180.0, 25.0))]
    hand = items[0].vertices[np.argmin(items[0].vertices[:, 1])]  # the most forward vertex
    close = frame_points(hand[None] + 0.12 * np.array([[-1, -1, -1], [1, 1, 1]]), -45.0, 30.0,
                         width=width // 2, height=height)
    views.append(render(items, close, ground=ground))
    save_png(out / "render_views.png", image_grid(views, cols=3, pad=4))
    print(f"wrote {path} and {out / 'render_views.png'}")
    if args.hand_view:
        frame = save_png(out / "render_hand_view.png",
                         next(render_frames(motion, video_cam, hand=hand_cam)))
        print(f"wrote {frame}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
