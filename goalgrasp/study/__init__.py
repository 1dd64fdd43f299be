"""Perceptual study kit (GOAL, CVPR 2022, Sec. 5): a static rating site of generated and
reference motion clips with catch trials, and the aggregation of the raters' CSVs into the
paper's mean ± std table. See ``docs/study.md``.

    from goalgrasp.study import make_study, aggregate, results_table

The names load on first use (PEP 562), so the command line can build its ``study`` options
(``goalgrasp.study.cli``) without importing the renderer and the exporters.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from goalgrasp._lazy import lazy_names

if TYPE_CHECKING:
    from goalgrasp.study.aggregate import aggregate, results_table, write_results
    from goalgrasp.study.design import CATCH_RULE, CSV_COLUMNS, FEATURES, QUESTIONS, rater_order
    from goalgrasp.study.site import Study, make_study, study_order

_PUBLIC = {
    "aggregate": "goalgrasp.study.aggregate",
    "results_table": "goalgrasp.study.aggregate",
    "write_results": "goalgrasp.study.aggregate",
    "CATCH_RULE": "goalgrasp.study.design",
    "CSV_COLUMNS": "goalgrasp.study.design",
    "FEATURES": "goalgrasp.study.design",
    "QUESTIONS": "goalgrasp.study.design",
    "rater_order": "goalgrasp.study.design",
    "Study": "goalgrasp.study.site",
    "make_study": "goalgrasp.study.site",
    "study_order": "goalgrasp.study.site",
}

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


__getattr__, __dir__ = lazy_names(__name__, _PUBLIC)
