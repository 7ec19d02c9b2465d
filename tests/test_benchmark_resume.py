"""A long benchmark is saved after every run and can be resumed without redoing finished runs."""

import json

from click.testing import CliRunner
from conftest import write_official_parquet

from vorausad.benchmark import run_benchmark
from vorausad.cli.main import cli


def test_resume_keeps_finished_runs_and_does_only_the_missing_ones(tmp_path, make_dataset):
    ds = make_dataset(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32, n_signals=6, seed=1)
    saved = []
    first = run_benchmark(ds, ["pca"], preset="quick", on_record=lambda r: saved.append(len(r.runs)))
    assert saved == [1]
    both = run_benchmark(ds, ["pca", "1nn"], preset="quick", resume=first.results, on_record=lambda r: saved.append(len(r.runs)))
    assert saved == [1, 2]  # only 1nn ran
    assert [r.method for r in both.results.runs] == ["pca", "1nn"]
    assert both.results.runs[0] is first.results.runs[0]


def test_cli_resume(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=8, n_test_normal=4, anomalies_per_category=2, categories=(0, 1))
    out = tmp_path / "run"
    runner = CliRunner()
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--out", str(out)])
    assert res.exit_code == 0, res.output
    first = json.loads((out / "results.json").read_text())["runs"]
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca,1nn", "--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    runs = json.loads((out / "results.json").read_text())["runs"]
    assert [r["method"] for r in runs] == ["pca", "1nn"] and runs[0] == first[0]
    # resuming with another preset or without --out is refused in one line
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--out", str(out), "--resume", "--preset", "paper"])
    assert res.exit_code == 2 and "cannot resume" in res.output
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--resume"])
    assert res.exit_code == 2 and "--resume needs --out" in res.output


class _Interrupt(Exception):
    pass


def test_run_stopped_mid_training_continues_from_its_checkpoint(tmp_path, make_dataset):
    from vorausad.benchmark.runner import BenchmarkProgress

    class StopAfterFirstEpoch(BenchmarkProgress):
        def epoch(self, done, total, info):
            if done == 1:
                raise _Interrupt

    ds = make_dataset(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32, n_signals=6, seed=1)
    tiny = {"cae": {"hidden_channels": 8, "latent_channels": 4}}
    whole = run_benchmark(ds, ["cae"], preset="quick", overrides=tiny).results.runs[0]
    ckpts = tmp_path / "checkpoints"
    try:
        run_benchmark(ds, ["cae"], preset="quick", overrides=tiny, checkpoint_dir=ckpts, progress=StopAfterFirstEpoch())
    except _Interrupt:
        pass
    assert [p.name for p in ckpts.iterdir()] == ["cae-seed0.pt"]
    resumed = run_benchmark(ds, ["cae"], preset="quick", overrides=tiny, checkpoint_dir=ckpts).results.runs[0]
    assert resumed.auroc == whole.auroc
    assert not any(ckpts.iterdir())


def test_cli_refuses_a_fresh_run_over_unfinished_training_state(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=8, n_test_normal=4, anomalies_per_category=2, categories=(0, 1))
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "mvt-flow-seed177.pt").write_bytes(b"x")
    res = CliRunner().invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--out", str(out)])
    assert res.exit_code == 2
    assert "holds the training state of an unfinished run: continue it with --resume" in res.output


def test_rerun_redoes_the_named_methods_only(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=8, n_test_normal=4, anomalies_per_category=2, categories=(0, 1))
    out = tmp_path / "run"
    runner = CliRunner()
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca,1nn", "--out", str(out)])
    assert res.exit_code == 0, res.output
    before = json.loads((out / "results.json").read_text())["runs"]
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca,1nn", "--out", str(out), "--resume",
                              "--rerun", "1nn"])
    assert res.exit_code == 0, res.output
    after = json.loads((out / "results.json").read_text())["runs"]
    assert [r["method"] for r in after] == ["pca", "1nn"]
    assert after[0] == before[0]  # kept as saved
    assert after[1]["train_seconds"] != before[1]["train_seconds"]  # done again
    # the first column redone: its run is now last in the file, its column stays first
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca,1nn", "--out", str(out), "--resume",
                              "--rerun", "pca"])
    assert res.exit_code == 0, res.output
    assert [r["method"] for r in json.loads((out / "results.json").read_text())["runs"]] == ["1nn", "pca"]
    assert (out / "results.md").read_text().splitlines()[0].startswith("| Category | pca | 1nn |")
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--out", str(out), "--rerun", "pca"])
    assert res.exit_code == 2 and "--rerun works with --resume" in res.output
    res = runner.invoke(cli, ["benchmark", "--data", str(data), "--methods", "pca", "--out", str(out), "--resume", "--rerun", "1nn"])
    assert res.exit_code == 2 and "--rerun names 1nn, which is not among the methods" in res.output


def test_resume_reads_a_parameter_added_since_as_the_value_the_run_had(make_dataset):
    """A CAE run recorded before ``bottleneck`` existed was a convolutional one: resuming keeps it
    for ``bottleneck=conv`` and refuses it for today's default, the vector code."""
    import dataclasses

    import pytest

    from vorausad.errors import ConfigError

    ds = make_dataset(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32, n_signals=6, seed=1)
    tiny = {"hidden_channels": 8, "latent_channels": 4, "epochs": 1}
    first = run_benchmark(ds, ["cae"], preset="quick", overrides={"cae": {**tiny, "bottleneck": "conv"}}).results
    old = dataclasses.replace(first, runs=[dataclasses.replace(r, params={k: v for k, v in r.params.items() if k != "bottleneck"}) for r in first.runs])
    assert "bottleneck" not in old.runs[0].params
    kept = run_benchmark(ds, ["cae"], preset="quick", overrides={"cae": {**tiny, "bottleneck": "conv"}}, resume=old).results
    assert kept.runs[0] is old.runs[0]
    with pytest.raises(ConfigError, match="ran with other parameters"):
        run_benchmark(ds, ["cae"], preset="quick", overrides={"cae": tiny}, resume=old)
