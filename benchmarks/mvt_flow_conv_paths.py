"""Does MVT-Flow's FFT convolution path keep the result? AUROC of the quick preset with
``conv="fft"`` and ``conv="direct"`` on the same data and seeds, and the training-time ratio.

    python benchmarks/mvt_flow_conv_paths.py [--seeds 2] [--scale 0.1] [--threads 1]

Uses the cached simulated default (generated on first use). Prints per-seed mean AUROC, the
mean ± std over seeds of each path, the largest per-seed difference, and train-time ratios.
"""

from __future__ import annotations

import argparse
import statistics

import torch

from vorausad.benchmark import run_benchmark
from vorausad.data import load_voraus
from vorausad.simulate import default_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--scale", type=float, default=0.1)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ds = load_voraus(default_dataset(scale=args.scale))
    out = {}
    for conv in ("direct", "fft"):
        res = run_benchmark(ds, ["mvt-flow"], preset="quick", n_seeds=args.seeds, overrides={"mvt-flow": {"conv": conv}}).results
        out[conv] = [(r.seed, r.auroc.mean, r.train_seconds) for r in res.runs]
        for seed, mean, secs in out[conv]:
            print(f"{conv:>6} seed {seed}: mean AUROC {100 * mean:.1f} %, train {secs:.0f} s", flush=True)
    for conv, runs in out.items():
        means = [100 * m for _, m, _ in runs]
        std = statistics.stdev(means) if len(means) > 1 else 0.0
        print(f"{conv:>6}: {statistics.mean(means):.1f} ± {std:.1f} over {len(means)} seeds, "
              f"train {statistics.mean(s for *_, s in runs):.0f} s")
    diffs = [100 * (f[1] - d[1]) for d, f in zip(out["direct"], out["fft"])]
    print(f"fft - direct per seed: {', '.join(f'{d:+.1f}' for d in diffs)} points")
    ratio = statistics.mean(d[2] for d in out["direct"]) / statistics.mean(f[2] for f in out["fft"])
    print(f"train-time ratio direct / fft: {ratio:.2f}")


if __name__ == "__main__":
    main()
