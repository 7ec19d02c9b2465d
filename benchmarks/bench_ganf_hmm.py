"""Inference time per cycle of the GANF and HMM baselines on the paper's data shape.

    python benchmarks/bench_ganf_hmm.py [--train 32] [--steps 1100] [--signals 130]
                                        [--threads 1] [--repeats 5]

Each detector is fitted with its ``quick`` preset on ``--train`` random standardised cycles
(smooth random walks, 90-100 % real steps, zero padding) of ``--steps`` × ``--signals``, then
scores one fresh cycle (batch 1, as an online monitor) and a batch of 16 cycles through the
public ``score`` API (length fitting and masking included); each line gives the median over
``--repeats`` timed calls after one warm-up call, in ms per cycle. GANF is also timed with its
paper architecture (hidden 32, tokens of 20 steps; trained for one epoch only: the weights do
not change the cost) and the HMM with 12 states (the top of the paper's BIC range; the quick
preset uses the paper's k = 7). Fit wall times are printed too. The whole run takes about a
minute on one core.
"""

from __future__ import annotations

import argparse
import time

import torch
from _synthetic import random_cycles

from vorausad.evaluate.timing import inference_ms_per_cycle
from vorausad.models.ganf import GANFDetector
from vorausad.models.hmm import HMMDetector


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", type=int, default=32)
    ap.add_argument("--steps", type=int, default=1100)
    ap.add_argument("--signals", type=int, default=130)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    train = random_cycles(args.train, args.steps, args.signals, seed=0)
    one = random_cycles(1, args.steps, args.signals, seed=1)
    batch = random_cycles(16, args.steps, args.signals, seed=2)
    print(f"{args.train} training cycles, {args.steps} steps x {args.signals} signals, torch threads {args.threads}")

    configs = [
        ("ganf quick", GANFDetector, dict(GANFDetector.presets["quick"].params)),
        ("ganf paper arch (1 epoch)", GANFDetector, dict(max_outer=0, final_epochs=1)),
        ("hmm quick (k=7)", HMMDetector, dict(HMMDetector.presets["quick"].params)),
        ("hmm k=12", HMMDetector, dict(HMMDetector.presets["quick"].params, n_states=12)),
    ]
    for label, cls, params in configs:
        det = cls(**params, seed=0)
        start = time.perf_counter()
        det.fit(train)
        fit_s = time.perf_counter() - start
        ms_one = inference_ms_per_cycle(det, one, batch_size=1, repeats=args.repeats, warmup=1)
        ms_batch = inference_ms_per_cycle(det, batch, batch_size=16, repeats=max(1, args.repeats // 2), warmup=1)
        print(f"{label:28s} fit {fit_s:6.1f} s | score batch 1: {ms_one:7.1f} ms/cycle | batch 16: {ms_batch:7.1f} ms/cycle")


if __name__ == "__main__":
    main()
