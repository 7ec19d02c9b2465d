"""Figures from a benchmark's per-cycle scores (``scores.parquet``): ROC curves per category and
the score histogram of normal vs anomalous cycles, per method.

Each method is drawn with its **median run**: the run whose mean AUROC over categories is the
median of the method's runs (for an even number of runs the lower of the two middle ones), so a
figure shows a typical run, not the best. ROC curves follow the protocol: each category's
anomalies against *all* test normals. The histogram counts are on a log axis; the scores on a
log axis too, shifted by ``1 - min`` where a method has scores <= 0 (MVT-Flow's NLL; the axis
label says so).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from vorausad._io import save_figure
from vorausad.evaluate.auroc import category_label, row_order
from vorausad.evaluate.results import Results, RunRecord


def median_run(results: Results, method: str) -> RunRecord:
    """The run of ``method`` with the median mean AUROC (the lower middle one for an even count)."""
    runs = sorted(results.runs_of(method), key=lambda r: (r.auroc.mean, -1 if r.seed is None else r.seed))
    if not runs:
        raise ValueError(f"no run of {method}")
    return runs[(len(runs) - 1) // 2]


def run_scores(table: Any, run: RunRecord) -> dict[str, np.ndarray] | None:
    """score, anomaly, category arrays of one run's rows of a scores table (None when it has none)."""
    methods = np.asarray(table.column("method").to_pylist(), dtype=object)
    seeds = table.column("seed").to_pylist()
    sel = (methods == run.method) & np.array([s == run.seed for s in seeds], dtype=bool)
    if not sel.any():
        return None
    return {
        "score": table.column("score").to_numpy()[sel].astype(np.float64),
        "anomaly": np.asarray(table.column("anomaly").to_pylist(), dtype=bool)[sel],
        "category": table.column("category").to_numpy()[sel].astype(np.int64),
    }


def _median_scores(results: Results, table: Any) -> dict[str, tuple[RunRecord, dict[str, np.ndarray]]]:
    out = {}
    for method in results.methods():
        run = median_run(results, method)
        sc = run_scores(table, run)
        if sc is not None:
            out[method] = (run, sc)
    return out


def plot_roc_per_category(results: Results, table: Any, path: str | os.PathLike[str]) -> Path | None:
    """One panel per anomaly category, one ROC curve per method (its median run); None without scores."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.metrics import roc_auc_score, roc_curve

    chosen = _median_scores(results, table)
    if not chosen:
        return None
    cats = row_order({int(c) for _, sc in chosen.values() for c in np.unique(sc["category"][sc["anomaly"]])})
    ncol = 4
    nrow = max(1, -(-len(cats) // ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 3.0 * nrow), dpi=90, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, cat in enumerate(cats):
        ax = axes[k // ncol][k % ncol]
        for i, (method, (_run, sc)) in enumerate(chosen.items()):
            sel = (~sc["anomaly"]) | (sc["category"] == cat)
            y = sc["anomaly"][sel]
            if y.all() or not y.any():
                continue
            fpr, tpr, _ = roc_curve(y, sc["score"][sel])
            auc = roc_auc_score(y, sc["score"][sel])
            ax.plot(fpr, tpr, color=colors[i % len(colors)], lw=1.0, label=f"{method} {100 * auc:.1f}")
        ax.plot([0, 1], [0, 1], color="gray", lw=0.5, ls=":")
        ax.set_title(category_label(cat, results.category_names), fontsize=9)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="lower right")
        if k % ncol == 0:
            ax.set_ylabel("true positive rate", fontsize=8)
        if k // ncol == nrow - 1:
            ax.set_xlabel("false positive rate", fontsize=8)
    for k in range(len(cats), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    fig.suptitle("ROC per category (each category vs all test normals; median run per method, AUROC % in the legend)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_score_histograms(results: Results, table: Any, path: str | os.PathLike[str]) -> Path | None:
    """One panel per method: histogram of the test normals' and the anomalies' scores (log counts)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    chosen = _median_scores(results, table)
    if not chosen:
        return None
    ncol = min(4, len(chosen))
    nrow = -(-len(chosen) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol, 2.8 * nrow), dpi=90, squeeze=False)
    for k, (method, (run, sc)) in enumerate(chosen.items()):
        ax = axes[k // ncol][k % ncol]
        ok = np.isfinite(sc["score"])
        values = sc["score"][ok]
        anomalous = sc["anomaly"][ok]
        shift = 0.0
        if values.size and not (values > 0).all():  # e.g. MVT-Flow's NLL: log axis of score - min + 1
            shift = 1.0 - float(values.min())
        values = values + shift
        lo, hi = (float(values.min()), float(values.max())) if values.size else (1.0, 2.0)
        bins = np.geomspace(lo, hi * (1 + 1e-9) + 1e-12, 40)
        ax.set_xscale("log")
        ax.set_yscale("log")
        subs = (1.0,) if hi > 100 * lo else (1.0, 2.0, 5.0)  # labels at 1 (2, 5) x 10^k only:
        ax.xaxis.set_major_locator(LogLocator(subs=subs))
        for axis in (ax.xaxis, ax.yaxis):  # the default minor labels overlap
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.hist(values[anomalous], bins=bins, alpha=0.55, color="tab:red", label="anomalous")
        ax.hist(values[~anomalous], bins=bins, alpha=0.55, color="tab:blue", label="normal")
        seed = "" if run.seed is None else f" seed {run.seed}"
        ax.set_title(f"{method}{seed}", fontsize=9)
        ax.set_xlabel("score (log)" if not shift else f"score + {shift:.4g} (log)", fontsize=8)
        ax.tick_params(which="both", labelsize=7)
        ax.legend(fontsize=7)
    for k in range(len(chosen), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    fig.suptitle("Test scores, normal vs anomalous (counts on a log axis; median run per method)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
