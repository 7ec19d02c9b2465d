"""Is GANF undertrained? Training NLL and AUROC against the number of final epochs, on a
simulated *development* set (simulator seed 1, never a benchmark's test split).

GANF's published settings count epochs over SWaT's sliding windows; an epoch over 948 whole
cycles here is only 30 optimiser steps, so the same epoch counts mean far fewer steps. This
script trains the quick preset with ``final_epochs`` 1 (the quick preset) and 12 and prints the
per-epoch training NLL (per step and signal) and the mean AUROC of each.

    .venv/bin/python benchmarks/ganf_training_length.py     # about 2 min on one core

``--batch-sizes 32 8`` instead compares batch sizes with the paper architecture for 6 epochs
(2 outer iterations, 4 final epochs): same data and epochs, more optimiser steps for the
smaller batch (about 3 min on one core).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from _devset import development_set

from vorausad.data.episodes import Dataset
from vorausad.evaluate import per_category_auroc
from vorausad.models.ganf.detector import GANFDetector


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (default 1)")
    ap.add_argument("--scale", type=float, default=0.2, help="scale of the development set (default 0.2)")
    ap.add_argument("--final-epochs", type=int, nargs="+", default=[1, 12], help="values to compare (default 1 12)")
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=None, help="compare these batch sizes instead")
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = development_set(args.seed, args.scale)
    if args.batch_sizes:
        for bs in args.batch_sizes:
            report(f"batch {bs:>3}", GANFDetector(max_outer=2, final_epochs=4, batch_size=bs), ds)
    else:
        for final in args.final_epochs:
            report(f"final_epochs {final:>3}", GANFDetector(**{**GANFDetector.presets["quick"].params, "final_epochs": final}), ds)


def report(label: str, det: GANFDetector, ds: Dataset) -> None:
    """Fit ``det`` on the training split and print its epochs, time, mean AUROC and NLL per epoch."""
    losses: list[float] = []
    start = time.perf_counter()
    det.fit(ds.train, progress=lambda done, total, info: losses.append(info["loss"]))
    fit_s = time.perf_counter() - start
    res = per_category_auroc(det.score(ds.test), ds.test.anomaly, ds.test.category)
    print(f"{label}: {len(losses)} epochs in {fit_s:.0f} s, mean AUROC {100 * np.mean(list(res.auroc.values())):.1f} %; "
          "training NLL per epoch " + " ".join(f"{v:.2f}" for v in losses))

if __name__ == "__main__":
    main()
