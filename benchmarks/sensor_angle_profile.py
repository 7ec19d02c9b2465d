"""Fit the torque sensors' reading as a fixed function of the motor angle to the fixture.

The fixture's torque sensors' high-pass residual in the first move repeats from cycle to cycle
(the realism report's "residual repeat": +0.85...+0.95) and follows the motor angle rather than
the time (``sensor_angle_scan.py``). This script fits, per sensor, a Fourier series of the logged
motor angle ``phi = GEAR_RATIO x motor_position`` (orders 1..K, one motor revolution its period):

    reading(phi) = sum_k  s_k sin(k phi) + c_k cos(k phi)

by ridge least squares of the sensor's high-pass residual (``realism.highpass_residual``) on the
same high-pass of the regressors, over the first move (``FIT_ROWS``) of the fixture's three
normal cycles together. Beside the series, two unpenalised regressors take up the free response
of the axis's elastic mode, which the simulator makes itself (``arm.default_drive``'s
``mode_hz`` / ``mode_zeta``): a damped sine and cosine of the time since the move's start
(``sensor_angle_scan.move_start``), so that the profile does not take the mode's ringing in a
second time. K and the ridge weight are chosen by leave-one-cycle-out prediction on
the fixture alone (fit on two cycles, predict the third's residual; the share of its variance
explained, pooled over the three held-out cycles and averaged over the 12 sensors), by the
one-standard-error rule: the smallest K whose best mean share is within one standard error (over
the 12 sensors) of the grid's best, with the ridge weight best for that K. A structure drawn anew in every cycle
predicts nothing (share <= 0); one the cycles share, up to their shared part.

Printed: the grid of held-out shares, the chosen (K, ridge), each sensor's residual, held-out
share and the std (Nm) of the fitted profile's part, the mode's and what is left, and the
coefficients as the simulator's constant (``sensors.SENSOR_ANGLE_PROFILE``,
Nm, (sin, cos) per order, in the robot's logged sign convention).

    .venv/bin/python benchmarks/sensor_angle_profile.py
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from _fixture import FIXTURE
from sensor_angle_scan import ROW_PERIOD_S, move_start

from vorausad import schema
from vorausad.benchmark.realism import GEAR_RATIO, highpass_residual, read_windows
from vorausad.errors import DataError
from vorausad.simulate.arm import default_drive

#: Rows of the first move: the move starts at rows 52-55; the 5-row filter's edge is row 98.
FIT_ROWS = slice(50, 97)
ORDER_GRID = (4, 6, 8, 10, 12, 16, 20, 24, 32)
RIDGE_GRID = (0.3, 1.0, 3.0, 10.0)
STEMS = ("torque_sensor_a", "torque_sensor_b")


#: Regressors of the mode's free response after the move's start (not penalised).
MODE_COLUMNS = 2


def mode_response(since: np.ndarray, hz: float, zeta: float) -> np.ndarray:
    """since: (K, W) seconds since the move's start -> (K, W, 2) the free response of a mode of
    ``hz`` and damping ``zeta`` (damped sine, cosine; zero before the start)."""
    w = 2 * np.pi * hz
    wd = w * np.sqrt(1.0 - zeta**2)
    tau = np.maximum(since, 0.0)
    decay = np.exp(-zeta * w * tau) * (since > 0)
    return np.stack([decay * np.sin(wd * tau), decay * np.cos(wd * tau)], -1)


def design(angle: np.ndarray, orders: int, mode: np.ndarray) -> np.ndarray:
    """angle: (K, W) motor angles (rad), mode: (K, W, MODE_COLUMNS) -> (K, W, 2 x orders +
    MODE_COLUMNS) high-passed regressors, columns (sin 1, cos 1, sin 2, cos 2, ..., mode)."""
    k = np.arange(1, orders + 1)
    phase = angle[..., None] * k
    x = np.stack([np.sin(phase), np.cos(phase)], -1).reshape(*angle.shape, 2 * orders)
    return highpass_residual(np.concatenate([x, mode], -1))


def ridge(x: np.ndarray, y: np.ndarray, weight: float) -> np.ndarray:
    """x: (N, P), y: (N,) -> (P,) ridge coefficients; the last ``MODE_COLUMNS`` unpenalised."""
    penalty = np.full(x.shape[1], weight)
    penalty[-MODE_COLUMNS:] = 0.0
    return np.linalg.solve(x.T @ x + np.diag(penalty), x.T @ y)


def held_out_share(x: np.ndarray, y: np.ndarray, weight: float) -> float:
    """x: (C, R, P), y: (C, R) over C cycles: the share of the held-out cycles' residual variance
    that a fit on the others predicts (pooled over the C folds)."""
    miss = total = 0.0
    for out in range(len(y)):
        keep = [i for i in range(len(y)) if i != out]
        coef = ridge(x[keep].reshape(-1, x.shape[-1]), y[keep].ravel(), weight)
        miss += float(np.sum((y[out] - x[out] @ coef) ** 2))
        total += float(np.sum(y[out] ** 2))
    return 1.0 - miss / total


Sensor = tuple[str, np.ndarray, np.ndarray, np.ndarray]


def sensor_data(windows: np.ndarray) -> list[Sensor]:
    """windows: (C, W, 130) -> per sensor (name, residual (C, W), motor angle (C, W), the mode's
    free response (C, W, MODE_COLUMNS))."""
    time = np.broadcast_to(np.arange(windows.shape[1]) * ROW_PERIOD_S, windows.shape[:2])
    since = time - move_start(windows, time)[:, None]
    drive = default_drive()
    out = []
    for stem in STEMS:
        for axis in range(1, 7):
            y = highpass_residual(windows[:, :, schema.MACHINE_SIGNALS.index(f"{stem}_{axis}")])
            angle = GEAR_RATIO * windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")]
            mode = mode_response(since, float(drive.mode_hz[axis - 1]), float(drive.mode_zeta[axis - 1]))
            out.append((f"{stem}_{axis}", y, angle, mode))
    return out


def choose(data: list[Sensor]) -> tuple[dict[tuple[int, float], float], float, int, float, np.ndarray]:
    """The grid's mean held-out shares, the best one's standard error over the sensors, the
    chosen (orders, ridge weight) and each sensor's held-out share there."""
    shares = {}
    for orders in ORDER_GRID:
        for weight in RIDGE_GRID:
            shares[orders, weight] = np.array([held_out_share(design(a, orders, md)[:, FIT_ROWS], y[:, FIT_ROWS], weight) for _, y, a, md in data])
    grid = {key: float(v.mean()) for key, v in shares.items()}
    best = max(grid, key=grid.__getitem__)
    error = float(shares[best].std(ddof=1) / np.sqrt(len(data)))
    orders = min(k for (k, _), v in grid.items() if v >= grid[best] - error)
    weight = max(RIDGE_GRID, key=lambda w: grid[orders, w])
    return grid, error, orders, weight, shares[orders, weight]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--fixture", type=Path, default=FIXTURE, help="real reference (default: the shared fixture)")
    args = parser.parse_args(argv)
    if not args.fixture.is_file():
        print(f"error: file not found: {args.fixture}", file=sys.stderr)
        return 2
    try:
        windows = np.concatenate(list(read_windows(args.fixture).values()))
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        data = sensor_data(windows)
    except ValueError as exc:  # a window without the first move
        print(f"error: {exc}", file=sys.stderr)
        return 2
    grid, error, orders, weight, chosen = choose(data)
    print(f"held-out share (mean over {len(data)} sensors, leave one of {len(windows)} cycles out), rows {FIT_ROWS.start}-{FIT_ROWS.stop - 1}")
    print("orders " + "".join(f"{'ridge ' + format(w, 'g'):>11}" for w in RIDGE_GRID))
    for k in ORDER_GRID:
        print(f"{k:>6} " + "".join(f"{grid[k, w]:>11.3f}" for w in RIDGE_GRID))
    print(f"chosen: orders 1-{orders}, ridge {weight:g} (the smallest K within one standard error, {error:.3f}, of the best {max(grid.values()):.3f})")
    print(f"{'sensor':<20}{'residual (Nm)':>14}{'held-out share':>16}{'profile':>10}{'mode':>10}{'rest':>10}")
    rows = []
    for (name, y, angle, mode), share in zip(data, chosen):
        x = design(angle, orders, mode)[:, FIT_ROWS]
        coef = ridge(x.reshape(-1, x.shape[-1]), y[:, FIT_ROWS].ravel(), weight)
        profile = x[..., :-MODE_COLUMNS] @ coef[:-MODE_COLUMNS]
        ringing = x[..., -MODE_COLUMNS:] @ coef[-MODE_COLUMNS:]
        rest = y[:, FIT_ROWS] - profile - ringing
        print(f"{name:<20}{float(np.std(y[:, FIT_ROWS])):>14.3f}{share:>16.2f}{float(np.std(profile)):>10.3f}{float(np.std(ringing)):>10.3f}{float(np.std(rest)):>10.3f}")
        rows.append(coef[:-MODE_COLUMNS].reshape(orders, 2))
    table = np.stack(rows).reshape(len(STEMS), 6, orders, 2)
    print("SENSOR_ANGLE_PROFILE = np.array([")
    for s, stem in enumerate(STEMS):
        print(f"    [  # {stem}")
        for axis in range(6):
            print("        [" + ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in table[s, axis]) + "],")
        print("    ],")
    print("])")
    return 0


if __name__ == "__main__":
    sys.exit(main())
