"""Online scoring: streamed scores equal the whole-cycle ones at the end, the vectorised
trajectories equal the row-by-row stream, and online alarms keep the false-alarm rate."""

from __future__ import annotations

import numpy as np
import pytest

from vorausad.deploy.calibrate import calibrate
from vorausad.deploy.online import (
    OnlineThreshold,
    detection_times,
    fit_online_threshold,
)
from vorausad.deploy.streaming import (
    PrefixReducer,
    prefix_stats,
    stream_scorer,
    trajectories,
)
from vorausad.errors import ConfigError
from vorausad.models.base import reduce_steps
from vorausad.models.knn import NearestNeighborDetector
from vorausad.models.mvt_flow.detector import MVTFlowDetector
from vorausad.models.pca import PCADetector

FLOW = {"n_blocks": 2, "scale": 1, "n_hidden_layers": 1, "epochs": 2, "batch_size": 8, "precision": "fp32",
        "conv": "direct", "score_window_s": 0.1, "seed": 3}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _stream(det, ep):
    """(live (N, T) as pushed, final (N,)) by pushing every real row of every cycle."""
    sc = stream_scorer(det)
    live = np.full(ep.mask.shape, np.nan)
    final = np.empty(len(ep))
    for i in range(len(ep)):
        sc.reset()
        for t in range(int(ep.mask[i].sum())):
            live[i, t] = sc.push(ep.x[i, t])
        final[i] = sc.finish()
    return live, final


@pytest.mark.parametrize("how", ["sum", "mean", "window_max"])
def test_prefix_reducer_matches_reduce_steps(how) -> None:
    rng = np.random.default_rng(0)
    steps = rng.normal(size=(3, 30))
    lengths = np.array([30, 17, 5])
    steps[np.arange(30)[None, :] >= lengths[:, None]] = 0.0
    stats = prefix_stats(steps, lengths, how, 7)
    for i, n in enumerate(lengths):
        red = PrefixReducer(how, 7)
        for p in range(n):
            value = red.push(float(steps[i, p]))
            assert value == pytest.approx(stats[i, p])
        mask = np.arange(30)[None, :] < n
        assert value == pytest.approx(reduce_steps(steps[i : i + 1], mask, how, 7)[0])


@pytest.mark.parametrize("steps", ["union", "test"])
def test_knn_stream_ends_at_the_whole_cycle_score(make_episodes, steps) -> None:
    train = make_episodes(n_normal=12, n_anomalous=0, n_steps=40, n_signals=5, seed=1, ragged=True)
    test = make_episodes(n_normal=4, n_anomalous=4, n_steps=40, n_signals=5, seed=2, ragged=True)
    det = NearestNeighborDetector(steps=steps).fit(train)
    live, final = _stream(det, test)
    np.testing.assert_allclose(final, det.score(test), rtol=1e-5)
    tr = trajectories(det, test)
    np.testing.assert_allclose(tr.final, final, rtol=1e-5)
    np.testing.assert_allclose(tr.live, live, rtol=1e-5, equal_nan=True)
    for row, n in zip(live, test.mask.sum(axis=1)):
        assert (np.diff(row[:n]) >= -1e-9).all()  # the prefix distance never falls


def test_flow_stream_is_the_whole_cycle_network_after_its_look_ahead(make_episodes) -> None:
    train = make_episodes(n_normal=16, n_anomalous=0, n_steps=80, n_signals=6, seed=1)
    test = make_episodes(n_normal=2, n_anomalous=2, n_steps=80, n_signals=6, seed=2, ragged=True)
    det = MVTFlowDetector(**FLOW).fit(train)
    sc = stream_scorer(det)
    assert sc.delay == 2 * 2 * 12  # 2 blocks x 2 subnets x kernel 13 / dilation 2 looks 12 ahead
    live, final = _stream(det, test)
    np.testing.assert_allclose(final, det.score(test), rtol=1e-4, atol=1e-4)
    sc.reset()
    n = int(test.mask[0].sum())
    for t in range(n):
        sc.push(test.x[0, t])
        assert len(sc.steps) == max(0, t + 1 - sc.delay)  # each step is final `delay` rows later
    sc.finish()
    np.testing.assert_allclose(sc.steps, det.score_timesteps(test[[0]])[0, :n], rtol=1e-4, atol=1e-4)
    tr = trajectories(det, test)
    np.testing.assert_allclose(tr.live, live, rtol=1e-4, atol=1e-4, equal_nan=True)
    assert np.isnan(live[:, : sc.delay]).all() and np.isfinite(live[:, sc.delay]).all()


def test_detectors_without_an_exact_stream_say_so(make_episodes) -> None:
    det = PCADetector(n_components=2).fit(make_episodes(n_normal=6, n_anomalous=0, n_steps=16, n_signals=3))
    with pytest.raises(ConfigError, match="no exact online"):
        stream_scorer(det)


def test_online_alarms_keep_the_rate_and_fire_after_the_onset(make_episodes) -> None:
    """Over 30 seeds, online alarms on fresh normals stay at alpha (+ 0.05 slack: 30 seeds x 100
    test normals, per-seed rate ~ Beta(k, n + 1 - k) with n = 42 conformal cycles), and the
    clear synthetic anomalies are caught online, after their onset."""
    alpha, rates = 0.1, []
    for seed in range(30):
        ep = make_episodes(n_normal=20 + 60 + 100, n_anomalous=0, n_steps=32, n_signals=4, seed=500 + seed, ragged=True)
        det = NearestNeighborDetector().fit(ep[np.arange(20)])
        online = fit_online_threshold(trajectories(det, ep[np.arange(20, 80)]), alpha, delay=0, hz=100.0, seed=seed)
        assert online.n_conformal == 42
        rates.append(float((online.alarm_step(trajectories(det, ep[np.arange(80, 180)])) >= 0).mean()))
    assert np.mean(rates) <= alpha + 0.05, np.mean(rates)
    assert np.mean(rates) >= alpha - 0.07, np.mean(rates)

    ep = make_episodes(n_normal=80, n_anomalous=12, n_steps=32, n_signals=4, seed=9, magnitude=8.0)
    det = NearestNeighborDetector().fit(ep[np.arange(20)])
    cal = calibrate(det, 0.1, normals=ep[np.arange(20, 80)])
    online = OnlineThreshold.from_json(cal.calibration.online)
    anomalies = ep[np.arange(80, 92)]
    times = detection_times(online, trajectories(det, anomalies), anomalies.onset, det.score(anomalies), cal.calibration.threshold)
    assert times.online_alarm.mean() >= 0.9 and times.whole_alarm.mean() >= 0.9
    # a causal score alarms on the anomaly once it has started; an alarm before the onset is a
    # false alarm on the cycle's normal prefix, which alpha = 0.1 allows now and then
    delays = times.delay_s[times.online_alarm]
    assert (delays >= 0).mean() >= 0.8 and 0.0 <= np.median(delays) <= 0.05
