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

import _fixture
import numpy as np

from vorausad.benchmark.realism import following_lag


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _fixture.add_arguments(parser, cycles=12)
    args = parser.parse_args(argv)
    both = _fixture.windows(args)
    if both is None:
        return 2
    real, sim = both
    print(f"lag (ms) of the measured positions behind target_position, rows 80-98: real {len(real)} cycles, simulated {len(sim)}")
    print(f"{'axis':>4}  {'motor real':>10} {'motor sim':>10}  {'joint real':>10} {'joint sim':>10}")
    lags = {(m, w): np.nanmedian(following_lag(x, m), axis=0) * 1e3 for m in ("motor_position", "joint_position") for w, x in (("real", real), ("sim", sim))}
    for a in range(6):
        cells = [lags[(m, w)][a] for m in ("motor_position", "joint_position") for w in ("real", "sim")]
        print(f"{a + 1:>4}  {cells[0]:>10.1f} {cells[1]:>10.1f}  {cells[2]:>10.1f} {cells[3]:>10.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
