"""Which of the published 108 features move the test normals out of the PCA detector's subspace.

For each file: the published PCA detector (standardised on the 570 fitting PRE_A cycles, 95 %
variance, threshold at the 95 % quantile of the 190 calibration cycles) and its false alarms on
the test normals; then, for the features given (default: the wrist currents' cycle means and the
features that carried most of the residual in the simulator's logs), the training normals' std,
the test normals' mean and median |z| against them, and the median squared PCA residual of that
feature in the test normals and in the calibration cycles. A feature whose test normals shift
as much in two files but whose residual differs was reconstructed by the training set's
principal components in one file and not in the other.

    python benchmarks/pca_feature_drift.py FILE [FILE ...] [--features mean:motor_iq_6,...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vorausad.benchmark.audit import _standardised_residuals, cycle_statistics, published_feature_names, published_features, published_split
from vorausad.errors import VorausadError

DEFAULT_FEATURES = "mean:motor_iq_4,mean:motor_iq_5,mean:motor_iq_6,std:motor_iq_3,mean:torque_sensor_a_6"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", type=Path, nargs="+", help="official-layout parquet files (simulated or real)")
    ap.add_argument("--features", default=DEFAULT_FEATURES, help="comma-separated 'stat:signal' names of the published features")
    args = ap.parse_args()
    names = published_feature_names()
    wanted = [f.strip() for f in args.features.split(",") if f.strip()]
    unknown = [f for f in wanted if f not in names]
    if unknown or not wanted:
        ap.error(f"not a published feature: {', '.join(unknown) or '(none given)'} (e.g. {names[0]})")
    for path in args.files:
        try:
            stats = cycle_statistics(path)
        except VorausadError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        x = published_features(stats)
        fit, calib = published_split(stats)
        normals = np.flatnonzero(~stats.train & ~stats.anomaly)
        sd = x[fit].std(0)
        z, r, keep, n_components = _standardised_residuals(x[fit], x, 0.95)  # every cycle, one fit
        z_test, r_test, r_cal = z[normals], r[normals], r[calib]
        threshold = np.quantile((r_cal**2).sum(1), 0.95)
        print(f"{path.name}: {n_components} components, false alarms {np.mean((r_test**2).sum(1) > threshold):.3f} "
              f"({len(normals)} test normals)")
        kept = [n for n, k in zip(names, keep) if k]
        for f in wanted:
            if f not in kept:
                print(f"  {f:<26} constant over the fitting cycles")
                continue
            j, jj = names.index(f), kept.index(f)
            print(f"  {f:<26} training std {sd[j]:.4g}   test normals: mean z {z_test[:, jj].mean():+5.2f}, median |z| "
                  f"{np.median(np.abs(z_test[:, jj])):4.2f}, median residual^2 {np.median(r_test[:, jj] ** 2):4.2f} "
                  f"(calibration {np.median(r_cal[:, jj] ** 2):4.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
