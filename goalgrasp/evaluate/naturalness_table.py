"""The naturalness table of ``results.md``: posture and gait figures of every source.

One row per source and distance band, from the summaries of ``goalgrasp.evaluate.summary``
(the naturalness keys of ``goalgrasp.evaluate.rows.NATURALNESS_KEYS``), followed by the CMU
reference rows (all their clips: a walk has no start distance nor grasp, so its "at the grasp"
cells are "-"), measured by the same code (``goalgrasp.metrics.naturalness``), and the targets
(:data:`goalgrasp.data.mocap.NATURALNESS_TARGETS`). Units: meters, degrees, m/s, percent.
"""

from __future__ import annotations

import math
from typing import Any

from goalgrasp.data.mocap import NATURALNESS_TARGETS

__all__ = ["NATURALNESS_HEADER", "naturalness_line", "naturalness_table", "number_cell",
           "pair_cell", "targets_note"]

NATURALNESS_HEADER = (
    "| data | motions | stance width walking | stance width at grasp, median (p95) | "
    "peak knee flexion | trunk lateral lean walking | trunk lateral lean at grasp, median "
    "(p95) | trunk forward lean at grasp | head roll walking | head roll at grasp, median (p95) "
    "| arm swing | alternation | starts >= 1 m with 2 alternating steps | double support | "
    "walking speed |")
_COLUMNS = NATURALNESS_HEADER.count("|") - 1


def number_cell(v: Any, fmt: str = "{:.1f}", unit: str = "") -> str:
    """A table cell: ``v`` formatted with ``fmt`` and ``unit``, or "-" for None/NaN/inf."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return fmt.format(v) + unit


def pair_cell(a: Any, b: Any, fmt: str, unit: str) -> str:
    """A table cell "a (b)unit", or "-" when both are None."""
    if a is None and b is None:
        return "-"
    return f"{number_cell(a, fmt)} ({number_cell(b, fmt)}){unit}"


def naturalness_line(label: str, s: dict[str, Any]) -> str:
    """One Markdown row of a :func:`goalgrasp.evaluate.summary.summarise` dict."""
    cells = [
        label, str(s["motions"]),
        number_cell(s["stance_width_walk_median_m"], "{:.2f}", " m"),
        pair_cell(s["stance_width_grasp_median_m"], s["stance_width_grasp_p95_m"], "{:.2f}", " m"),
        number_cell(s["peak_knee_flexion_median_deg"], "{:.0f}", " deg"),
        number_cell(s["trunk_lateral_lean_walk_median_deg"], "{:.1f}", " deg"),
        pair_cell(s["trunk_lateral_lean_grasp_median_deg"], s["trunk_lateral_lean_grasp_p95_deg"],
              "{:.1f}", " deg"),
        number_cell(s["trunk_forward_lean_grasp_median_deg"], "{:.1f}", " deg"),
        number_cell(s["head_roll_walk_median_deg"], "{:.1f}", " deg"),
        pair_cell(s["head_roll_grasp_median_deg"], s["head_roll_grasp_p95_deg"], "{:.1f}", " deg"),
        number_cell(s["arm_swing_median_m"], "{:.2f}", " m"),
        number_cell(s["alternation_median"], "{:.2f}"),
        number_cell(s["alternating_pct"], "{:.0f}", " %"),
        number_cell(s["double_support_median"], "{:.2f}"),
        number_cell(s["walking_speed_median_m_s"], "{:.2f}", " m/s"),
    ]
    return "| " + " | ".join(cells) + " |"


def naturalness_table(lines: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """The Markdown table of (label, summary) rows, those with motions only."""
    return [NATURALNESS_HEADER, "|" + " --- |" * _COLUMNS] + [
        naturalness_line(label, s) for label, s in lines if s["motions"]]


def targets_note() -> str:
    """One line listing the corpus targets."""
    return "Targets (issue 14): " + "; ".join(f"{what} {target}"
                                              for _, what, target in NATURALNESS_TARGETS) + "."
