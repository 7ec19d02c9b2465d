"""Split-conformal thresholds: the finite-sample guarantee, the rank, storage, predict."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vorausad.deploy.conformal import (
    Calibration,
    conformal_rank,
    conformal_threshold,
    false_alarm_rate,
    holdout_calibrate,
    load_calibration,
    save_calibration,
)
from vorausad.errors import ConfigError, ModelFileError
from vorausad.models.base import Detector
from vorausad.models.pca import PCADetector


def test_rank_is_the_finite_sample_corrected_quantile() -> None:
    assert conformal_rank(99, 0.01) == 99  # ceil(100 * 0.99)
    assert conformal_rank(19, 0.05) == 19
    assert conformal_rank(100, 0.05) == 96  # ceil(101 * 0.95) = ceil(95.95)
    with pytest.raises(ConfigError, match="at least 99 calibration cycles"):
        conformal_rank(98, 0.01)
    assert conformal_threshold(np.arange(1.0, 101.0), 0.05) == 96.0


def test_guarantee_over_seeds_on_normal_cycles(make_episodes) -> None:
    """Over 120 seeds (fresh training, calibration and test normals each), the mean false-alarm
    rate on fresh normals stays <= alpha + 0.02 and is not trivially small.

    With n = 39 calibration cycles and alpha = 0.1 the rank is k = 36, so the expected rate is
    exactly 1 - 36/40 = 0.1 for continuous scores; per seed the rate is Beta(4, 36) distributed
    (std 0.047) plus binomial noise over 150 test cycles, so the mean over 120 seeds has a std of
    about 0.0045: the slack of 0.02 is > 4 of them, and the lower bound 0.06 likewise.
    """
    alpha, rates = 0.1, []
    for seed in range(120):
        ep = make_episodes(n_normal=20 + 39 + 150, n_anomalous=0, n_steps=24, n_signals=4, seed=1000 + seed)
        det = PCADetector(n_components=3).fit(ep[np.arange(20)])
        cal = Calibration.from_scores(det.score(ep[np.arange(20, 59)]), alpha)
        rates.append(false_alarm_rate(det.score(ep[np.arange(59, 209)]), cal.threshold))
    mean = float(np.mean(rates))
    assert mean <= alpha + 0.02, mean
    assert mean >= alpha - 0.04, mean


def test_holdout_refits_on_the_rest_and_stores(make_episodes, tmp_path) -> None:
    ep = make_episodes(n_normal=60, n_anomalous=0, n_steps=24, n_signals=4, seed=3)
    det = PCADetector(n_components=3).fit(ep)
    fresh, cal, held = holdout_calibrate(det, ep, 0.05, fraction=0.4, seed=1)
    assert fresh is not det and len(held) == 24 and cal.n_calibration == 24
    assert cal.source["n_fit"] == 36
    # held-out cycles are scored by a model that never saw them: a 1-NN refit would give 0 otherwise
    np.testing.assert_allclose(np.sort(fresh.score(held)), cal.scores)
    folder = fresh.save(tmp_path / "m")
    save_calibration(cal, folder)
    back = load_calibration(folder)
    assert back is not None and back.threshold == cal.threshold and back.alpha == 0.05
    loaded = Detector.load(folder)
    assert loaded.threshold_ == cal.threshold
    assert (loaded.predict(held) == (fresh.score(held) > cal.threshold)).all()


def test_predict_needs_a_calibration_and_too_few_cycles_fail_early(make_episodes) -> None:
    ep = make_episodes(n_normal=30, n_anomalous=0, n_steps=24, n_signals=4, seed=4)
    det = PCADetector(n_components=3).fit(ep)
    with pytest.raises(ModelFileError, match="calibrate"):
        det.predict(ep)
    with pytest.raises(ConfigError, match="at least 99"):
        holdout_calibrate(det, ep, 0.01, fraction=0.5)
    assert math.isfinite(conformal_threshold(det.score(ep), 0.05))
