"""Per-row latency of online scoring (``vorausad.deploy.streaming``): MVT-Flow and 1-NN.

    python benchmarks/bench_online_latency.py [--rows 3300] [--signals 130] [--steps 1100]
                                              [--train 948] [--threads 1] [--paced]
                                              [--wait sleep|spin|spin-warm]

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

How a paced run waits (``--wait``), to tell the causes of a slower paced row apart: ``sleep``
(default, as a monitor waits), ``spin`` (busy-wait: the core never idles), ``spin-warm``
(sleep to 2 ms before the row, read every weight / training array of the scorer once, then
busy-wait: caches hold the scorer's data when the row comes). The 1-NN stream is also timed
with its training set in the cycle-major layout it used before (``(M, T, S)``, one row of
every cycle strided through the whole array), as the baseline of its time-major layout.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from vorausad.benchmark.runner import cpu_model as cpu_name
from vorausad.deploy.streaming import MVTFlowStream, NearestNeighborStream
from vorausad.models.mvt_flow.network import MVTFlow


class CycleMajorNearestNeighborStream(NearestNeighborStream):
    """The 1-NN stream as it was: each row read from the cycle-major (M, T, S) array (baseline)."""

    def push(self, row: np.ndarray) -> float:
        if self.t >= self.n_steps:
            return float(self.dist[self._best])
        diff = np.abs(self.x_train[:, self.t, :] - row)  # (M, S), strided over M
        self.dist += diff.sum(axis=1, dtype=np.float64)
        self._best = int(np.argmin(self.dist))
        self._last_diff = diff[self._best]
        self.t += 1
        return float(self.dist[self._best])


def warm(scorer, t: int) -> None:
    """Read once what the scorer's next row (row ``t`` of its cycle) reads: weights, training rows."""
    if isinstance(scorer, MVTFlowStream):
        for stage in scorer.stages:
            if hasattr(stage, "w_t"):
                stage.w_t.sum()
    elif isinstance(scorer, CycleMajorNearestNeighborStream):
        scorer.x_train[:, min(t, scorer.n_steps - 1)].sum()
    else:
        scorer._by_step[min(t, scorer.n_steps - 1)].sum()


def wait_until(tick: float, how: str, scorer, t: int) -> None:
    """Wait for the next row's tick as ``--wait`` says (sleep / spin / spin-warm)."""
    if how in ("sleep", "spin-warm"):
        wait = tick - time.perf_counter() - (0.002 if how == "spin-warm" else 0.0)
        if wait > 0:
            time.sleep(wait)
        if how == "sleep":
            return
        warm(scorer, t)
    while time.perf_counter() < tick:
        pass


def run(scorer, rows: np.ndarray, steps: int, paced: bool, how: str = "sleep") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
            wait_until(tick, how, scorer, i % steps)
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
    ap.add_argument("--wait", choices=("sleep", "spin", "spin-warm"), default="sleep",
                    help="how a paced run waits for the next row (default sleep)")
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
          f"{args.rows} rows{f', paced at 100 Hz ({args.wait})' if args.paced else ', back to back'}")
    with threadpool_limits(limits=args.threads):
        p99s: dict[str, float] = {}
        for name, make in (("mvt-flow (paper network)", lambda: MVTFlowStream(net, "window_max", 200, capacity=args.steps + 16)),
                           (f"1nn ({args.train} training cycles, time-major)", lambda: NearestNeighborStream(x_train, "union")),
                           ("1nn baseline: cycle-major rows (before)", lambda: CycleMajorNearestNeighborStream(x_train, "union"))):
            scorer = make()
            run(scorer, rows[: min(200, len(rows))], args.steps, False)  # warm-up
            push, cpu, fin = run(scorer, rows, args.steps, args.paced, args.wait)
            p50, p99 = np.percentile(push, [50, 99])
            c50, c99 = np.percentile(cpu, [50, 99])
            print(f"{name}: per row p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {push.max():.2f} ms "
                  f"(CPU time of the thread: p50 {c50:.3f} ms, p99 {c99:.3f} ms); "
                  f"end of cycle (flush) {np.median(fin):.1f} ms; look-ahead {scorer.delay} rows; "
                  f"p99 < 1 ms: {'yes' if p99 < 1 else 'no'}; keeps up with 100 Hz (p99 < 10 ms): {'yes' if p99 < 10 else 'no'}")
            p99s[name] = float(p99)
        new, old = (v for k, v in p99s.items() if k.startswith("1nn"))
        print(f"1nn p99, time-major / cycle-major (same run): {new / old:.2f}")


if __name__ == "__main__":
    main()
