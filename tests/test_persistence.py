"""Saving models and files: atomic writes, never replacing a folder that is not a model."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from vorausad._io import atomic_path, atomic_write_text
from vorausad.benchmark.single import SCALER_FILE, load_model, save_model, write_scores
from vorausad.data.episodes import Scaler
from vorausad.errors import ModelFileError
from vorausad.models.pca import PCADetector


@pytest.fixture
def fitted(make_episodes):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=20, n_signals=4, seed=0)
    return PCADetector(n_components=3).fit(train), train


def _scaler(names):
    return Scaler(mean=np.zeros(len(names)), std=np.ones(len(names)), signal_names=tuple(names))


def test_save_refuses_a_folder_that_holds_no_model(fitted, tmp_path):
    det, _ = fitted
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    with pytest.raises(ModelFileError, match="holds no vorausad model"):
        det.save(folder)
    assert (folder / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # no temp folder left behind
    empty = tmp_path / "empty"
    empty.mkdir()
    assert (det.save(empty) / "model.json").is_file()


def test_save_model_replaces_a_model_with_its_scaler_in_one_step(fitted, tmp_path):
    det, train = fitted
    folder = tmp_path / "model"
    save_model(det, folder, _scaler(train.signal_names), {"n_train": 1})
    save_model(det, folder, _scaler(train.signal_names), {"n_train": 2})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]
    assert sorted(p.name for p in folder.iterdir()) == ["model.json", SCALER_FILE, "weights.safetensors"]
    back, scaler, info = load_model(folder)
    assert info == {"n_train": 2} and scaler is not None and np.array_equal(back.score(train), det.score(train))
    umask = os.umask(0)
    os.umask(umask)
    assert folder.stat().st_mode & 0o777 == 0o777 & ~umask
    assert {p.name: p.stat().st_mode & 0o777 for p in folder.iterdir()} == dict.fromkeys(
        ["model.json", SCALER_FILE, "weights.safetensors"], 0o666 & ~umask
    )
    with pytest.raises(ModelFileError, match="extra file"):
        det.save(folder, extra_files={"model.json": "{}"})
    assert json.loads((folder / SCALER_FILE).read_text())["trained_on"] == {"n_train": 2}


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    path = tmp_path / "sub" / "out.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert path.read_text() == "old"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]


def test_write_scores_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "scores.csv"
    rows = [{"sample": 1, "split": "test", "anomaly": False, "category": 12, "category_name": "normal", "score": 0.5}]
    write_scores(rows, path)
    before = path.read_text()
    bad = [{**rows[0], "score": 1.0, "extra": 1}]  # DictWriter raises on the unknown key mid-write
    with pytest.raises(ValueError):
        write_scores(rows + bad, path)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scores.csv"]


def test_weights_that_do_not_fit_give_a_one_line_error(make_episodes, tmp_path):
    import torch
    from safetensors.numpy import load_file, save_file

    from vorausad.models.base import Detector
    from vorausad.models.cae import CAEDetector

    torch.set_num_threads(1)
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=16, n_signals=3, seed=0)
    folder = CAEDetector(hidden_channels=8, latent_channels=4, epochs=1, batch_size=4).fit(train).save(tmp_path / "m")
    meta = json.loads((folder / "model.json").read_text())
    meta["params"]["hidden_channels"] = 6
    (folder / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFileError) as info:
        Detector.load(folder)
    msg = str(info.value)
    assert "\n" not in msg and "of another shape (first: encoder.0.weight is (8, 3, 7) in the file, (6, 3, 7) in the model)" in msg
    meta["params"]["hidden_channels"] = 8
    (folder / "model.json").write_text(json.dumps(meta))
    arrays = load_file(str(folder / "weights.safetensors"))
    arrays.pop("decoder.0.bias")
    arrays["extra.weight"] = np.zeros(2, np.float32)
    save_file(arrays, str(folder / "weights.safetensors"))
    with pytest.raises(ModelFileError) as info:
        Detector.load(folder)
    msg = str(info.value)
    assert "\n" not in msg and "1 missing (first: decoder.0.bias); 1 unexpected (first: extra.weight)" in msg
