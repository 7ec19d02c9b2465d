"""CAE detector: network shapes, training, masking, seeds, persistence, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from vorausad.errors import ConfigError, ModelFileError, TrainingError
from vorausad.models.base import Detector
from vorausad.models.cae import CAEDetector, ConvAutoencoder
from vorausad.models.cae.network import coded_length
from vorausad.models.registry import make_detector

SMALL = {"hidden_channels": 16, "latent_channels": 8, "epochs": 2, "batch_size": 4}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("t", [1, 37, 40, 64])
def test_network_shapes_and_paper_layout(t):
    net = ConvAutoencoder(130, n_steps=t)
    convs = [m for m in net.encoder if isinstance(m, torch.nn.Conv1d)]
    deconvs = [m for m in net.decoder if isinstance(m, torch.nn.ConvTranspose1d)]
    assert len(convs) == 3 and len(deconvs) == 3
    assert all(c.kernel_size == (7,) and c.stride == (2,) for c in convs + deconvs)
    assert [c.out_channels for c in convs] == [220, 220, 220]
    assert [c.out_channels for c in deconvs] == [220, 220, 130]
    # the paper's "latent space of 200 dimensions": one code of 200 numbers per cycle
    assert net.to_code.in_features == 220 * coded_length(t, 3) == 220 * -(-t // 8) and net.to_code.out_features == 200
    x = torch.randn(2, t, 130)
    assert net.encode(x).shape == (2, 200)
    assert net(x).shape == (2, t, 130)
    with pytest.raises(ValueError, match=f"cycles of {t} steps"):
        net(torch.randn(2, t + 1, 130))


@pytest.mark.parametrize("t", [1, 37, 40, 64])
def test_convolutional_bottleneck_codes_every_position(t):
    net = ConvAutoencoder(130, bottleneck="conv")
    convs = [m for m in net.encoder if isinstance(m, torch.nn.Conv1d)]
    assert [c.out_channels for c in convs] == [220, 220, 200]
    x = torch.randn(2, t, 130)
    assert net.encode(x).shape == (2, 200, -(-t // 8))
    assert net(x).shape == (2, t, 130)


def test_network_arguments_are_checked():
    with pytest.raises(ValueError, match="n_steps"):
        ConvAutoencoder(4)  # the vector code needs the cycle length
    with pytest.raises(ValueError, match="bottleneck"):
        ConvAutoencoder(4, bottleneck="dense", n_steps=8)
    with pytest.raises(ValueError, match="odd"):
        ConvAutoencoder(4, kernel_size=6, n_steps=8)


def test_the_vector_code_is_the_only_path_from_input_to_output():
    """Every output step depends on every input step (through the 200 numbers), while the
    convolutional code keeps a change local: the reading of the paper's bottleneck that makes
    a slow change of the whole cycle cost reconstruction error."""
    torch.manual_seed(0)
    x = torch.randn(1, 64, 5, requires_grad=True)
    vec = ConvAutoencoder(5, hidden_channels=8, latent_channels=3, n_steps=64)
    vec(x)[0, 60].sum().backward()
    assert x.grad is not None and bool(x.grad[0, :4].abs().sum() > 0)
    x.grad = None
    conv = ConvAutoencoder(5, hidden_channels=8, latent_channels=3, bottleneck="conv")
    conv(x)[0, 60].sum().backward()
    assert x.grad is not None and float(x.grad[0, :4].abs().sum()) == 0.0


def test_model_files_without_the_bottleneck_load_as_convolutional(make_episodes, tmp_path):
    import json

    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=24, n_signals=3, seed=4)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=24, n_signals=3, seed=5)
    old = CAEDetector(**SMALL, bottleneck="conv", seed=3).fit(train)
    old.save(tmp_path / "m")
    cfg = tmp_path / "m" / "model.json"
    meta = json.loads(cfg.read_text())
    del meta["params"]["bottleneck"]  # as written before the parameter existed
    cfg.write_text(json.dumps(meta))
    loaded = Detector.load(tmp_path / "m")
    assert isinstance(loaded, CAEDetector) and loaded.bottleneck == "conv"
    np.testing.assert_array_equal(loaded.score(test), old.score(test))
    assert CAEDetector().bottleneck == "vector"


def test_training_reduces_loss_and_detects_anomalies(make_episodes):
    train = make_episodes(n_normal=24, n_anomalous=0, n_steps=48, n_signals=6, seed=0)
    test = make_episodes(n_normal=8, n_anomalous=6, n_steps=48, n_signals=6, seed=1)
    det = make_detector("cae", hidden_channels=32, latent_channels=16, epochs=12, lr=3e-3, lr_decay_epoch=9, batch_size=8, seed=1)
    det.fit(train)
    assert len(det.history_["loss"]) == 12 and det.history_["loss"][-1] < 0.2 * det.history_["loss"][0]
    s = det.score(test)
    assert s.shape == (len(test),) and s.dtype == np.float64 and np.isfinite(s).all()
    assert s[test.anomaly].min() > 2 * s[~test.anomaly].max()
    ts = det.score_timesteps(test)
    assert ts.shape == (len(test), 48)
    np.testing.assert_allclose(ts.sum(1) / test.mask.sum(1), s, rtol=1e-10)  # per real step
    # a large offset on normal cycles raises every score
    x = test.x.copy()
    x[:, 12:24, 1] += 10.0
    s2 = det.score(replace(test, x=x))
    assert np.all(s2[~test.anomaly] > s[~test.anomaly] + 100 / test.mask.sum(1)[~test.anomaly])


def test_padding_changes_no_score(make_episodes, padding_contract):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=30, n_signals=4, seed=2, ragged=True)
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=30, n_signals=4, seed=3, ragged=True)
    det = CAEDetector(**SMALL, seed=0).fit(train)
    # garbage and 11 more padded steps (41 in all) in the test cycles; cycle 2 alone
    base = padding_contract(det, test, garbage=99.0, extra_steps=11, extra_value=0.0, rtol=1e-5, single=2)
    # garbage in the training padding leaves the trained model unchanged
    xt = train.x.copy()
    xt[~train.mask] = -40.0
    det2 = CAEDetector(**SMALL, seed=0).fit(replace(train, x=xt))
    np.testing.assert_allclose(det2.score(test), base, rtol=1e-5)


def test_seed_determinism_and_round_trip(make_episodes, tmp_path):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=24, n_signals=3, seed=4)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=24, n_signals=3, seed=5)
    a = CAEDetector(**SMALL, seed=7).fit(train)
    b = CAEDetector(**SMALL, seed=7).fit(train)
    c = CAEDetector(**SMALL, seed=8).fit(train)
    np.testing.assert_array_equal(a.score(test), b.score(test))
    assert not np.allclose(a.score(test), c.score(test))
    a.save(tmp_path / "m")
    loaded = Detector.load(tmp_path / "m")
    assert isinstance(loaded, CAEDetector) and loaded.get_params() == a.get_params()
    np.testing.assert_array_equal(loaded.score(test), a.score(test))
    np.testing.assert_array_equal(loaded.score_timesteps(test), a.score_timesteps(test))
    assert loaded.history_ == a.history_


def test_contract_and_errors(make_episodes, tmp_path):
    assert not CAEDetector.deterministic and CAEDetector.has_timestep_scores
    assert set(CAEDetector.presets) >= {"quick", "paper"} and CAEDetector.presets["paper"].params == {}
    d = CAEDetector()
    assert (d.hidden_channels, d.latent_channels, d.n_layers, d.kernel_size, d.bottleneck) == (220, 200, 3, 7, "vector")
    assert (d.epochs, d.lr, d.lr_decay_epoch, d.lr_decay, d.batch_size) == (60, 5.2e-4, 55, 0.1, 32)
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=16, n_signals=3, seed=0)
    with pytest.raises(ConfigError):
        CAEDetector(kernel_size=6).fit(train)
    with pytest.raises(ConfigError):
        CAEDetector(epochs=0).fit(train)
    with pytest.raises(ConfigError, match="bottleneck"):
        CAEDetector(bottleneck="dense").fit(train)
    x = train.x.copy()
    x[1, 3, 0] = np.nan
    with pytest.raises(TrainingError, match="epoch 1"):
        CAEDetector(**SMALL).fit(replace(train, x=x))
    det = CAEDetector(**SMALL).fit(train)
    with pytest.raises(ModelFileError):
        det.score(make_episodes(n_normal=2, n_anomalous=0, n_steps=16, n_signals=4, seed=0))
    det.save(tmp_path / "m")
    (tmp_path / "m" / "weights.safetensors").write_bytes(b"not a model")
    with pytest.raises(ModelFileError):
        Detector.load(tmp_path / "m")


def test_progress_callback_per_epoch(make_episodes):
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=16, n_signals=3, seed=0)
    calls = []
    det = CAEDetector(**{**SMALL, "epochs": 3}).fit(train, progress=lambda done, total, info: calls.append((done, total, info["loss"])))
    assert [c[:2] for c in calls] == [(1, 3), (2, 3), (3, 3)]
    assert [c[2] for c in calls] == det.history_["loss"]


def test_a_huge_vector_code_is_announced(make_episodes):
    net = ConvAutoencoder(130, n_steps=1137)
    lin = sum(p.numel() for m in (net.to_code, net.from_code) for p in m.parameters())
    assert CAEDetector().code_parameters(1137) == lin  # 12.6 M at the benchmark's length
    assert CAEDetector(bottleneck="conv").code_parameters(10**6) == 0
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=64, n_signals=3, seed=0)
    det = CAEDetector(**{**SMALL, "epochs": 1})
    det.LARGE_CODE_PARAMETERS = det.code_parameters(64) - 1  # type: ignore[misc]
    with pytest.warns(UserWarning, match="vector code for cycles of 64 steps"):
        det.fit(train)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        CAEDetector(**{**SMALL, "epochs": 1}).fit(train)  # far below the limit: silent
