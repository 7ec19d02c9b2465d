"""Which signals make a single-statistic detector of the audit strong, per anomaly category.

``benchmarks/realism.py`` reports how far each one-line detector gets (max over the signals of
the |z| of one per-cycle statistic); this says which signal gives each test cycle its maximum,
per test group, and how much that statistic varies between training normals (std / |mean|). A
signal that wins for an anomaly category while barely varying between normals is the place to
look (version 7 before its wrist fit: power_load_mech_4's std, docs/experiments/simulator-v7-dev.md)::

    python benchmarks/single_statistic_signals.py --data FILE [--stat std] [--top 3] [--cv SIGNAL,...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vorausad.benchmark.audit import cycle_statistics, deciding_signals, format_deciding
from vorausad.errors import DataError

STATS = ("mean", "std", "min", "max", "rms", "zeros")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="official-layout parquet file")
    parser.add_argument("--stat", default="std", choices=STATS)
    parser.add_argument("--top", type=int, default=3, help="deciding signals listed per group (>= 1)")
    parser.add_argument("--cv", default="", help="comma-separated signals whose training spread to print as well")
    args = parser.parse_args(argv)
    if args.top < 1:
        print(f"error: --top must be at least 1, got {args.top}", file=sys.stderr)
        return 2
    if not args.data.is_file():
        print(f"error: file not found: {args.data}", file=sys.stderr)
        return 2
    try:
        also = tuple(name for name in args.cv.split(",") if name)
        result = deciding_signals(cycle_statistics(args.data), args.stat, args.top, also)
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_deciding(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
