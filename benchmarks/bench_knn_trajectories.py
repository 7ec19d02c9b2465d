"""Offline 1-NN online-score trajectories: the batched ``torch.cdist`` path against the old one.

    python benchmarks/bench_knn_trajectories.py [--train 948] [--steps 1100] [--signals 130]
                                                [--cycles 3] [--threads 1]

``deploy.streaming.trajectories`` of a 1-NN detector computes, for every test cycle, the prefix
L1 distance to every training cycle after each row. It now takes one ``torch.cdist`` per cycle
over a time-major copy of the training set; before, it formed the element-wise difference of the
whole (M, T, S) array in chunks. Both are timed here on the same random cycles in the same run
(``--cycles`` test cycles, median seconds per cycle) and checked equal; the line gives the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from bench_online_latency import cpu_name

from vorausad.deploy.streaming import prefix_nearest_distance


def chunked_difference(x_train: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """The old path: (T,) smallest prefix distance, chunks of the (M, T, S) difference."""
    chunk = max(1, int(2**25 // max(1, x_train.shape[1] * x_train.shape[2])))
    best = torch.full((x_train.shape[1],), float("inf"), dtype=torch.float64)
    for a in range(0, x_train.shape[0], chunk):
        d = (x_train[a : a + chunk] - x).abs().sum(-1, dtype=torch.float64).cumsum(1)  # (m, T)
        best = torch.minimum(best, d.min(0).values)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=int, default=948)
    ap.add_argument("--steps", type=int, default=1100)
    ap.add_argument("--signals", type=int, default=130)
    ap.add_argument("--cycles", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    x_train = torch.from_numpy(rng.normal(size=(args.train, args.steps, args.signals)).astype(np.float32))
    by_step = x_train.transpose(0, 1).contiguous()
    tests = [torch.from_numpy(rng.normal(size=(args.steps, args.signals)).astype(np.float32)) for _ in range(args.cycles)]
    times: dict[str, list[float]] = {"chunked difference (before)": [], "batched cdist": []}
    worst = 0.0
    for x in tests:  # interleaved, so that load from other processes hits both alike
        t0 = time.perf_counter()
        old = chunked_difference(x_train, x)
        t1 = time.perf_counter()
        new = prefix_nearest_distance(by_step, x)
        t2 = time.perf_counter()
        times["chunked difference (before)"].append(t1 - t0)
        times["batched cdist"].append(t2 - t1)
        worst = max(worst, float(((old - new).abs().max() / old.abs().max()).item()))
    print(f"CPU: {cpu_name()}; {args.threads} thread(s); {args.train} training cycles of {args.steps} x {args.signals}")
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in med.items():
        print(f"{k}: {v:.3f} s per cycle")
    print(f"speed-up (same run): {med['chunked difference (before)'] / med['batched cdist']:.1f}x; "
          f"largest relative difference {worst:.1e}")


if __name__ == "__main__":
    main()
