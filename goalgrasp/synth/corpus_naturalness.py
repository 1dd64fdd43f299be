"""The naturalness part of the motion corpus report: the corpus's figures, the CMU rows, the
targets (issue 14) and whether they are met.

Each accepted sequence is measured by
:func:`goalgrasp.metrics.body_naturalness.sequence_naturalness` (joints by ``body.roles``, toe
points on the soles, the "at the grasp" figures at its grasp frame) and turned into the row keys
of ``goalgrasp.evaluate``'s rows (``goalgrasp.metrics.body_naturalness.naturalness_row``); the
CMU walks by
:func:`goalgrasp.data.mocap.cmu_naturalness_reference` (the BVH walks split into corpus and
held-out subjects, and the ASF/AMC walks), the same code. Targets:
:data:`goalgrasp.data.mocap.NATURALNESS_TARGETS`; the knee target is relative to the median of
the CMU BVH walks of the corpus subjects (else the ASF/AMC ones).

Conventions: meters, degrees, m/s; shares 0-1, percentages 0-100.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np

from goalgrasp.metrics.body_naturalness import naturalness_row

__all__ = ["NATURALNESS_ROWS", "corpus_naturalness", "naturalness_lines"]

#: (row key, label, unit) of the report's naturalness rows.
NATURALNESS_ROWS = (
    ("stance_width_walk_m", "stance width, walking", "m"),
    ("stance_width_grasp_m", "stance width at the grasp", "m"),
    ("peak_knee_flexion_deg", "peak knee flexion in swing", "deg"),
    ("trunk_lateral_lean_walk_deg", "trunk lateral lean, walking", "deg"),
    ("trunk_lateral_lean_grasp_deg", "trunk lateral lean at the grasp", "deg"),
    ("trunk_forward_lean_grasp_deg", "trunk forward lean at the grasp", "deg"),
    ("head_roll_walk_deg", "head roll, walking", "deg"),
    ("head_roll_grasp_deg", "head roll at the grasp", "deg"),
    ("arm_swing_m", "arm swing", "m"),
    ("foot_strikes", "foot strikes", ""),
    ("alternation", "alternation", "share"),
    ("double_support_share", "double support", "share"),
    ("walking_speed_m_s", "walking speed", "m/s"),
)


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
    if not len(a):
        return {}
    return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)),
            "p90": float(np.percentile(a, 90)), "p95": float(np.percentile(a, 95)),
            "n": float(len(a))}


@functools.lru_cache(maxsize=4)
def _cmu_groups(bvh_dir: str | None, cmu_dir: str | None) -> dict[str, dict[str, float]]:
    from goalgrasp.data.mocap import cmu_naturalness_reference

    table = cmu_naturalness_reference(bvh_dir, cmu_dir)
    return {label: {**naturalness_row(g), "clips": g["clips"]}
            for label, g in table["groups"].items()}


def corpus_naturalness(files: list[Path], distances: list[float | None], body,
                       bvh_dir: Path | None = None, cmu_dir: Path | None = None
                       ) -> dict[str, Any]:
    """The naturalness section of the report.

    Args:
        files: accepted sequence files.
        distances: (len(files),) each sequence's start distance, m (None: unknown).
        body: the Anny body that poses them.
        bvh_dir: ``shared/data/mocap/cmu_bvh`` or None; cmu_dir: ``shared/data/mocap/cmu``.
    Returns:
        ``{"corpus": {row key: median/p10/p90/p95/n}, "speed_2_3m": stats,
        "alternating_1m_pct": float or None, "cmu": {group: {row key: median}},
        "targets": [{"figure", "target", "value", "met"}]}``.
    """
    from goalgrasp.data.mocap import CORPUS_GROUP, NATURALNESS_TARGETS
    from goalgrasp.data.sequence import load_sequence
    from goalgrasp.metrics.body_naturalness import sequence_naturalness

    rows = [naturalness_row(sequence_naturalness(load_sequence(f), body)) for f in files]
    corpus = {key: _stats([r[key] for r in rows]) for key, _, _ in NATURALNESS_ROWS}
    mid = [r["walking_speed_m_s"] for r, d in zip(rows, distances, strict=True)
           if d is not None and 2.0 <= d <= 3.0]
    far = [r["alternating_pairs"] >= 1 for r, d in zip(rows, distances, strict=True)
           if d is not None and d >= 1.0]
    out: dict[str, Any] = {"corpus": corpus, "speed_2_3m": _stats(mid),
                           "alternating_1m_pct": 100.0 * float(np.mean(far)) if far else None,
                           "cmu": {}}
    if (bvh_dir and Path(bvh_dir).is_dir()) or (cmu_dir and Path(cmu_dir).is_dir()):
        out["cmu"] = _cmu_groups(str(bvh_dir) if bvh_dir and Path(bvh_dir).is_dir() else None,
                                 str(cmu_dir) if cmu_dir and Path(cmu_dir).is_dir() else None)
    ref = out["cmu"].get(CORPUS_GROUP) or next(iter(out["cmu"].values()), {})
    knee_ref = ref.get("peak_knee_flexion_deg", math.nan)
    g = lambda key, stat: corpus.get(key, {}).get(stat, math.nan)  # noqa: E731
    checks = {
        "stance_width_walk_m": (g("stance_width_walk_m", "median"),
                                lambda v: 0.06 <= v <= 0.20),
        "stance_width_grasp_m": (g("stance_width_grasp_m", "p95"), lambda v: v <= 0.35),
        "peak_knee_flexion_deg": (g("peak_knee_flexion_deg", "median"),
                                  lambda v: abs(v - knee_ref) <= 10.0),
        "trunk_lateral_lean_grasp_deg": ((g("trunk_lateral_lean_grasp_deg", "median"),
                                          g("trunk_lateral_lean_grasp_deg", "p95")),
                                         lambda v: v[0] <= 6.0 and v[1] <= 15.0),
        "head_roll_grasp_deg": ((g("head_roll_grasp_deg", "median"),
                                 g("head_roll_grasp_deg", "p95")),
                                lambda v: v[0] <= 8.0 and v[1] <= 15.0),
        "walking_speed_m_s": (out["speed_2_3m"].get("median", math.nan),
                              lambda v: 0.8 <= v <= 1.4),
        "alternating_pairs": (math.nan if out["alternating_1m_pct"] is None
                              else out["alternating_1m_pct"], lambda v: v >= 100.0),
    }
    targets = []
    for key, what, target in NATURALNESS_TARGETS:
        value, ok = checks[key]
        vals = value if isinstance(value, tuple) else (value,)
        known = all(math.isfinite(v) for v in vals)
        if key == "peak_knee_flexion_deg":
            known = known and math.isfinite(knee_ref)
            target = f"{target} ({knee_ref:.0f} deg)" if math.isfinite(knee_ref) else target
        targets.append({"figure": what, "target": target,
                        "value": [float(v) for v in vals] if known else None,
                        "met": bool(ok(value)) if known else None})
    out["targets"] = targets
    return out


def _cell(x: float | None, fmt: str = "{:.3g}") -> str:
    return "-" if x is None or not math.isfinite(x) else fmt.format(x)


def naturalness_lines(nat: dict[str, Any]) -> list[str]:
    """Markdown: the corpus's figures beside the CMU groups, then the targets."""
    groups = list(nat.get("cmu", {}))
    lines = ["| figure | corpus median (p10-p90) | corpus p95 | "
             + " | ".join(f"{g} ({nat['cmu'][g]['clips']:.0f} clips)" for g in groups)
             + (" |" if groups else "|"),
             "|" + " --- |" * (3 + len(groups))]
    for key, label, unit in NATURALNESS_ROWS:
        c = nat["corpus"].get(key) or {}
        here = (f"{_cell(c['median'])} ({_cell(c['p10'])}-{_cell(c['p90'])})" if c else "-")
        cmu = [_cell(nat["cmu"][g].get(key)) for g in groups]
        lines.append(f"| {label}{f' ({unit})' if unit else ''} | {here} | {_cell(c.get('p95'))} | "
                     + " | ".join(cmu) + (" |" if groups else "|"))
    lines += ["", "CMU walks have no grasp frame: their 'at the grasp' cells give nothing.", "",
              "| target | corpus | target value | met |", "| --- | --- | --- | --- |"]
    for t in nat["targets"]:
        value = "-" if t["value"] is None else " / ".join(_cell(v) for v in t["value"])
        value += " %" if t["figure"].startswith("starts of") and t["value"] else ""
        met = "-" if t["met"] is None else ("yes" if t["met"] else "no")
        lines.append(f"| {t['figure']} | {value} | {t['target']} | {met} |")
    return lines
