"""The paper's published results (Table "results", real voraus-AD data) and the comparison of a
run with them: per method, the Spearman rank correlation of its per-category AUROC with the
paper's column and the difference of the means. This is the simulator's realism target.

The numbers are facts from the paper (AUROC in percent, mean over 9 seeds where it reports a
std); inference times are the paper's Fig. "durations" text (ms per cycle at 100 Hz, MVT-Flow /
GANF / LSTM-VAE / CAE on an RTX 4090, the rest on an i9-13900K; GANF's time is not stated).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

# category ids: 0 friction, 1 axis weight, 2 foam, 3 cables, 4 cardboard, 5 misgrip, 6 lose can,
# 7 can weight, 8 cable at robot, 9 invalid position, 10 miscommutation, 11 unstable platform
_TABLE: dict[str, dict[int, float]] = {
    "1nn": {0: 74.8, 10: 80.8, 5: 100.0, 6: 68.7, 1: 75.0, 2: 69.6, 3: 74.5, 4: 82.8, 7: 63.7, 8: 63.0, 9: 93.4, 11: 83.6},
    "pca": {0: 76.4, 10: 87.0, 5: 100.0, 6: 70.1, 1: 79.2, 2: 73.9, 3: 75.7, 4: 83.6, 7: 64.2, 8: 71.6, 9: 92.1, 11: 85.9},
    "cae": {0: 89.4, 10: 99.1, 5: 100.0, 6: 72.6, 1: 93.5, 2: 81.5, 3: 79.6, 4: 78.6, 7: 72.3, 8: 83.1, 9: 88.8, 11: 83.9},
    "lstm-vae": {0: 88.7, 10: 98.1, 5: 100.0, 6: 70.4, 1: 82.7, 2: 81.5, 3: 77.3, 4: 82.8, 7: 71.4, 8: 96.0, 9: 97.7, 11: 93.6},
    "ganf": {0: 88.5, 10: 98.8, 5: 47.6, 6: 72.1, 1: 93.2, 2: 81.2, 3: 82.7, 4: 77.5, 7: 68.9, 8: 76.6, 9: 86.6, 11: 84.6},
    "hmm": {0: 88.0, 10: 93.7, 5: 71.0, 6: 88.8, 1: 89.6, 2: 89.8, 3: 91.8, 4: 86.3, 7: 90.9, 8: 84.4, 9: 91.8, 11: 82.5},
    "mvt-flow": {0: 96.6, 10: 99.8, 5: 95.3, 6: 96.2, 1: 94.1, 2: 87.5, 3: 84.7, 4: 88.3, 7: 85.1, 8: 100.0, 9: 100.0, 11: 96.1},
}

#: method -> category id -> AUROC % on the real data (paper, Table "results").
PAPER_AUROC: Mapping[str, Mapping[int, float]] = MappingProxyType({k: MappingProxyType(v) for k, v in _TABLE.items()})

#: method -> mean AUROC % as printed in the paper's "Mean" row.
PAPER_MEAN: Mapping[str, float] = MappingProxyType(
    {"1nn": 77.5, "pca": 80.0, "cae": 85.2, "lstm-vae": 86.7, "ganf": 79.9, "hmm": 87.4, "mvt-flow": 93.6}
)

#: method -> inference ms per cycle reported in the paper (GANF not stated).
PAPER_INFERENCE_MS: Mapping[str, float] = MappingProxyType(
    {"1nn": 102.1, "pca": 4.7, "cae": 0.43, "lstm-vae": 12.2, "hmm": 75.9, "mvt-flow": 13.1}
)


@dataclass(frozen=True)
class PaperComparison:
    """One method's run against the paper's column.

    Attributes:
        method: registry name.
        spearman: rank correlation over the categories both have (NaN with < 3 categories).
        mean_ours: our unweighted category mean AUROC in %.
        mean_paper: the paper's mean in %.
        n_categories: categories compared.
    """

    method: str
    spearman: float
    mean_ours: float
    mean_paper: float
    n_categories: int

    @property
    def mean_difference(self) -> float:
        """Our mean minus the paper's, in AUROC points."""
        return self.mean_ours - self.mean_paper


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation of two (K,) arrays (mid-ranks for ties)."""
    from scipy.stats import spearmanr

    if len(a) < 3:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def compare_with_paper(method: str, auroc_percent: Mapping[int, float]) -> PaperComparison | None:
    """Compare per-category AUROC (% , category id -> value) with the paper; None for unknown methods."""
    paper = PAPER_AUROC.get(method)
    if paper is None:
        return None
    cats = sorted(set(paper) & set(int(c) for c in auroc_percent))
    ours = np.array([auroc_percent[c] for c in cats], dtype=float)
    ref = np.array([paper[c] for c in cats], dtype=float)
    return PaperComparison(
        method=method,
        spearman=spearman(ours, ref),
        mean_ours=float(ours.mean()) if cats else float("nan"),
        mean_paper=float(np.mean(list(paper.values()))),
        n_categories=len(cats),
    )


def ranking_spearman(mean_percent: Mapping[str, float]) -> tuple[float, int]:
    """Spearman correlation of methods' mean AUROCs (method -> %) with the paper's means, over
    the methods the paper has: (rho, number of methods; rho NaN with fewer than 3)."""
    methods = sorted(m for m in mean_percent if m in PAPER_MEAN)
    ours = np.array([mean_percent[m] for m in methods], dtype=float)
    ref = np.array([PAPER_MEAN[m] for m in methods], dtype=float)
    return spearman(ours, ref), len(methods)
