"""Paper comparison (rank correlation, mean difference) and the report command."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vorausad.cli.main import cli
from vorausad.evaluate.auroc import CategoryAUROC
from vorausad.evaluate.paper import PAPER_AUROC, PAPER_MEAN, compare_with_paper, ranking_spearman
from vorausad.evaluate.results import Results, RunRecord


def test_paper_table_is_consistent_with_its_mean_row():
    for method, col in PAPER_AUROC.items():
        assert len(col) == 12
        assert np.mean(list(col.values())) == pytest.approx(PAPER_MEAN[method], abs=0.06), method


def test_identical_ranking_gives_rho_one_and_shifted_mean():
    paper = PAPER_AUROC["pca"]
    cmp = compare_with_paper("pca", {c: v - 5.0 for c, v in paper.items()})
    assert cmp is not None and cmp.spearman == pytest.approx(1.0)
    assert cmp.mean_difference == pytest.approx(-5.0)
    reversed_ = compare_with_paper("pca", {c: 200 - v for c, v in paper.items()})
    assert reversed_ is not None and reversed_.spearman < -0.9
    assert compare_with_paper("my-method", {0: 50.0}) is None


def test_ranking_of_the_methods_against_the_papers():
    same = {m: v - 3.0 for m, v in PAPER_MEAN.items()}
    assert ranking_spearman(same) == (pytest.approx(1.0), len(PAPER_MEAN))
    flipped = {m: 200.0 - v for m, v in PAPER_MEAN.items()}
    assert ranking_spearman(flipped)[0] == pytest.approx(-1.0)
    rho, n = ranking_spearman({"pca": 70.0, "1nn": 60.0, "my-method": 99.0})
    assert n == 2 and rho != rho  # NaN below three methods; unknown methods are left out


def _results() -> Results:
    runs = []
    for seed in (0, 1):
        auroc = {c: v / 100 - 0.01 * seed for c, v in PAPER_AUROC["mvt-flow"].items()}
        runs.append(RunRecord("mvt-flow", seed, CategoryAUROC(auroc, {c: 3 for c in auroc}, 10), 1.0, 2.0))
    auroc = {c: v / 100 for c, v in PAPER_AUROC["1nn"].items()}
    runs.append(RunRecord("1nn", None, CategoryAUROC(auroc, {c: 3 for c in auroc}, 10), 0.1, 50.0))
    return Results(runs=runs)


def test_report_writes_figure_and_comparison(tmp_path):
    res = _results()
    res.save(tmp_path)
    out = CliRunner().invoke(cli, ["report", str(tmp_path)])
    assert out.exit_code == 0, out.output
    png = (tmp_path / "time_vs_auroc.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    md = (tmp_path / "paper_comparison.md").read_text()
    assert "| mvt-flow | +1.00 |" in md and "| 1nn | +1.00 |" in md


def test_report_on_folder_without_results(tmp_path):
    out = CliRunner().invoke(cli, ["report", str(tmp_path)])
    assert out.exit_code == 2 and out.output.startswith("error: ") and "results.json" in out.output
    (tmp_path / "results.json").write_text(json.dumps({"format": "other"}))
    out = CliRunner().invoke(cli, ["report", str(tmp_path)])
    assert out.exit_code == 2 and "not a vorausad results file" in out.output


@pytest.mark.parametrize("body", ["[1]", '"text"', "{not json", '{"format": "vorausad-results"}'])
def test_report_on_a_broken_results_json_is_one_line(tmp_path, body):
    (tmp_path / "results.json").write_text(body)
    out = CliRunner().invoke(cli, ["report", str(tmp_path)])
    assert out.exit_code == 2, out.output
    lines = out.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "is not a vorausad results file" in lines[0]


def test_report_merges_runs_done_apart(tmp_path):
    res = _results()
    base = Results(runs=[r for r in res.runs if r.method == "1nn"], config={"preset": "paper", "methods": ["1nn"]},
                   data={"path": "/data/x.parquet"})
    flow = Results(runs=[r for r in res.runs if r.method == "mvt-flow"], config={"preset": "paper", "methods": ["mvt-flow"]},
                   data={"path": "/data/x.parquet"})
    base.save(tmp_path / "a")
    flow.save(tmp_path / "b")
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "all")])
    assert out.exit_code == 0, out.output
    merged = json.loads((tmp_path / "all" / "results.json").read_text())
    assert [r["method"] for r in merged["runs"]] == ["1nn", "mvt-flow", "mvt-flow"]
    assert merged["config"]["methods"] == ["1nn", "mvt-flow"]
    assert (tmp_path / "all" / "time_vs_auroc.png").is_file() and (tmp_path / "all" / "results.md").is_file()
    # several folders need --out; the same run twice, another preset or another data file is refused
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "b")])
    assert out.exit_code == 2 and "--out" in out.output
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "a"), "--out", str(tmp_path / "x")])
    assert out.exit_code == 2 and "1nn is in more than one part with the same parameters" in out.output
    # a rerun with other parameters in a later folder replaces the earlier run, with a note
    again = RunRecord("1nn", None, base.runs[0].auroc, 0.2, 40.0, params={"steps": "test"})
    Results(runs=[again], config={"preset": "paper", "methods": ["1nn"]}, data={"path": "/data/x.parquet"}).save(tmp_path / "e")
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "b"), str(tmp_path / "e"), "--out", str(tmp_path / "y")])
    assert out.exit_code == 0, out.output
    assert "note: 1nn: the run of part 3 replaces the one of part 1 (other parameters)" in out.output
    runs = json.loads((tmp_path / "y" / "results.json").read_text())["runs"]
    assert [(r["method"], r["params"]) for r in runs][0] == ("1nn", {"steps": "test"})
    Results(runs=flow.runs, config={"preset": "quick"}, data={"path": "/data/x.parquet"}).save(tmp_path / "c")
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(tmp_path / "x")])
    assert out.exit_code == 2 and "used preset 'quick'" in out.output
    Results(runs=flow.runs, config={"preset": "paper"}, data={"path": "/data/y.parquet"}).save(tmp_path / "d")
    out = CliRunner().invoke(cli, ["report", str(tmp_path / "a"), str(tmp_path / "d"), "--out", str(tmp_path / "x")])
    assert out.exit_code == 2 and "ran on /data/y.parquet" in out.output


def _flat(text: str) -> str:
    """``text`` with every run of whitespace as one space: the console wraps long notes (paths)."""
    return " ".join(text.split())


def test_report_merges_parts_run_on_a_moved_file_or_a_file_holding_the_same_table(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    res = _results()
    table = pa.table({"sample": np.repeat(np.arange(4), 5), "v": np.arange(20, dtype=np.float64)})
    pq.write_table(table, tmp_path / "x.parquet")
    pq.write_table(table.replace_schema_metadata({"build": "2"}), tmp_path / "x2.parquet", row_group_size=7)
    pq.write_table(table.set_column(1, "v", pa.array(np.arange(20, dtype=np.float64) + 1)), tmp_path / "z.parquet")

    def part(name: str, method: str, data: dict) -> Path:
        Results(runs=[r for r in res.runs if r.method == method], config={"preset": "paper", "methods": [method]}, data=data).save(tmp_path / name)
        return tmp_path / name

    a = part("a", "1nn", {"path": str(tmp_path / "x.parquet")})
    # the same file moved: same fingerprint, other path
    moved = part("m", "mvt-flow", {"path": "/elsewhere/x.parquet", "fingerprint": {"bytes": 1, "blake2b": "ab"}})
    a_fp = part("afp", "1nn", {"path": str(tmp_path / "x.parquet"), "fingerprint": {"bytes": 1, "blake2b": "ab"}})
    out = CliRunner().invoke(cli, ["report", str(a_fp), str(moved), "--out", str(tmp_path / "all1")])
    assert out.exit_code == 0, out.output
    assert "a file with the same fingerprint" in _flat(out.output)
    # the same fingerprint but another data description (another scale): not the same data
    other_scale = part("os", "mvt-flow", {"path": "/elsewhere/x.parquet", "fingerprint": {"bytes": 1, "blake2b": "ab"}, "scale": 0.5})
    out = CliRunner().invoke(cli, ["report", str(a_fp), str(other_scale), "--out", str(tmp_path / "no-scale")])
    assert out.exit_code == 2 and "ran on /elsewhere/x.parquet" in _flat(out.output)
    # another file holding the same table (other metadata and row groups): compared, merged, noted
    same = part("s", "mvt-flow", {"path": str(tmp_path / "x2.parquet")})
    out = CliRunner().invoke(cli, ["report", str(a), str(same), "--out", str(tmp_path / "all2")])
    assert out.exit_code == 0, out.output
    assert "another file holding the same table" in _flat(out.output)
    merged = json.loads((tmp_path / "all2" / "results.json").read_text())
    assert merged["data"]["path"] == str(tmp_path / "x.parquet") and [r["method"] for r in merged["runs"]] == ["1nn", "mvt-flow", "mvt-flow"]
    assert [d["path"] for d in merged["config"]["merged_data"]] == [str(tmp_path / "x.parquet"), str(tmp_path / "x2.parquet")]
    # a file rewritten since its run (its recorded fingerprint no longer matches): not compared, refused
    from vorausad.data.files import file_fingerprint

    stale = part("st", "mvt-flow", {"path": str(tmp_path / "x2.parquet"), "fingerprint": {**file_fingerprint(tmp_path / "x2.parquet"), "blake2b": "00"}})
    out = CliRunner().invoke(cli, ["report", str(a), str(stale), "--out", str(tmp_path / "no-stale")])
    assert out.exit_code == 2 and "ran on" in _flat(out.output) and "comparing" not in out.output
    # the same path with two different recorded fingerprints: rewritten between the runs
    fa = part("fa", "1nn", {"path": "/data/q.parquet", "fingerprint": {"bytes": 1, "blake2b": "aa"}})
    fb = part("fb", "mvt-flow", {"path": "/data/q.parquet", "fingerprint": {"bytes": 1, "blake2b": "bb"}})
    out = CliRunner().invoke(cli, ["report", str(fa), str(fb), "--out", str(tmp_path / "no-rewrite")])
    assert out.exit_code == 2 and "rewritten between the runs" in _flat(out.output)
    # other values, or a file that is gone: refused as before
    for name, path in (("z", tmp_path / "z.parquet"), ("g", tmp_path / "gone.parquet")):
        other = part(name, "mvt-flow", {"path": str(path)})
        out = CliRunner().invoke(cli, ["report", str(a), str(other), "--out", str(tmp_path / f"no-{name}")])
        assert out.exit_code == 2 and f"ran on {path}" in _flat(out.output), out.output
