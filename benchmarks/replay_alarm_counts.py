"""How many cycles the monitor's replay test alarms on: the README's Open points quote it.

``tests/test_deploy_monitor.py::test_replay_of_a_simulated_cell_alarms_on_its_anomalies`` replays
a small simulated cell (its ``SIM_PLAN``: training normals, test normals of PRE_B and nine
anomalies, seed 11) through ``vorausad monitor`` with 1-NN on all 130 signals calibrated at 20 %
on half of the training normals, and asserts bounds on the alarms. This prints the counts that
the bounds are about, for the simulator version of the checkout::

    python benchmarks/replay_alarm_counts.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_deploy_monitor import SIM_PLAN, _lines  # noqa: E402

from vorausad.cli.main import cli  # noqa: E402
from vorausad.simulate.cycle import CycleSpec, simulate_cycles  # noqa: E402
from vorausad.simulate.dataset import SIMULATOR_VERSION  # noqa: E402
from vorausad.simulate.writer import write_cycles  # noqa: E402


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        specs = [CycleSpec(i, c, s, np.random.SeedSequence(11, spawn_key=(i,))) for i, (c, s) in enumerate(SIM_PLAN)]
        f = write_cycles(d / "sim.parquet", [simulate_cycles(specs)])
        run = CliRunner()
        for args in (["train", "--data", str(f), "--method", "1nn", "--out", str(d / "m")], ["calibrate", "--model", str(d / "m"), "--fpr", "0.2", "--holdout", "0.5"]):
            res = run.invoke(cli, args)
            if res.exit_code != 0:
                print(f"error: {' '.join(args[:1])} failed: {res.output.strip()}", file=sys.stderr)
                return 2
        res = run.invoke(cli, ["monitor", "--model", str(d / "m"), "--replay", str(f), "--speed", "0", "--no-view"])
        if res.exit_code != 0:
            print(f"error: monitor failed: {res.output.strip()}", file=sys.stderr)
            return 2
    cycles = {e["cycle"]: e for e in _lines(res.output) if e["event"] == "cycle"}
    anomalies = [(i, c, s) for i, (c, s) in enumerate(SIM_PLAN) if c != 12]
    normals = [i for i, (_, s) in enumerate(SIM_PLAN) if s == 73]
    missed = [f"cycle {i} (category {c}, setting {s})" for i, c, s in anomalies if not cycles[i]["alarm"]]
    print(f"simulator version {SIMULATOR_VERSION}: alarms on {len(anomalies) - len(missed)} of {len(anomalies)} anomalies" + (f" (missed: {', '.join(missed)})" if missed else ""))
    print(f"alarms on {sum(bool(cycles[i]['alarm']) for i in normals)} of {len(normals)} test normals")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
