"""Perceptual study kit (GOAL, CVPR 2022, Sec. 5): a static rating site of generated and
reference motion clips with catch trials, and the aggregation of the raters' CSVs into the
paper's mean ± std table. See ``docs/study.md``.

    from goalgrasp.study import make_study, aggregate, results_table
"""

from goalgrasp.study.aggregate import aggregate, results_table, write_results
from goalgrasp.study.design import CATCH_RULE, CSV_COLUMNS, FEATURES, QUESTIONS, rater_order
from goalgrasp.study.site import Study, make_study, study_order

__all__ = [
    "CATCH_RULE",
    "CSV_COLUMNS",
    "FEATURES",
    "QUESTIONS",
    "Study",
    "aggregate",
    "make_study",
    "rater_order",
    "results_table",
    "study_order",
    "write_results",
]
