"""Development scripts under benchmarks/: bad input is one ``error`` line and exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "drift_grid.py"), *args], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("FOO=1",), "not a numeric constant of simulate.sessions: 'FOO'"),
        (("JOINT_RISE_K=3",), "not a numeric constant of simulate.sessions: 'JOINT_RISE_K'"),
        (("TRAIN_DAYS=x",), "not a number for TRAIN_DAYS: 'x'"),
        (("1:2:3",), "expected ZERO:COULOMB:VISCOUS:TAU or NAME=VALUE"),
        (("TRAIN_DAYS=1", "--seed", "0"), "seed 0 is the benchmark's data"),
    ],
)
def test_drift_grid_refuses_bad_settings_before_simulating(args: tuple[str, ...], message: str) -> None:
    res = _run(*args)
    assert res.returncode == 2, res.stderr
    errors = [line for line in res.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0], res.stderr
    assert "Traceback" not in res.stderr
