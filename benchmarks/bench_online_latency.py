"""Per-row latency of online scoring (``vorausad.deploy.streaming``): MVT-Flow and 1-NN.

    python benchmarks/bench_online_latency.py [--rows 3300] [--signals 130] [--steps 1100]
                                              [--train 948] [--threads 1] [--paced]

The paper-size MVT-Flow network (4 blocks, r = 2, kernels 13/1/1, dilations 2/1/1, one hidden
layer; weights drawn at random: the cost does not depend on them) and 1-NN over ``--train``
stored training cycles of ``--steps`` x ``--signals`` each take one standardised row at a time
(``push``), as the monitor feeds them, ``--rows`` rows in all (cycles of ``--steps`` rows, each
ended by ``finish``, whose time is reported apart). One core: torch and the BLAS library run
``--threads`` threads. ``--paced`` waits for the next 10 ms tick between rows (100 Hz, as the
cell delivers them) instead of pushing back to back; with the CPU shared, pacing measures the
wake-up cost too. Prints p50 / p99 / max per row in ms and whether p99 < 1 ms (the target) and
< 10 ms (keeps up with 100 Hz); next to the wall time, the CPU time of the scoring thread per
row (``time.thread_time``), which leaves out the waits for a CPU shared with other jobs.
"""

from __future__ import annotations

import argparse
import platform
import subprocess
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from vorausad.deploy.streaming import MVTFlowStream, NearestNeighborStream
from vorausad.models.mvt_flow.network import MVTFlow


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        return next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, subprocess.CalledProcessError, StopIteration):
        return platform.processor() or "unknown CPU"


def run(scorer, rows: np.ndarray, steps: int, paced: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(wall ms per row, CPU ms per row of this thread, wall ms per end of cycle)."""
    push, cpu, fin = [], [], []
    tick = time.perf_counter()
    for i, row in enumerate(rows):
        if i % steps == 0:
            if i:
                t0 = time.perf_counter()
                scorer.finish()
                fin.append(time.perf_counter() - t0)
            scorer.reset()
        if paced:
            tick += 0.01
            wait = tick - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        c0, t0 = time.thread_time(), time.perf_counter()
        scorer.push(row)
        push.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    t0 = time.perf_counter()
    scorer.finish()
    fin.append(time.perf_counter() - t0)
    return np.array(push) * 1e3, np.array(cpu) * 1e3, np.array(fin) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=3300)
    ap.add_argument("--signals", type=int, default=130)
    ap.add_argument("--steps", type=int, default=1100)
    ap.add_argument("--train", type=int, default=948)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--paced", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(args.rows, args.signals)).astype(np.float32)
    torch.manual_seed(0)
    net = MVTFlow(args.signals)
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0.0, 0.02)
    net.eval()
    x_train = rng.normal(size=(args.train, args.steps, args.signals)).astype(np.float32)
    print(f"CPU: {cpu_name()}; {args.threads} thread(s); {args.signals} signals, cycles of {args.steps} rows, "
          f"{args.rows} rows{', paced at 100 Hz' if args.paced else ', back to back'}")
    with threadpool_limits(limits=args.threads):
        for name, scorer in (("mvt-flow (paper network)", MVTFlowStream(net, "window_max", 200, capacity=args.steps + 16)),
                             (f"1nn ({args.train} training cycles)", NearestNeighborStream(x_train, "union"))):
            run(scorer, rows[: min(200, len(rows))], args.steps, False)  # warm-up
            push, cpu, fin = run(scorer, rows, args.steps, args.paced)
            p50, p99 = np.percentile(push, [50, 99])
            c50, c99 = np.percentile(cpu, [50, 99])
            print(f"{name}: per row p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {push.max():.2f} ms "
                  f"(CPU time of the thread: p50 {c50:.3f} ms, p99 {c99:.3f} ms); "
                  f"end of cycle (flush) {np.median(fin):.1f} ms; look-ahead {scorer.delay} rows; "
                  f"p99 < 1 ms: {'yes' if p99 < 1 else 'no'}; keeps up with 100 Hz (p99 < 10 ms): {'yes' if p99 < 10 else 'no'}")


if __name__ == "__main__":
    main()
