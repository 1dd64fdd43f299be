"""Corpus throughput: whole-body grasps per second and approach-and-grasp sequences per hour.

    python benchmarks/bench_corpus.py [--objects builtin|DIR] [--scenes 32] [--sequences 24]
                                      [--workers 2] [--out /tmp/goalgrasp_bench_corpus]

Runs the real corpus commands at their default settings into a fresh folder and prints the
wall-clock rates and the CPU seconds per item (the latter is what a core costs, whatever else
the machine is doing). Targets (issues 3 and 4): >= 2 grasps/s and 2,000 sequences in under an
hour on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import time
from pathlib import Path

from goalgrasp.synth.corpus_grasps import run_grasp_corpus
from goalgrasp.synth.corpus_motions import run_motion_corpus


def _cpu_seconds() -> float:
    """CPU time of this process and its finished children (the workers)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="builtin")
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--sequences", type=int, default=24)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=Path("/tmp/goalgrasp_bench_corpus"))
    args = parser.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    gso = str(args.objects) if (Path(args.objects) / "index.json").exists() else None

    cpu, wall = _cpu_seconds(), time.perf_counter()
    grasps = run_grasp_corpus(args.objects, args.scenes, args.out / "grasps",
                              workers=args.workers, progress=False)
    cpu, wall = _cpu_seconds() - cpu, time.perf_counter() - wall
    kept = grasps["accepted"]
    print(f"grasps: {args.scenes} scenes, {grasps['candidates']} solved, {grasps['passed']} "
          f"passed ({100 * grasps['gate_pass_rate']:.1f} %), {kept} kept")
    print(f"  {kept / wall:.2f} grasps/s wall with {args.workers} workers "
          f"(incl. start-up and report), {cpu / max(kept, 1):.2f} CPU s per grasp")

    cpu, wall = _cpu_seconds(), time.perf_counter()
    seqs = run_motion_corpus(args.out / "grasps", args.sequences, args.out / "sequences",
                             workers=args.workers, progress=False, gso_dir=gso, report=False)
    cpu, wall = _cpu_seconds() - cpu, time.perf_counter() - wall
    print(f"sequences: {seqs['sequences']} made, {seqs['passed']} passed "
          f"({100 * seqs['pass_rate']:.1f} %)")
    per_hour = 3600 * seqs["sequences"] / wall
    print(f"  {per_hour:.0f} sequences/hour wall with {args.workers} workers, "
          f"{cpu / seqs['sequences']:.2f} CPU s per sequence; 2,000 sequences take "
          f"{2000 / per_hour:.2f} h at this rate")


if __name__ == "__main__":
    main()
