"""One call that calibrates a model for deployment: whole-cycle threshold and, where the
detector streams (1-NN, MVT-Flow), the online threshold per elapsed time.

Two sources of calibration cycles (``deploy.conformal`` says why they must be unseen normals):

* ``train``: the training normals the model was fitted on. A seeded ``fraction`` is held out,
  a fresh detector with the same hyperparameters is fitted on the rest and replaces the model
  (for MVT-Flow that is a full retraining);
* ``normals``: a separate set of normal cycles (anomalous ones in it are ignored); the model is
  kept as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.deploy.conformal import Calibration, holdout_calibrate, normals_calibrate
from vorausad.deploy.online import OnlineThreshold, fit_online_threshold
from vorausad.deploy.streaming import stream_scorer, trajectories
from vorausad.errors import ConfigError
from vorausad.models.base import Detector


@dataclass
class Calibrated:
    """The result of ``calibrate``: the detector (refitted in the ``train`` mode), its calibration,
    and whether the detector was refitted (then the model folder must be rewritten)."""

    detector: Detector
    calibration: Calibration
    refitted: bool


def concat(a: Episodes, b: Episodes) -> Episodes:
    """The cycles of ``a`` then ``b`` (same signals, rate and padded length)."""
    if a.signal_names != b.signal_names or a.n_steps != b.n_steps:
        raise ValueError("episodes differ in signals or length")

    def cat(x: np.ndarray | None, y: np.ndarray | None, n: int, m: int) -> np.ndarray | None:
        if x is None and y is None:
            return None
        x = np.full(n, np.nan) if x is None else x
        y = np.full(m, np.nan) if y is None else y
        return np.concatenate([x, y])

    return replace(
        a, x=np.concatenate([a.x, b.x]), mask=np.concatenate([a.mask, b.mask]), anomaly=np.concatenate([a.anomaly, b.anomaly]),
        category=np.concatenate([a.category, b.category]), variant=np.concatenate([a.variant, b.variant]),
        sample_id=np.concatenate([a.sample_id, b.sample_id]), onset=cat(a.onset, b.onset, len(a), len(b)),
        end=cat(a.end, b.end, len(a), len(b)), category_names={**a.category_names, **b.category_names},
    )


def has_online(detector: Detector) -> bool:
    """Whether ``detector`` has an exact streaming score (``deploy.streaming``)."""
    try:
        stream_scorer(detector)
    except ConfigError:
        return False
    return True


def calibrate(detector: Detector, alpha: float, *, train: Episodes | None = None, normals: Episodes | None = None,
              fraction: float = 0.2, seed: int = 0, online: bool = True, source: dict[str, Any] | None = None) -> Calibrated:
    """Calibrate ``detector`` at false-alarm rate ``alpha`` on ``train`` (held out) or ``normals``.

    ``online``: also the per-elapsed-time threshold where the detector streams (skipped silently
    for the others; ``calibration.online`` is then None).
    """
    if (train is None) == (normals is None):
        raise ConfigError("calibrate on either the training normals or a set of normal cycles")
    if train is not None:
        det, cal, held = holdout_calibrate(detector, train, alpha, fraction=fraction, seed=seed)
        refitted = True
    else:
        assert normals is not None
        det = detector
        held = normals[normals.normal]
        cal = normals_calibrate(det, normals, alpha, source)
        refitted = False
    if source:
        cal.source.update(source)
    if online and has_online(det):
        cal.online = online_threshold(det, held, alpha, seed=seed).to_json()
    return Calibrated(det, cal, refitted)


def online_threshold(detector: Detector, normals: Episodes, alpha: float, *, seed: int = 0) -> OnlineThreshold:
    """The per-elapsed-time threshold of a streaming detector on normal calibration cycles."""
    scorer = stream_scorer(detector)
    return fit_online_threshold(trajectories(detector, normals), alpha, delay=scorer.delay, hz=float(detector.hz_), seed=seed)
