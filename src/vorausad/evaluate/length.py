"""Does a detector's score depend on the cycle's length? A label-free check.

A cycle is not more or less anomalous for being a little longer (a longer detection wait, a
later stop of the recorder). A score that sums per-step values over the real steps grows or
shrinks with the length wherever the per-step value is not centred at 0 (MVT-Flow's per-step NLL
is about -310 nats: longer cycles looked more normal). The check needs no labels: the Spearman
rank correlation of the scores of held-out *training* normals with their lengths, which should
stay within ``LENGTH_BIAS_LIMIT``.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr

#: The largest |Spearman rho(score, length)| accepted on held-out training normals.
LENGTH_BIAS_LIMIT = 0.2


def length_correlation(scores: np.ndarray, lengths: np.ndarray) -> float:
    """Spearman rank correlation of ``scores`` (N,) with ``lengths`` (N,) (real steps per cycle).

    NaN when either is constant (no length spread: nothing to measure).
    """
    scores = np.asarray(scores, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)
    if scores.shape != lengths.shape or scores.ndim != 1:
        raise ValueError(f"scores {scores.shape} and lengths {lengths.shape} must be equal 1-d shapes")
    if np.ptp(scores) == 0 or np.ptp(lengths) == 0:
        return float("nan")
    return float(spearmanr(scores, lengths).statistic)
