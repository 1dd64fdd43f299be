"""The ``goalgrasp study`` commands.

    goalgrasp study make --generated DIR|FILES... --reference DIR|FILES... --out SITE
    goalgrasp study aggregate CSV... --key SITE/key.json --out DIR

:func:`add_study_parser` adds them to the ``goalgrasp`` parser's subparsers; :func:`run_study`
runs the parsed arguments. Errors are raised (ValueError, FileNotFoundError, OSError) for the
main command to report in one line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_study_parser", "run_study", "run_make", "run_aggregate"]


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="print errors only")
    parser.add_argument("--verbose", action="store_true", help="print progress details")


def add_study_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``study make`` and ``study aggregate`` to ``subparsers`` (from
    ``parser.add_subparsers(dest="command")``); returns the ``study`` parser."""
    p = subparsers.add_parser("study", help="perceptual study: make the rating site, aggregate "
                              "the ratings")
    study = p.add_subparsers(dest="study_command", required=True)
    m = study.add_parser("make", help="render clips and write a static rating site")
    m.add_argument("--generated", type=Path, nargs="+", required=True, metavar="PATH",
                   help="generated motion.npz files, or folders holding them")
    m.add_argument("--reference", type=Path, nargs="+", required=True, metavar="PATH",
                   help="reference (ground-truth) motion.npz or sequence files, or folders")
    m.add_argument("--out", type=Path, required=True, help="site folder to create (new or "
                   "empty)")
    m.add_argument("--seed", type=int, default=0, help="fixes clip ids, catch clips and "
                   "orders (default 0)")
    m.add_argument("--catch", type=int, default=2, metavar="N",
                   help="catch clips every rater sees (default 2)")
    m.add_argument("--clips-per-rater", type=int, default=None, metavar="K",
                   help="rated clips per rater, a random subset per rater id (default: all)")
    m.add_argument("--size", default="640x480", help="clip WIDTHxHEIGHT in pixels")
    m.add_argument("--title", default="Motion rating study", help="page title")
    m.add_argument("--no-full-view", action="store_true",
                   help="let raters go on before a clip has played to its end")
    m.add_argument("--gso-dir", type=Path, default=None,
                   help="GSO object folder, for sequences with gso: objects")
    m.add_argument("--smplx-model", type=Path, default=None,
                   help="SMPL-X model file, for SMPL-X sequences")
    _common(m)
    a = study.add_parser("aggregate", help="raters' CSVs -> mean ± std table per feature")
    a.add_argument("csv", type=Path, nargs="+", help="CSV files the raters downloaded")
    a.add_argument("--key", type=Path, required=True, help="the site's key.json")
    a.add_argument("--out", type=Path, required=True, help="folder for results.json and "
                   "results.md")
    a.add_argument("--min-raters", type=int, default=10,
                   help="warn for items with fewer ratings (default 10, as in the paper)")
    a.add_argument("--max-catch-failures", type=int, default=0,
                   help="catch trials a rater may fail and still be kept (default 0)")
    _common(a)
    return p


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    return width, height


def run_make(args: argparse.Namespace) -> None:
    """``goalgrasp study make``: write the site and say where."""
    from goalgrasp.study.site import make_study

    s = make_study(args.generated, args.reference, args.out, seed=args.seed,
                   catch_trials=args.catch, clips_per_rater=args.clips_per_rater,
                   size=_size(args.size), require_full_view=not args.no_full_view,
                   title=args.title, gso_dir=args.gso_dir, smplx_model=args.smplx_model,
                   progress=not args.quiet)
    skipped = f"; skipped {len(s.skipped)} other npz files" if s.skipped else ""
    sys.stdout.write(f"wrote study {s.study} to {s.out}: {s.generated} generated, "
                     f"{s.reference} reference and {s.catch} catch clips{skipped}. Open "
                     f"{s.out / 'index.html'}; keep {s.out / 'key.json'} private\n")


def run_aggregate(args: argparse.Namespace) -> None:
    """``goalgrasp study aggregate``: write results.json and results.md, show the table."""
    from goalgrasp.study.aggregate import aggregate, results_table, write_results

    result = aggregate(args.csv, args.key, min_raters=args.min_raters,
                       max_catch_failures=args.max_catch_failures)
    json_path, md_path = write_results(result, args.out)
    if not args.quiet:
        sys.stdout.write(results_table(result))
    sys.stdout.write(f"wrote {json_path} and {md_path}\n")


def run_study(args: argparse.Namespace) -> None:
    """Run the parsed ``goalgrasp study ...`` arguments."""
    {"make": run_make, "aggregate": run_aggregate}[args.study_command](args)
