"""The CAE's two bottlenecks side by side at the paper preset, on a development set.

    python benchmarks/cae_bottleneck.py [--seed 1] [--scale 0.3] [--bottlenecks vector,conv]

Trains one CAE per bottleneck (``models.cae.network``: ``"vector"``, one 200-number code per
cycle; ``"conv"``, 200 channels per coded step) with the paper's settings on the simulated
development set of ``--seed`` (never 0, the benchmark's) and prints each one's mean AUROC, its
AUROC per category and its wall time (docs/experiments/cae-bottleneck.md).
"""

from __future__ import annotations

import argparse
import sys
import time

from _devset import development_set, option_problem

from vorausad.benchmark.runner import run_benchmark
from vorausad.errors import VorausadError
from vorausad.models.cae.network import BOTTLENECKS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (not 0)")
    parser.add_argument("--scale", type=float, default=0.3)
    parser.add_argument("--bottlenecks", default="vector,conv")
    args = parser.parse_args(argv)
    chosen = [b.strip() for b in args.bottlenecks.split(",") if b.strip()]
    bad = [b for b in chosen if b not in BOTTLENECKS]
    if bad or not chosen:
        print(f"error: --bottlenecks takes {', '.join(BOTTLENECKS)}, got {args.bottlenecks!r}", file=sys.stderr)
        return 2
    problem = option_problem(args.seed, args.scale)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        data = development_set(args.seed, args.scale)
    except (VorausadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for bottleneck in chosen:
        start = time.perf_counter()
        try:
            outcome = run_benchmark(data, ["cae"], preset="paper", n_seeds=1, overrides={"cae": {"bottleneck": bottleneck}})
        except VorausadError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not outcome.results.runs:
            reason = outcome.failures[0].error if outcome.failures else "no run recorded"
            print(f"error: the {bottleneck} CAE did not finish: {reason}", file=sys.stderr)
            return 2
        summary = outcome.results.summary("cae")
        per = "  ".join(f"{c}: {100 * v:.1f}" for c, v in summary.mean.items())
        print(f"{bottleneck:<7} mean {100 * summary.overall_mean:.1f}  ({time.perf_counter() - start:.0f} s)  {per}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
