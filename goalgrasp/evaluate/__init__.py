"""Evaluation: scenarios, per-motion rows, summaries, reports and plots of generated and
reference motions, measured with the shared metric definitions of :mod:`goalgrasp.metrics`
(DESIGN §9).

Conventions (DESIGN §2): world frame, +z up, meters, 30 fps; units in the row keys' names.
"""

from goalgrasp.evaluate.gnet_eval import evaluate_gnet, gnet_table
from goalgrasp.evaluate.motion_eval import (
    evaluate_motions,
    evaluate_rollouts,
    motion_metrics,
    motion_table,
)
from goalgrasp.evaluate.run import EvaluateConfig, run_evaluation

__all__ = [
    "EvaluateConfig",
    "evaluate_gnet",
    "evaluate_motions",
    "evaluate_rollouts",
    "gnet_table",
    "motion_metrics",
    "motion_table",
    "run_evaluation",
]
