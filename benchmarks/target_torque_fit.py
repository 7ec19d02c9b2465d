"""What the fixture's target_torque follows: a least-squares fit on the target's own motion.

In the fixture's first second (about 0.5 s at rest, then the scan move's first 0.45 s at a
constant acceleration on every axis) ``target_torque_i`` rises smoothly from its rest noise and
follows the axis's target velocity some rows late; it shows no step where the acceleration
starts, as an inertial feed-forward (M qdd) or a Coulomb friction feed-forward would. Per axis
this fits, over ``FIT_ROWS`` of the normal cycles pooled::

    target_torque(t) = k * target_velocity(t - lag) + a * target_acceleration(t) + c

for every lag of 0-15 rows, and prints the lag with the smallest residual, its coefficients, the
residual's std, the rest noise (std over ``REST_ROWS``) and, per cycle, the correlation of the
target torque with the lagged velocity; and the simulator's law (``sensors.TARGET_TORQUE_PER_*``),
the fit without lag or constant, ``k * target_velocity(t) + a * target_acceleration(t)``. Under a
constant acceleration v(t - lag) = v(t) - lag * dt * acc, so the window tells the lag from the
acceleration term only at the move's start. Run it on a simulated file to compare (same windows)::

    python benchmarks/target_torque_fit.py [FILE ...]
"""

from __future__ import annotations

from pathlib import Path

import _fixture
import numpy as np

from vorausad import schema
from vorausad.benchmark.realism import read_windows

FIT_ROWS = slice(20, 97)
REST_ROWS = slice(0, 40)
MAX_LAG = 15


def lagged(x: np.ndarray, lag: int) -> np.ndarray:
    """x: (K, W) shifted ``lag`` rows later along axis 1, the first row repeated in front."""
    if lag == 0:
        return x
    return np.concatenate([np.repeat(x[:, :1], lag, 1), x[:, :-lag]], 1)


def fit_axis(tt: np.ndarray, v: np.ndarray, acc: np.ndarray) -> tuple[int, np.ndarray, float, np.ndarray]:
    """Best lag, coefficients (k, a, c), residual std and per-cycle correlations for one axis.

    tt, v, acc: (K, W) target torque, target velocity and target acceleration of K windows.
    """
    best: tuple[int, np.ndarray, float, np.ndarray] | None = None
    for lag in range(MAX_LAG + 1):
        vl = lagged(v, lag)[:, FIT_ROWS]
        design = np.stack([vl.ravel(), acc[:, FIT_ROWS].ravel(), np.ones(vl.size)], 1)
        coef, *_ = np.linalg.lstsq(design, tt[:, FIT_ROWS].ravel(), rcond=None)
        resid = float(np.std(tt[:, FIT_ROWS].ravel() - design @ coef))
        if best is None or resid < best[2]:
            with np.errstate(invalid="ignore", divide="ignore"):
                corr = np.array([np.corrcoef(vl[i], tt[i, FIT_ROWS])[0, 1] for i in range(len(tt))])
            best = (lag, coef, resid, corr)
    assert best is not None
    return best


def fit_law(tt: np.ndarray, v: np.ndarray, acc: np.ndarray) -> tuple[np.ndarray, float]:
    """Coefficients (k, a) and residual std of ``tt = k v + a acc`` over ``FIT_ROWS``; (K, W) each."""
    design = np.stack([v[:, FIT_ROWS].ravel(), acc[:, FIT_ROWS].ravel()], 1)
    y = tt[:, FIT_ROWS].ravel()
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    return coef, float(np.std(y - design @ coef))


def target_torque_facts(path: Path, cycles: int = 3) -> list[str]:
    """Lines with the fit of every axis over the first ``cycles`` normal windows of ``path``."""
    windows = np.concatenate(list(read_windows(path).values()))[:cycles]

    def sig(stem: str, axis: int) -> np.ndarray:
        return windows[:, :, schema.MACHINE_SIGNALS.index(f"{stem}_{axis}")]

    lines = [f"{path.name}: {len(windows)} normal cycles, fit over rows {FIT_ROWS.start}-{FIT_ROWS.stop - 1}"]
    for axis in range(1, 7):
        tt, v, acc = (sig(s, axis) for s in ("target_torque", "target_velocity", "target_acceleration"))
        lag, (k, a, c), resid, corr = fit_axis(tt, v, acc)
        rest = tt[:, REST_ROWS].std(1)
        lines.append(
            f"  axis {axis}: lag {lag} rows, k {k:+.1f} Nm s/rad, a {a:+.2f} Nm s^2/rad, c {c:+.2f} Nm; "
            f"residual {resid:.2f} Nm; rest noise {rest.round(3)} Nm; r {corr.round(2)}"
        )
        (k0, a0), resid0 = fit_law(tt, v, acc)
        lines.append(f"          no lag, no constant: k {k0:+.2f} Nm s/rad, a {a0:+.2f} Nm s^2/rad; residual {resid0:.2f} Nm")
    return lines


def main(argv: list[str] | None = None) -> int:
    return _fixture.main_over_files(argv, __doc__.splitlines()[0], target_torque_facts)


if __name__ == "__main__":
    raise SystemExit(main())
