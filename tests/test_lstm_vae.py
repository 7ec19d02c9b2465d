"""LSTM-VAE detector: ELBO terms, std floor, causality, training, masking, seeds, persistence."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

from vorausad.errors import ConfigError, ModelFileError, TrainingError
from vorausad.models.base import Detector
from vorausad.models.lstm_vae import LSTMVAE, LSTMVAEDetector
from vorausad.models.registry import make_detector

SMALL = {"hidden_size": 16, "latent_size": 4, "epochs": 2, "batch_size": 4}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_neg_elbo_matches_torch_distributions():
    torch.manual_seed(0)
    net = LSTMVAE(5, hidden_size=8, latent_size=3)
    x = torch.randn(2, 9, 5)
    nll, kl = net.neg_elbo(x, sample=False)
    mu_z, logvar_z = net.encode(x)
    mu_x, std_x = net.decode(mu_z)
    ref_nll = -Normal(mu_x, std_x).log_prob(x).sum(-1)
    ref_kl = kl_divergence(Normal(mu_z, torch.exp(0.5 * logvar_z)), Normal(0.0, 1.0)).sum(-1)
    torch.testing.assert_close(nll, ref_nll, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(kl, ref_kl, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(net(x), ref_nll + ref_kl, rtol=1e-5, atol=1e-5)
    assert nll.shape == kl.shape == (2, 9)


def test_std_floor_and_causality():
    torch.manual_seed(1)
    net = LSTMVAE(4, hidden_size=8, latent_size=2, std_floor=0.05)
    with torch.no_grad():
        net.to_x.bias[4:] = -50.0  # push the softplus to ~0
        _, std = net.decode(torch.zeros(1, 6, 2))
    assert torch.all(std >= 0.05) and torch.all(std < 0.0501)
    x = torch.randn(1, 12, 4)
    y = x.clone()
    y[0, 7:] += 5.0
    with torch.no_grad():
        a, b = net(x), net(y)
    torch.testing.assert_close(a[:, :7], b[:, :7])  # steps before the change are untouched
    assert not torch.allclose(a[:, 7:], b[:, 7:])


def test_training_reduces_loss_and_detects_anomalies(make_episodes):
    train = make_episodes(n_normal=24, n_anomalous=0, n_steps=40, n_signals=6, seed=0)
    test = make_episodes(n_normal=8, n_anomalous=6, n_steps=40, n_signals=6, seed=1)
    det = make_detector("lstm-vae", hidden_size=32, latent_size=8, epochs=15, lr=5e-3, batch_size=8, seed=0).fit(train)
    assert len(det.history_["loss"]) == 15 and det.history_["loss"][-1] < det.history_["loss"][0] - 1.0
    s = det.score(test)
    assert s.shape == (len(test),) and s.dtype == np.float64 and np.isfinite(s).all()
    assert s[test.anomaly].min() > s[~test.anomaly].max()
    ts = det.score_timesteps(test)
    assert ts.shape == (len(test), 40)
    np.testing.assert_allclose(ts.sum(1) / test.mask.sum(1), s, rtol=1e-10)  # per real step
    x = test.x.copy()
    x[:, 10:20, 3] += 10.0
    s2 = det.score(replace(test, x=x))
    assert np.all(s2[~test.anomaly] > s[~test.anomaly] + 50 / test.mask.sum(1)[~test.anomaly])


def test_padding_changes_no_score(make_episodes, padding_contract):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=30, n_signals=4, seed=2, ragged=True)
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=30, n_signals=4, seed=3, ragged=True)
    det = LSTMVAEDetector(**SMALL, seed=0).fit(train)
    base = padding_contract(det, test, garbage=99.0, extra_steps=14, extra_value=0.0, rtol=1e-5, single=4)
    xt = train.x.copy()
    xt[~train.mask] = -40.0
    det2 = LSTMVAEDetector(**SMALL, seed=0).fit(replace(train, x=xt))
    np.testing.assert_allclose(det2.score(test), base, rtol=1e-5)


def test_seed_determinism_and_round_trip(make_episodes, tmp_path):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=20, n_signals=3, seed=4)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=20, n_signals=3, seed=5)
    a = LSTMVAEDetector(**SMALL, seed=3).fit(train)
    b = LSTMVAEDetector(**SMALL, seed=3).fit(train)
    c = LSTMVAEDetector(**SMALL, seed=4).fit(train)
    np.testing.assert_array_equal(a.score(test), b.score(test))
    assert not np.allclose(a.score(test), c.score(test))
    a.save(tmp_path / "m")
    loaded = Detector.load(tmp_path / "m")
    assert isinstance(loaded, LSTMVAEDetector) and loaded.get_params() == a.get_params()
    np.testing.assert_array_equal(loaded.score(test), a.score(test))
    np.testing.assert_array_equal(loaded.score_timesteps(test), a.score_timesteps(test))


def test_contract_and_errors(make_episodes):
    assert not LSTMVAEDetector.deterministic and LSTMVAEDetector.has_timestep_scores
    assert LSTMVAEDetector.presets["paper"].params == {} and LSTMVAEDetector.presets["paper"].frequency_divider == 10
    assert LSTMVAEDetector.presets["quick"].frequency_divider == 10
    d = LSTMVAEDetector()
    assert (d.hidden_size, d.latent_size, d.std_floor, d.epochs, d.lr) == (128, 32, 0.05, 90, 1e-3)
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=12, n_signals=3, seed=0)
    with pytest.raises(ConfigError):
        LSTMVAEDetector(std_floor=0.0).fit(train)
    with pytest.raises(ConfigError):
        LSTMVAEDetector(latent_size=0).fit(train)
    x = train.x.copy()
    x[0, 2, 1] = np.inf
    with pytest.raises(TrainingError, match="epoch 1"):
        LSTMVAEDetector(**SMALL).fit(replace(train, x=x))
    det = LSTMVAEDetector(**SMALL).fit(train)
    with pytest.raises(ModelFileError):
        det.score(replace(train, hz=10.0))


def test_progress_callback_per_epoch(make_episodes):
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=16, n_signals=3, seed=0)
    calls = []
    det = LSTMVAEDetector(**{**SMALL, "epochs": 3}).fit(train, progress=lambda done, total, info: calls.append((done, total, info["loss"])))
    assert [c[:2] for c in calls] == [(1, 3), (2, 3), (3, 3)]
    assert [c[2] for c in calls] == det.history_["loss"]
