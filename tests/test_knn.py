"""1-NN detector: exactness against brute force, masking, persistence, API contract."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vorausad.errors import ConfigError, ModelFileError
from vorausad.models.base import Detector, fit_length
from vorausad.models.knn import NearestNeighborDetector
from vorausad.models.registry import make_detector


def _brute_force(train, test, steps, reduce="sum"):
    """(N, M) L1 distances with explicit loops over the cycles (numpy, float64)."""
    xt = np.where(train.mask[..., None], train.x, 0.0).astype(np.float64)
    xq = np.where(test.mask[..., None], test.x, 0.0).astype(np.float64)
    d = np.zeros((len(test), len(train)))
    for a in range(len(test)):
        for b in range(len(train)):
            if steps == "union":
                keep = test.mask[a] | train.mask[b]
            elif steps == "common":
                keep = test.mask[a] & train.mask[b]
            else:
                keep = test.mask[a]
            d[a, b] = np.abs(xq[a] - xt[b])[keep].sum()
            if reduce == "mean":
                d[a, b] /= max(1, keep.sum())
    return d


@pytest.mark.parametrize("reduce", ["sum", "mean"])
@pytest.mark.parametrize("steps", ["union", "test", "common"])
@pytest.mark.parametrize("chunks", [(64, 1024), (3, 4)])
def test_exact_against_brute_force(make_episodes, steps, chunks, reduce):
    train = make_episodes(n_normal=11, n_anomalous=0, n_steps=30, n_signals=5, seed=1, ragged=True)
    test = make_episodes(n_normal=5, n_anomalous=4, n_steps=30, n_signals=5, seed=2, ragged=True)
    det = NearestNeighborDetector(steps=steps, chunk_size=chunks[0], train_chunk_size=chunks[1], score_reduce=reduce).fit(train)
    brute = _brute_force(train, test, steps, reduce)
    idx, dist = det.neighbors(test)
    np.testing.assert_array_equal(idx, brute.argmin(axis=1))
    np.testing.assert_allclose(dist, brute.min(axis=1), rtol=1e-5)
    np.testing.assert_allclose(det.score(test), brute.min(axis=1), rtol=1e-5)
    # per-step L1 to that neighbour on the test cycle's real steps
    ts = det.score_timesteps(test)
    xq = np.where(test.mask[..., None], test.x, 0.0)
    xn = np.where(train.mask[idx][..., None], train.x[idx], 0.0)
    expected = np.abs(xq - xn).sum(-1) * test.mask
    np.testing.assert_allclose(ts, expected, rtol=1e-6, atol=1e-6)
    assert np.all(ts[~test.mask] == 0)
    if steps == "test" and reduce == "sum":
        np.testing.assert_allclose(ts.sum(axis=1), det.score(test), rtol=1e-5)


def test_training_cycle_has_distance_zero(make_episodes):
    train = make_episodes(n_normal=7, n_anomalous=0, n_steps=20, n_signals=4, seed=3, ragged=True)
    det = NearestNeighborDetector().fit(train)
    idx, dist = det.neighbors(train)
    np.testing.assert_array_equal(idx, np.arange(len(train)))
    np.testing.assert_allclose(dist, 0.0, atol=1e-4)


def test_anomalies_score_above_normals(make_episodes):
    train = make_episodes(n_normal=20, n_anomalous=0, n_steps=48, n_signals=6, seed=0)
    test = make_episodes(n_normal=8, n_anomalous=6, n_steps=48, n_signals=6, seed=1)
    s = make_detector("1nn").fit(train).score(test)
    assert s.shape == (len(test),) and s.dtype == np.float64 and np.isfinite(s).all()
    assert s[test.anomaly].min() > s[~test.anomaly].max()
    # a large offset on one signal raises every normal cycle's score
    x = test.x.copy()
    x[:, 10:20, 2] += 8.0
    s2 = make_detector("1nn").fit(train).score(replace(test, x=x))
    assert np.all(s2[~test.anomaly] > s[~test.anomaly])


@pytest.mark.parametrize("steps", ["union", "test"])
def test_padding_changes_no_score(make_episodes, steps):
    train = make_episodes(n_normal=10, n_anomalous=0, n_steps=40, n_signals=4, seed=5, ragged=True)
    test = make_episodes(n_normal=4, n_anomalous=3, n_steps=40, n_signals=4, seed=6, ragged=True)
    det = NearestNeighborDetector(steps=steps).fit(train)
    base = det.score(test)
    # longer arrays (extra padding) are cut back to the training length
    longer = fit_length(test, 55)
    np.testing.assert_allclose(det.score(longer), base, rtol=1e-6)
    # garbage on the padded steps is ignored, in test and in training data
    x = test.x.copy()
    x[~test.mask] = 123.0
    np.testing.assert_allclose(det.score(replace(test, x=x)), base, rtol=1e-6)
    xt = train.x.copy()
    xt[~train.mask] = -50.0
    det2 = NearestNeighborDetector(steps=steps).fit(replace(train, x=xt))
    np.testing.assert_allclose(det2.score(test), base, rtol=1e-6)


def test_shorter_test_arrays_are_padded(make_episodes):
    train = make_episodes(n_normal=6, n_anomalous=0, n_steps=30, n_signals=3, seed=7)
    test = make_episodes(n_normal=3, n_anomalous=0, n_steps=30, n_signals=3, seed=8)
    det = NearestNeighborDetector(steps="test").fit(train)
    short = replace(test, x=np.ascontiguousarray(test.x[:, :20]), mask=np.ascontiguousarray(test.mask[:, :20]))
    brute = _brute_force(train, fit_length(short, 30), "test")
    np.testing.assert_allclose(det.score(short), brute.min(axis=1), rtol=1e-5)
    assert det.score_timesteps(short).shape == (3, 30)


def test_save_load_round_trip(make_episodes, tmp_path):
    train = make_episodes(n_normal=9, n_anomalous=0, n_steps=25, n_signals=4, seed=9, ragged=True)
    test = make_episodes(n_normal=3, n_anomalous=3, n_steps=25, n_signals=4, seed=10, ragged=True)
    det = NearestNeighborDetector(steps="test", chunk_size=2).fit(train)
    det.save(tmp_path / "m")
    loaded = Detector.load(tmp_path / "m")
    assert isinstance(loaded, NearestNeighborDetector)
    assert loaded.get_params() == det.get_params()
    np.testing.assert_array_equal(loaded.score(test), det.score(test))
    np.testing.assert_array_equal(loaded.score_timesteps(test), det.score_timesteps(test))
    np.testing.assert_array_equal(loaded.mask_train_, det.mask_train_)


def test_contract_and_errors(make_episodes):
    assert NearestNeighborDetector.deterministic and NearestNeighborDetector.has_timestep_scores
    assert set(NearestNeighborDetector.presets) >= {"quick", "paper"}
    train = make_episodes(n_normal=4, n_anomalous=0, n_steps=10, n_signals=3, seed=0)
    with pytest.raises(ConfigError):
        NearestNeighborDetector(steps="both").fit(train)
    with pytest.raises(ConfigError):
        NearestNeighborDetector(chunk_size=0).fit(train)
    det = NearestNeighborDetector().fit(train)
    other = make_episodes(n_normal=2, n_anomalous=0, n_steps=10, n_signals=4, seed=0)
    with pytest.raises(ModelFileError):
        det.score(other)
    with pytest.raises(ModelFileError):
        NearestNeighborDetector().score(train)


def test_window_max_scores_the_worst_window_of_the_papers_neighbour(make_episodes):
    from vorausad.models.base import reduce_steps

    train = make_episodes(n_normal=11, n_anomalous=0, n_steps=30, n_signals=5, seed=1, ragged=True, hz=4.0)
    test = make_episodes(n_normal=5, n_anomalous=4, n_steps=30, n_signals=5, seed=2, ragged=True, hz=4.0)
    det = NearestNeighborDetector(score_reduce="window_max", score_window_s=2.0).fit(train)
    steps = det.score_timesteps(test)  # per-step distance to the summed-distance neighbour
    np.testing.assert_array_equal(det.neighbors(test)[0], NearestNeighborDetector().fit(train).neighbors(test)[0])
    np.testing.assert_allclose(det.score(test), reduce_steps(steps, test.mask, "window_max", 8))
