"""Fit the shipped pose prior (``goalgrasp.synth.pose_prior``) and measure it, and the grasps.

    python benchmarks/fit_pose_prior.py [--bvh ../shared/data/mocap/cmu_bvh]
        [--amc ../shared/data/mocap/cmu] [--out goalgrasp/weights/pose_prior_anny.npz]
        [--components 4] [--scenes 0] [--weights 0 0.05] [--seed 0] [--render DIR]

1. **Frames**: every CMU walk of ``index.json`` and the reaches 13_10, 14_07, 14_08 (Daz BVH),
   plus the bending clip 02_06 (ASF/AMC), retargeted onto Anny (``synth.mocap_retarget``) for
   the default shape and two shapes of ``synth.scenes.sample_shapes`` (seed 0); every
   ``--step``-th frame at 30 fps. Subjects :data:`HELD_OUT` (5 and 6) are held out.
2. **Fit**: weighted EM (``fit_pose_prior``): the walks together and the reach/bend clips
   together weigh half each (the grasps reach and bend; the walks are the most frames).
3. **NLL**: mean and median NLL (nats per pose) of the training frames, the held-out frames, and
   (``--scenes N``) the static grasps of ``N`` built-in scenes (``synth.grasps`` with the
   whole-body solve's ``pose_prior`` weight at 0, i.e. without the prior).
4. **Grasps** (``--scenes N``): for each ``--weights`` value, the grasps solved with that prior
   weight: median |lateral trunk lean| and |head roll| (``metrics.naturalness``, roles from
   the body's joints: root, hips, neck01, eyes), median |left shoulder abduction| and the
   gate pass rate, and the median prior NLL. ``--render DIR`` writes a picture per weight.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch

from goalgrasp.body.anny_body import AnnyBody
from goalgrasp.data.mocap import load_mocap
from goalgrasp.data.mocap.skeleton import read_cmu_bvh
from goalgrasp.metrics.naturalness import head_roll, trunk_lean
from goalgrasp.synth.mocap_retarget import retarget_clip
from goalgrasp.synth.pose_prior import DEFAULT_PRIOR_PATH, PosePrior, fit_pose_prior

HELD_OUT = (5, 6)
REACHES = ("13_10", "14_07", "14_08")
BENDS = ("02_06",)


def frames(body: AnnyBody, bvh: Path, amc: Path, step: int) -> list[dict]:
    """Retargeted frames per (clip, shape): dicts with clip, subject, kind, rotations."""
    index = json.loads((bvh / "index.json").read_text())
    clips = [(e["clip"], e["subject"], "walk") for e in index if "walk" in e["description"]]
    clips += [(c, int(c[:2]), "reach") for c in REACHES]
    clips += [(c, int(c[:2]), "bend") for c in BENDS]
    from goalgrasp.synth.scenes import sample_shapes

    shapes = [body.default_shape()[0]] + list(
        torch.as_tensor(sample_shapes(body, 2, np.random.default_rng(0))))
    out = []
    for clip_id, subject, kind in clips:
        clip = (read_cmu_bvh(bvh / f"{clip_id}.bvh") if (bvh / f"{clip_id}.bvh").is_file()
                else load_mocap(amc / f"{clip_id}.amc"))
        for k, shape in enumerate(shapes):
            result = retarget_clip(clip, body, shape.to(body.dtype))
            out.append({"clip": clip_id, "subject": subject, "kind": kind, "shape": k,
                        "rotations": result.rotations[::step].double()})
    return out


def _stats(nll: torch.Tensor) -> str:
    return f"{float(nll.mean()):8.1f} {float(nll.median()):8.1f} {len(nll):6d}"


def posture_figures(body: AnnyBody, rotations: torch.Tensor, translation: torch.Tensor,
                    shape: torch.Tensor) -> dict[str, np.ndarray]:
    """Per pose: |lateral trunk lean| and |head roll| (deg) and |left shoulder abduction| (deg,
    ``body.limits`` angles)."""
    from goalgrasp.body.limits import joint_limits

    r = body.roles
    roles = {"pelvis": 0, "left_hip": r.index("hip", "left"), "right_hip": r.index("hip", "right"),
             "neck_base": int(r.ids("neck")[0]), "left_eye": r.index("eye", "left"),
             "right_eye": r.index("eye", "right")}
    with torch.no_grad():
        joints = body(rotations, translation, shape,
                      vertex_ids=torch.zeros(0, dtype=torch.long)).joints.double().numpy()
        angles = joint_limits(body).angles(rotations)
    return {"lean_deg": np.abs(trunk_lean(joints, roles)[:, 0]),
            "roll_deg": np.abs(head_roll(joints, roles)),
            "abduction_deg": np.degrees(np.abs(angles[:, r.index("shoulder", "left"), 1]
                                               .double().numpy()))}


def grasps(body: AnnyBody, n: int, seed: int, weight: float):
    """The solved (not only accepted) grasps of ``n`` built-in scenes with prior ``weight``:
    rotations, translations, shapes, gate pass flags; plus the scenes' results."""
    from goalgrasp.objects.catalogue import builtin_pool
    from goalgrasp.synth import grasps as g
    from goalgrasp.synth.scenes import scene_stream
    from goalgrasp.synth.wholebody import WholeBodyConfig

    scenes = list(scene_stream(builtin_pool(), n, seed, body))
    captured = {}
    solve = g.solve_whole_body

    def spy(*args, **kwargs):
        captured["result"] = solve(*args, **kwargs)
        captured["target"] = args[1]
        return captured["result"]

    cfg = g.GraspSynthConfig(wholebody=WholeBodyConfig(pose_prior=weight), per_scene=100)
    g.solve_whole_body = spy
    try:
        results = g.synthesize_scenes(scenes, body, g.ObjectCache(), cfg)
    finally:
        g.solve_whole_body = solve
    solved, target = captured["result"], captured["target"]
    candidates = sum(res.candidates for res in results)
    accepted = sum(len(res.sequences) for res in results)
    return solved, target, accepted, candidates, results


def render(body: AnnyBody, rotations, translation, shape, path: Path, count: int = 6) -> None:
    """A strip of the first ``count`` poses seen from the front-left and from behind."""
    from goalgrasp.export.camera import look_at_camera
    from goalgrasp.export.png import image_grid, save_png
    from goalgrasp.export.render import Ground, MeshItem
    from goalgrasp.export.render import render as draw

    faces = body.faces.cpu().numpy()
    images = []
    for azimuth in (30.0, 90.0):
        for i in range(min(count, len(rotations))):
            with torch.no_grad():
                v = body(rotations[i:i + 1], translation[i:i + 1], shape[i:i + 1]
                         ).vertices[0].numpy()
            target = v.mean(0)
            target[2] = 0.5 * float(v[:, 2].max())
            camera = look_at_camera(target, 1.8 * float(v[:, 2].max()), azimuth, 8.0,
                                    width=260, height=320)
            images.append(draw([MeshItem(v, faces, color=(0.75, 0.7, 0.65))], camera,
                               ground=Ground()))
    save_png(path, image_grid(images, cols=min(count, len(rotations)), pad=2))


def main() -> None:
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bvh", type=Path, default=data / "cmu_bvh")
    parser.add_argument("--amc", type=Path, default=data / "cmu")
    parser.add_argument("--out", type=Path, default=DEFAULT_PRIOR_PATH)
    parser.add_argument("--components", type=int, default=4)
    parser.add_argument("--floor", type=float, default=1e-3, help="covariance floor")
    parser.add_argument("--step", type=int, default=2, help="keep every step-th frame")
    parser.add_argument("--cache", type=Path, help="keep the retargeted frames in this file")
    parser.add_argument("--no-fit", action="store_true", help="load --out instead of fitting")
    parser.add_argument("--scenes", type=int, default=0, help="built-in grasp scenes")
    parser.add_argument("--weights", type=float, nargs="*", default=[0.0, 0.1])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--render", type=Path, help="write a PNG per weight to this folder")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    body = AnnyBody()
    start = time.perf_counter()
    if not args.no_fit:
        if args.cache and args.cache.is_file():
            rows = torch.load(args.cache)
        else:
            rows = frames(body, args.bvh, args.amc, args.step)
            if args.cache:
                torch.save(rows, args.cache)
        train = [r for r in rows if r["subject"] not in HELD_OUT]
        held = [r for r in rows if r["subject"] in HELD_OUT]
        rot = torch.cat([r["rotations"] for r in train])
        walk = torch.cat([torch.full((len(r["rotations"]),), r["kind"] == "walk")
                          for r in train])
        weight = torch.where(walk, 0.5 / walk.sum(), 0.5 / (~walk).sum()).double()
        prior = fit_pose_prior(body, rot, args.components, weight, args.floor, seed=args.seed,
                               meta={"clips": sorted({r["clip"] for r in train}),
                                     "held_out_subjects": list(HELD_OUT), "step": args.step,
                                     "shapes": 3, "floor": args.floor})
        args.out.parent.mkdir(parents=True, exist_ok=True)
        prior.save(args.out)
        print(f"fitted {args.components} components on {len(rot)} frames in "
              f"{time.perf_counter() - start:.0f} s; wrote {args.out} "
              f"({args.out.stat().st_size / 1024:.0f} KiB)")
        prior = PosePrior.load(args.out)
        print("| frames | mean NLL | median NLL | poses |\n| --- | --- | --- | --- |")
        with torch.no_grad():
            for label, part in (("train walks", [r for r in train if r["kind"] == "walk"]),
                                ("train reach/bend", [r for r in train if r["kind"] != "walk"]),
                                ("held-out walks (subjects 5, 6)", held)):
                nll = prior.nll(torch.cat([r["rotations"] for r in part]))
                print(f"| {label} | " + " | ".join(_stats(nll).split()) + " |")
            held_nll = prior.nll(torch.cat([r["rotations"] for r in held]))
    else:
        prior = PosePrior.load(args.out)
        held_nll = None
    if args.scenes:
        print("\n| prior weight | grasps | gate pass | |lean| deg | |head roll| deg | "
              "|L abduction| deg | NLL median | s |\n" + "| --- " * 8 + "|")
        for w in args.weights:
            t0 = time.perf_counter()
            solved, target, accepted, candidates, results = grasps(body, args.scenes,
                                                                   args.seed, w)
            fig = posture_figures(body, solved.rotations, solved.translation, target.shape)
            with torch.no_grad():
                nll = prior.nll(solved.rotations.double())
            med = {k: float(np.median(v)) for k, v in fig.items()}
            print(f"| {w:g} | {candidates} | {accepted}/{candidates} | {med['lean_deg']:.1f} | "
                  f"{med['roll_deg']:.1f} | {med['abduction_deg']:.1f} | "
                  f"{float(nll.median()):.1f} | {time.perf_counter() - t0:.0f} |", flush=True)
            reasons = sum((r.rejected for r in results), Counter())
            reasons.pop("rejected grasps", None)
            print(f"  rejected: {dict(reasons.most_common(4))}")
            if held_nll is not None and w == 0:
                share = float((nll[:, None] > held_nll[None]).double().mean())
                print(f"  grasps (no prior) score above {100 * share:.0f} % of held-out "
                      f"frame NLLs")
            if args.render:
                args.render.mkdir(parents=True, exist_ok=True)
                path = args.render / f"grasps_prior_{w:g}.png"
                render(body, solved.rotations, solved.translation, target.shape, path)
                print(f"  wrote {path}")


if __name__ == "__main__":
    main()
