"""Simulate a development set with other drift constants and print its audit and drift profile.

    python benchmarks/drift_grid.py ZERO:COULOMB:VISCOUS:TAU [...] [--seed 1] [--scale 1.0] [--keep DIR]
    python benchmarks/drift_grid.py NAME=VALUE[,NAME=VALUE...] [...]

Each argument is one setting of constants of ``simulate.sessions``. The short form sets four: the
torque sensors' random zero offset at each power-on (std, fraction of full scale;
``SENSOR_POWER_ON_STD_FS``; version 4's ``SENSOR_ZERO_STD_FS``, its re-zeroing error), the Coulomb
and viscous friction change per kelvin (``COULOMB_PER_K``, ``VISCOUS_PER_K``) and the joints'
thermal time constant in minutes (``THERMAL_TAU_S`` / 60). The long form sets any numeric
constant of the module by its name (an integer one stays an integer; unknown names are refused),
the others keep the code's values. For each setting the full set of ``--seed`` is simulated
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

SHORT_FORM = ("SENSOR_POWER_ON_STD_FS", "COULOMB_PER_K", "VISCOUS_PER_K", "THERMAL_TAU_S")


def parse(setting: str) -> dict[str, float | int]:
    """One command-line setting as {constant name: value}."""
    if "=" not in setting:
        parts = setting.split(":")
        if len(parts) != 4:
            raise argparse.ArgumentTypeError(f"expected ZERO:COULOMB:VISCOUS:TAU or NAME=VALUE,..., got {setting!r}")
        try:
            values = [float(x) for x in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"not four numbers: {setting!r}") from None
        values[3] *= 60.0
        return dict(zip(SHORT_FORM, values))
    out: dict[str, float | int] = {}
    for item in setting.split(","):
        name, _, text = item.partition("=")
        current = getattr(sessions, name, None)
        if not name.isupper() or isinstance(current, bool) or not isinstance(current, (int, float)):
            raise argparse.ArgumentTypeError(f"not a numeric constant of simulate.sessions: {name!r}")
        try:
            out[name] = int(text) if isinstance(current, int) else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number for {name}: {text!r}") from None
    return out


def label(setting: dict[str, float | int]) -> str:
    return ",".join(f"{k}={v:g}" for k, v in setting.items())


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
        defaults = {name: getattr(sessions, name) for setting in args.settings for name in setting}
        for number, setting in enumerate(args.settings):
            for name, value in {**defaults, **setting}.items():
                setattr(sessions, name, value)
            path = folder / f"drift-grid-{number}-seed{args.seed}-scale{args.scale:g}.parquet"
            t = time.perf_counter()
            simulate_dataset(path, scale=args.scale, seed=args.seed, workers=args.workers, force=True)
            stats = cycle_statistics(path)
            print(f"=== {label(setting)} (seed {args.seed}, scale {args.scale:g}; {time.perf_counter() - t:.0f} s; file {path.name})")
            print(audit_report(stats), flush=True)
            if args.keep is None:
                path.unlink()
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
