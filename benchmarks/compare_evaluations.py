"""Two `goalgrasp evaluate` runs on the same scenarios, side by side, with the noise of each
change.

    python benchmarks/compare_evaluations.py BEFORE_DIR AFTER_DIR [--resamples 2000] [--seed 0]

Per distance band, for the motions both runs made (matched by scenario and sample): each
figure before and after, the change, and its 95 % interval from a paired bootstrap over the
motions (the pairs are resampled with replacement). A change inside its interval is within the
noise of that many motions: the pipeline amplifies rounding, so another seed or thread count
gives other motions, much as another draw of scenarios does. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: Figure name -> (row key, statistic over the motions, scale).
FIGURES: dict[str, tuple[str, Callable[[np.ndarray], float], float]] = {
    "holds %": ("holds", np.mean, 100.0),
    "fingers touch %": ("fingers_touch", np.mean, 100.0),
    "hand penetration, median mm": ("penetration_mm", np.median, 1.0),
    "head error, median deg": ("head_error_last_s_deg", np.median, 1.0),
    "foot sliding, mean %": ("foot_sliding_pct", np.mean, 1.0),
    "foot sliding, median %": ("foot_sliding_pct", np.median, 1.0),
    "support within 1 cm %": ("support_ok", np.mean, 100.0),
    "motions > 8 m/s %": ("max_vertex_speed_m_s", lambda x: float(np.mean(x > 8.0)), 100.0),
    "lowest vertex, median cm": ("ground_min_cm", np.median, 1.0),
    "peak knee flexion, median deg": ("peak_knee_flexion_deg", np.median, 1.0),
    "stance width walking, median m": ("stance_width_walk_m", np.median, 1.0),
    "seconds per motion, median": ("seconds_per_motion", np.median, 1.0),
}


def load_rows(folder: Path) -> dict[str, dict]:
    """The generated motions of an evaluate run, keyed by scenario and sample."""
    path = folder / "rows.jsonl"
    if not path.is_file():
        raise SystemExit(f"{path} not found: pass the --out folder of a goalgrasp evaluate run.")
    rows = {}
    for line in path.read_text().splitlines():
        for r in json.loads(line).get("rows", []):
            if r.get("source", "generated") == "generated":
                rows[f"{r['scenario']}#{r.get('sample', 0)}"] = r
    return rows


def compare(before: dict[str, dict], after: dict[str, dict], resamples: int, seed: int
            ) -> list[str]:
    """Markdown lines: per band, each figure's before, after, change and 95 % interval."""
    rng = np.random.default_rng(seed)
    keys = sorted(set(before) & set(after))
    lines = []
    for band in sorted({before[k]["band"] for k in keys}):
        ks = [k for k in keys if before[k]["band"] == band]
        lines += [f"\n### {band} ({len(ks)} motions)\n",
                  "| figure | before | after | change | 95 % interval of the change |",
                  "| --- | --- | --- | --- | --- |"]
        for name, (key, stat, scale) in FIGURES.items():
            x = np.array([np.nan if before[k].get(key) is None else float(before[k][key])
                          for k in ks])
            y = np.array([np.nan if after[k].get(key) is None else float(after[k][key])
                          for k in ks])
            ok = ~(np.isnan(x) | np.isnan(y))
            x, y = x[ok], y[ok]
            if not len(x):
                continue
            picks = rng.integers(0, len(x), (resamples, len(x)))
            boots = [scale * (stat(y[i]) - stat(x[i])) for i in picks]
            lo, hi = np.percentile(boots, [2.5, 97.5])
            change = scale * (stat(y) - stat(x))
            lines.append(f"| {name} | {scale * stat(x):.2f} | {scale * stat(y):.2f} | "
                         f"{change:+.2f} | {lo:+.2f} .. {hi:+.2f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--resamples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    before, after = load_rows(args.before), load_rows(args.after)
    if not set(before) & set(after):
        raise SystemExit("the two runs share no scenario: run both with the same evaluate options.")
    print("\n".join(compare(before, after, args.resamples, args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
