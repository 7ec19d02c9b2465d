"""The measured signals' noise while the first move cruises: the real trio against a simulated file.

Rows 62-96 of the fixture's first second: every axis's first move has ended its acceleration
ramp and runs at a nearly constant acceleration, so the high-pass residual (``x`` less its
5-row moving average, the realism report's) is the signal's noise in motion. Per axis, the
median over the windows of that residual's std, real / simulated, for the motor and joint
velocities, the torque sensor a, the motor current and the controller's motor torque, and of
``motor_torque - k x motor_iq`` with ``k`` the least-squares slope of the two at rest (rows 0-44,
an intercept per window): the part of the torque's noise that the logged current does not
carry (the fixture: 0.2-1.7 Nm; a simulator that logs ``k x iq``: 0). Which noise acts on the
plant and which is only in a measurement decides the motor velocities' noise in motion
(docs/experiments/simulator-v12-dev.md, "Where the torque noise in motion comes from")::

    python benchmarks/motion_noise.py --data FILE [--fixture FIXTURE] [--cycles 8]
"""

from __future__ import annotations

import argparse

import _fixture
import numpy as np

from vorausad import schema
from vorausad.benchmark.realism import CRUISE_ROWS, highpass_residual, rest_slope

SIGNALS = ("motor_velocity", "joint_velocity", "torque_sensor_a", "motor_iq", "motor_id", "motor_torque")


def residual(windows: np.ndarray, name: str) -> np.ndarray:
    """(K, W) high-pass residual of one signal of windows (K, W, 130)."""
    return highpass_residual(windows[:, :, schema.MACHINE_SIGNALS.index(name)])


def noise_table(windows: np.ndarray) -> np.ndarray:
    """(6, len(SIGNALS) + 1) median residual stds over ``CRUISE_ROWS``; the last column is
    ``motor_torque - k x motor_iq``'s with ``k`` = ``rest_slope``."""
    out = np.empty((6, len(SIGNALS) + 1))
    for a in range(6):
        for j, stem in enumerate(SIGNALS):
            out[a, j] = np.median(residual(windows, f"{stem}_{a + 1}")[:, CRUISE_ROWS].std(1))
        k = rest_slope(windows, a + 1)
        diff = residual(windows, f"motor_torque_{a + 1}") - k * residual(windows, f"motor_iq_{a + 1}")
        out[a, -1] = np.median(diff[:, CRUISE_ROWS].std(1))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    _fixture.add_arguments(parser, cycles=8)
    args = parser.parse_args(argv)
    both = _fixture.windows(args)
    if both is None:
        return 2
    real, sim = both
    r, s = noise_table(real), noise_table(sim)
    print(f"median high-pass std over rows {CRUISE_ROWS.start}-{CRUISE_ROWS.stop - 1} (first move, cruise), real / simulated: {len(real)} / {len(sim)} cycles")
    heads = [*SIGNALS, "torque - k x iq"]
    print("axis " + "".join(f"{h:>20}" for h in heads))
    for a in range(6):
        print(f"{a + 1:>4} " + "".join(f"{f'{r[a, j]:.4g} / {s[a, j]:.4g}':>20}" for j in range(len(heads))))
    slopes = [f"{rest_slope(real, a + 1):.4g} / {rest_slope(sim, a + 1):.4g}" for a in range(6)]
    print("k at rest (Nm/A), real / simulated: " + ", ".join(slopes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
