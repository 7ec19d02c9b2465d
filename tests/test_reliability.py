"""Regression tests of issue 11: each family of bad input or fault ends in one clear ``error:`` line.

Families: OS errors at the CLI boundary (and writability checked before the work), validated
model / scaler / results / checkpoint files, data identity and locking of benchmark folders,
loader checks, stray temp files, and CLI argument values. The generated (hypothesis) cases
of the same families are in ``test_properties.py``.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import write_official_parquet

from vorausad.cli.main import cli
from vorausad.errors import ConfigError, DataError, ModelFileError


def run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def one_error(res, *needles: str) -> str:
    """Assert exit code 2 and exactly one ``error:`` line holding every needle; returns the line."""
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1, res.output
    assert "Traceback" not in res.output
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """A tiny official-layout file and a PCA model trained on it (with its scores)."""
    root = tmp_path_factory.mktemp("rel")
    data = write_official_parquet(root / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1,
                                  categories=(0, 1), n_steps=24)
    res = run("train", "--data", data, "--method", "pca", "--out", root / "model", "--preset", "quick")
    assert res.exit_code == 0, res.output
    res = run("score", "--model", root / "model", "--data", data, "--out", root / "scores.csv")
    assert res.exit_code == 0, res.output
    return root, data


# -- 1. OS errors ---------------------------------------------------------------------------------

def test_outputs_under_a_file_fail_at_once_naming_the_path(cell, tmp_path):
    root, data = cell
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = blocker / "sub" / "out"
    one_error(run("score", "--model", root / "model", "--data", data, "--out", bad), str(blocker))
    one_error(run("train", "--data", data, "--method", "pca", "--out", bad), str(blocker))
    one_error(run("benchmark", "--data", data, "--methods", "pca", "--out", bad), str(blocker))
    one_error(run("simulate", "--out", bad, "--scale", "0.02"), "sub")
    (tmp_path / "r").mkdir()
    one_error(run("report", tmp_path / "r", "--out", bad), str(blocker))
    one_error(run("train", "--data", data, "--method", "cae", "--out", tmp_path / "m", "--checkpoint", bad), str(blocker))


def test_a_permission_error_is_found_before_the_training(cell, tmp_path, monkeypatch):
    """A folder the process cannot write (root ignores chmod: the probe's OS call is made to fail)."""
    import tempfile

    from vorausad.models.pca import PCADetector

    root, data = cell
    target = tmp_path / "ro"
    target.mkdir()
    real = tempfile.mkstemp

    def refuse(*args, **kwargs):
        if Path(kwargs.get("dir", "")) == target:
            raise PermissionError(errno.EACCES, "Permission denied", str(target))
        return real(*args, **kwargs)

    fitted = []
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    monkeypatch.setattr(PCADetector, "fit", lambda self, *a, **k: fitted.append(1))
    one_error(run("train", "--data", data, "--method", "pca", "--out", target / "model"), str(target), "Permission denied")
    one_error(run("benchmark", "--data", data, "--methods", "pca", "--out", target / "b"), str(target), "Permission denied")
    one_error(run("score", "--model", root / "model", "--data", data, "--out", target / "s.csv"), "Permission denied")
    assert fitted == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_one_error_line(cell, tmp_path):
    root, data = cell
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        one_error(run("score", "--model", root / "model", "--data", data, "--out", ro / "s.csv"), str(ro))
    finally:
        ro.chmod(0o700)


def test_a_full_disk_while_writing_is_one_error_line(cell, tmp_path, monkeypatch):
    root, data = cell
    out = tmp_path / "s.csv"

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(os, "replace", full)
    line = one_error(run("score", "--model", root / "model", "--data", data, "--out", out), "No space left on device", str(out))
    assert "free some space" in line
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.fixture
def small_disk(tmp_path):
    """A real 256 KiB file system (tmpfs); skipped where this process may not mount one."""
    mount = tmp_path / "small"
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    try:
        yield mount
    finally:
        import gc

        gc.collect()  # torch's writer of the failed checkpoint keeps its (deleted) file open until collected
        subprocess.run(["umount", "--lazy", str(mount)], check=False)


def test_a_really_full_disk(cell, small_disk, tmp_path):
    """On a real file system: a checkpoint that does not fit, then a full disk found before the work."""
    root, data = cell
    res = run("train", "--data", data, "--method", "cae", "--out", tmp_path / "m", "--checkpoint", small_disk / "ck.pt",
              "--param", "hidden_channels=64", "--param", "epochs=2", "--threads", "1")
    one_error(res, str(small_disk / "ck.pt"), "No space left on device")  # torch.save's RuntimeError, reported as what it is
    assert list(small_disk.iterdir()) == []  # its temp file is gone
    with pytest.raises(OSError), (small_disk / "filler").open("wb", buffering=0) as fh:
        while True:  # fill the file system to the last block
            fh.write(b"x" * 4096)
    for args in (["score", "--model", root / "model", "--data", data, "--out", small_disk / "s.csv"],
                 ["simulate", "--out", small_disk / "sim.parquet", "--scale", "0.02"],
                 ["benchmark", "--data", data, "--methods", "pca", "--out", small_disk / "b"],
                 ["train", "--data", data, "--method", "pca", "--out", small_disk / "m"]):
        one_error(run(*args), "no space left")
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"]


def test_unreadable_model_file_is_not_called_corrupt(cell, tmp_path, monkeypatch):
    root, data = cell
    real = Path.read_bytes

    def deny(self):
        if self.name == "model.json":
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", deny)
    line = one_error(run("score", "--model", root / "model", "--data", data, "--out", tmp_path / "s.csv"), "cannot read", "Permission denied")
    assert "corrupt" not in line


def test_click_usage_errors_are_one_line():
    res = run("simulate", "--out")
    one_error(res, "--out")
    res = run("benchmark", "--seeds", "0")
    one_error(res, "--seeds", "--help")
    bare = run()  # a bare group shows its help, as before
    assert bare.exit_code == 0 and "Commands:" in bare.output and "error:" not in bare.output


def test_failed_benchmark_runs_end_in_one_error_line(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    # the paper's LSTM-VAE reads at 10 Hz: 24 rows at 100 Hz leave 3 steps per cycle, and HMM's 100-step windows fail too
    res = run("benchmark", "--data", data, "--methods", "pca,hmm", "--out", tmp_path / "b", "--preset", "paper")
    if res.exit_code == 0:
        pytest.skip("no run failed on this data")
    line = one_error(res, "run(s) failed")
    assert "hmm" in line
    assert json.loads((tmp_path / "b" / "results.json").read_text())["runs"][0]["method"] == "pca"


# -- 2. validated file formats --------------------------------------------------------------------

def _tampered(src: Path, dst: Path, file: str, edit) -> Path:
    shutil.copytree(src, dst)
    obj = json.loads((dst / file).read_text())
    edit(obj)
    (dst / file).write_text(json.dumps(obj))
    return dst


@pytest.mark.parametrize("edit, field", [
    (lambda m: m.update(detector=5), "detector"),
    (lambda m: m.update(hz="fast"), "hz"),
    (lambda m: m.update(hz=float("nan")), "hz"),
    (lambda m: m.update(n_steps=0), "n_steps"),
    (lambda m: m["params"].update(batch_size=-5), "batch_size"),
    (lambda m: m["params"].update(batch_size="256"), "batch_size"),
    (lambda m: m["params"].update(batch_size=2.5), "batch_size"),
    (lambda m: m.update(signal_names=m["signal_names"][:-1] + m["signal_names"][:1]), "signal_names"),
])
def test_tampered_model_json_is_refused_naming_the_field(cell, tmp_path, edit, field):
    root, data = cell
    model = _tampered(root / "model", tmp_path / "m", "model.json", edit)
    one_error(run("score", "--model", model, "--data", data, "--out", tmp_path / "s.csv"), field)


@pytest.mark.parametrize("edit, field", [
    (lambda s: s["scaler"].update(mean=s["scaler"]["mean"][:-1]), "mean"),
    (lambda s: s["scaler"]["std"].__setitem__(0, 0.0), "std"),
    (lambda s: s["scaler"]["mean"].__setitem__(3, "1.0"), "mean"),
    (lambda s: s["trained_on"].update(frequency_divider=0), "frequency_divider"),
])
def test_tampered_scaler_is_refused_naming_the_field(cell, tmp_path, edit, field):
    root, data = cell
    model = _tampered(root / "model", tmp_path / "m", "scaler.json", edit)
    one_error(run("score", "--model", model, "--data", data, "--out", tmp_path / "s.csv"), "scaler.json", field)


@pytest.mark.parametrize("dtype", [np.int32, np.float16, np.float64])
def test_weights_resaved_in_another_dtype_are_refused(cell, tmp_path, dtype):
    from safetensors.numpy import load_file, save_file

    root, data = cell
    model = tmp_path / "m"
    shutil.copytree(root / "model", model)
    arrays = load_file(str(model / "weights.safetensors"))
    arrays["components"] = arrays["components"].astype(dtype)
    save_file(arrays, str(model / "weights.safetensors"))
    one_error(run("score", "--model", model, "--data", data, "--out", tmp_path / "s.csv"), "components", np.dtype(dtype).name)


def test_results_json_with_a_bad_field_is_refused(tmp_path):
    obj = {"format": "vorausad-results", "format_version": 1, "runs": [
        {"method": "pca", "seed": None, "auroc": {"auroc": {"0": 1.7}, "n_anomalous": {"0": 2}, "n_normal": 3},
         "train_seconds": 1.0, "infer_ms_per_cycle": 1.0}]}
    (tmp_path / "results.json").write_text(json.dumps(obj))
    one_error(run("report", tmp_path), "runs.0.auroc.auroc.0")


def test_report_draws_a_zero_time_and_refuses_a_run_without_auroc(tmp_path):
    run_ = {"method": "pca", "seed": None, "auroc": {"auroc": {"0": 0.8}, "n_anomalous": {"0": 2}, "n_normal": 3},
            "train_seconds": 0.0, "infer_ms_per_cycle": 0.0}
    obj = {"format": "vorausad-results", "format_version": 1, "runs": [run_]}
    (tmp_path / "results.json").write_text(json.dumps(obj))
    res = run("report", tmp_path)
    assert res.exit_code == 0 and (tmp_path / "time_vs_auroc.png").is_file(), res.output
    run_["auroc"]["auroc"], run_["auroc"]["n_anomalous"] = {}, {}
    (tmp_path / "results.json").write_text(json.dumps(obj))
    one_error(run("report", tmp_path), "runs.0.auroc.auroc")


def _cae_checkpoint(make_dataset, tmp_path):
    """A real CAE checkpoint after 1 of 3 epochs (the run is stopped by its progress callback)."""
    from vorausad.models.cae import CAEDetector

    class Stop(Exception):
        pass

    ds = make_dataset(n_train=6, n_test_normal=2, n_anomalous=2, n_steps=16, n_signals=3, seed=0)
    det = CAEDetector(hidden_channels=4, latent_channels=2, epochs=3, batch_size=4)
    path = tmp_path / "ck.pt"

    def stop(done, total, info):
        raise Stop

    with pytest.raises(Stop):
        det.fit(ds.train, checkpoint=path, progress=stop)
    return det, ds, path


def test_tampered_checkpoints_are_refused(make_dataset, tmp_path):
    import torch

    det, ds, path = _cae_checkpoint(make_dataset, tmp_path)
    good = torch.load(path, weights_only=True)
    ckpt = det._training_checkpoint(path, ds.train)
    assert ckpt.load()["epoch"] == 1

    def tampered(edit):
        state = torch.load(path, weights_only=True)
        edit(state)
        bad = tmp_path / "bad.pt"
        torch.save(state, bad)
        return det._training_checkpoint(bad, ds.train)

    first = next(iter(good["network"]))
    cases = [
        (lambda s: s.update(epoch=100), "epoch"),
        (lambda s: s.update(epoch=2), "epoch"),
        (lambda s: s["network"].__setitem__(first, s["network"][first][..., :1].clone()), "shape"),
        (lambda s: s["network"].__setitem__(first, s["network"][first].half()), "dtype"),
        (lambda s: s["network"].pop(first), "missing"),
        (lambda s: s["rng"].__setitem__("torch", torch.zeros(3, dtype=torch.uint8)), "rng.torch"),
        (lambda s: s["history"]["loss"].__setitem__(0, float("nan")), "history.loss"),
        (lambda s: s.update(history=[0.5]), "history"),
        (lambda s: s["optimizer"]["state"][0].pop("exp_avg"), "optimizer.state.0"),
        (lambda s: s.update(epoch="1"), "epoch"),
    ]
    for edit, needle in cases:
        with pytest.raises(ModelFileError, match=needle):
            tampered(edit).load()
    # resuming from the untouched checkpoint still works, to the end
    det.fit(ds.train, checkpoint=path)
    assert len(det.history_["loss"]) == 3 and not path.exists()


# -- 3. data identity, overwrite, lock ------------------------------------------------------------

def test_resume_refuses_other_signals_or_another_file_at_the_same_path(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    out = tmp_path / "run"
    assert run("benchmark", "--data", data, "--methods", "pca", "--out", out).exit_code == 0
    saved = json.loads((out / "results.json").read_text())
    assert saved["data"]["fingerprint"]["bytes"] == data.stat().st_size and saved["data"]["hz"] == 100.0
    one_error(run("benchmark", "--data", data, "--methods", "pca,1nn", "--out", out, "--resume", "--signals", "axis1"), "--signals")
    write_official_parquet(data, n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24, seed=5)
    one_error(run("benchmark", "--data", data, "--methods", "pca,1nn", "--out", out, "--resume"), "content of the data file")
    assert json.loads((out / "results.json").read_text()) == saved  # nothing was run or written


def test_resume_identifies_the_data_by_content_not_by_name(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    out = tmp_path / "run"
    assert run("benchmark", "--data", data, "--methods", "pca", "--out", out).exit_code == 0
    copy = tmp_path / "copy.parquet"
    shutil.copy(data, copy)
    res = run("benchmark", "--data", copy, "--methods", "pca,1nn", "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    assert [r["method"] for r in json.loads((out / "results.json").read_text())["runs"]] == ["pca", "1nn"]
    # a folder of an older vorausad (no fingerprint): checked by path, with a warning
    obj = json.loads((out / "results.json").read_text())
    del obj["data"]["fingerprint"]
    (out / "results.json").write_text(json.dumps(obj))
    one_error(run("benchmark", "--data", data, "--methods", "pca,1nn", "--out", out, "--resume"), "was run on")
    res = run("benchmark", "--data", copy, "--methods", "pca,1nn", "--out", out, "--resume")
    assert res.exit_code == 0 and "warning:" in res.output and "records no fingerprint" in res.output, res.output


def test_out_over_finished_runs_without_resume_is_refused(tmp_path):
    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    out = tmp_path / "run"
    assert run("benchmark", "--data", data, "--methods", "pca", "--out", out).exit_code == 0
    before = (out / "results.json").read_bytes()
    one_error(run("benchmark", "--data", data, "--methods", "1nn", "--out", out), "--resume", "nothing was overwritten")
    assert (out / "results.json").read_bytes() == before


def test_a_second_benchmark_on_the_same_folder_fails_at_once(tmp_path):
    from vorausad._io import FolderLock

    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    out = tmp_path / "run"
    code = ("import sys, time; from vorausad._io import FolderLock; FolderLock(sys.argv[1]).acquire(); "
            "print('locked', flush=True); time.sleep(30)")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        one_error(run("benchmark", "--data", data, "--methods", "pca", "--out", out), "in use by another", f"pid {holder.pid}")
    finally:
        holder.kill()
        holder.wait()
    # the kernel dropped the killed holder's lock: the folder is free again
    assert run("benchmark", "--data", data, "--methods", "pca", "--out", out).exit_code == 0
    assert not (out / FolderLock.NAME).exists()


def test_two_real_benchmarks_on_one_folder_lose_nothing(tmp_path):
    """The issue's scenario: two processes start ``benchmark --out D`` at once; one runs, the other is refused."""
    data = write_official_parquet(tmp_path / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    cmd = [sys.executable, "-m", "vorausad.cli.main", "benchmark", "--data", str(data), "--out", str(out), "--threads", "1"]
    procs = [subprocess.Popen([*cmd, "--methods", m], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
             for m in ("pca", "1nn")]
    done = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in done)
    assert codes == [0, 2], done
    refusal = next(err for code, err in done if code == 2)
    lines = [ln for ln in refusal.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and ("in use by another" in lines[0] or "earlier benchmark" in lines[0]), refusal
    winner = next(m for (code, _), m in zip(done, ("pca", "1nn"), strict=True) if code == 0)
    assert [r["method"] for r in json.loads((out / "results.json").read_text())["runs"]] == [winner]


# -- 4. loaders -----------------------------------------------------------------------------------

def _generic_rows(n_cycles=6, rows=20, dt=0.01):
    cols = {"sample": [], "time": [], "anomaly": [], "category": [], "a": [], "b": []}
    rng = np.random.default_rng(0)
    for c in range(n_cycles):
        anom = c >= n_cycles - 2
        cols["sample"] += [c] * rows
        cols["time"] += list(np.arange(rows) * dt)
        cols["anomaly"] += [anom] * rows
        cols["category"] += [("hit" if anom else "ok")] * rows
        cols["a"] += list(rng.normal(size=rows))
        cols["b"] += list(rng.normal(size=rows))
    return cols


def test_duplicate_column_names_are_refused(tmp_path):
    from vorausad.data import load_episodes

    cols = _generic_rows()
    header = "sample,time,a,a\n"
    body = "".join(f"{s},{t},{a},{b}\n" for s, t, a, b in zip(cols["sample"], cols["time"], cols["a"], cols["b"]))
    (tmp_path / "d.csv").write_text(header + body)
    with pytest.raises(DataError, match="duplicate column name.*'a'"):
        load_episodes(tmp_path / "d.csv")
    table = pa.Table.from_arrays([pa.array(cols["sample"]), pa.array(cols["time"]), pa.array(cols["a"]), pa.array(cols["b"])],
                                 names=["sample", "time", "a", "a"])
    pq.write_table(table, tmp_path / "d.parquet")
    one_error(run("data", "info", tmp_path / "d.parquet"), "duplicate column")


def test_a_latin1_csv_is_named_as_such(tmp_path):
    cols = _generic_rows()
    header = "sample,time,drehmoment_ä,b\n"
    body = "".join(f"{s},{t},{a},{b}\n" for s, t, a, b in zip(cols["sample"], cols["time"], cols["a"], cols["b"]))
    (tmp_path / "d.csv").write_bytes((header + body).encode("latin-1"))
    one_error(run("data", "info", tmp_path / "d.csv"), "not UTF-8", "line 1")


def test_label_contradictions_are_refused(tmp_path):
    from vorausad.data import load_episodes, load_voraus

    path = write_official_parquet(tmp_path / "o.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    t = pq.read_table(path)
    anomaly = t.column("anomaly").to_numpy().copy()
    sample = t.column("sample").to_numpy()
    anomaly[sample == 7] = True  # a test normal (category 12) flagged anomalous
    pq.write_table(t.set_column(t.schema.get_field_index("anomaly"), "anomaly", pa.array(anomaly)), tmp_path / "bad.parquet")
    with pytest.raises(DataError, match="cycle 7 is labelled anomalous.*NORMAL"):
        load_voraus(tmp_path / "bad.parquet")
    cols = _generic_rows()
    cols["category"] = ["ok" if s != 5 else "hit" for s in cols["sample"]]  # cycle 4: anomalous but "ok" like the normals
    pq.write_table(pa.table(cols), tmp_path / "g.parquet")
    with pytest.raises(DataError, match="labels both anomalous cycles"):
        load_episodes(tmp_path / "g.parquet")
    cols = _generic_rows()
    cols["category"] = [12 if a else 12 for a in cols["anomaly"]]
    pq.write_table(pa.table(cols), tmp_path / "g12.parquet")
    with pytest.raises(DataError, match="category is NORMAL"):
        load_episodes(tmp_path / "g12.parquet")


def test_a_damaged_data_page_is_named_not_a_traceback(tmp_path):
    """Bytes flipped inside the compressed pages: pyarrow's decoding error becomes one line naming the file."""
    path = write_official_parquet(tmp_path / "o.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    good = path.read_bytes()
    damaged = 0
    for pos in range(8, len(good) // 2, len(good) // 80):
        data = bytearray(good)
        data[pos : pos + 16] = bytes(16)
        bad = tmp_path / "bad.parquet"
        bad.write_bytes(bytes(data))
        res = run("data", "info", bad, "--json")
        if res.exit_code:
            line = one_error(res, str(bad))
            damaged += "damaged" in line or "not a readable" in line
    assert damaged > 0


def test_official_layout_time_order_is_checked(tmp_path):
    from vorausad.data import load_voraus

    path = write_official_parquet(tmp_path / "o.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    t = pq.read_table(path)
    time = t.column("time").to_numpy().copy()
    time[[3, 4]] = time[[4, 3]]  # two swapped stamps in cycle 0
    pq.write_table(t.set_column(t.schema.get_field_index("time"), "time", pa.array(time)), tmp_path / "swap.parquet")
    with pytest.raises(DataError, match="time goes backwards within cycle 0"):
        load_voraus(tmp_path / "swap.parquet")
    rev = t.column("time").to_numpy()[::-1].copy()
    pq.write_table(t.set_column(t.schema.get_field_index("time"), "time", pa.array(rev)), tmp_path / "rev.parquet")
    with pytest.raises(DataError, match="time goes backwards"):
        load_voraus(tmp_path / "rev.parquet")


def test_mixed_sample_rates_and_bad_hz_are_refused(tmp_path):
    from vorausad.data import load_episodes

    cols = _generic_rows()
    rows = 20
    cols["time"] = [((i % rows) * (0.01 if s < 3 else 0.002)) for i, s in enumerate(cols["sample"])]
    pq.write_table(pa.table(cols), tmp_path / "mixed.parquet")
    with pytest.raises(DataError, match="different sample rates: cycle 0 100 Hz, cycle 3 500 Hz"):
        load_episodes(tmp_path / "mixed.parquet")
    pq.write_table(pa.table(_generic_rows()), tmp_path / "ok.parquet")
    assert load_episodes(tmp_path / "ok.parquet").hz == 100.0
    for hz in (0, -100, float("nan"), float("inf"), "fast", True):
        with pytest.raises(ConfigError, match="hz must be a finite number > 0"):
            load_episodes(tmp_path / "ok.parquet", hz=hz)


def test_loader_options_of_the_wrong_type_are_named(tmp_path):
    from vorausad.data import load_episodes, load_voraus

    path = write_official_parquet(tmp_path / "o.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=24)
    for options, name in (({"signals": 0}, "signals"), ({"min_rows": "5"}, "min_rows"), ({"seed": None}, "seed"),
                          ({"train_fraction": float("nan")}, "train_fraction"), ({"frequency_divider": 2.0}, "frequency_divider"),
                          ({"with_events": 1}, "with_events")):
        with pytest.raises(ConfigError, match=name):
            load_voraus(path, **options)
    with pytest.raises(ConfigError, match="train_share"):
        load_episodes(path, train_share="0.5")


def test_a_value_beyond_float32_is_not_called_infinite(tmp_path):
    from vorausad.data import load_episodes

    cols = _generic_rows()
    cols["a"][5] = 1e308
    pq.write_table(pa.table(cols), tmp_path / "big.parquet")
    with pytest.raises(DataError, match="value 1e\\+308 \\(beyond the float32 range"):
        load_episodes(tmp_path / "big.parquet")


# -- 5. stray temp files --------------------------------------------------------------------------

def test_stray_temp_files_are_removed_by_the_next_write(tmp_path):
    import fcntl

    from vorausad._io import atomic_write_text

    target = tmp_path / "results.json"
    stray = tmp_path / ".results.json.k1ll3d.tmp"
    stray.write_text("half")
    busy = tmp_path / ".results.json.busy01.tmp"  # a write still in progress in another process
    busy.write_text("writing")
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, sys, time; f = open(sys.argv[1]); "
                               "fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); time.sleep(30)", str(busy)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        other = tmp_path / ".other.json.x.tmp"  # another file's temp: not ours to remove
        other.write_text("x")
        atomic_write_text(target, "{}")
        assert not stray.exists() and busy.exists() and other.exists() and target.read_text() == "{}"
    finally:
        holder.kill()
        holder.wait()
    assert fcntl  # the lock is flock: released when its holder dies
    atomic_write_text(target, "{}")
    assert not busy.exists()


def test_a_killed_simulation_leaves_nothing_for_the_next_one(tmp_path):
    """``simulate`` removes the temp file of a simulation of the same path that was killed; a second
    simulation of a path being written fails at once."""
    from vorausad._io import output_lock

    out = tmp_path / "sim.parquet"
    stray = tmp_path / ".sim.parquet.x7k2qa.tmp"
    stray.write_bytes(b"PAR1 half a file")
    held = output_lock(out, what="vorausad simulate")  # as if a simulation of this path were running
    try:
        one_error(run("simulate", "--out", out, "--scale", "0.02"), "in use by another vorausad simulate")
        assert stray.exists()  # it may be the running one's: left alone
    finally:
        held.release()
    res = run("simulate", "--out", out, "--scale", "0.02", "--seed", "3")
    assert res.exit_code == 0, res.output
    assert not stray.exists() and pq.read_metadata(out).num_rows > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim.parquet"]


def test_stray_model_temp_folders_are_removed_by_the_next_save(make_dataset, tmp_path):
    from vorausad.models.pca import PCADetector

    ds = make_dataset(n_train=6, n_test_normal=2, n_anomalous=2, n_steps=16, n_signals=3)
    det = PCADetector(n_components=2).fit(ds.train)
    (tmp_path / ".m.abcd1234").mkdir()
    (tmp_path / ".m.abcd1234" / "weights.safetensors").write_text("half")
    (tmp_path / ".m.old").mkdir()
    det.save(tmp_path / "m")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


def test_concurrent_saves_to_one_folder_both_succeed(make_dataset, tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from vorausad.models.base import Detector
    from vorausad.models.pca import PCADetector

    ds = make_dataset(n_train=6, n_test_normal=2, n_anomalous=2, n_steps=16, n_signals=3)
    det = PCADetector(n_components=2).fit(ds.train)
    # Many rounds: the checks before the lock once looked at the path twice and lost a race with
    # another save's swap about one round in nine.
    with ThreadPoolExecutor(4) as pool:
        for _ in range(30):
            paths = list(pool.map(lambda _: det.save(tmp_path / "m"), range(8)))
            assert paths == [tmp_path / "m"] * 8
    np.testing.assert_array_equal(Detector.load(tmp_path / "m").score(ds.test), det.score(ds.test))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


# -- 6. CLI argument values -----------------------------------------------------------------------

def test_cli_values_out_of_range_are_refused(cell, tmp_path):
    root, data = cell
    one_error(run("simulate", "--out", tmp_path / "s.parquet", "--seed", "-1"), "seed")
    one_error(run("simulate", "--out", tmp_path / "s.parquet", "--scale", "1e308"), "--scale", "0<x<=100")
    one_error(run("benchmark", "--sim-seed", "-1"), "--sim-seed")
    one_error(run("train", "--data", data, "--method", "cae", "--out", tmp_path / "m", "--param", "epochs=1.5"),
              "epochs must be an integer", "got 1.5")
    one_error(run("train", "--data", data, "--method", "cae", "--out", tmp_path / "m", "--param", "lr=NaN"), "lr must be", "nan")
    assert not (tmp_path / "m").exists()
