"""Fit the simulator's unpublished anomaly magnitudes to the real file's feature shifts, per setting.

    python benchmarks/anomaly_magnitudes.py --data dev-seed1.parquet dev-seed2.parquet

Nobody published how hard the friction brake was set, how far out the extra weights were clamped,
how far the encoder was turned, how stiff the obstacles were or how damped the platform was. What
was published is how strongly each setting moved a simple set of features of the real file: the
median 108-feature max |z| of the setting's test cycles (``benchmark.audit.
REAL_SETTING_MEDIAN_MAX_Z``, from the per-cycle scores of the published analysis). This script
compares that median with the simulated one of development files (never the benchmark's seed 0)
and proposes, per setting, the magnitude that would give the real shift:

- the shift of a setting above the noise floor: ``effect = sqrt(max(median^2 - floor^2, 1))``,
  with the floor = the median of the PRE_B test normals (a real file's 3.38; effects at the noise
  floor count as 1, i.e. "about one spread");
- a real median at or below the largest median of a normal test setting (BETWEEN_B's 4.85) may be
  session drift rather than the anomaly: such a setting only lowers a simulated magnitude that
  is too strong, never raises one (ratio at most 1);
- ratio = real effect / simulated effect, and the magnitude changes by the response law of its
  mechanism: friction level, obstacle force and weight lever act linearly on the currents
  (x ratio; the vertical axis 1 feels a weight through its inertia only, lever squared: x sqrt);
  a commutation offset delta raises the current by 1 / cos(delta) - 1 (solved for it; one
  offset for HIGH, one for all MEDIUM settings, fitted to their geometric-mean ratio, since the
  names say the MEDIUM offset is the same on every axis; one lever per axis over its three
  masses likewise); a platform's resonance grows as 1 / damping ratio (/ ratio, at most critical
  damping).

It prints the table and the new constants for ``simulate/anomalies.py``; docs/experiments/
simulator-v9-dev.md logs the iterations. The can weights, drop times and misgrip are not fitted:
their magnitudes are published facts.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import gmean

from vorausad import schema
from vorausad.benchmark.audit import REAL_SETTING_MEDIAN_MAX_Z, cycle_statistics, run_audit
from vorausad.errors import VorausadError
from vorausad.simulate import anomalies
from vorausad.simulate.writer import SIMULATOR_KEY

FLOOR_SETTING = 73  # PRE_B: the bulk of the test normals
DRIFT_SETTING = 75  # BETWEEN_B: the normal setting the real file's drift moves most
MAX_COMMUTATION = math.radians(75.0)


def effect(median: float, floor: float) -> float:
    """The shift of a setting's median max |z| above the noise floor (at least 1)."""
    return math.sqrt(max(median * median - floor * floor, 1.0))


def commutation_for(delta: float, ratio: float) -> float:
    """The offset whose current rise 1 / cos - 1 is ``ratio`` times that of ``delta``."""
    rise = (1.0 / math.cos(delta) - 1.0) * ratio
    return min(math.acos(1.0 / (1.0 + rise)), MAX_COMMUTATION)


def simulator_seed(path: Path) -> int | None:
    """The simulator seed a file was written with (its ``vorausad.simulator`` metadata), if any."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    fields = dict(item.split("=", 1) for item in meta.get(SIMULATOR_KEY, b"").decode().split() if "=" in item)
    return int(fields["seed"]) if "seed" in fields else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="development files (simulator seeds other than 0)")
    args = parser.parse_args()
    for path in args.data:
        if not path.is_file():
            print(f"error: file not found: {path}", file=sys.stderr)
            return 2
        if simulator_seed(path) == 0:
            print(f"error: {path} is simulator seed 0, the benchmark's data; fit on development seeds", file=sys.stderr)
            return 2
    try:
        medians: dict[int, list[float]] = {}
        for path in args.data:
            row = run_audit(cycle_statistics(path)).row("108-feature max |z|")
            for s, m in row.median_per_setting.items():
                medians.setdefault(s, []).append(m)
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sim = {s: float(np.mean(v)) for s, v in medians.items()}
    missing = sorted(s for s in list(REAL_SETTING_MEDIAN_MAX_Z) if s not in sim)
    if missing:
        print(f"error: the development files lack the test cycles of settings {missing}; simulate them at full scale", file=sys.stderr)
        return 2
    floor_sim, floor_real = sim[FLOOR_SETTING], REAL_SETTING_MEDIAN_MAX_Z[FLOOR_SETTING]
    drift_real = REAL_SETTING_MEDIAN_MAX_Z[DRIFT_SETTING]
    ratio = {}
    for s in sim:
        if s < 72 and s in REAL_SETTING_MEDIAN_MAX_Z:
            real = REAL_SETTING_MEDIAN_MAX_Z[s]
            ratio[s] = effect(real, floor_real) / effect(sim[s], floor_sim)
            if real <= drift_real:
                ratio[s] = min(ratio[s], 1.0)
    print(f"files: {', '.join(str(p) for p in args.data)}; noise floor (PRE_B median max |z|): sim {floor_sim:.2f}, real {floor_real:.2f}")
    print(f"{'setting':<28}{'sim':>8}{'real':>8}{'ratio':>8}   magnitude now -> proposed")

    def line(s: int, now: float, new: float, unit: str = "") -> None:
        print(f"{f'{s} {schema.setting_name(s)}'[:27]:<28}{sim[s]:8.2f}{REAL_SETTING_MEDIAN_MAX_Z[s]:8.2f}{ratio[s]:8.2f}   {now:.3g}{unit} -> {new:.3g}{unit}")

    friction = {}
    for s, now in anomalies.FRICTION_LEVEL.items():
        friction[s] = round(now * ratio[s], 3)
        line(s, now, friction[s])
    lever = {}
    for axis, now in anomalies.AXIS_WEIGHT_LEVER.items():
        settings = [s for s in anomalies.CATEGORY_SETTINGS[1] if anomalies._axis(s) == axis]
        r = float(gmean([ratio[s] for s in settings]))
        lever[axis] = round(now * (math.sqrt(r) if axis == 0 else r), 3)
        for s in settings:
            line(s, now, lever[axis], " (axis lever)")
    commutation = {}
    for group in ([62], list(range(63, 69))):
        now = anomalies.COMMUTATION[group[0]]
        r = float(gmean([ratio[s] for s in group]))
        for s in group:
            commutation[s] = commutation_for(now, r)
            line(s, math.degrees(now), math.degrees(commutation[s]), " deg")
    force = {}
    for s, now in anomalies.OBSTACLE_FORCE.items():
        force[s] = round(now * ratio[s], 3)
        line(s, now, force[s])
    zeta = {}
    for s, now in anomalies.PLATFORM_ZETA.items():
        zeta[s] = round(min(now / ratio[s], 1.0), 3)
        line(s, now, zeta[s])
    print()
    print(f"FRICTION_LEVEL = {friction}")
    print(f"AXIS_WEIGHT_LEVER = {lever}")
    print(f"COMMUTATION (degrees; the constant holds radians) = { {s: round(math.degrees(v), 1) for s, v in commutation.items()} }")
    print(f"OBSTACLE_FORCE = {force}")
    print(f"PLATFORM_ZETA = {zeta}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
