"""CLI: benchmark / train / score / evaluate on a tiny official-layout file, and every bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from vorausad.cli.main import cli

FLOW = ["--param", "n_blocks=2", "--param", "scale=1", "--param", "kernels=[5,1,1]", "--param", "n_hidden_layers=0",
        "--param", "epochs=2", "--param", "batch_size=4"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import write_official_parquet

    root = tmp_path_factory.mktemp("cli")
    data = write_official_parquet(root / "data.parquet", n_train=8, n_test_normal=4, anomalies_per_category=2,
                                  categories=(0, 10), n_steps=40, seed=0)
    other = write_official_parquet(root / "other.parquet", n_train=6, n_test_normal=3, anomalies_per_category=2,
                                   categories=(0, 1), n_steps=36, seed=3)
    return root, data, other


def run(*args: str):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def model(files):
    root, data, _ = files
    out = root / "model"
    res = run("train", "--data", data, "--method", "mvt-flow", "--out", out, "--threads", "1", *FLOW)
    assert res.exit_code == 0, res.output
    return out


def test_train_writes_model_with_scaler(model) -> None:
    assert (model / "model.json").is_file() and (model / "weights.safetensors").is_file()
    meta = json.loads((model / "scaler.json").read_text())
    assert len(meta["scaler"]["mean"]) == 130 and meta["trained_on"]["n_train"] == 8


def test_score_then_evaluate(model, files) -> None:
    root, data, other = files
    out = root / "scores.csv"
    res = run("score", "--model", model, "--data", other, "--out", out)
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 6 + 3 + 4 and {r["split"] for r in rows} == {"train", "test"}
    assert rows[0].keys() == {"sample", "split", "anomaly", "category", "category_name", "score"}
    res = run("evaluate", "--scores", out, "--json")
    assert res.exit_code == 0, res.output
    obj = json.loads(res.output)
    assert set(obj["auroc"]) == {"0", "1"} and obj["n_normal"] == 3
    assert "10" in obj["skipped"]  # official ids: missing categories are reported
    # evaluating from model + data gives the same numbers as the CSV of the same file
    res2 = run("evaluate", "--model", model, "--data", other, "--json")
    assert json.loads(res2.output)["auroc"] == pytest.approx(obj["auroc"])
    table = run("evaluate", "--scores", out)
    assert "Add. Friction" in table.output and "Mean" in table.output and "skipped" in table.output


def test_benchmark_with_data_writes_results(files) -> None:
    root, data, _ = files
    out = root / "bench"
    res = run("benchmark", "--data", data, "--methods", "mvt-flow", "--threads", "1", "--out", out)
    assert res.exit_code == 0, res.output
    for line in ("Add. Friction", "Miscommutation", "Mean", "Inference ms/cycle"):
        assert line in res.output
    assert {p.name for p in out.iterdir()} == {"results.json", "results.csv", "results.md", "results.txt", "scores.parquet"}
    obj = json.loads((out / "results.json").read_text())
    assert obj["config"]["preset"] == "quick" and obj["data"]["path"].endswith("data.parquet")
    assert obj["environment"]["torch"] and len(obj["runs"]) == 1


def _err(res) -> str:
    return (res.stderr if hasattr(res, "stderr") else res.output).strip()


def test_bad_inputs_one_line_exit_2(model, files, tmp_path) -> None:
    root, data, _ = files
    cases = []
    # unknown method
    cases.append((run("benchmark", "--data", data, "--methods", "mvt-flo"), "did you mean mvt-flow"))
    # data signals differ from the model's
    sub = tmp_path / "sub.parquet"
    import pyarrow.parquet as pq

    table = pq.read_table(data)
    pq.write_table(table.drop(["motor_iq_3"]), sub)
    cases.append((run("score", "--model", model, "--data", sub, "--out", tmp_path / "s.csv"), "motor_iq_3"))
    # a foreign folder and a corrupt one
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("hi")
    cases.append((run("score", "--model", foreign, "--data", data, "--out", tmp_path / "s.csv"), "not a vorausad model folder"))
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    for f in ("model.json", "scaler.json"):
        (corrupt / f).write_text((model / f).read_text())
    (corrupt / "weights.safetensors").write_bytes(b"\x00garbage")
    cases.append((run("score", "--model", corrupt, "--data", data, "--out", tmp_path / "s.csv"), "corrupt"))
    # NaN scores in a CSV, zero normals, zero anomalies
    for name, body, msg in (
        ("nan.csv", "sample,split,anomaly,category,score\n1,test,False,12,1.0\n2,test,True,0,nan\n", "NaN"),
        ("nonormal.csv", "sample,split,anomaly,category,score\n1,test,True,0,1.0\n2,test,True,1,2.0\n", "no normal cycles"),
        ("noanom.csv", "sample,split,anomaly,category,score\n1,test,False,12,1.0\n", "no anomalous cycles"),
        ("cols.csv", "sample,score\n1,2\n", "lacks the column"),
    ):
        p = tmp_path / name
        p.write_text(body)
        cases.append((run("evaluate", "--scores", p), msg))
    cases.append((run("evaluate", "--scores", tmp_path / "missing.csv"), "not found"))
    cases.append((run("evaluate"), "either --scores"))
    cases.append((run("train", "--data", data, "--method", "mvt-flow", "--out", tmp_path / "m", "--param", "depth=2"), "unknown parameter"))
    cases.append((run("train", "--data", data, "--method", "cae", "--out", tmp_path / "m", "--param", "hidden_channels=abc"),
                  "hidden_channels must be an integer >= 1"))
    # training into a folder that is not a model: refused before training, the folder kept
    cases.append((run("train", "--data", data, "--method", "pca", "--out", foreign), "holds no vorausad model"))
    for res, msg in cases:
        text = _err(res)
        assert res.exit_code == 2, text
        assert msg in text, text
        assert len(text.splitlines()) == 1, text
        assert text.startswith("error: ")
    assert (foreign / "notes.txt").read_text() == "hi"


def test_training_that_diverges_names_the_epoch(files, tmp_path) -> None:
    root, data, _ = files
    res = run("train", "--data", data, "--method", "mvt-flow", "--out", tmp_path / "m", *FLOW, "--param", "lr=1e6",
              "--param", "clamp=1e6")
    errors = [line for line in _err(res).splitlines() if line.startswith("error:")]
    assert res.exit_code == 2 and len(errors) == 1 and "diverged" in errors[0] and "epoch 1/2" in errors[0]


def test_demo_uses_the_simulated_default_at_quick_scale(monkeypatch, files) -> None:
    import sys
    import types

    root, data, _ = files
    calls = []
    fake = types.ModuleType("vorausad.simulate")

    def default_dataset(*, scale=0.1, hz=100, seed=0, progress=None):
        calls.append((scale, hz, seed))
        return data

    fake.default_dataset = default_dataset  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "vorausad.simulate", fake)
    res = run("demo", "--methods", "mvt-flow", "--out", root / "demo")
    assert res.exit_code == 0, res.output
    assert calls == [(0.1, 100, 0)] and "Mean" in res.output
    obj = json.loads((root / "demo" / "results.json").read_text())
    assert obj["data"]["simulated"] is True and obj["data"]["scale"] == 0.1


def test_benchmark_without_simulator_says_so(monkeypatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "vorausad.simulate", None)  # import fails
    res = run("benchmark", "--methods", "mvt-flow")
    assert res.exit_code == 2 and "pass --data FILE" in _err(res)


def test_warnings_are_one_line(files, tmp_path) -> None:
    root, data, _ = files
    res = run("train", "--data", data, "--method", "pca", "--out", tmp_path / "m", "--param", "n_components=500")
    assert res.exit_code == 0, res.output
    text = _err(res)
    lines = [line for line in text.splitlines() if "n_components=500" in line]
    assert lines and lines[0].startswith("warning: pca: n_components=500 exceeds the rank"), text
    assert "det.fit(" not in text and "UserWarning" not in text, text


def test_train_with_checkpoint_removes_it_and_rejects_methods_without(files, tmp_path) -> None:
    _, data, _ = files
    ckpt = tmp_path / "train-state.pt"
    res = run("train", "--data", data, "--method", "mvt-flow", "--out", tmp_path / "m", "--threads", "1", *FLOW,
              "--checkpoint", ckpt)
    assert res.exit_code == 0, res.output
    assert (tmp_path / "m" / "model.json").is_file() and not ckpt.exists()
    res = CliRunner().invoke(cli, ["train", "--data", str(data), "--method", "pca", "--out", str(tmp_path / "p"),
                                   "--checkpoint", str(ckpt)])
    assert res.exit_code == 2 and "pca has no resumable training" in res.output
