"""HMM (Azzalini et al., online): Hellinger distance, BIC, online decoding, scores, persistence."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, ModelFileError
from vorausad.models.base import Detector
from vorausad.models.hmm import HMMDetector, hellinger_diag, n_hmm_parameters
from vorausad.models.registry import get_detector_class

TINY = dict(n_states=3, n_iter=15, window=10, stride=5)


@pytest.fixture(scope="module")
def fitted():
    from conftest import episodes_factory

    train = episodes_factory(n_normal=10, n_anomalous=0, n_steps=60, n_signals=4, seed=0)
    return HMMDetector(**TINY, seed=1).fit(train)


def _as_episodes(seqs: list[np.ndarray], hz: float = 100.0) -> Episodes:
    n = len(seqs)
    t = max(len(q) for q in seqs)
    s = seqs[0].shape[1]
    x = np.zeros((n, t, s), np.float32)
    mask = np.zeros((n, t), bool)
    for i, q in enumerate(seqs):
        x[i, : len(q)] = q
        mask[i, : len(q)] = True
    return Episodes(
        x=x,
        mask=mask,
        anomaly=np.zeros(n, bool),
        category=np.full(n, 12, np.int64),
        variant=np.full(n, -1, np.int64),
        sample_id=np.arange(n, dtype=np.int64),
        signal_names=tuple(f"s{j}" for j in range(s)),
        hz=hz,
    )


def test_registry_points_here():
    assert get_detector_class("hmm") is HMMDetector
    assert set(HMMDetector.presets) >= {"quick", "paper"}
    assert HMMDetector.presets["paper"].params == {}
    paper = HMMDetector()
    assert paper.n_states == "bic" and paper.bic_range == (1, 12) and paper.covariance_type == "diag"


@pytest.mark.parametrize("m1,s1,m2,s2", [(0.0, 1.0, 0.0, 1.0), (0.0, 1.0, 1.5, 1.0), (-0.3, 0.5, 0.8, 2.0), (2.0, 0.1, 2.1, 0.3)])
def test_hellinger_matches_closed_form_and_integral_in_1d(m1, s1, m2, s2):
    closed = np.sqrt(1 - np.sqrt(2 * s1 * s2 / (s1**2 + s2**2)) * np.exp(-((m1 - m2) ** 2) / (4 * (s1**2 + s2**2))))
    grid = np.linspace(-20, 20, 400_001)
    p = np.exp(-0.5 * ((grid - m1) / s1) ** 2) / (s1 * np.sqrt(2 * np.pi))
    q = np.exp(-0.5 * ((grid - m2) / s2) ** 2) / (s2 * np.sqrt(2 * np.pi))
    integral = np.sqrt(max(0.0, 1 - np.trapezoid(np.sqrt(p * q), grid)))
    for per_signal in (True, False):
        got = hellinger_diag(np.array([m1]), np.array([s1**2]), np.array([m2]), np.array([s2**2]), per_signal=per_signal)
        assert got == pytest.approx(closed, abs=1e-12)
        assert got == pytest.approx(integral, abs=1e-5)


def test_hellinger_joint_and_per_signal_in_2d():
    m1, v1 = np.array([0.0, 1.0]), np.array([1.0, 0.25])
    m2, v2 = np.array([0.5, 0.0]), np.array([2.0, 0.25])
    bc = [1 - hellinger_diag(m1[[d]], v1[[d]], m2[[d]], v2[[d]]) ** 2 for d in range(2)]
    assert hellinger_diag(m1, v1, m2, v2, per_signal=False) == pytest.approx(np.sqrt(1 - bc[0] * bc[1]), rel=1e-12)
    per = hellinger_diag(m1, v1, m2, v2, per_signal=True)
    assert per == pytest.approx(np.mean([np.sqrt(1 - b) for b in bc]), rel=1e-12)
    # broadcasting over leading axes
    out = hellinger_diag(m1[None], v1[None], np.stack([m1, m2]), np.stack([v1, v2]))
    assert out.shape == (2,) and out[0] == pytest.approx(0.0, abs=1e-12)


def test_bic_picks_the_true_number_of_states():
    from hmmlearn.hmm import GaussianHMM

    gen = GaussianHMM(n_components=3, covariance_type="diag", random_state=0)
    gen.startprob_ = np.array([0.6, 0.3, 0.1])
    gen.transmat_ = np.array([[0.95, 0.04, 0.01], [0.02, 0.95, 0.03], [0.03, 0.02, 0.95]])
    gen.means_ = np.array([[0.0, 0.0, 0.0], [3.0, -2.0, 1.0], [-3.0, 2.0, 2.5]])
    gen.covars_ = np.array([[0.3, 0.2, 0.4], [0.2, 0.5, 0.3], [0.4, 0.3, 0.2]])
    seqs = [gen.sample(150, random_state=i)[0] for i in range(8)]
    det = HMMDetector(n_states="bic", bic_range=(1, 6), n_iter=50, window=20, stride=10, seed=0).fit(_as_episodes(seqs))
    assert det.n_states_ == 3
    assert set(det.bic_) == set(range(1, 7))
    assert min(det.bic_, key=det.bic_.get) == 3
    # the recovered emission means match the generator's (up to the state order)
    found = np.sort(det.means_[:, 0])
    np.testing.assert_allclose(found, np.sort(gen.means_[:, 0]), atol=0.2)


def test_parameter_count_for_bic():
    # k - 1 start + k (k - 1) transitions + k S means + k S (diag) or k (spherical) variances
    assert n_hmm_parameters(3, 4, "diag") == 2 + 6 + 12 + 12
    assert n_hmm_parameters(3, 4, "spherical") == 2 + 6 + 12 + 3


def test_online_decoding_never_looks_ahead(fitted, make_episodes):
    ep = make_episodes(n_normal=1, n_anomalous=0, n_steps=60, n_signals=4, seed=3)
    obs = ep.x[0].astype(np.float64)
    states = fitted.decode_online(obs)
    changed = obs.copy()
    changed[30:] += 5.0
    states2 = fitted.decode_online(changed)
    np.testing.assert_array_equal(states[:30], states2[:30])
    assert states.shape == (60,) and states.min() >= 0 and states.max() < fitted.n_states_


def test_fit_scores_shapes(fitted, make_episodes):
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=60, n_signals=4, seed=1)
    s = fitted.score(test)
    ts = fitted.score_timesteps(test)
    assert s.shape == (7,) and s.dtype == np.float64 and np.isfinite(s).all()
    assert ts.shape == (7, 60) and np.isfinite(ts).all()
    assert np.all(ts.max(axis=1) >= s - 1e-12)  # the cycle score is the mean window score
    assert fitted.means_.shape == (3, 4) and fitted.variances_.shape == (3, 4)
    assert fitted.dist_mean_.shape == (3, 4) and np.all(fitted.dist_std_ > 0)
    np.testing.assert_allclose(fitted.transmat_.sum(axis=1), 1.0)


def test_raw_distances_without_calibration(make_episodes):
    """calibration_cycles=0, mean over signals, max over windows: plain Hellinger distances in [0, 1]."""
    from conftest import episodes_factory

    train = episodes_factory(n_normal=10, n_anomalous=0, n_steps=60, n_signals=4, seed=0)
    raw = HMMDetector(**TINY, seed=1, calibration_cycles=0, signal_reduce="mean", window_reduce="max").fit(train)
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=60, n_signals=4, seed=1)
    s, ts = raw.score(test), raw.score_timesteps(test)
    assert np.all((s >= 0) & (s <= 1))
    np.testing.assert_allclose(ts.max(axis=1), s)
    np.testing.assert_array_equal(raw.dist_mean_, 0.0)
    # one window by hand: count-weighted mean over states of the per-signal mean distance
    obs = test.x[0].astype(np.float64)
    states = raw.decode_online(obs)
    w = obs[: raw.window]
    total = 0.0
    for k in np.unique(states[: raw.window]):
        part = w[states[: raw.window] == k]
        v = (((part - part.mean(0)) ** 2).sum(0) + raw.variances_[k]) / (len(part) + 1.0)
        total += len(part) * hellinger_diag(raw.means_[k], raw.variances_[k], part.mean(0), np.maximum(v, raw.min_covar))
    _, _, win = raw._window_scores(obs)
    assert win[0] == pytest.approx(total / raw.window, rel=1e-9)


def test_calibration_statistics_are_the_normal_mean_and_std(make_episodes):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=60, n_signals=4, seed=11)
    det = HMMDetector(**TINY, seed=2, max_fit_cycles=None, calibration_cycles=3).fit(train)
    # every training cycle went into the fit, so the first three calibrate
    n_sum, s1, s2 = np.zeros(det.n_states_), np.zeros((det.n_states_, 4)), np.zeros((det.n_states_, 4))
    for i in range(3):
        _, _, n, d = det._window_distances(train.x[i].astype(np.float64))
        n_sum += n.sum(0)
        s1 += (n[..., None] * d).sum(0)
        s2 += (n[..., None] * d**2).sum(0)
    seen = n_sum >= det.window
    assert seen.any()
    mean = s1[seen] / n_sum[seen, None]
    np.testing.assert_allclose(det.dist_mean_[seen], mean, rtol=1e-9)
    np.testing.assert_allclose(det.dist_std_[seen], np.sqrt(s2[seen] / n_sum[seen, None] - mean**2) + 1e-3, rtol=1e-6)


def test_obvious_anomaly_scores_above_normals(fitted, make_episodes):
    test = make_episodes(n_normal=6, n_anomalous=0, n_steps=60, n_signals=4, seed=2)
    x = test.x.copy()
    x[:3, 20:35, :2] += 6.0  # large offset on 2 of 4 signals
    x[3:, 40:45, :] += 8.0  # short large spike on every signal
    normal, bad = fitted.score(test), fitted.score(replace(test, x=x))
    assert bad.min() > normal.max()
    ts_bad, ts_ok = fitted.score_timesteps(replace(test, x=x)), fitted.score_timesteps(test)
    assert np.all(ts_bad[:3, 25] > ts_ok[:3, 25])


def test_save_load_round_trip(fitted, make_episodes, tmp_path):
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=60, n_signals=4, seed=4)
    fitted.save(tmp_path / "m")
    again = Detector.load(tmp_path / "m")
    assert isinstance(again, HMMDetector)
    np.testing.assert_array_equal(again.score(test), fitted.score(test))
    np.testing.assert_array_equal(again.score_timesteps(test), fitted.score_timesteps(test))
    assert again.bic_ == fitted.bic_ and again.n_states_ == fitted.n_states_
    # the rebuilt hmmlearn model holds the same parameters and gives the same likelihood
    obs = test.x[0].astype(np.float64)
    assert again.hmm_.score(obs) == pytest.approx(fitted.hmm_.score(obs), rel=1e-12)


def test_deterministic_for_a_seed(make_episodes):
    train = make_episodes(n_normal=8, n_anomalous=0, n_steps=40, n_signals=3, seed=5)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=40, n_signals=3, seed=6)
    cfg = dict(TINY, n_states=4, max_fit_cycles=5)
    a = HMMDetector(**cfg, seed=7).fit(train)
    b = HMMDetector(**cfg, seed=7).fit(train)
    np.testing.assert_array_equal(a.score(test), b.score(test))
    np.testing.assert_array_equal(a.means_, b.means_)


def test_padding_changes_no_score(fitted, make_episodes, padding_contract):
    test = make_episodes(n_normal=4, n_anomalous=2, n_steps=60, n_signals=4, seed=9, ragged=True)
    padding_contract(fitted, test, garbage=40.0, extra_steps=5, extra_value=9.0)


def test_bad_input(fitted, make_episodes):
    train = make_episodes(n_normal=3, n_anomalous=0, n_steps=20, n_signals=3)
    with pytest.raises(ConfigError):
        HMMDetector(n_states="aic").fit(train)
    with pytest.raises(ConfigError):
        HMMDetector(bic_range=(5, 2)).fit(train)
    with pytest.raises(ConfigError, match="signal_reduce must be one of max, mean"):
        HMMDetector(signal_reduce="median").fit(train)
    with pytest.raises(ConfigError, match="calibration_cycles must be an integer >= 0"):
        HMMDetector(calibration_cycles=-1).fit(train)
    with pytest.raises(ModelFileError):
        fitted.score(make_episodes(n_normal=2, n_anomalous=0, n_steps=60, n_signals=5))
