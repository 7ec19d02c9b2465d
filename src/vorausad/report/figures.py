"""Figures from ``Results``: the paper's "inference time vs AUROC" plot for our run."""

from __future__ import annotations

import os
from pathlib import Path

from vorausad._io import save_figure
from vorausad.evaluate.paper import PAPER_INFERENCE_MS, PAPER_MEAN
from vorausad.evaluate.results import Results

#: Smallest inference time drawn (ms); a time at or below it (a coarse clock) is drawn there, labelled.
MIN_MS = 1e-3


def plot_time_vs_auroc(results: Results, path: str | os.PathLike[str], *, with_paper: bool = True, title: str | None = None) -> Path:
    """Scatter of mean AUROC (%) over inference ms per cycle (log x), one point per method.

    With ``with_paper`` the paper's numbers (real data, its hardware) are drawn as hollow markers.
    Written atomically as PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 4.2), dpi=120)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, method in enumerate(results.methods()):
        color = colors[i % len(colors)]
        s = results.summary(method)
        ms, _ = results.mean_timing(method)
        label = method
        if not ms >= MIN_MS:  # a log axis has no 0: drawn at its floor, and the label says so
            ms, label = MIN_MS, f"{method} (<= {MIN_MS:g} ms)"
        ax.errorbar(ms, 100 * s.overall_mean, yerr=100 * s.overall_std, fmt="o", color=color, capsize=3, label=f"{method} (ours)")
        ax.annotate(label, (ms, 100 * s.overall_mean), textcoords="offset points", xytext=(5, 4), fontsize=8, color=color)
        if with_paper and method in PAPER_INFERENCE_MS:
            ax.scatter([PAPER_INFERENCE_MS[method]], [PAPER_MEAN[method]], facecolors="none", edgecolors=color, marker="s")
    if with_paper:
        ax.scatter([], [], facecolors="none", edgecolors="gray", marker="s", label="paper (real data, its hardware)")
    ax.set_xscale("log")
    ax.set_xlabel("inference time per cycle [ms] (log)")
    ax.set_ylabel("mean AUROC over categories [%]")
    ax.set_title(title or "Inference time vs. anomaly detection performance")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # outside: never hides a point
    fig.tight_layout()
    return save_figure(fig, path)
