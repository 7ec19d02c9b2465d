"""MVT-Flow's scoring through the detector with ``compile_mode`` "off" against "default".

``bench_mvt_flow.py --compile`` times the network alone on cycles of one fixed length; this
script times what a user gets from ``MVTFlowDetector.score``: padded batches of cycles of
different lengths, masks, dynamic shapes (``_engine.TorchDetector._compiled``) and the compile
time paid by the first batches. Per variant: the first ``score`` call (compilation included) and
the median of ``--repeats`` later calls, in ms per cycle, interleaved so that both see the same
moments of a VM whose speed drifts. The network is the paper preset's (2,574,000 parameters for
130 signals), fitted for one epoch on random cycles (its speed does not depend on the weights).

    python benchmarks/bench_compile_scoring.py [--cycles 96] [--repeats 5] [--precision auto]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _synthetic import random_cycles  # noqa: E402
from bench_online_latency import cpu_name  # noqa: E402

from vorausad.benchmark.single import set_compile  # noqa: E402
from vorausad.models import _engine  # noqa: E402
from vorausad.models.mvt_flow.detector import MVTFlowDetector  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=96, help="cycles scored per call (default 96: 3 batches of 32)")
    ap.add_argument("--steps", type=int, default=1100, help="longest cycle in steps (the lengths vary over 90-100 %%)")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per variant after the first (median)")
    ap.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--backend", default="inductor", choices=["inductor", "eager"],
                    help="torch.compile backend (eager: traces only, for the smoke test)")
    args = ap.parse_args()
    if min(args.cycles, args.steps, args.repeats, args.threads) < 1:
        ap.error("--cycles, --steps, --repeats and --threads must be at least 1")
    torch.set_num_threads(args.threads)
    _engine.COMPILE_BACKEND = args.backend
    train = random_cycles(32, args.steps, 130, seed=0)
    test = random_cycles(args.cycles, args.steps, 130, seed=1)
    det = MVTFlowDetector.from_preset("paper", epochs=1, precision=args.precision).fit(train)
    dets = {"off": det, "default": set_compile(copy.copy(det), "default")}  # the same fitted network
    print(f"CPU: {cpu_name()}; torch {torch.__version__}, {args.threads} thread(s), precision={args.precision}, "
          f"{args.cycles} cycles of {int(0.9 * args.steps)}-{args.steps} steps, batch {det.batch_size}, backend {args.backend}")
    ref = det.score(test)
    first: dict[str, float] = {}
    for name, d in dets.items():
        t0 = time.perf_counter()
        scores = d.score(test)
        first[name] = time.perf_counter() - t0
        diff = float(np.max(np.abs(scores - ref) / (np.abs(ref) + 1.0)))
        print(f"compile_mode={name:<8} first call {first[name]:7.1f} s (compilation included); max relative difference to 'off': {diff:.1e}")
    times: dict[str, list[float]] = {name: [] for name in dets}
    for _ in range(args.repeats):
        for name, d in dets.items():
            t0 = time.perf_counter()
            d.score(test)
            times[name].append(time.perf_counter() - t0)
    med = {name: statistics.median(t) for name, t in times.items()}
    for name in dets:
        print(f"compile_mode={name:<8} {1000 * med[name] / args.cycles:7.1f} ms/cycle (median of {args.repeats})   "
              f"x{med['off'] / med[name]:4.2f} vs off")
    gain = (med["off"] - med["default"]) / args.cycles
    extra = first["default"] - first["off"]
    if gain > 0:
        print(f"compilation pays after about {extra / gain:,.0f} cycles scored in one process")
    else:
        print("compilation does not pay here")


if __name__ == "__main__":
    main()
