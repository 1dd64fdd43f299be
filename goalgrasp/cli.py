"""The ``goalgrasp`` command.

    goalgrasp setup                       build the body-model cache (first run, about a minute)
    goalgrasp info                        versions, backends, caches, weights found
    goalgrasp pose --object mug --out DIR the default body standing before a placed object
    goalgrasp generate --object mug --out DIR   a motion (npz, glb, html, bvh, mp4, ...)
    goalgrasp generate --batch SCENES.jsonl --out DIR [--ray auto]   one folder per scene
    goalgrasp retarget MOTION.npz --smplx-model PATH --out DIR   an Anny motion on SMPL-X
    goalgrasp evaluate --objects builtin --out DIR   the results table (resumable)
    goalgrasp study make|aggregate ...    a perceptual study site and its results table

Errors are one line on stderr and exit code 2; nothing half-written is left in the output folder.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from goalgrasp._atomic import staging as _staging
from goalgrasp._device import add_device_argument
from goalgrasp.cli_corpus import add_corpus_parser, run_corpus

__all__ = ["main"]

logger = logging.getLogger("goalgrasp")


def _configure_logging(quiet: bool, verbose: bool) -> None:
    level = logging.ERROR if quiet else logging.INFO if verbose else logging.WARNING
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("goalgrasp: %(message)s"))
    logger.handlers[:] = [handler]
    logger.setLevel(level)
    logger.propagate = False


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="print errors only")
    parser.add_argument("--verbose", action="store_true", help="print progress details")


def _add_placement(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--object", default="mug",
                        help="a mesh file trimesh reads, or a built-in name (default: mug)")
    parser.add_argument("--object-units", default="auto", choices=["auto", "m", "cm", "mm"],
                        help="units of the mesh file (auto: metres, or an error naming mm/cm)")
    parser.add_argument("--object-position", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        default=None, help="world position of the object's bottom centre, m "
                        "(default: 0.6 0 0.8, a table-height spot)")
    parser.add_argument("--object-yaw", type=float, default=0.0, metavar="DEG",
                        help="object rotation about +z, degrees")
    parser.add_argument("--start-position", type=float, nargs=2, metavar=("X", "Y"),
                        default=None, help="where the body stands, m (default: 1 m from the "
                        "object, facing it)")
    parser.add_argument("--start-yaw", type=float, default=None, metavar="DEG",
                        help="body heading, degrees, 0 = facing +x, counter-clockwise "
                        "(default: facing the object)")


def _add_hand(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hand", default="right", choices=["right", "left", "auto"],
                        help="the grasping hand; auto: chosen per scene (docs/hands.md)")


def _add_gnet_solver(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gnet-solver", default=None, choices=["adam", "lm"],
                        help="the GNet refinement's solver (default: lm, Levenberg-Marquardt; "
                        "adam: the paper's; docs/gnet.md)")


def _add_support(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--support", default="table", metavar="SUPPORT",
                        help="what the object rests on: table (default: a table whose top is "
                        "the object's bottom, on the side away from the start), none, "
                        "box:W,D,H (meters) or a mesh file (docs/support.md)")


def _add_parallel(parser: argparse.ArgumentParser, workers: int = 1) -> None:
    parser.add_argument("--workers", type=int, default=workers,
                        help=f"local processes (default: {workers})")
    parser.add_argument("--ray", default=None, metavar="auto|local|ADDRESS",
                        help="run the tasks on a Ray cluster instead (docs/cluster.md)")


#: One-line helps of the sub-commands whose options are only built when that command runs
#: (building them imports torch and the training or evaluation code: 2 s).
_LAZY_HELP = {
    "train": "train the networks (resumable; torchrun for DDP)",
    "evaluate": "generate motions for scripted scenarios and measure them and reference data "
                "(results.md, results.json, plots; resumable)",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command-line parser. With ``command`` (the sub-command about to run), the options
    of the other heavy sub-commands (``_LAZY_HELP``) are left out, so that a command does not
    import what only another one needs; None builds every option."""
    parser = argparse.ArgumentParser(
        prog="goalgrasp",
        description="Whole-body grasping motion synthesis (GOAL) on free body models.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("setup", help="build the body-model cache (first run: about a minute)")
    _add_common(p)

    p = sub.add_parser("info", help="versions, body backends, caches and weights found")
    _add_common(p)

    add_corpus_parser(sub, _add_parallel, _add_common)

    p = sub.add_parser("train", help=_LAZY_HELP["train"])
    if command in (None, "train"):
        train = p.add_subparsers(dest="train_command", required=True)
        from goalgrasp.train.gnet import GNET_COMMAND
        from goalgrasp.train.mnet import MNET_COMMAND

        for trainer, text in ((GNET_COMMAND, "GNet on a folder of grasp sequences"),
                              (MNET_COMMAND, "MNet on a folder of motion sequences")):
            t = train.add_parser(trainer.name, help=text, description=trainer.description)
            trainer.add_arguments(t)  # defines --quiet itself
            t.set_defaults(verbose=False)

    p = sub.add_parser("data", help="convert datasets you have (GRAB) into sequence files")
    data = p.add_subparsers(dest="data_command", required=True)
    g = data.add_parser("grab", help="GRAB -> GNet grasp frames or MNet motion segments")
    g.add_argument("--grab-root", type=Path, required=True,
                   help="GRAB folder (holds grab/ and tools/)")
    g.add_argument("--smplx-model", type=Path, default=None,
                   help="SMPL-X model file or folder with SMPLX_MALE.npz / SMPLX_FEMALE.npz")
    g.add_argument("--out", type=Path, required=True, help="output folder")
    g.add_argument("--kind", choices=["gnet", "mnet"], default="gnet")
    g.add_argument("--stride", type=int, default=1, help="keep every N-th selected GNet frame")
    _add_common(g)

    p = sub.add_parser("render", help="render a motion.npz to an mp4 preview")
    p.add_argument("motion", type=Path, help="a motion.npz")
    p.add_argument("--out", type=Path, default=None, help="output .mp4 (default: beside MOTION)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels")
    p.add_argument("--azimuth", type=float, default=None, metavar="DEG",
                   help="camera direction relative to the body's heading (0: in front; "
                   "default: -45, or 45 for a left-hand motion)")
    p.add_argument("--elevation", type=float, default=15.0, metavar="DEG")
    p.add_argument("--hand-view", action="store_true",
                   help="inset a close-up of the grasping hand at the grasp in every frame")
    _add_common(p)
    p = sub.add_parser("view", help="write a motion's HTML viewer and open it in a browser")
    p.add_argument("motion", type=Path, help="a motion.npz")
    p.add_argument("--out", type=Path, default=None, help="output .html (default: beside MOTION)")
    p.add_argument("--no-open", action="store_true", help="write the file only")
    _add_common(p)

    p = sub.add_parser("generate", help="motions walking up to an object and grasping it")
    _add_placement(p)
    p.add_argument("--samples", type=int, default=1, help="number of motions")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--body", choices=["anny", "smplx"], default="anny", help="body backend")
    p.add_argument("--smplx-model", type=Path, default=None,
                   help="SMPL-X model file or folder (with --body smplx)")
    from goalgrasp.cli_retarget import add_retarget_parser, add_smplx_options

    add_smplx_options(p)  # --smplx-gender, --betas
    p.add_argument("--formats", default="npz,glb,html",
                   help="comma-separated: npz, glb, bvh, mp4, gif, html, amass (SMPL-X only)")
    p.add_argument("--gnet", type=Path, default=None, help="a GNet checkpoint (default: shipped)")
    p.add_argument("--mnet", type=Path, default=None, help="an MNet checkpoint (default: shipped)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--batch", type=Path, default=None, metavar="SCENES.jsonl",
                   help="one scene a line (JSON, keys = these flags with underscores; missing "
                   "keys take the flags): one folder per scene, index.jsonl, resumable")
    p.add_argument("--retry-failed", action="store_true", help="--batch: rerun failed scenes")
    _add_parallel(p)
    add_device_argument(p)
    _add_support(p)
    _add_hand(p)
    _add_gnet_solver(p)
    _add_common(p)

    p = sub.add_parser("grasp", help="goal grasps of a placed object by GNet (default weights)")
    _add_placement(p)
    p.add_argument("--samples", type=int, default=1, help="number of grasps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-refine", action="store_true", help="GNet's raw output, unrefined")
    p.add_argument("--weights", type=Path, default=None,
                   help="a GNet checkpoint (default: the shipped goalgrasp/weights/gnet_anny.pt)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    _add_support(p)
    _add_hand(p)
    _add_gnet_solver(p)
    add_device_argument(p)
    _add_common(p)

    p = sub.add_parser("pose", help="write the default body standing before a placed object")
    _add_placement(p)
    p.add_argument("--out", required=True, type=Path, help="output folder")
    _add_common(p)

    from goalgrasp.study.cli import add_study_parser

    add_study_parser(sub)  # `study make`, `study aggregate`
    add_retarget_parser(sub)  # `retarget MOTION.npz` onto SMPL-X

    if command in (None, "evaluate"):
        from goalgrasp.evaluate.run import add_evaluate_parser

        add_evaluate_parser(sub, _LAZY_HELP["evaluate"])
    else:
        sub.add_parser("evaluate", help=_LAZY_HELP["evaluate"])
    return parser


def _cmd_setup(args: argparse.Namespace) -> None:
    from goalgrasp.body.anny_body import AnnyBody, anny_cache_dir
    from goalgrasp.body.regions import cache_dir
    from goalgrasp.objects import BUILTIN_OBJECTS, builtin_object

    body = AnnyBody()  # anny's cache, then the project's pack of it (goalgrasp.body.anny_pack)
    for name in BUILTIN_OBJECTS:  # cached too, so a later start-up needs no trimesh
        builtin_object(name)
    logger.info("Anny ready: %d vertices, %d joints, cache in %s", body.num_vertices,
                body.num_joints, anny_cache_dir())
    sys.stdout.write(f"body model cache ready in {anny_cache_dir()} and {cache_dir()}\n")


def _cmd_info(args: argparse.Namespace) -> None:
    import importlib.metadata as md

    import goalgrasp
    from goalgrasp.body.anny_body import anny_cache_dir
    from goalgrasp.body.regions import cache_dir

    lines = [f"goalgrasp {goalgrasp.__version__}"]
    for pkg in ("torch", "anny", "roma", "trimesh", "numpy"):
        try:
            lines.append(f"  {pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            lines.append(f"  {pkg} not installed")
    lines.append("body backends: anny (default, bundled), smplx (needs your model file)")
    lines.append(f"anny cache: {anny_cache_dir()}")
    lines.append(f"goalgrasp cache: {cache_dir()}")
    weights = sorted(p.name for p in (Path(goalgrasp.__file__).parent / "weights").glob("*.pt"))
    lines.append("weights: " + (", ".join(weights) if weights else "none shipped yet"))
    sys.stdout.write("\n".join(lines) + "\n")


def _load_cli_object(spec: str, units: str):
    """A built-in name or a mesh path (the object catalogue); an unknown name lists the
    built-ins."""
    from goalgrasp.objects.catalogue import load_source

    return load_source(spec, units=units)


def _default_start(obj_position: Sequence[float]) -> tuple[float, float]:
    """1 m from the object along -x of its position (so, by default, facing +x)."""
    return obj_position[0] - 1.0, obj_position[1]


def _cmd_pose(args: argparse.Namespace) -> None:
    import numpy as np
    import torch
    import trimesh

    from goalgrasp.body import create_body, standing_pose
    from goalgrasp.objects import place_object

    obj = _load_cli_object(args.object, args.object_units)
    obj_position = args.object_position or (0.6, 0.0, 0.8)
    placed = place_object(obj, np.asarray(obj_position, dtype=np.float64),
                          math.radians(args.object_yaw))
    start = args.start_position or _default_start(obj_position)
    if args.start_yaw is None:
        yaw = math.atan2(obj_position[1] - start[1], obj_position[0] - start[0])
    else:
        yaw = math.radians(args.start_yaw)

    body = create_body("anny")
    shape = body.default_shape()
    rotations, translation = standing_pose(
        body, shape, torch.tensor([start], dtype=torch.float32),
        torch.tensor([yaw], dtype=torch.float32))
    with torch.no_grad():
        vertices = body(rotations, translation, shape).vertices[0].numpy()
    body_mesh = trimesh.Trimesh(vertices, body.faces.numpy(), process=False)
    object_mesh = trimesh.Trimesh(placed.vertices, placed.faces, process=False)

    with _staging(args.out) as stage:
        body_mesh.export(stage / "body.ply")
        object_mesh.export(stage / "object.ply")
        scene = trimesh.Scene()
        scene.add_geometry(body_mesh, geom_name="body")
        scene.add_geometry(object_mesh, geom_name="object")
        scene.export(stage / "scene.glb")
        np.savez(stage / "pose.npz", rotations=rotations[0].numpy(),
                 translation=translation[0].numpy(), shape=shape[0].numpy(),
                 body_model=np.array(body.name), object_pose=placed.pose)
    sys.stdout.write(f"wrote {args.out}/scene.glb, body.ply, object.ply, pose.npz\n")


def _cmd_generate(args: argparse.Namespace) -> int | None:
    import numpy as np

    from goalgrasp._device import resolve_device
    from goalgrasp.batch import check_formats, cli_bodies, write_motions
    from goalgrasp.pipeline import generate, gnet_solver_options

    dev = resolve_device(args.device)  # no GPU for cuda: one line, nothing written
    if args.batch is not None:
        from goalgrasp.batch import run_batch_command

        return run_batch_command(args)
    formats = check_formats(args.formats, args.body)
    if args.samples < 1:
        raise ValueError(f"--samples must be at least 1, got {args.samples}")
    if args.body == "smplx" and args.gnet is None and args.mnet is None:
        from goalgrasp.cli_retarget import run_generate_smplx

        return run_generate_smplx(args, formats)  # on the shipped Anny networks (issue 18)
    obj = _load_cli_object(args.object, args.object_units)
    obj_position = np.asarray(args.object_position or (0.6, 0.0, 0.8), dtype=np.float64)
    start = args.start_position or _default_start(obj_position)
    heading = None if args.start_yaw is None else math.radians(args.start_yaw)
    body, runner = cli_bodies(args.body, args.smplx_model, dev)
    motions = generate(obj, obj_position, math.radians(args.object_yaw), start_position=start,
                       start_heading=heading, samples=args.samples, seed=args.seed, body=runner,
                       gnet=args.gnet, mnet=args.mnet, progress=not args.quiet,
                       support=args.support, hand=args.hand, device=dev,
                       **gnet_solver_options(args.gnet_solver))
    with _staging(args.out) as stage:
        write_motions(stage, motions, formats, body, progress=not args.quiet)
    frames = ", ".join(str(m.num_frames) for m in motions)
    sys.stdout.write(f"wrote {len(motions)} motion(s) ({frames} frames at 30 fps) to "
                     f"{args.out}: {', '.join(formats)}\n")


def _cmd_grasp(args: argparse.Namespace) -> None:
    import numpy as np

    from goalgrasp._device import resolve_device
    from goalgrasp.export import write_glb
    from goalgrasp.goal_grasp import GoalGraspModel
    from goalgrasp.motion import save_motion
    from goalgrasp.pipeline import gnet_solver_options, grasp

    dev = resolve_device(args.device)  # no GPU for cuda: one line, nothing written
    if args.samples < 1:
        raise ValueError(f"--samples must be at least 1, got {args.samples}")
    obj = _load_cli_object(args.object, args.object_units)
    obj_position = np.asarray(args.object_position or (0.6, 0.0, 0.8), dtype=np.float64)
    start = args.start_position or _default_start(obj_position)
    motions = grasp(obj, obj_position, math.radians(args.object_yaw), start_position=start,
                    samples=args.samples, seed=args.seed, refine=not args.no_refine,
                    gnet=(model := GoalGraspModel.load(args.weights, device=dev)),
                    support=args.support, hand=args.hand, device=dev,
                    refine_config=gnet_solver_options(args.gnet_solver).get(
                        "gnet_refine_config"))
    writer = model.body if dev.type == "cpu" else GoalGraspModel.load(args.weights).body
    with _staging(args.out) as stage:
        for i, motion in enumerate(motions):
            name = "grasp" if len(motions) == 1 else f"grasp_{i:03d}"
            save_motion(stage / f"{name}.npz", motion)
            write_glb(stage / f"{name}.glb", motion, writer)
    sys.stdout.write(f"wrote {len(motions)} goal grasp(s) to {args.out} (.npz in the motion "
                     "format, one frame; .glb to view)\n")


def _cmd_render(args: argparse.Namespace) -> None:
    from goalgrasp.export.video import default_camera, write_video
    from goalgrasp.motion import load_motion

    try:
        size = tuple(int(x) for x in args.size.lower().split("x"))
        if len(size) != 2:
            raise ValueError
    except ValueError:
        raise ValueError(f"--size must be WIDTHxHEIGHT, e.g. 640x480, got {args.size!r}"
                         ) from None
    motion = load_motion(args.motion)
    camera = default_camera(motion, size, args.azimuth, args.elevation)
    out = write_video(args.out or args.motion.with_suffix(".mp4"), motion, fps=motion.fps,
                      camera=camera, hand_view=args.hand_view, progress=not args.quiet)
    sys.stdout.write(f"wrote {out}\n")


def _cmd_view(args: argparse.Namespace) -> None:
    import webbrowser

    from goalgrasp.export.viewer import write_viewer
    from goalgrasp.motion import load_motion

    out = write_viewer(args.out or args.motion.with_suffix(".html"), load_motion(args.motion))
    sys.stdout.write(f"wrote {out}\n")
    if not args.no_open:
        webbrowser.open(out.resolve().as_uri())


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from goalgrasp.evaluate.run import run_evaluate

    return run_evaluate(args)


def _cmd_study(args: argparse.Namespace) -> int | None:
    from goalgrasp.study.cli import run_study

    return run_study(args)


def _cmd_train(args: argparse.Namespace) -> int:
    if args.train_command == "mnet":
        from goalgrasp.train.mnet import MNET_COMMAND as command
    else:
        from goalgrasp.train.gnet import GNET_COMMAND as command
    return command.run(args)


def _cmd_retarget(args: argparse.Namespace) -> None:
    from goalgrasp.cli_retarget import run_retarget

    run_retarget(args)


def _cmd_data(args: argparse.Namespace) -> None:
    from goalgrasp.data.grab import convert_grab

    s = convert_grab(args.grab_root, args.smplx_model, args.out, kind=args.kind,
                     stride=args.stride, progress=not args.quiet)
    f = s["files"]
    sys.stdout.write(f"{sum(f.values())} {args.kind} files from {s['converted']} of "
                     f"{s['sequences']} GRAB sequences (train {f['train']}, validation "
                     f"{f['validation']}, test {f['test']}) in {args.out}\n")


COMMANDS = {"setup": _cmd_setup, "info": _cmd_info, "pose": _cmd_pose, "corpus": run_corpus,
            "data": _cmd_data, "render": _cmd_render, "view": _cmd_view, "train": _cmd_train,
            "grasp": _cmd_grasp, "generate": _cmd_generate, "study": _cmd_study,
            "evaluate": _cmd_evaluate, "retarget": _cmd_retarget}


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if not w.startswith("-")), "")
    args = build_parser(command).parse_args(words)
    _configure_logging(args.quiet, args.verbose)
    try:
        return COMMANDS[args.command](args) or 0
    except (ValueError, FileNotFoundError, OSError) as exc:
        sys.stderr.write(f"goalgrasp: error: {exc}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
