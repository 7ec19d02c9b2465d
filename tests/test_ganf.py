"""GANF: flow density against brute force, DAG constraint, scores, persistence, masking."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from vorausad.errors import ConfigError, ModelFileError
from vorausad.models.base import Detector
from vorausad.models.ganf import ConditionalMAF, GANFDetector, GANFNet, acyclicity
from vorausad.models.registry import get_detector_class

TINY = dict(hidden_size=8, patch_len=4, max_outer=4, final_epochs=2, batch_size=4, lr=5e-3)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def fitted():
    from conftest import episodes_factory

    train = episodes_factory(n_normal=12, n_anomalous=0, n_steps=40, n_signals=5, seed=0)
    return GANFDetector(**TINY, seed=3).fit(train)


def _brute_log_density(fn, x: torch.Tensor) -> torch.Tensor:
    """log N(z(x)) + log|det dz/dx| for one flattened input ``x``."""
    z, _ = fn(x)
    jac = torch.autograd.functional.jacobian(lambda v: fn(v)[0].reshape(-1), x).reshape(z.numel(), x.numel())
    return (-0.5 * (z * z + math.log(2 * math.pi))).sum() + torch.linalg.slogdet(jac)[1]


def test_registry_points_here():
    assert get_detector_class("ganf") is GANFDetector
    assert set(GANFDetector.presets) >= {"quick", "paper"}
    assert GANFDetector.presets["paper"].params == {}
    assert GANFDetector.has_timestep_scores and not GANFDetector.deterministic


@pytest.mark.parametrize("n_blocks", [1, 2])
def test_maf_log_density_matches_change_of_variables(n_blocks):
    torch.manual_seed(0)
    maf = ConditionalMAF(n_dims=4, cond_dims=3, hidden_size=12, n_blocks=n_blocks, n_hidden=2, clamp=5.0).double()
    for p in maf.parameters():  # non-trivial weights (the output layer starts near zero otherwise)
        torch.nn.init.normal_(p, std=0.5)
    x = torch.randn(3, 4, dtype=torch.float64)
    c = torch.randn(3, 3, dtype=torch.float64)
    per_dim = maf.log_density(x, c)
    assert per_dim.shape == (3, 4)
    for i in range(3):
        brute = _brute_log_density(lambda v, i=i: maf(v[None], c[i : i + 1]), x[i])
        torch.testing.assert_close(per_dim[i].sum(), brute, rtol=1e-9, atol=1e-9)


def test_single_made_is_autoregressive():
    torch.manual_seed(1)
    maf = ConditionalMAF(n_dims=5, cond_dims=2, hidden_size=10, n_blocks=1, n_hidden=2, clamp=5.0).double()
    for p in maf.parameters():
        torch.nn.init.normal_(p, std=0.5)
    x = torch.randn(5, dtype=torch.float64)
    c = torch.randn(1, 2, dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(lambda v: maf(v[None], c)[0][0], x)
    assert torch.all(jac.triu(1) == 0)  # z_d depends on x_<=d only
    assert torch.all(jac.diagonal() != 0)
    # term d of the per-dim log-density depends on x_<=d only
    ld = torch.autograd.functional.jacobian(lambda v: maf.log_density(v[None], c)[0], x)
    assert torch.all(ld.triu(1) == 0)


def test_full_model_density_is_a_change_of_variables_on_a_dag():
    torch.manual_seed(2)
    s, t = 3, 6
    dag = torch.tensor([[0.0, 0.0, 0.0], [0.7, 0.0, 0.0], [0.3, 0.9, 0.0]])  # 0 -> 1 -> 2, 0 -> 2
    net = GANFNet(s, patch_len=2, hidden_size=6, n_blocks=2, n_hidden=1, clamp=5.0, adjacency_init=dag).double()
    for name, p in net.named_parameters():
        if name != "adjacency":
            torch.nn.init.normal_(p, std=0.4)
    assert float(net.acyclicity().detach()) == pytest.approx(0.0, abs=1e-12)
    x = torch.randn(1, t, s, dtype=torch.float64)
    mask = torch.ones(1, t, dtype=torch.bool)
    logp = net(x, mask).sum()
    brute = _brute_log_density(lambda v: net.transform(v.reshape(1, t, s), mask), x.reshape(-1))
    torch.testing.assert_close(logp, brute, rtol=1e-9, atol=1e-9)


def test_acyclicity_is_zero_on_dags_and_positive_on_cycles():
    dag = torch.tensor([[0.0, 0.5], [0.0, 0.0]])
    cyc = torch.tensor([[0.0, 0.5], [0.5, 0.0]])
    assert float(acyclicity(dag)) == pytest.approx(0.0, abs=1e-7)
    # tr(exp(M)) - 2 for M = [[0, .25], [.25, 0]] is 2 cosh(.25) - 2
    assert float(acyclicity(cyc)) == pytest.approx(2 * math.cosh(0.25) - 2, rel=1e-5)


def test_fit_scores_shapes_and_consistency(fitted, make_episodes):
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=40, n_signals=5, seed=1)
    s = fitted.score(test)
    ts = fitted.score_timesteps(test)
    assert s.shape == (7,) and s.dtype == np.float64 and np.isfinite(s).all()
    assert ts.shape == (7, 40) and np.isfinite(ts).all()
    # cycles shorter than the default 2-s window: its maximum is the mean per real step
    np.testing.assert_allclose(ts.sum(axis=1) / test.mask.sum(axis=1), s, rtol=1e-9)


def test_window_max_is_the_worst_window_of_real_steps(fitted, make_episodes):
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=40, n_signals=5, seed=1)
    ts = fitted.score_timesteps(test)
    mean = fitted.score(test)
    w = 7
    before = fitted.score_reduce, fitted.score_window_s
    try:  # scoring parameters: set on the fitted model, no refit
        fitted.score_reduce, fitted.score_window_s = "window_max", w / fitted.hz_
        s = fitted.score(test)
        for i in range(len(test)):
            n = int(test.mask[i].sum())
            assert n >= w
            best = max(ts[i, a : a + w].mean() for a in range(n - w + 1))
            assert s[i] == pytest.approx(best, rel=1e-9)
        assert np.all(s > mean)  # the worst window lies above the cycle's mean here
        # a window of the whole cycle or more is the mean
        fitted.score_window_s = 1000.0
        np.testing.assert_allclose(fitted.score(test), mean, rtol=1e-9)
    finally:
        fitted.score_reduce, fitted.score_window_s = before


def test_default_score_is_the_worst_two_seconds(make_episodes):
    """By default a cycle longer than 2 s scores its worst 200 steps (at 100 Hz), not its mean."""
    assert GANFDetector().score_reduce == "window_max" and GANFDetector().score_window_s == 2.0
    train = make_episodes(n_normal=6, n_anomalous=0, n_steps=260, n_signals=3, seed=5)
    det = GANFDetector(**{**TINY, "max_outer": 1, "final_epochs": 1}, seed=3).fit(train)
    assert det.hz_ == 100.0
    test = make_episodes(n_normal=3, n_anomalous=0, n_steps=260, n_signals=3, seed=6)
    ts = det.score_timesteps(test)
    s = det.score(test)
    for i in range(len(test)):
        n = int(test.mask[i].sum())
        expected = max(ts[i, a : a + 200].mean() for a in range(n - 199)) if n >= 200 else ts[i, :n].mean()
        assert s[i] == pytest.approx(expected, rel=1e-9)
    assert not np.allclose(s, ts.sum(axis=1) / test.mask.sum(axis=1))


def test_model_files_without_score_reduce_load_as_summed(fitted, make_episodes, tmp_path):
    """Model files from before ``score_reduce`` existed were scored by the sum over the steps."""
    import json

    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=40, n_signals=5, seed=7)
    fitted.save(tmp_path / "m")
    cfg = tmp_path / "m" / "model.json"
    meta = json.loads(cfg.read_text())
    del meta["params"]["score_reduce"], meta["params"]["score_window_s"]
    cfg.write_text(json.dumps(meta))
    loaded = Detector.load(tmp_path / "m")
    assert loaded.score_reduce == "sum"
    np.testing.assert_allclose(loaded.score(test), fitted.score_timesteps(test).sum(axis=1), rtol=1e-9)


def test_adjacency_zero_diagonal_and_constraint_decreases(fitted):
    a = fitted.adjacency_
    assert a.shape == (5, 5)
    assert np.all(np.diag(a) == 0)
    assert a.min() >= 0 and a.max() <= 1
    assert a.max() > 0  # the graph was not simply zeroed
    hs = [h["h"] for h in fitted.outer_history_]
    assert fitted.h_init_ > 0.1
    assert hs[-1] < hs[0] and fitted.h_ < 0.1 * fitted.h_init_
    # the penalty grows or stays as the augmented Lagrangian goes on
    rhos = [h["rho"] for h in fitted.outer_history_]
    assert rhos == sorted(rhos)


def test_obvious_anomaly_scores_above_normals(fitted, make_episodes):
    test = make_episodes(n_normal=6, n_anomalous=0, n_steps=40, n_signals=5, seed=2)
    x = test.x.copy()
    x[:3, 10:20, :2] += 8.0  # large offset on 2 of 5 signals
    x[3:, 25, :] += 10.0  # one large spike on every signal
    bad = replace(test, x=x)
    normal_scores = fitted.score(test)
    bad_scores = fitted.score(bad)
    assert np.all(bad_scores > normal_scores)
    assert bad_scores.min() > normal_scores.max()
    ts_bad, ts_ok = fitted.score_timesteps(bad), fitted.score_timesteps(test)
    assert np.all(ts_bad[3:, 25] > ts_ok[3:, 25])


def test_save_load_round_trip(fitted, make_episodes, tmp_path):
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=40, n_signals=5, seed=4)
    fitted.save(tmp_path / "m")
    again = Detector.load(tmp_path / "m")
    assert isinstance(again, GANFDetector)
    np.testing.assert_array_equal(again.score(test), fitted.score(test))
    np.testing.assert_array_equal(again.score_timesteps(test), fitted.score_timesteps(test))
    np.testing.assert_array_equal(again.adjacency_, fitted.adjacency_)
    assert again.h_ == fitted.h_ and again.history_ == fitted.history_


def test_deterministic_for_a_seed(make_episodes):
    train = make_episodes(n_normal=6, n_anomalous=0, n_steps=24, n_signals=4, seed=5)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=24, n_signals=4, seed=6)
    cfg = dict(TINY, max_outer=2, final_epochs=1)
    a = GANFDetector(**cfg, seed=7).fit(train).score(test)
    b = GANFDetector(**cfg, seed=7).fit(train).score(test)
    c = GANFDetector(**cfg, seed=8).fit(train).score(test)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_padding_changes_no_score(fitted, make_episodes, padding_contract):
    test = make_episodes(n_normal=4, n_anomalous=2, n_steps=40, n_signals=5, seed=9, ragged=True)
    # garbage in the padding; 7 more padded steps (longer than the training length); exact
    padding_contract(fitted, test, garbage=50.0, extra_steps=7, extra_value=3.0)


def test_bad_input(fitted, make_episodes):
    with pytest.raises(ConfigError):
        GANFDetector(patch_len=0).fit(make_episodes(n_normal=3, n_anomalous=0, n_steps=8, n_signals=3))
    with pytest.raises(ModelFileError):
        fitted.score(make_episodes(n_normal=2, n_anomalous=0, n_steps=40, n_signals=6))


def test_progress_callback(make_episodes):
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=16, n_signals=3, seed=10)
    calls = []
    det = GANFDetector(**dict(TINY, max_outer=2, final_epochs=1)).fit(train, progress=lambda d, n, info: calls.append((d, n, info)))
    assert [c[0] for c in calls] == list(range(1, det.n_epochs_ + 1))
    assert all(c[1] >= c[0] for c in calls) and all(np.isfinite(c[2]["loss"]) for c in calls)
