"""What the fixture says about the drives: torque constants, held friction, and the motion's extra torque.

The controller logs its rigid-body model's torque (``computed_torque``, gravity and link inertia
of the target) beside its own motor-torque estimate (``motor_torque``) and the torque-forming
current (``motor_iq``). From the fixture's three normal cycles (first second: ~0.5 s at rest,
then the scan move's first 0.45 s) this prints, per axis:

- ``motor_torque / motor_iq`` (rows with |iq| > 0.1 A): the controller's torque constant;
- at rest (rows 0-39), ``motor_torque - computed_torque``: the torque the standing joint holds
  beyond its model (static friction carrying the loop's integrator, ``dynamics.standstill_hold``);
- on the moving axes (1 and 6) during the scan move's constant-acceleration phase (rows 60-98):
  the extra torque's rise with the joint velocity (a viscous coefficient) and its value
  extrapolated to zero velocity (Coulomb friction plus rotor inertia times the acceleration).

Run it on a simulated file to compare (same windows)::

    python benchmarks/drive_fit.py [FILE ...]
"""

from __future__ import annotations

from pathlib import Path

import _fixture
import numpy as np

from vorausad import schema
from vorausad.benchmark.realism import read_windows

REST_ROWS = slice(0, 40)
MOVE_ROWS = slice(60, 99)


def drive_facts(path: Path, cycles: int = 3) -> list[str]:
    """Lines describing the drives of the first ``cycles`` normal windows of ``path``."""
    windows = np.concatenate(list(read_windows(path).values()))[:cycles]

    def sig(stem: str, axis: int) -> np.ndarray:
        return windows[:, :, schema.MACHINE_SIGNALS.index(f"{stem}_{axis}")]

    lines = [f"{path.name}: {len(windows)} normal cycles"]
    for axis in range(1, 7):
        iq, mt, tau, v, acc = (sig(s, axis) for s in ("motor_iq", "motor_torque", "computed_torque", "joint_velocity", "target_acceleration"))
        moving = np.abs(iq) > 0.1
        ratio = np.percentile(mt[moving] / iq[moving], [5, 50, 95]) if moving.any() else np.full(3, np.nan)
        extra = mt - tau  # the torque beyond the controller's rigid-body model
        held = extra[:, REST_ROWS].mean(1)
        line = f"  axis {axis}: motor_torque / iq 5/50/95 % {ratio.round(2)} Nm/A; held at rest {held.round(2)} Nm"
        if axis in (1, 6):
            slope, intercept = np.polyfit(v[:, MOVE_ROWS].ravel(), extra[:, MOVE_ROWS].ravel(), 1)
            line += f"; moving: extra torque {intercept:.2f} Nm + {slope:.2f} Nm s/rad x v (acceleration {np.median(acc[:, MOVE_ROWS]):.2f} rad/s^2)"
        lines.append(line)
    return lines


def main(argv: list[str] | None = None) -> int:
    return _fixture.main_over_files(argv, __doc__.splitlines()[0], drive_facts)


if __name__ == "__main__":
    raise SystemExit(main())
