"""HMM score aggregation on a simulated *development* set (never a benchmark's test split).

Fits the HMM (k = 7, hmmlearn, 100 fit cycles) with and without the calibration of the
Hellinger distances on held-out training normals, then scores the development test split with
every (signal_reduce, window_reduce) combination and prints the mean AUROC of each: the
numbers behind the defaults documented in ``vorausad.models.hmm``.

    .venv/bin/python benchmarks/hmm_aggregation.py            # simulator seed 1, scale 0.2

The benchmark's data uses simulator seed 0; this script uses another seed so that no choice
is made on the data the benchmark reports.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _devset import development_set

from vorausad.evaluate import per_category_auroc
from vorausad.models.hmm import HMMDetector


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (default 1)")
    ap.add_argument("--scale", type=float, default=0.2, help="scale of the development set (default 0.2)")
    ap.add_argument("--states", type=int, default=7, help="HMM states (default 7, the paper's BIC choice)")
    args = ap.parse_args()
    ds = development_set(args.seed, args.scale)
    print(f"{'calibration':<12} {'signals':<8} {'windows':<8} mean AUROC %")
    for cal in (50, 0):
        start = time.perf_counter()
        det = HMMDetector(n_states=args.states, n_iter=10, calibration_cycles=cal).fit(ds.train)
        fit_s = time.perf_counter() - start
        for sig in ("mean", "max"):
            for win in ("max", "mean"):
                det.signal_reduce, det.window_reduce = sig, win  # scoring-only parameters
                res = per_category_auroc(det.score(ds.test), ds.test.anomaly, ds.test.category)
                label = f"{cal} cycles" if cal else "none (raw)"
                print(f"{label:<12} {sig:<8} {win:<8} {100 * np.mean(list(res.auroc.values())):.1f}")
        print(f"  (fit {fit_s:.0f} s)")


if __name__ == "__main__":
    main()
