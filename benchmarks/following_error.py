"""How far the measured positions trail their targets in the first move: the real trio against a simulated file.

In the fixture's first second the arm starts its first move (rows 52-53) and accelerates at a
constant rate to row 98; a measured position that trails its target by a time D then differs
from it by -D x target velocity. That error's shape decides the positions' residual lag-1
autocorrelation in the realism report (a smooth error raises it, a white one lowers it).
Prints per axis the median lag (ms) of motor_position and joint_position, real and simulated::

    python benchmarks/following_error.py --data FILE [--fixture FIXTURE] [--cycles 12]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vorausad.benchmark.realism import following_lag, read_windows
from vorausad.errors import DataError

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="simulated official-layout parquet file")
    parser.add_argument("--fixture", type=Path, default=FIXTURE, help="real reference (default: the shared fixture)")
    parser.add_argument("--cycles", type=int, default=12, help="simulated normal cycles per setting (>= 1)")
    args = parser.parse_args(argv)
    if args.cycles < 1:
        print(f"error: --cycles must be at least 1, got {args.cycles}", file=sys.stderr)
        return 2
    for path in (args.data, args.fixture):
        if not path.is_file():
            print(f"error: file not found: {path}", file=sys.stderr)
            return 2
    try:
        real = np.concatenate(list(read_windows(args.fixture).values()))
        sim = np.concatenate(list(read_windows(args.data, per_setting=args.cycles, seed=0).values()))
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"lag (ms) of the measured positions behind target_position, rows 80-98: real {len(real)} cycles, simulated {len(sim)}")
    print(f"{'axis':>4}  {'motor real':>10} {'motor sim':>10}  {'joint real':>10} {'joint sim':>10}")
    lags = {(m, w): np.nanmedian(following_lag(x, m), axis=0) * 1e3 for m in ("motor_position", "joint_position") for w, x in (("real", real), ("sim", sim))}
    for a in range(6):
        cells = [lags[(m, w)][a] for m in ("motor_position", "joint_position") for w in ("real", "sim")]
        print(f"{a + 1:>4}  {cells[0]:>10.1f} {cells[1]:>10.1f}  {cells[2]:>10.1f} {cells[3]:>10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
