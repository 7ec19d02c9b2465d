"""Evaluation protocol: per-category AUROC, seed aggregation, results tables, timing."""

from vorausad.evaluate.auroc import (
    PAPER_ROW_ORDER,
    CategoryAUROC,
    SeedSummary,
    aggregate_seeds,
    category_label,
    per_category_auroc,
    roc_auc,
    row_order,
)
from vorausad.evaluate.results import Results, RunRecord, merge_results
from vorausad.evaluate.timing import Timer, inference_ms_per_cycle

__all__ = [
    "PAPER_ROW_ORDER",
    "CategoryAUROC",
    "Results",
    "RunRecord",
    "SeedSummary",
    "Timer",
    "aggregate_seeds",
    "category_label",
    "inference_ms_per_cycle",
    "merge_results",
    "per_category_auroc",
    "roc_auc",
    "row_order",
]
