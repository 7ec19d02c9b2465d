"""The shared options of the scripts that compare the fixture's real trio with a simulated file."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vorausad.benchmark.realism import read_windows
from vorausad.errors import DataError

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def add_arguments(parser: argparse.ArgumentParser, *, cycles: int) -> None:
    """``--data`` (required), ``--fixture`` and ``--cycles`` (simulated normal cycles per setting)."""
    parser.add_argument("--data", type=Path, required=True, help="simulated official-layout parquet file")
    parser.add_argument("--fixture", type=Path, default=FIXTURE, help="real reference (default: the shared fixture)")
    parser.add_argument("--cycles", type=int, default=cycles, help="simulated normal cycles per setting (>= 1)")


def windows(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray] | None:
    """(real, simulated) windows (K, WINDOW_ROWS, 130) of the normal cycles, or None after one
    ``error:`` line on stderr (the caller exits with 2)."""
    if args.cycles < 1:
        print(f"error: --cycles must be at least 1, got {args.cycles}", file=sys.stderr)
        return None
    for path in (args.data, args.fixture):
        if not path.is_file():
            print(f"error: file not found: {path}", file=sys.stderr)
            return None
    try:
        real = np.concatenate(list(read_windows(args.fixture).values()))
        sim = np.concatenate(list(read_windows(args.data, per_setting=args.cycles, seed=0).values()))
    except DataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    return real, sim


def main_over_files(argv: list[str] | None, description: str, facts: Callable[[Path], list[str]]) -> int:
    """Print ``facts(path)`` for each file named on the command line (default: the fixture); one
    ``error:`` line and 2 for a missing or unreadable file."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("files", nargs="*", type=Path, help="official-layout parquet files (default: the fixture)")
    args = parser.parse_args(argv)
    for path in args.files or [FIXTURE]:
        if not path.is_file():
            print(f"error: file not found: {path}", file=sys.stderr)
            return 2
        try:
            lines = facts(path)
        except Exception as exc:  # pyarrow raises its own types for unreadable or foreign files
            print(f"error: cannot read {path}: {' '.join(str(exc).split())[:200]}", file=sys.stderr)
            return 2
        print("\n".join(lines))
    return 0
