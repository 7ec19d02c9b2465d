"""PCA detector: agreement with scikit-learn, component choice, masking, persistence."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from sklearn.decomposition import PCA

from vorausad.errors import ConfigError, DataError, ModelFileError
from vorausad.models.base import Detector
from vorausad.models.pca import PCADetector
from vorausad.models.registry import make_detector


def _flat(ep):
    return np.where(ep.mask[..., None], ep.x, 0.0).reshape(len(ep), -1).astype(np.float64)


@pytest.mark.parametrize("shape", [(12, 20, 4), (40, 6, 3)])  # N < D (Gram path) and N > D (covariance path)
def test_matches_sklearn(make_episodes, shape):
    n, t, s = shape
    train = make_episodes(n_normal=n, n_anomalous=0, n_steps=t, n_signals=s, seed=1, ragged=True)
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=t, n_signals=s, seed=2, ragged=True)
    k = 5
    det = PCADetector(n_components=k).fit(train)
    ref = PCA(n_components=k, svd_solver="full").fit(_flat(train))
    np.testing.assert_allclose(det.explained_variance_ratio_, ref.explained_variance_ratio_, rtol=1e-4)
    np.testing.assert_allclose(det.explained_variance_, ref.explained_variance_, rtol=1e-4)
    # same subspace: projectors agree
    np.testing.assert_allclose(det.components_.T @ det.components_, ref.components_.T @ ref.components_, atol=1e-4)
    xq = _flat(test)
    recon = ref.inverse_transform(ref.transform(xq))
    err = ((xq - recon) ** 2).reshape(len(test), t, s).sum(-1) * test.mask
    np.testing.assert_allclose(det.score_timesteps(test), err, rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(det.score(test), err.sum(1) / test.mask.sum(1), rtol=1e-3, atol=1e-5)
    det.score_reduce = "sum"
    np.testing.assert_allclose(det.score(test), err.sum(1), rtol=1e-3, atol=1e-5)


def test_variance_fraction_picks_fewest_components(make_episodes):
    train = make_episodes(n_normal=30, n_anomalous=0, n_steps=24, n_signals=5, seed=3)
    ratio = PCA(svd_solver="full").fit(_flat(train)).explained_variance_ratio_
    for frac in (0.5, 0.811, 0.95, 0.999):
        det = PCADetector(n_components=frac).fit(train)
        expected = int(np.searchsorted(np.cumsum(ratio), frac) + 1)
        assert det.n_components_ == expected, frac
        assert det.explained_variance_ratio_.sum() >= frac - 1e-9
        assert det.explained_variance_ratio_[:-1].sum() < frac


def test_too_many_components_are_clamped_with_a_warning(make_episodes):
    train = make_episodes(n_normal=6, n_anomalous=0, n_steps=20, n_signals=4, seed=4)
    with pytest.warns(UserWarning, match="exceeds the rank"):
        det = PCADetector(n_components=90).fit(train)
    assert det.n_components_ == 5  # rank of 6 centred cycles
    assert np.isfinite(det.components_).all()
    np.testing.assert_allclose(det.components_ @ det.components_.T, np.eye(5), atol=1e-4)


def test_anomalies_score_above_normals(make_episodes):
    train = make_episodes(n_normal=30, n_anomalous=0, n_steps=48, n_signals=6, seed=0)
    test = make_episodes(n_normal=8, n_anomalous=6, n_steps=48, n_signals=6, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        det = make_detector("pca", n_components=6).fit(train)
    s = det.score(test)
    assert s.shape == (len(test),) and s.dtype == np.float64 and np.isfinite(s).all()
    assert s[test.anomaly].min() > s[~test.anomaly].max()
    ts = det.score_timesteps(test)
    assert ts.shape == (len(test), 48)
    # the per-step error peaks inside the anomalous window
    for i in np.flatnonzero(test.anomaly):
        lo, hi = int(test.onset[i] * test.hz), int(test.end[i] * test.hz)
        assert lo <= int(ts[i].argmax()) < hi


def test_padding_changes_no_score(make_episodes, padding_contract):
    train = make_episodes(n_normal=15, n_anomalous=0, n_steps=32, n_signals=4, seed=5, ragged=True)
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=32, n_signals=4, seed=6, ragged=True)
    det = PCADetector(n_components=4).fit(train)
    base = padding_contract(det, test, garbage=77.0, extra_steps=13, extra_value=0.0, rtol=1e-6)
    xt = train.x.copy()
    xt[~train.mask] = -9.0
    det2 = PCADetector(n_components=4).fit(replace(train, x=xt))
    np.testing.assert_allclose(det2.score(test), base, rtol=1e-5)


def test_deterministic_and_round_trip(make_episodes, tmp_path):
    train = make_episodes(n_normal=14, n_anomalous=0, n_steps=22, n_signals=3, seed=7, ragged=True)
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=22, n_signals=3, seed=8, ragged=True)
    det = PCADetector(n_components=0.9).fit(train)
    again = PCADetector(n_components=0.9).fit(train)
    np.testing.assert_array_equal(det.components_, again.components_)
    np.testing.assert_array_equal(det.score(test), again.score(test))
    det.save(tmp_path / "m")
    loaded = Detector.load(tmp_path / "m")
    assert isinstance(loaded, PCADetector) and loaded.n_components_ == det.n_components_
    assert loaded.get_params() == {"n_components": 0.9, "batch_size": 256, "score_reduce": "mean", "score_window_s": 2.0}
    np.testing.assert_array_equal(loaded.score(test), det.score(test))
    np.testing.assert_array_equal(loaded.score_timesteps(test), det.score_timesteps(test))


def test_contract_and_errors(make_episodes):
    assert PCADetector.deterministic and PCADetector.has_timestep_scores
    assert set(PCADetector.presets) >= {"quick", "paper"}
    assert PCADetector().n_components == 90
    train = make_episodes(n_normal=5, n_anomalous=0, n_steps=10, n_signals=3, seed=0)
    for bad in (0, -3, 1.5, 0.0, "90", True):
        with pytest.raises(ConfigError):
            PCADetector(n_components=bad).fit(train)
    with pytest.raises(DataError):
        PCADetector(n_components=1).fit(train[:1])
    det = PCADetector(n_components=2).fit(train)
    with pytest.raises(ModelFileError):
        det.score(replace(train, hz=10.0))
