"""Is the torque sensors' fine structure in the first move locked to the motor angle or to time?

The fixture's sensors' high-pass residual repeats from cycle to cycle in the first move (the
realism report's "residual repeat"). Two kinds of cause predict that: a function of the motor angle
(cogging, the gear's meshing, the strain gauges reading the wave generator) or a response to the
move that follows the time since it started (an elastic mode). The three fixture cycles run the
same move, so a repeat alone cannot tell them apart; but the move accelerates at a constant rate
(the speed ramps from 0 to 1.6 rad/s on axis 1 over rows 52-98), so a sinusoid of the angle
sweeps in frequency while a sinusoid of the time does not, and one sinusoid of the right kind
fits all three cycles better than the other kind.

For every torque sensor and each trio (the fixture's three normal cycles; simulated trios for
comparison), over rows 58-94: least squares of the high-pass residual (``realism.
highpass_residual``) on the same high-pass of sin / cos of ``order x GEAR_RATIO x
motor_position`` (one pair of coefficients for the trio, orders 0.5-60 in quarter steps), and
of sin / cos of ``2 pi f (t - t0)`` (f 1-50 Hz in eighth steps; t0 where a line through axis 1's
target velocity over its first 15 moving rows reaches zero: the move's start to within a
fraction of a row in every cycle alike, since the ramp's short jerk phase is the same in each;
a constant offset of t0 only turns the fitted phase). Time is the row index times the fixture's
mean row period (``ROW_PERIOD_S``), in the simulated windows too. The simulated trios are
consecutive cycles of the PRE_A and PRE_B draws (the fixture's trio holds two PRE_A cycles and
one PRE_B). Printed: the best order and frequency with the share of the residual's
variance each explains, for the fixture and as the median / 95 % of the simulated trios' best
shares (a structure drawn anew in every cycle gives the scan's chance level there).

    .venv/bin/python benchmarks/sensor_angle_scan.py --data sim.parquet [--cycles 30]
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
from _fixture import add_arguments, windows

from vorausad import schema
from vorausad.benchmark.realism import GEAR_RATIO, highpass_residual

#: Rows of the first move (past the 5-row filter's reach into the rest before it and the window's end).
SCAN_ROWS = slice(58, 95)
ORDERS = np.arange(0.5, 60.001, 0.25)
FREQUENCIES_HZ = np.arange(1.0, 50.001, 0.125)
#: The recorder's mean row period in the fixture (s): the report's windows hold the machine
#: signals only, so the time axis is the row index times this.
ROW_PERIOD_S = 0.010066
SENSORS = schema.axis_signals(("torque_sensor_a", "torque_sensor_b"))


def _share(y: np.ndarray, phase: np.ndarray) -> float:
    """Share of sum(y^2) that one high-passed (sin, cos) pair of ``phase`` explains; y, phase: (K, W)."""
    x = np.stack([highpass_residual(np.sin(phase)), highpass_residual(np.cos(phase))], -1)[:, SCAN_ROWS].reshape(-1, 2)
    target = y[:, SCAN_ROWS].ravel()
    coef, *_ = np.linalg.lstsq(x, target, rcond=None)
    total = float(target @ target)
    return float(1.0 - np.sum((target - x @ coef) ** 2) / total) if total > 0 else float("nan")


def move_start(windows: np.ndarray, time: np.ndarray) -> np.ndarray:
    """windows: (K, W, 130), time: (K, W) seconds -> (K,) the first move's start (s): where a line
    through axis 1's target velocity over its first 15 moving rows reaches zero."""
    velocity = np.abs(windows[:, :, schema.MACHINE_SIGNALS.index("target_velocity_1")])
    start = np.empty(len(windows))
    for k, (t, v) in enumerate(zip(time, velocity)):
        first = int(np.argmax(v > 0))
        if not v[first] > 0 or first + 15 > len(v):
            raise ValueError("a window whose axis 1 does not start to move early enough: no first move to scan")
        slope, intercept = np.polyfit(t[first : first + 15], v[first : first + 15], 1)
        start[k] = -intercept / slope
    return start


def scan(trio: np.ndarray, time: np.ndarray) -> dict[str, tuple[float, float, float, float]]:
    """trio: (3, W, 130) windows, time: (3, W) seconds -> per sensor (best order, its share, best
    frequency in Hz, its share)."""
    since = time - move_start(trio, time)[:, None]
    out = {}
    for name in SENSORS:
        axis = name.rsplit("_", 1)[1]
        y = highpass_residual(trio[:, :, schema.MACHINE_SIGNALS.index(name)])
        angle = GEAR_RATIO * trio[:, :, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")]
        if not np.any(y[:, SCAN_ROWS]):
            out[name] = (float("nan"),) * 4  # a constant sensor: nothing to explain
            continue
        by_order = [_share(y, o * angle) for o in ORDERS]
        by_freq = [_share(y, 2 * np.pi * f * since) for f in FREQUENCIES_HZ]
        i, j = int(np.nanargmax(by_order)), int(np.nanargmax(by_freq))
        out[name] = (float(ORDERS[i]), by_order[i], float(FREQUENCIES_HZ[j]), by_freq[j])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser, cycles=30)
    args = parser.parse_args(argv)
    if args.cycles == 1:
        print("error: --cycles must be at least 2 (a trio needs three simulated cycles)", file=sys.stderr)
        return 2
    pair = windows(args)
    if pair is None:
        return 2
    real, sim = pair
    n_trios = len(sim) // 3
    if n_trios < 1:
        print(f"error: need at least 3 simulated normal cycles, the file has {len(sim)}", file=sys.stderr)
        return 2
    grid = np.arange(real.shape[1]) * ROW_PERIOD_S
    try:
        fixture = scan(real, np.broadcast_to(grid, real.shape[:2]))
        sims = [scan(sim[3 * k : 3 * k + 3], np.broadcast_to(grid, (3, sim.shape[1]))) for k in range(n_trios)]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"fixture trio vs {n_trios} simulated trios; rows {SCAN_ROWS.start}-{SCAN_ROWS.stop - 1}; share of the high-pass residual's variance")
    print(f"{'sensor':<20} {'angle: order':>12} {'share':>6} {'sim med/95%':>12}   {'time: Hz':>9} {'share':>6} {'sim med/95%':>12}")
    for name in SENSORS:
        order, s_order, freq, s_freq = fixture[name]
        so = np.array([s[name][1] for s in sims])
        sf = np.array([s[name][3] for s in sims])
        with warnings.catch_warnings():  # a sensor constant in every simulated trio: NaN, said so
            warnings.simplefilter("ignore", RuntimeWarning)
            so_mid, so_hi, sf_mid, sf_hi = np.nanmedian(so), np.nanquantile(so, 0.95), np.nanmedian(sf), np.nanquantile(sf, 0.95)
        print(f"{name:<20} {order:>12g} {s_order:>6.2f} {so_mid:>5.2f}/{so_hi:<6.2f}   "
              f"{freq:>9g} {s_freq:>6.2f} {sf_mid:>5.2f}/{sf_hi:<6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
