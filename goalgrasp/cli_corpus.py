"""The ``goalgrasp corpus`` command (registered by :mod:`goalgrasp.cli`):

    goalgrasp corpus grasps --objects builtin|DIR --n N --out DIR [...]
    goalgrasp corpus motions --grasps GRASP_DIR --n N --out DIR [...]
    goalgrasp corpus make --objects builtin|DIR --n N --out DIR [...]

The corpus code (:mod:`goalgrasp.synth`) is imported only when the command runs.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from goalgrasp._device import add_device_argument

__all__ = ["add_corpus_parser", "run_corpus"]


def add_corpus_parser(subparsers: argparse._SubParsersAction,
                      add_parallel: Callable[..., None],
                      add_common: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add ``corpus grasps|motions|make`` to ``subparsers``; ``add_parallel`` and
    ``add_common`` add the command line's shared ``--workers``/``--ray`` and
    ``--quiet``/``--verbose`` options."""
    p = subparsers.add_parser("corpus", help="make the synthetic training corpus")
    corpus = p.add_subparsers(dest="corpus_command", required=True)

    def command(name: str, text: str, source: str, what: str) -> argparse.ArgumentParser:
        c = corpus.add_parser(name, help=text)
        if source == "objects":
            c.add_argument("--objects", default="builtin", help="'builtin', a GSO-style folder "
                           "(index.json) or a folder of mesh files")
        else:
            c.add_argument("--grasps", type=Path, required=True,
                           help="a grasp corpus folder (from `goalgrasp corpus grasps`)")
        c.add_argument("--n", type=int, required=True, help=f"number of {what} to make")
        c.add_argument("--out", type=Path, required=True,
                       help="output folder (resumes if present)")
        c.add_argument("--seed", type=int, default=0)
        add_parallel(c, max(1, os.cpu_count() or 1))
        add_device_argument(c)
        add_common(c)
        return c

    g = command("grasps", "whole-body static grasps (resumable, parallel)", "objects", "scenes")
    g.add_argument("--per-scene", type=int, default=6,
                   help="grasps kept per scene (different hand grasps, most natural first)")
    g.add_argument("--scenes-per-batch", type=int, default=8,
                   help="scenes whose whole-body poses are solved in one batch")
    m = command("motions", "approach-and-grasp sequences from a grasp corpus", "grasps",
                "sequences")
    m.add_argument("--gso-dir", default=None, help="GSO folder for gso: objects")
    k = command("make", "grasps, then sequences: the whole corpus in one go", "objects",
                "sequences")
    for corpus_cmd in (m, k):
        corpus_cmd.add_argument("--validation-share", type=float, default=0.1,
                            help="share of the sequences made from validation grasps")


def run_corpus(args: argparse.Namespace) -> None:
    """Run ``goalgrasp corpus grasps|motions|make`` and print its one-line summary."""
    from goalgrasp.synth.corpus_grasps import run_grasp_corpus
    from goalgrasp.synth.corpus_motions import run_motion_corpus

    if args.corpus_command in ("motions", "make"):
        grasps, gso = getattr(args, "grasps", None), getattr(args, "gso_dir", None)
        if args.corpus_command == "make":
            # About 3 grasps per scene; each grasp serves a few starts.
            scenes = max(8, -(-args.n // 4))
            grasps = args.out / "grasps"
            run_grasp_corpus(args.objects, scenes, grasps, seed=args.seed, device=args.device,
                             workers=args.workers, progress=not args.quiet, ray=args.ray)
            gso = str(args.objects) if (Path(args.objects) / "index.json").exists() else None
        report = run_motion_corpus(grasps, args.n, args.out / "sequences"
                                   if args.corpus_command == "make" else args.out,
                                   seed=args.seed, workers=args.workers, ray=args.ray,
                                   progress=not args.quiet, gso_dir=gso,
                                   validation_share=args.validation_share,
                                   device=args.device)
        rate = report["this_run"]["sequences_per_hour"]
        sys.stdout.write(f"{report['passed']} of {report['sequences']} sequences passed the gate"
                         f" ({100 * report['pass_rate']:.1f} %"
                         + (f", {rate:.0f} sequences/hour this run" if rate else "")
                         + f"); report in {args.out}/report/report.md\n")
        return

    report = run_grasp_corpus(args.objects, args.n, args.out, seed=args.seed,
                              workers=args.workers, per_scene=args.per_scene,
                              scenes_per_batch=args.scenes_per_batch,
                              progress=not args.quiet, ray=args.ray, device=args.device)
    rate = report["this_run"]["grasps_per_second"]
    sys.stdout.write(
        f"{report['accepted']} grasps from {report['scenes']} scenes "
        f"(gate pass rate {100 * report['gate_pass_rate']:.1f} %"
        + (f", {rate:.2f} grasps/s this run" if rate else "")
        + f"); report in {args.out}/report/report.md\n")
