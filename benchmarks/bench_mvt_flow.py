"""MVT-Flow speed on this machine: inference ms per cycle and training time, direct vs FFT path.

One 11 s cycle at 100 Hz with 130 signals (1100 steps). Variants are timed interleaved
(A B A B ...) so that load from other processes hits every variant alike; every ratio is
against the fp32 direct-convolution baseline measured in the same run.

    .venv/bin/python benchmarks/bench_mvt_flow.py                 # paper network, 2 threads
    .venv/bin/python benchmarks/bench_mvt_flow.py --threads 1 --hidden 0 --repeats 5

Training: seconds per optimiser step of a batch of 32 cycles (forward, backward, Adam),
extrapolated to the paper preset (948 training cycles = 30 batches per epoch, 70 epochs).
bf16 autocast is included only where ``_torch.bf16_fast()`` says the CPU has bf16 units.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable

import torch

from vorausad.models import _torch
from vorausad.models.mvt_flow.detector import FFT_BLOCK
from vorausad.models.mvt_flow.network import MVTFlow, count_parameters

PAPER_TRAIN_CYCLES = 948
PAPER_EPOCHS = 70


def build(hidden: int, seed: int = 0) -> MVTFlow:
    torch.manual_seed(seed)
    flow = MVTFlow(130, n_hidden_layers=hidden)
    with torch.no_grad():
        for p in flow.parameters():  # away from the identity start so every op does real work
            p.normal_(0.0, 0.01)
    return flow


def interleaved(fns: dict[str, Callable[[], None]], repeats: int) -> dict[str, float]:
    """Median seconds of each function, timed in rounds A B C, A B C, ... after one warm-up each."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2 = this machine's cores)")
    ap.add_argument("--hidden", type=int, default=1, help="hidden layers per subnetwork (1 = paper, 0 = reference code)")
    ap.add_argument("--steps", type=int, default=1100, help="time steps per cycle (11 s at 100 Hz)")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds per measurement (median)")
    ap.add_argument("--no-train", action="store_true", help="skip the training measurement")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    flow = build(args.hidden)
    flows: dict[int | None, MVTFlow] = {}  # one copy per convolution path (keeps each FFT weight cache)
    variants: dict[str, tuple[int | None, bool]] = {"fp32 direct": (None, False), f"fp32 fft{FFT_BLOCK}": (FFT_BLOCK, False)}
    if _torch.bf16_fast():
        variants["bf16 direct"] = (None, True)
    print(f"MVT-Flow, 130 signals x {args.steps} steps, {count_parameters(flow):,} parameters "
          f"(n_hidden_layers={args.hidden}), torch {torch.__version__}, {args.threads} thread(s), bf16_fast={_torch.bf16_fast()}")

    # -- inference ------------------------------------------------------------------------------
    for batch in (1, 32):
        x = torch.randn(batch, args.steps, 130)

        def infer(block: int | None, bf16: bool, x: torch.Tensor = x) -> Callable[[], None]:
            net = flows.setdefault(block, copy.deepcopy(flow).set_fft(block))

            def run() -> None:
                with torch.no_grad(), _torch.autocast(bf16):
                    net.nll_steps(x)

            return run

        res = interleaved({k: infer(*v) for k, v in variants.items()}, args.repeats)
        base = res["fp32 direct"]
        for name, sec in res.items():
            print(f"inference batch {batch:>2}  {name:<12} {1000 * sec / batch:8.1f} ms/cycle   x{base / sec:4.2f} vs fp32 direct")

    if args.no_train:
        return
    # -- training -------------------------------------------------------------------------------
    x = torch.randn(32, args.steps, 130)
    mask = torch.ones(32, args.steps, dtype=torch.bool)
    opt = torch.optim.Adam(flow.parameters(), lr=1e-6)

    def train(block: int | None, bf16: bool) -> Callable[[], None]:
        def run() -> None:
            flow.set_fft(block)
            with _torch.autocast(bf16):
                nll = flow.nll_steps(x, mask)
            loss = nll.float().sum() / (mask.sum() * 130)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return run

    res = interleaved({k: train(*v) for k, v in variants.items()}, max(1, args.repeats - 1))
    base = res["fp32 direct"]
    batches = -(-PAPER_TRAIN_CYCLES // 32)
    for name, sec in res.items():
        epoch = sec * batches
        print(f"training step (32 cycles) {name:<12} {sec:6.2f} s   epoch of {PAPER_TRAIN_CYCLES} ~ {epoch / 60:5.1f} min"
              f"   {PAPER_EPOCHS} epochs ~ {epoch * PAPER_EPOCHS / 3600:5.2f} h   x{base / sec:4.2f} vs fp32 direct")


if __name__ == "__main__":
    main()
