"""The paper's protocol (section "Metrics"): AUROC per anomaly category, then the unweighted mean.

Each category's anomalies are ranked against *all* test normals; the mean is taken over the
categories present, never one ROC over every sample (the category sizes would weight it).
Categories without anomalies are skipped and reported; without normals nothing can be
evaluated (``DataError``). Multi-seed runs are summarised as mean +- standard deviation over
seeds (sample std, ddof=1; 0 for a single run).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from vorausad import schema
from vorausad.errors import DataError


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` for binary ``labels`` (ties count one half).

    labels: (N,) bool, True = positive (anomaly). scores: (N,) float, higher = more anomalous.
    Computed as the Mann-Whitney statistic from mid-ranks.
    """
    labels = np.asarray(labels, dtype=bool)
    scores = np.asarray(scores, dtype=np.float64)
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    if n_pos == 0 or n_neg == 0:
        raise ValueError("AUROC needs at least one positive and one negative")
    order = np.argsort(scores, kind="mergesort")
    sorted_scores = scores[order]
    ranks = np.empty(scores.size, dtype=np.float64)
    # mid-ranks of tied groups (1-based)
    _, first, counts = np.unique(sorted_scores, return_index=True, return_counts=True)
    mid = first + (counts + 1) / 2.0
    ranks[order] = np.repeat(mid, counts)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


@dataclass(frozen=True)
class CategoryAUROC:
    """AUROC of one run, per anomaly category.

    Attributes:
        auroc: category id -> AUROC in [0, 1], for every category that has anomalies.
        n_anomalous: category id -> number of anomalous test cycles used.
        n_normal: number of normal test cycles (shared by every category).
        skipped: category id -> reason, for the expected categories that could not be evaluated.
    """

    auroc: dict[int, float]
    n_anomalous: dict[int, int]
    n_normal: int
    skipped: dict[int, str] = field(default_factory=dict)

    @property
    def mean(self) -> float:
        """Unweighted mean over the evaluated categories (NaN when there are none)."""
        return float(np.mean(list(self.auroc.values()))) if self.auroc else float("nan")

    def to_json(self) -> dict[str, object]:
        return {
            "auroc": {str(k): v for k, v in self.auroc.items()},
            "n_anomalous": {str(k): v for k, v in self.n_anomalous.items()},
            "n_normal": self.n_normal,
            "skipped": {str(k): v for k, v in self.skipped.items()},
            "mean": self.mean,
        }

    @classmethod
    def from_json(cls, obj: dict[str, object]) -> CategoryAUROC:
        def ints(d: object) -> dict[int, object]:
            return {int(k): v for k, v in dict(d).items()}  # type: ignore[call-overload]

        return cls(
            auroc={k: float(v) for k, v in ints(obj["auroc"]).items()},  # type: ignore[arg-type]
            n_anomalous={k: int(v) for k, v in ints(obj["n_anomalous"]).items()},  # type: ignore[call-overload]
            n_normal=int(obj["n_normal"]),  # type: ignore[call-overload]
            skipped={k: str(v) for k, v in ints(obj.get("skipped", {})).items()},
        )


def per_category_auroc(
    scores: np.ndarray,
    anomaly: np.ndarray,
    category: np.ndarray,
    *,
    expected: Iterable[int] | None = None,
    sample_id: np.ndarray | None = None,
) -> CategoryAUROC:
    """Per-category AUROC: each category's anomalies vs all normals.

    scores: (N,) anomaly scores; anomaly: (N,) bool; category: (N,) int ids of the cycles.
    expected: categories that should be present (e.g. ``schema.ANOMALY_CATEGORIES``); those
        without anomalies are listed in ``skipped``. Default: the categories of the anomalies.
    sample_id: (N,) ids used to name cycles in error messages.
    Raises ``DataError`` for NaN / infinite scores, no normal cycles, or no anomalies at all.
    """
    scores = np.asarray(scores, dtype=np.float64)
    anomaly = np.asarray(anomaly, dtype=bool)
    category = np.asarray(category, dtype=np.int64)
    if not (scores.shape == anomaly.shape == category.shape) or scores.ndim != 1:
        raise ValueError(f"scores, anomaly, category must be (N,) alike: {scores.shape}, {anomaly.shape}, {category.shape}")
    bad = np.flatnonzero(~np.isfinite(scores))
    if bad.size:
        ids = sample_id if sample_id is not None else np.arange(scores.size)
        raise DataError(
            f"{bad.size} of {scores.size} scores are NaN or infinite (first: cycle {int(ids[bad[0]])}); "
            "the model probably diverged"
        )
    normal = ~anomaly
    n_normal = int(normal.sum())
    if n_normal == 0:
        raise DataError("the test data has no normal cycles: AUROC needs normal cycles to compare against")
    present = sorted(int(c) for c in np.unique(category[anomaly]))
    if not present:
        raise DataError("the test data has no anomalous cycles: nothing to evaluate")
    wanted = sorted(set(present) | set(int(c) for c in expected)) if expected is not None else present
    auroc: dict[int, float] = {}
    counts: dict[int, int] = {}
    skipped: dict[int, str] = {}
    for cat in wanted:
        sel = anomaly & (category == cat)
        n = int(sel.sum())
        if n == 0:
            skipped[cat] = "no anomalous cycles in the test data"
            continue
        both = sel | normal
        auroc[cat] = roc_auc(sel[both], scores[both])
        counts[cat] = n
    return CategoryAUROC(auroc=auroc, n_anomalous=counts, n_normal=n_normal, skipped=skipped)


@dataclass(frozen=True)
class SeedSummary:
    """Mean and std over seeds of each category's AUROC and of the per-run mean."""

    mean: dict[int, float]
    std: dict[int, float]
    overall_mean: float
    overall_std: float
    n_runs: int
    category_std: float  # std over categories of the seed-mean AUROCs (the paper's "Mean" row +-)


def _std(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def aggregate_seeds(runs: Sequence[CategoryAUROC]) -> SeedSummary:
    """Summarise runs of one method over seeds (categories missing in a run are left out of it)."""
    if not runs:
        raise ValueError("no runs to aggregate")
    cats = sorted({c for r in runs for c in r.auroc})
    mean = {c: float(np.mean([r.auroc[c] for r in runs if c in r.auroc])) for c in cats}
    std = {c: _std([r.auroc[c] for r in runs if c in r.auroc]) for c in cats}
    per_run = [r.mean for r in runs]
    cat_std = float(np.std(list(mean.values()), ddof=0)) if mean else float("nan")
    return SeedSummary(
        mean=mean, std=std, overall_mean=float(np.mean(per_run)), overall_std=_std(per_run), n_runs=len(runs), category_std=cat_std
    )


#: The paper's row order of the results table (category ids).
PAPER_ROW_ORDER: tuple[int, ...] = (0, 10, 5, 6, 1, 2, 3, 4, 7, 8, 9, 11)


def row_order(categories: Iterable[int]) -> list[int]:
    """Categories in the paper's table order; ids outside it follow in ascending order."""
    cats = set(int(c) for c in categories)
    head = [c for c in PAPER_ROW_ORDER if c in cats]
    return head + sorted(cats - set(PAPER_ROW_ORDER))


def category_label(category: int, names: dict[int, str] | None = None) -> str:
    """Row label: the paper's label for official ids, else the data's own name."""
    if names and int(category) in names and names[int(category)] != schema.CATEGORIES.get(int(category)):
        return names[int(category)]
    return schema.CATEGORY_LABELS.get(int(category), (names or {}).get(int(category), f"category {int(category)}"))
