"""The SMPL-X paths of the ``goalgrasp`` command (registered by :mod:`goalgrasp.cli`):

    goalgrasp generate ... --body smplx --smplx-model PATH [--smplx-gender G] [--betas B ...]
    goalgrasp retarget MOTION.npz --smplx-model PATH [--smplx-gender G] [--betas B ...] --out DIR

Both make SMPL-X motions from the shipped Anny networks (:mod:`goalgrasp.retarget`) and write
``motion.npz`` (the motion format plus the SMPL-X parameters,
:mod:`goalgrasp.export.smplx_motion`), and as asked ``motion_amass.npz`` (AMASS-style), GLB,
BVH (SMPL-X's joint names), mp4, gif and the HTML viewer.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from goalgrasp._atomic import staging

__all__ = ["add_smplx_options", "add_retarget_parser", "run_generate_smplx", "run_retarget",
           "SMPLX_FORMATS"]

#: Formats the SMPL-X paths write.
SMPLX_FORMATS = ("npz", "amass", "glb", "bvh", "mp4", "gif", "html")
_SUFFIX = {"npz": ".npz", "amass": "_amass.npz", "glb": ".glb", "bvh": ".bvh", "mp4": ".mp4",
           "gif": ".gif", "html": ".html"}


def add_smplx_options(parser: argparse.ArgumentParser) -> None:
    """``--smplx-gender`` and ``--betas`` (``--smplx-model`` is the caller's)."""
    parser.add_argument("--smplx-gender", choices=["neutral", "female", "male"], default=None,
                        help="SMPL-X gender (default: from the model file's name, else neutral)")
    parser.add_argument("--betas", type=float, nargs="+", default=None, metavar="B",
                        help="SMPL-X shape coefficients (default: 10 zeros)")


def add_retarget_parser(sub) -> None:
    """The ``retarget`` subcommand."""
    p = sub.add_parser("retarget", help="an Anny motion.npz onto an SMPL-X body")
    p.add_argument("motion", type=Path, help="a motion.npz made on the default (anny) body")
    p.add_argument("--smplx-model", type=Path, default=None,
                   help="SMPL-X model file or folder (default: $GOALGRASP_SMPLX_DIR, cache)")
    add_smplx_options(p)
    p.add_argument("--formats", default="npz,amass,glb,bvh,html",
                   help=f"comma-separated: {', '.join(SMPLX_FORMATS)}")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--quiet", action="store_true", help="print errors only")
    p.add_argument("--verbose", action="store_true", help="print progress details")


def _formats(text: str) -> list[str]:
    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    unknown = [f for f in formats if f not in SMPLX_FORMATS]
    if unknown or not formats:
        raise ValueError(f"--formats: unknown {', '.join(unknown) or '(empty)'}; choose from "
                         f"{', '.join(SMPLX_FORMATS)}")
    return formats


def _smplx_body(args: argparse.Namespace):
    """(SMPL-X body, betas (S,), gender) from the flags; one-line errors name the fix."""
    from goalgrasp.body.smplx import SMPLXBody
    from goalgrasp.retarget.generate import check_betas, gender_of

    betas = args.betas
    num = 10 if betas is None else len(betas)
    body = SMPLXBody(args.smplx_model, num_betas=num, gender=args.smplx_gender or "neutral")
    try:
        betas = check_betas(body, betas)
    except ValueError as exc:
        raise ValueError(f"--betas: {exc}") from None
    return body, betas, args.smplx_gender or gender_of(body)


def _write(stage: Path, stem: str, motion, body, formats: list[str], quiet: bool) -> None:
    from goalgrasp.export import write_amass_npz, write_bvh, write_glb, write_video, write_viewer
    from goalgrasp.export.smplx_motion import save_smplx_motion

    gender = motion.meta.get("smplx_gender")
    writers = {
        "npz": lambda p: save_smplx_motion(p, motion, body, gender=gender),
        "amass": lambda p: write_amass_npz(p, motion, body, gender=gender),
        "glb": lambda p: write_glb(p, motion, body),
        "bvh": lambda p: write_bvh(p, motion, body),
        "mp4": lambda p: write_video(p, motion, progress=not quiet),
        "gif": lambda p: write_video(p, motion, size=(320, 240), progress=not quiet),
        "html": lambda p: write_viewer(p, motion),
    }
    for fmt in formats:
        writers[fmt](stage / f"{stem}{_SUFFIX[fmt]}")


def run_generate_smplx(args: argparse.Namespace, formats: list[str]) -> None:
    """``generate --body smplx`` on the shipped Anny networks (module docstring)."""
    import math

    import numpy as np

    from goalgrasp.cli import _default_start, _load_cli_object
    from goalgrasp.pipeline import gnet_solver_options
    from goalgrasp.retarget.generate import generate_smplx

    formats = _formats(",".join(formats))
    body, betas, gender = _smplx_body(args)
    obj = _load_cli_object(args.object, args.object_units)
    position = np.asarray(args.object_position or (0.6, 0.0, 0.8), dtype=np.float64)
    start = args.start_position or _default_start(position)
    heading = None if args.start_yaw is None else math.radians(args.start_yaw)
    motions = generate_smplx(obj, position, math.radians(args.object_yaw), betas, body=body,
                             gender=gender, start_position=start, start_heading=heading,
                             samples=args.samples, seed=args.seed, progress=not args.quiet,
                             support=args.support, hand=args.hand,
                             device=getattr(args, "device", None),
                             **gnet_solver_options(args.gnet_solver))
    with staging(args.out) as stage:
        for i, motion in enumerate(motions):
            stem = "motion" if len(motions) == 1 else f"motion_{i:03d}"
            _write(stage, stem, motion, body, formats, args.quiet)
    frames = ", ".join(str(m.num_frames) for m in motions)
    sys.stdout.write(f"wrote {len(motions)} SMPL-X motion(s) ({frames} frames at 30 fps, "
                     f"retargeted from Anny) to {args.out}: {', '.join(formats)}\n")


def run_retarget(args: argparse.Namespace) -> None:
    """``goalgrasp retarget`` (module docstring)."""
    from goalgrasp.motion import load_motion
    from goalgrasp.retarget.transfer import retarget_motion

    formats = _formats(args.formats)
    motion = load_motion(args.motion)
    body, betas, gender = _smplx_body(args)
    result = retarget_motion(motion, body, betas,
                             meta={"gender": gender, "smplx_model": Path(body.model_path).name})
    result.motion.meta["smplx_gender"] = gender
    with staging(args.out) as stage:
        _write(stage, "motion", result.motion, body, formats, args.quiet)
    r = result.report
    sys.stdout.write(f"wrote the SMPL-X motion ({result.motion.num_frames} frames; joint error "
                     f"body {r['fit_body_target_cm']:.2f} cm, fingers "
                     f"{r['fit_fingers_target_cm']:.2f} cm) to {args.out}: "
                     f"{', '.join(formats)}\n")
