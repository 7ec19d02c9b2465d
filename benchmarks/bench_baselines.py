"""Inference time per cycle of the 1-NN, PCA, CAE and LSTM-VAE baselines on a realistic shape.

    python benchmarks/bench_baselines.py [--train 100] [--steps 1100] [--signals 130]
                                         [--threads 1] [--repeats 5] [--batch 1]
                                         [--methods 1nn,pca,cae,lstm-vae]

Each detector is fitted (paper-size settings, neural ones for 1 epoch only: the weights do
not change the inference cost) on ``--train`` random standardised cycles of ``--steps`` steps ×
``--signals`` signals (lengths 90-100 %, zero padding), then scores ``--batch`` fresh cycles;
the line gives the median over ``--repeats`` timed calls (after one warm-up call) divided by the
batch size, in ms per cycle, through the public ``score`` API (length fitting and masking
included). The LSTM-VAE is timed at 100 Hz and at its paper rate of 10 Hz (every 10th step).
1-NN time grows linearly with the number of training cycles (the paper used 948).
"""

from __future__ import annotations

import argparse
import time

import torch
from _synthetic import random_cycles

from vorausad.benchmark.runner import downsample
from vorausad.evaluate.timing import inference_ms_per_cycle
from vorausad.models.registry import make_detector


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", type=int, default=100)
    ap.add_argument("--steps", type=int, default=1100)
    ap.add_argument("--signals", type=int, default=130)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--methods", default="1nn,pca,cae,lstm-vae", help="comma-separated subset")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    train = random_cycles(args.train, args.steps, args.signals, seed=0)
    test = random_cycles(args.batch, args.steps, args.signals, seed=1)
    runs = [
        ("1nn", {}, 1),
        ("pca", {"n_components": min(90, args.train - 1)}, 1),
        ("cae", {"epochs": 1}, 1),
        ("lstm-vae", {"epochs": 1}, 1),
        ("lstm-vae", {"epochs": 1}, 10),
    ]
    wanted = {m.strip() for m in args.methods.split(",") if m.strip()}
    runs = [r for r in runs if r[0] in wanted]
    print(
        f"torch {torch.__version__}, {args.threads} thread(s), train {args.train} cycles, "
        f"test batch {args.batch}, cycle {args.steps} steps x {args.signals} signals at 100 Hz"
    )
    print(f"{'method':<10} {'rate':>6} {'fit s':>8} {'ms/cycle':>10}")
    for name, params, divider in runs:
        tr, te = (train, test) if divider == 1 else (downsample(train, divider), downsample(test, divider))
        det = make_detector(name, **params)
        t0 = time.perf_counter()
        det.fit(tr)
        fit_s = time.perf_counter() - t0
        ms = inference_ms_per_cycle(det, te, repeats=args.repeats, warmup=1)
        print(f"{name:<10} {tr.hz:>4g}Hz {fit_s:>8.2f} {ms:>10.2f}", flush=True)


if __name__ == "__main__":
    main()
