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
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vorausad.data import load_voraus
from vorausad.evaluate import per_category_auroc
from vorausad.models.ganf.detector import GANFDetector
from vorausad.simulate import simulate_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (default 1)")
    ap.add_argument("--scale", type=float, default=0.2, help="scale of the development set (default 0.2)")
    ap.add_argument("--final-epochs", type=int, nargs="+", default=[1, 12], help="values to compare (default 1 12)")
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=None, help="compare these batch sizes instead")
    args = ap.parse_args()
    if args.seed == 0:
        raise SystemExit("error: seed 0 is the benchmark's data; pick another seed for a development set")
    torch.set_num_threads(1)
    folder = Path(tempfile.gettempdir()) / "vorausad-dev"
    path = folder / f"sim-seed{args.seed}-scale{args.scale:g}.parquet"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        simulate_dataset(path, scale=args.scale, seed=args.seed, workers=2)
    ds = load_voraus(path)
    print(f"development set {path.name}: {len(ds.train)} training, {len(ds.test)} test cycles")
    if args.batch_sizes:
        for bs in args.batch_sizes:
            losses: list[float] = []
            start = time.perf_counter()
            det = GANFDetector(max_outer=2, final_epochs=4, batch_size=bs)
            det.fit(ds.train, progress=lambda done, total, info: losses.append(info["loss"]))
            res = per_category_auroc(det.score(ds.test), ds.test.anomaly, ds.test.category)
            print(f"batch {bs:>3}: {len(losses)} epochs in {time.perf_counter() - start:.0f} s, mean AUROC "
                  f"{100 * np.mean(list(res.auroc.values())):.1f} %; training NLL per epoch " + " ".join(f"{v:.2f}" for v in losses))
        return
    for final in args.final_epochs:
        losses: list[float] = []
        start = time.perf_counter()
        det = GANFDetector(**{**GANFDetector.presets["quick"], "final_epochs": final})
        det.fit(ds.train, progress=lambda done, total, info: losses.append(info["loss"]))
        fit_s = time.perf_counter() - start
        res = per_category_auroc(det.score(ds.test), ds.test.anomaly, ds.test.category)
        print(f"final_epochs {final:>3}: {len(losses)} epochs in {fit_s:.0f} s, mean AUROC "
              f"{100 * np.mean(list(res.auroc.values())):.1f} %; training NLL per epoch "
              + " ".join(f"{v:.2f}" for v in losses))


if __name__ == "__main__":
    main()
