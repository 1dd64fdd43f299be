"""Summaries of per-motion rows (``goalgrasp.evaluate.rows``): one figure per table column.

Every statistic skips rows without the metric and non-finite (None) values, so a CMU clip,
which has no hand or head metric, adds to the gait columns only; a statistic over no value is
None (shown as "-"). Percentages are 0-100. ``alternating_pct`` is the share of the motions
starting at least :data:`ALTERNATING_FROM_M` away that take two steps on alternating feet
(``alternating_pairs`` >= 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

__all__ = ["SUMMARY_KEYS", "group_rows", "summarise", "values"]

# (summary key, row key, statistic); "share" is the percentage of true values.
_STATS: tuple[tuple[str, str, str], ...] = (
    ("holds_pct", "holds", "share"),
    ("fingers_touch_pct", "fingers_touch", "share"),
    ("contact_spread_median_deg", "contact_spread_deg", "median"),
    ("reached_pct", "reached", "share"),
    ("foot_sliding_median_pct", "foot_sliding_pct", "median"),
    ("foot_sliding_mean_pct", "foot_sliding_pct", "mean"),
    ("foot_sliding_joints_median_pct", "foot_sliding_joints_pct", "median"),
    ("ground_min_median_cm", "ground_min_cm", "median"),
    ("ground_min_worst_cm", "ground_min_cm", "min"),
    ("ground_penetration_mean_pct", "ground_penetration_pct", "mean"),
    ("penetration_median_mm", "penetration_mm", "median"),
    ("penetration_p90_mm", "penetration_mm", "p90"),
    ("support_ok_pct", "support_ok", "share"),
    ("support_penetration_max_mm", "support_penetration_mm", "max"),
    ("head_error_median_deg", "head_error_last_s_deg", "median"),
    ("steps_median", "n_steps", "median"),
    ("max_vertex_speed_median_m_s", "max_vertex_speed_m_s", "median"),
    ("max_vertex_speed_max_m_s", "max_vertex_speed_m_s", "max"),
    ("walk_speed_median_m_s", "walk_speed_m_s", "median"),
    ("step_length_median_m", "step_length_m", "median"),
    ("cadence_median_steps_min", "cadence_steps_min", "median"),
    ("duration_median_s", "duration_s", "median"),
    ("seconds_per_motion_mean", "seconds_per_motion", "mean"),
    # naturalness (goalgrasp.evaluate.rows.NATURALNESS_KEYS)
    ("stance_width_walk_median_m", "stance_width_walk_m", "median"),
    ("stance_width_grasp_median_m", "stance_width_grasp_m", "median"),
    ("stance_width_grasp_p95_m", "stance_width_grasp_m", "p95"),
    ("peak_knee_flexion_median_deg", "peak_knee_flexion_deg", "median"),
    ("trunk_lateral_lean_walk_median_deg", "trunk_lateral_lean_walk_deg", "median"),
    ("trunk_lateral_lean_grasp_median_deg", "trunk_lateral_lean_grasp_deg", "median"),
    ("trunk_lateral_lean_grasp_p95_deg", "trunk_lateral_lean_grasp_deg", "p95"),
    ("trunk_forward_lean_grasp_median_deg", "trunk_forward_lean_grasp_deg", "median"),
    ("head_roll_walk_median_deg", "head_roll_walk_deg", "median"),
    ("head_roll_grasp_median_deg", "head_roll_grasp_deg", "median"),
    ("head_roll_grasp_p95_deg", "head_roll_grasp_deg", "p95"),
    ("arm_swing_median_m", "arm_swing_m", "median"),
    ("alternation_median", "alternation", "median"),
    ("double_support_median", "double_support_share", "median"),
    ("walking_speed_median_m_s", "walking_speed_m_s", "median"),
)
#: Starts at least this far (m) should take two alternating steps (``alternating_pct``).
ALTERNATING_FROM_M = 1.0
#: The keys :func:`summarise` returns besides ``motions``.
SUMMARY_KEYS = (*(k for k, _, _ in _STATS), "alternating_pct")

_FUNCS: dict[str, Callable[[np.ndarray], float]] = {
    "median": lambda a: float(np.median(a)),
    "mean": lambda a: float(np.mean(a)),
    "min": lambda a: float(np.min(a)),
    "max": lambda a: float(np.max(a)),
    "p90": lambda a: float(np.percentile(a, 90)),
    "p95": lambda a: float(np.percentile(a, 95)),
    "share": lambda a: 100.0 * float(np.mean(a)),
}


def values(rows: Iterable[dict[str, Any]], key: str) -> np.ndarray:
    """(N,) float64 finite values of ``key`` over ``rows`` (bools as 0/1; missing and None
    skipped)."""
    out = []
    for r in rows:
        v = r.get(key)
        if v is None or isinstance(v, str):
            continue
        v = float(v)
        if math.isfinite(v):
            out.append(v)
    return np.asarray(out, dtype=np.float64)


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """``motions`` (row count) and each :data:`SUMMARY_KEYS` figure over ``rows``.

    Args:
        rows: per-motion rows (``holds``/``reached`` bools, metrics with units in their names).
    Returns:
        key -> float, or None when no row has a finite value for it.
    """
    out: dict[str, Any] = {"motions": len(rows)}
    for key, source, stat in _STATS:
        a = values(rows, source)
        out[key] = _FUNCS[stat](a) if len(a) else None
    far = [r for r in rows if r.get("alternating_pairs") is not None
           and (_distance(r) or 0.0) >= ALTERNATING_FROM_M]
    out["alternating_pct"] = (100.0 * float(np.mean([r["alternating_pairs"] >= 1 for r in far]))
                              if far else None)
    return out


def _distance(row: dict[str, Any]) -> float | None:
    """A row's start distance: its scenario's (generated) or its own (sequences)."""
    d = row.get("scenario_distance_m", row.get("start_distance_m"))
    return None if d is None else float(d)


def group_rows(rows: Iterable[dict[str, Any]], key: str) -> dict[str, list[dict[str, Any]]]:
    """Rows by the value of ``key`` (as text), in order of first appearance; rows without it
    are left out."""
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get(key) is not None:
            out.setdefault(str(r[key]), []).append(r)
    return out


def band_of(distance: float | None, bands: tuple[tuple[float, float], ...]) -> str | None:
    """The label of the band holding ``distance`` (low <= d < high; the last band includes its
    high end), or None."""
    from goalgrasp.evaluate.scenarios import band_label

    if distance is None or not math.isfinite(distance):
        return None
    for i, (lo, hi) in enumerate(bands):
        if lo <= distance < hi or (i == len(bands) - 1 and distance == hi):
            return band_label((lo, hi))
    return None
