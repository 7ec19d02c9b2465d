"""Realism report and trivial-statistics audit of a simulated (or any official-layout) file.

    python benchmarks/realism.py [--data FILE | --seed 1 --scale 1.0] [--per-signal] [--settings] [--audit-only | --report-only] [--trio-ends K]

1. Realism report (``vorausad.benchmark.realism``): the fixture's three real normal cycles
   against simulated trios (two PRE_A, one PRE_B), statistic by statistic over the fixture's
   first second; per statistic the share of signals whose real value lies inside the
   simulator's 5-95 % band, overall and per signal group (``--per-signal``: every signal).
2. Trivial-statistics audit (``vorausad.benchmark.audit``): single per-cycle statistics as
   detectors, and the published 108-feature max |z| / PCA detectors with their protocol; for
   these two the per-category AUROC beside the real file's (``--settings``: the median max |z|
   of every setting beside the real file's).
3. Drift profile (``audit.drift_profile``): per normal setting, the median |z| of the current,
   velocity and torque-sensor features against the real file's, and the features that carry the
   PCA detector's residual; and per normal setting the max |z| along the sample ids (the
   recording order) against the real file's (``audit.format_trends``).

Without ``--data`` the simulated file of ``--seed`` / ``--scale`` is generated once into the
temp folder (seed 0 is the benchmark's data; calibrate on another seed).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from vorausad.benchmark.audit import (
    CycleStatistics,
    cycle_statistics,
    drift_profile,
    format_audit,
    format_drift,
    format_setting_medians,
    format_trends,
    run_audit,
)
from vorausad.benchmark.realism import format_report, read_windows, realism_report
from vorausad.errors import VorausadError
from vorausad.simulate import SIMULATOR_VERSION, simulate_dataset
from vorausad.simulate.dataset import source_fingerprint

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def simulated(seed: int, scale: float) -> Path:
    folder = Path(tempfile.gettempdir()) / "vorausad-dev"
    path = folder / f"sim-v{SIMULATOR_VERSION}-{source_fingerprint()}-seed{seed}-scale{scale:g}.parquet"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        simulate_dataset(path, scale=scale, seed=seed, workers=2, force=True)
        print(f"simulated {path.name} in {time.perf_counter() - t:.0f} s")
    return path


def audit_report(stats: CycleStatistics, settings: bool = False) -> str:
    """The trivial-statistics audit and the drift profile of a file's cycle statistics
    (``settings``: also the median max |z| per setting against the real file's)."""
    audit = run_audit(stats)
    text = f"{format_audit(audit)}\n\n{format_drift(drift_profile(stats))}\n\n{format_trends(audit)}"
    return f"{text}\n\n{format_setting_medians(audit)}" if settings else text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="an official-layout parquet file (default: simulate)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--fixture", type=Path, default=FIXTURE)
    parser.add_argument("--per-signal", action="store_true")
    parser.add_argument("--settings", action="store_true", help="the median max |z| per setting against the real file's")
    parser.add_argument("--audit-only", action="store_true")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument(
        "--trio-ends", type=int, default=None, metavar="K",
        help="draw the simulated trios where the fixture's cycles lie: from the first and last K PRE_A and the first K PRE_B cycles (default: random)",
    )
    args = parser.parse_args()
    if args.trio_ends is not None and args.trio_ends < 1:
        print(f"error: --trio-ends must be at least 1, got {args.trio_ends}", file=sys.stderr)
        return 2
    try:
        path = args.data or simulated(args.seed, args.scale)
        print(f"data: {path}")
        if not args.audit_only:
            if not args.fixture.is_file():
                print(f"error: the fixture {args.fixture} is missing (it lies in ../shared/data beside the clone)", file=sys.stderr)
                return 2
            if args.trio_ends is None:
                report = realism_report(read_windows(args.fixture), read_windows(path, per_setting=200))
            else:
                report = realism_report(read_windows(args.fixture), read_windows(path, ends=args.trio_ends), ends=args.trio_ends)
            print(format_report(report, per_signal=args.per_signal))
            print()
        if not args.report_only:
            print(audit_report(cycle_statistics(path), settings=args.settings))
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
