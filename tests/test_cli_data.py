"""`vorausad data info` and the one-line error contract of the CLI."""

import json
from pathlib import Path

from click.testing import CliRunner

from vorausad.cli.main import cli

FIXTURE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def test_info_prints_splits_categories_and_rate(official_parquet):
    res = CliRunner().invoke(cli, ["data", "info", str(official_parquet)])
    assert res.exit_code == 0, res.output
    assert "100 Hz" in res.output and "130 signals" in res.output
    for name in ("AXIS_FRICTION", "AXIS_WEIGHT", "COLLISION_FOAM", "NORMAL_OPERATION"):
        assert name in res.output


def test_info_json(official_parquet):
    res = CliRunner().invoke(cli, ["data", "info", str(official_parquet), "--json"])
    assert res.exit_code == 0
    summary = json.loads(res.output)
    assert summary["train"]["cycles"] == 6 and summary["test"]["anomalous"] == 3
    assert summary["categories"]["NORMAL_OPERATION"] == {"id": 12, "train": 6, "test": 4}


def test_user_errors_are_one_line_with_exit_2(tmp_path, official_parquet):
    bad = tmp_path / "x.txt"
    bad.write_text("hello")
    cases = [
        ["data", "info", str(tmp_path / "missing.parquet")],
        ["data", "info", str(bad)],
        ["data", "info", str(official_parquet), "--signals", "motor_iqq_1"],
    ]
    for args in cases:
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 2, (args, res.output)
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output
        assert "Traceback" not in res.output
