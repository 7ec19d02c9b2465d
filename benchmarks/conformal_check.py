"""The conformal guarantee where it applies: false alarms on unseen normals of the calibration's
own recording sessions (PRE_A), over several random splits.

    python benchmarks/conformal_check.py [--method pca] [--preset paper] [--scale 1.0] [--sim-seed 0]
        [--splits 5] [--alphas 0.01,0.05] [--threads 1]

Each split (seed i) divides the training normals of the cached simulated file into 60 % fit,
20 % calibration, 20 % evaluation; the detector is fitted on the first part, its split-conformal
thresholds come from the second (``deploy.conformal``), and the false-alarm rate is counted on
the third, which is exchangeable with the calibration cycles (same sessions, random split).
Prints the rate per split and the mean per alpha (expected: at most alpha; per split it
scatters by about sqrt(alpha (1 - alpha) / n_eval)).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from bench_online_latency import cpu_name

from vorausad.benchmark.single import build_detector
from vorausad.data import load_voraus
from vorausad.deploy.conformal import Calibration, false_alarm_rate
from vorausad.models.params import PRESET_NAMES
from vorausad.simulate import default_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", default="pca")
    ap.add_argument("--preset", default="paper", choices=list(PRESET_NAMES))
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--sim-seed", type=int, default=0)
    ap.add_argument("--splits", type=int, default=5)
    ap.add_argument("--alphas", default="0.01,0.05")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    alphas = [float(a) for a in args.alphas.split(",")]
    path = default_dataset(scale=args.scale, hz=100, seed=args.sim_seed)
    train = load_voraus(path).train
    n = len(train)
    rates: dict[float, list[float]] = {a: [] for a in alphas}
    for split in range(args.splits):
        perm = np.random.default_rng(split).permutation(n)
        fit, cal, ev = np.split(perm, [int(0.6 * n), int(0.8 * n)])
        det, _ = build_detector(args.method, preset=args.preset)
        det.fit(train[np.sort(fit)])
        cal_scores, ev_scores = det.score(train[np.sort(cal)]), det.score(train[np.sort(ev)])
        line = []
        for a in alphas:
            r = false_alarm_rate(ev_scores, Calibration.from_scores(cal_scores, a).threshold)
            rates[a].append(r)
            line.append(f"alpha {100 * a:g} %: {100 * r:.1f} %")
        print(f"split {split}: fit {len(fit)}, calibrate {len(cal)}, evaluate {len(ev)}; " + ", ".join(line))
    print(f"{args.method} ({args.preset}) on {path.name}, {cpu_name()}, {time.perf_counter() - t0:.0f} s")
    for a in alphas:
        print(f"alpha {100 * a:g} %: mean false-alarm rate on unseen PRE_A normals {100 * np.mean(rates[a]):.1f} % "
              f"(splits {', '.join(f'{100 * r:.1f}' for r in rates[a])})")


if __name__ == "__main__":
    main()
