"""Foundation timings: body-model forward/backward (both backends) and surface queries.

    python benchmarks/bench_foundation.py [--threads 2] [--repeats 10]

Prints median milliseconds. SMPL-X runs on a synthetic model file in the official layout
(``goalgrasp.body.smplx_synthetic``, detail=2: 12,438 vertices, close to SMPL-X's 10,475),
since the real files are licensed.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from _timing import median_seconds

from goalgrasp.body import create_body
from goalgrasp.body.smplx_synthetic import write_synthetic_smplx
from goalgrasp.objects import ObjectSurface, builtin_object, place_object


def _median_ms(fn, repeats: int) -> float:
    return 1e3 * median_seconds(fn, repeats)


def bench_body(body, repeats: int) -> list[str]:
    rows = []
    for batch in (1, 64):
        g = torch.Generator().manual_seed(0)
        rot = body.identity_pose(batch)
        trans = torch.randn(batch, 3, generator=g)
        shape = body.default_shape(1)  # one shape, as in a motion or a grasp batch
        for label, ids in (("all vertices", None), ("400-vertex sample", body.regions.body_sample)):
            def forward(rot=rot, trans=trans, shape=shape, ids=ids):
                with torch.no_grad():
                    body(rot, trans, shape, vertex_ids=ids)

            def forward_backward(rot=rot, trans=trans, shape=shape, ids=ids):
                r = rot.clone().requires_grad_(True)
                body(r, trans, shape, vertex_ids=ids).vertices.square().sum().backward()

            rows.append(f"{body.name:6s} V={body.num_vertices:5d} B={batch:3d} {label:18s} "
                        f"forward {_median_ms(forward, repeats):7.1f} ms   "
                        f"forward+backward {_median_ms(forward_backward, repeats):7.1f} ms")
    return rows


def bench_surface(repeats: int) -> list[str]:
    rows = []
    placed = place_object(builtin_object("mug"), (0.6, 0.0, 0.8), 0.3)
    surface = ObjectSurface.from_object(placed)
    g = torch.Generator().manual_seed(0)
    centre = torch.tensor(placed.centre, dtype=torch.float32)
    for n in (99, 1000, 10000):
        points = centre + 0.06 * torch.randn(n, 3, generator=g)

        def query(points=points):
            with torch.no_grad():
                surface.signed_distance(points)

        def query_backward(points=points):
            p = points.clone().requires_grad_(True)
            surface.signed_distance(p).sum().backward()

        rows.append(f"mug signed distance  {n:5d} points   forward "
                    f"{_median_ms(query, repeats):7.1f} ms   forward+backward "
                    f"{_median_ms(query_backward, repeats):7.1f} ms")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, float32, CPU")
    for row in bench_body(create_body("anny"), args.repeats):
        print(row)
    with tempfile.TemporaryDirectory() as tmp:
        path = write_synthetic_smplx(Path(tmp) / "SMPLX_SYNTHETIC.npz", detail=2)
        for row in bench_body(create_body("smplx", model_path=path), args.repeats):
            print(row)
    for row in bench_surface(args.repeats):
        print(row)


if __name__ == "__main__":
    main()
