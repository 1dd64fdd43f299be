"""The paper's refinement ablation for MNet: roll-outs with and without the refinement.

MNet is rolled out from the first frame of held-out corpus sequences (validation objects) to
each sequence's own goal grasp (its grasp frame, so GNet plays no part), then measured with
the shared metrics (``goalgrasp.evaluate.motion_eval.evaluate_rollouts``) three ways: the
roll-out as it stopped, the roll-out with the MNet refinement, and the corpus sequences
themselves (the reference). GNet's own with/without-refinement table is
``benchmarks/bench_gnet.py`` / ``goalgrasp.evaluate.gnet_eval`` (docs/gnet.md).

    python benchmarks/ablation_refinement.py --data CORPUS/motions/motions \\
        [--max-sequences 64] [--mnet CKPT] [--gso-dir ../shared/data/objects/gso] [--json F]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from goalgrasp.evaluate.motion_eval import evaluate_rollouts
from goalgrasp.rollout import MotionModel

COLUMNS = (("holds_pct", "grasp holds (%)", "{:.0f}"),
           ("reached_pct", "reached by MNet alone (%)", "{:.0f}"),
           ("foot_sliding_pct", "foot sliding (%)", "{:.1f}"),
           ("ground_min_cm", "lowest vertex (cm)", "{:.1f}"),
           ("penetration_mm", "hand penetration (mm)", "{:.1f}"),
           ("head_error_last_s_deg", "head error, last 1 s (°)", "{:.1f}"),
           ("max_vertex_speed_m_s", "fastest vertex (m/s)", "{:.1f}"),
           ("duration_s", "duration (s)", "{:.2f}"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="motion sequence folder")
    parser.add_argument("--max-sequences", type=int, default=64)
    parser.add_argument("--mnet", default=None, help="MNet checkpoint (default: shipped)")
    parser.add_argument("--gso-dir", default=None)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    model = MotionModel.load(args.mnet)
    rows = {}
    for refine in (False, True):
        started = time.perf_counter()
        out = evaluate_rollouts(model, args.data, max_sequences=args.max_sequences,
                                refine=refine, gso_dir=args.gso_dir)
        rows["MNet + refinement" if refine else "MNet alone"] = out["generated"]
        rows["corpus (reference)"] = out["corpus"]
        print(f"refine={refine}: {out['generated']['motions']} motions in "
              f"{time.perf_counter() - started:.0f} s", flush=True)
    print("\n| | " + " | ".join(label for _, label, _ in COLUMNS) + " |")
    print("| --- " * (len(COLUMNS) + 1) + "|")
    for name in ("MNet alone", "MNet + refinement", "corpus (reference)"):
        cells = [fmt.format(rows[name][key]) if key in rows[name] else "-"
                 for key, _, fmt in COLUMNS]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if args.json:
        args.json.write_text(json.dumps({k: {m: v for m, v in r.items() if m != "per_motion"}
                                         for k, r in rows.items()}, indent=1, default=float))


if __name__ == "__main__":
    main()
