"""Simulate a development set with other drift constants and print its audit and drift profile.

    python benchmarks/drift_grid.py ZERO:COULOMB:VISCOUS:TAU [...] [--seed 1] [--scale 1.0] [--keep DIR]

Each argument is one setting of four constants of ``simulate.sessions``: the torque sensors'
zeroing error (std, fraction of full scale; ``SENSOR_ZERO_STD_FS``), the Coulomb and viscous
friction change per kelvin (``COULOMB_PER_K``, ``VISCOUS_PER_K``) and the joints' thermal time
constant in minutes (``THERMAL_TAU_S`` / 60). For each, the full set of ``--seed`` is simulated
into the temp folder (about 3.5 min on 2 cores at scale 1), the trivial-statistics audit and the
drift profile of ``benchmarks/realism.py`` are printed, and the file is deleted (unless
``--keep``). A development tool: never run it on the benchmark's seed 0 to choose a constant.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from realism import audit_report

import vorausad.simulate.sessions as sessions
from vorausad.benchmark.audit import cycle_statistics
from vorausad.errors import VorausadError
from vorausad.simulate import simulate_dataset


def parse(setting: str) -> tuple[float, float, float, float]:
    parts = setting.split(":")
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(f"expected ZERO:COULOMB:VISCOUS:TAU, got {setting!r}")
    try:
        return tuple(float(x) for x in parts)  # type: ignore[return-value]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not four numbers: {setting!r}") from None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("settings", nargs="+", type=parse)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the simulated files in this folder")
    args = ap.parse_args()
    if args.seed == 0:
        print("error: seed 0 is the benchmark's data; choose constants on another seed", file=sys.stderr)
        return 2
    folder = args.keep or Path(tempfile.gettempdir())
    try:
        for zero, coulomb, viscous, tau in args.settings:
            sessions.SENSOR_ZERO_STD_FS, sessions.COULOMB_PER_K, sessions.VISCOUS_PER_K = zero, coulomb, viscous
            sessions.THERMAL_TAU_S = tau * 60.0
            path = folder / f"drift-grid-{zero:g}_{coulomb:g}_{viscous:g}_{tau:g}-seed{args.seed}-scale{args.scale:g}.parquet"
            t = time.perf_counter()
            simulate_dataset(path, scale=args.scale, seed=args.seed, workers=args.workers, force=True)
            stats = cycle_statistics(path)
            print(f"=== zero std {zero * 100:g} % FS, Coulomb {coulomb * 100:g} %/K, viscous {viscous * 100:g} %/K, "
                  f"tau {tau:g} min (seed {args.seed}, scale {args.scale:g}; {time.perf_counter() - t:.0f} s)")
            print(audit_report(stats), flush=True)
            if args.keep is None:
                path.unlink()
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
