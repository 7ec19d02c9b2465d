"""The ringing of the torque sensors after the scan move's jerk: a damped sine fitted per cycle.

For each normal training / PRE_B cycle (by default the fixture's three normal cycles), each axis
and each torque sensor asked for: rows ``--rows`` (default 58-98, after axis 1's acceleration
ramp of the fixture's scan move) are fitted by least squares with a quadratic trend plus
``A exp(-zeta 2 pi f t) sin(2 pi f t + phase)`` over a grid of frequencies (``--f-min`` to
``--f-max`` in 0.05 Hz steps) and damping ratios (``damping_grid``: 0 to 0.195 in steps of 0.005,
and with ``--zeta-max`` above 0.2 on to it in steps of 0.02); the best (f, zeta, A) and the share
of the trend-free variance it explains are printed. A fit at the grid's last damping is a
response more damped than the grid holds: widen it before reading its frequency (the v18 dev log,
part 6: axis 1's sensors a and b fit at 17 / 12 Hz on the default grid, both at its edge, and at
damping 0.64-0.90 with ``--zeta-max 0.95``). This is where the
simulator version-6 candidate's arm mode of axes 2-4 comes from
(docs/experiments/simulator-v6-dev.md).

    python benchmarks/torque_ringing.py [FILE] [--axes 2,3,4] [--sensors a,b] [--cycles 3] [--zeta-max 0.95]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow.dataset as pads

from vorausad.schema import NORMAL_TEST_SETTINGS, TRAIN_SETTING

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"
PERIOD_S = 0.0100659  # the recordings' median row period at 100 Hz


def damping_grid(zeta_max: float = 0.195) -> np.ndarray:
    """Damping ratios to try: 0 to min(zeta_max, 0.195) in steps of 0.005, then 0.2 to zeta_max
    in steps of 0.02 (a heavily damped response needs no finer step)."""
    fine = np.arange(0.0, min(zeta_max, 0.195) + 1e-9, 0.005)
    coarse = np.arange(0.2, zeta_max + 1e-9, 0.02) if zeta_max >= 0.2 else np.empty(0)
    return np.r_[fine, coarse]


def fit_ringing(x: np.ndarray, f_grid: np.ndarray, zeta_grid: np.ndarray) -> tuple[float, float, float, float]:
    """x: (n,) rows -> (f Hz, zeta, amplitude, R^2 against the quadratic trend alone)."""
    n = len(x)
    t = np.arange(n) * PERIOD_S
    base = np.c_[np.ones(n), t, t**2]
    trend_free = x - base @ np.linalg.lstsq(base, x, rcond=None)[0]
    best = (np.inf, 0.0, 0.0, 0.0)
    for f in f_grid:
        for zeta in zeta_grid:
            env = np.exp(-zeta * 2 * np.pi * f * t)
            design = np.c_[base, env * np.sin(2 * np.pi * f * t), env * np.cos(2 * np.pi * f * t)]
            coef = np.linalg.lstsq(design, x, rcond=None)[0]
            err = float(np.sum((x - design @ coef) ** 2))
            if err < best[0]:
                best = (err, float(f), float(zeta), float(np.hypot(coef[3], coef[4])))
    return best[1], best[2], best[3], 1.0 - best[0] / float(np.sum(trend_free**2))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", type=Path, nargs="?", default=FIXTURE, help="official-layout parquet file (default: the fixture)")
    ap.add_argument("--axes", default="2,3,4", help="comma-separated axes 1-6")
    ap.add_argument("--sensors", default="a,b", help="torque sensors: a, b or a,b")
    ap.add_argument("--cycles", type=int, default=3, help="normal cycles to fit, in file order (default 3)")
    ap.add_argument("--rows", default="58:99", help="row range START:STOP of each cycle (default 58:99)")
    ap.add_argument("--f-min", type=float, default=5.0)
    ap.add_argument("--f-max", type=float, default=30.0)
    ap.add_argument("--zeta-max", type=float, default=0.195, help="largest damping ratio tried (default 0.195; at most 0.99)")
    args = ap.parse_args()
    try:
        axes = [int(a) for a in args.axes.split(",")]
        start, stop = (int(v) for v in args.rows.split(":"))
    except ValueError:
        ap.error("--axes takes integers like 2,3,4 and --rows START:STOP")
    sensors = args.sensors.split(",")
    if not set(axes) <= set(range(1, 7)) or not set(sensors) <= {"a", "b"} or args.cycles < 1 or not 0 <= start < stop - 5:
        ap.error("axes must be 1-6, sensors a and/or b, --cycles at least 1, --rows START:STOP with at least 6 rows")
    if not 0 < args.f_min < args.f_max:
        ap.error("--f-min and --f-max must satisfy 0 < f-min < f-max")
    if not 0 <= args.zeta_max <= 0.99:
        ap.error("--zeta-max must be within 0-0.99")
    if not args.file.is_file():
        print(f"error: file not found: {args.file}", file=sys.stderr)
        return 2
    columns = [f"torque_sensor_{s}_{a}" for a in axes for s in sensors]
    normal = pads.field("setting").isin([TRAIN_SETTING, *NORMAL_TEST_SETTINGS]) & ~pads.field("anomaly")
    try:
        table = pads.dataset(args.file).to_table(columns=["sample", *columns], filter=normal).to_pandas()
    except Exception as exc:  # pyarrow raises its own types for unreadable or foreign files
        print(f"error: cannot read {args.file}: {' '.join(str(exc).split())[:200]}", file=sys.stderr)
        return 2
    f_grid = np.arange(args.f_min, args.f_max + 1e-9, 0.05)
    zeta_grid = damping_grid(args.zeta_max)
    samples = list(dict.fromkeys(table["sample"]))[: args.cycles]
    print(f"{args.file.name}: cycles {samples}, rows {start}-{stop - 1}; f Hz / damping / amplitude Nm / R^2")
    for axis in axes:
        cells = []
        for sample in samples:
            rows = table[table["sample"] == sample]
            for s in sensors:
                x = rows[f"torque_sensor_{s}_{axis}"].to_numpy(dtype=np.float64)[start:stop]
                if len(x) < stop - start:
                    cells.append(f"{sample}{s}: too short")
                    continue
                f, zeta, amp, r2 = fit_ringing(x, f_grid, zeta_grid)
                cells.append(f"{sample}{s}: {f:5.2f}/{zeta:.3f}/{amp:.2f}/{r2:.2f}")
        print(f"  axis {axis}: " + " | ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
