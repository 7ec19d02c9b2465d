"""Alarm thresholds at a chosen false-alarm rate, from normal cycles only (split conformal).

A detector's score has no natural unit, so a cell engineer cannot pick a threshold by eye, and
anomalies to tune it on are what the cell does not have. Split conformal prediction needs only
normal cycles the model has not been trained on: with ``n`` calibration scores and a target
false-alarm rate ``alpha``, the threshold is the ``k``-th smallest calibration score with

    k = ceil((n + 1) * (1 - alpha))

and a cycle alarms when its score is strictly above it. If the calibration cycles and a new
normal cycle are exchangeable (drawn alike from the same cell state), the new cycle's score is
equally likely to take any rank among the ``n + 1``, so ``P(alarm) <= 1 - k / (n + 1) <= alpha``
(over the draw of the calibration set and the new cycle), for any detector and any ``n``. The
guarantee needs ``k <= n``, i.e. ``n >= 1 / alpha - 1`` cycles (99 for 1 %, 19 for 5 %); with
fewer, no finite threshold keeps it and ``ConfigError`` says how many are needed.

What breaks exchangeability breaks the guarantee: calibrating on the training cycles themselves
(a fitted model scores them too low: 1-NN gives them 0), or a cell that has drifted since the
calibration (a new day, a new sensor zero). ``holdout_calibrate`` therefore refits the detector
on the rest of the training normals and calibrates on the held-out ones; ``deploy.drift`` handles
a new recording session.

``calibration.json`` (in the model folder, written atomically)::

    {"format": "vorausad-calibration", "version": 1, "alpha": 0.01, "threshold": 12.3,
     "n_calibration": 190, "k": 189, "scores": [...sorted...], "source": {...},
     "online": {...} or null, "recalibrated": {...} or absent}
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vorausad._io import atomic_write_text
from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError, ModelFileError
from vorausad.models.base import CALIBRATION_FILE, Detector

CALIBRATION_FORMAT = "vorausad-calibration"
CALIBRATION_VERSION = 1


def check_alpha(alpha: float) -> float:
    """``alpha`` as a float in (0, 1), else ``ConfigError``."""
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ConfigError(f"the false-alarm rate must be a number in (0, 1), got {alpha!r}") from None
    if not 0.0 < a < 1.0:
        raise ConfigError(f"the false-alarm rate must lie in (0, 1), got {alpha}")
    return a


def conformal_rank(n: int, alpha: float) -> int:
    """``k = ceil((n + 1)(1 - alpha))``: the rank (1-based) of the calibration score used as threshold.

    ``ConfigError`` when ``k > n`` (too few calibration cycles for this ``alpha``).
    """
    a = check_alpha(alpha)
    # the small epsilon keeps e.g. (99 + 1) * 0.99 = 99.00000000000001 from rounding up to 100
    k = int(math.ceil((n + 1) * (1.0 - a) - 1e-9))
    if k > n:
        need = int(math.ceil((1.0 - a) / a - 1e-9))
        raise ConfigError(f"a false-alarm rate of {a:g} needs at least {need} calibration cycles, got {n}")
    return max(k, 1)


def conformal_threshold(scores: np.ndarray, alpha: float) -> float:
    """The split-conformal threshold of calibration ``scores`` (n,): their k-th smallest value.

    A new exchangeable normal score exceeds it with probability at most ``alpha``.
    """
    s = np.asarray(scores, dtype=np.float64).ravel()
    if s.size == 0:
        raise DataError("no calibration scores")
    if not np.isfinite(s).all():
        raise DataError(f"{int((~np.isfinite(s)).sum())} calibration scores are NaN or infinite")
    k = conformal_rank(s.size, alpha)
    return float(np.partition(s, k - 1)[k - 1])


@dataclass
class Calibration:
    """A calibrated whole-cycle threshold (and optionally the online one) of one model.

    Attributes:
        alpha: the target false-alarm rate per normal cycle.
        threshold: alarm when the cycle's score is strictly above it.
        scores: (n,) sorted calibration scores (kept so that a new alpha needs no rescoring).
        source: where the calibration cycles came from (file, holdout fraction, seed, ...).
        online: ``deploy.online.OnlineThreshold.to_json()`` or None.
        recalibrated: set by ``deploy.drift`` (the session's cycles used, the offsets), else None.
    """

    alpha: float
    threshold: float
    scores: np.ndarray
    source: dict[str, Any] = field(default_factory=dict)
    online: dict[str, Any] | None = None
    recalibrated: dict[str, Any] | None = None

    @property
    def n_calibration(self) -> int:
        return int(self.scores.size)

    @classmethod
    def from_scores(cls, scores: np.ndarray, alpha: float, source: dict[str, Any] | None = None) -> Calibration:
        """The conformal threshold of ``scores`` at ``alpha``."""
        s = np.sort(np.asarray(scores, dtype=np.float64).ravel())
        return cls(alpha=check_alpha(alpha), threshold=conformal_threshold(s, alpha), scores=s, source=dict(source or {}))

    def to_json(self) -> dict[str, Any]:
        out = {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "alpha": self.alpha,
            "threshold": self.threshold,
            "n_calibration": self.n_calibration,
            "k": conformal_rank(self.n_calibration, self.alpha),
            "scores": self.scores.tolist(),
            "source": self.source,
            "online": self.online,
        }
        if self.recalibrated is not None:
            out["recalibrated"] = self.recalibrated
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Calibration:
        if not isinstance(obj, dict) or obj.get("format") != CALIBRATION_FORMAT:
            raise ValueError("not a vorausad calibration")
        if obj.get("version") != CALIBRATION_VERSION:
            raise ValueError(f"calibration version {obj.get('version')}; this vorausad reads {CALIBRATION_VERSION}")
        return cls(
            alpha=float(obj["alpha"]),
            threshold=float(obj["threshold"]),
            scores=np.asarray(obj["scores"], dtype=np.float64),
            source=dict(obj.get("source", {})),
            online=obj.get("online"),
            recalibrated=obj.get("recalibrated"),
        )


def save_calibration(calibration: Calibration, model_dir: str | os.PathLike[str]) -> Path:
    """Write ``calibration.json`` into the model folder atomically; returns its path."""
    folder = Path(model_dir)
    if not folder.is_dir():
        raise ModelFileError(f"model folder not found: {folder}")
    return atomic_write_text(folder / CALIBRATION_FILE, json.dumps(calibration.to_json(), indent=1))


def load_calibration(model_dir: str | os.PathLike[str]) -> Calibration | None:
    """The ``Calibration`` stored in a model folder, or None where it has none."""
    path = Path(model_dir) / CALIBRATION_FILE
    if not path.is_file():
        return None
    try:
        return Calibration.from_json(json.loads(path.read_text()))
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path} is corrupt: {exc}") from None


def apply(detector: Detector, calibration: Calibration) -> Detector:
    """Set ``detector.threshold_`` / ``alpha_`` from ``calibration`` (what ``Detector.load`` does); returns it."""
    detector.threshold_ = calibration.threshold
    detector.alpha_ = calibration.alpha
    return detector


def holdout_split(n: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(fit indices, calibration indices) of ``n`` training cycles; a seeded random ``fraction`` is held out."""
    if not 0.0 < float(fraction) < 1.0:
        raise ConfigError(f"the held-out fraction must lie in (0, 1), got {fraction}")
    n_cal = int(round(n * float(fraction)))
    if n_cal < 1 or n - n_cal < 2:
        raise DataError(f"cannot hold out {fraction:g} of {n} training cycles and still fit on at least 2")
    perm = np.random.default_rng(int(seed)).permutation(n)
    return np.sort(perm[n_cal:]), np.sort(perm[:n_cal])


def holdout_calibrate(
    detector: Detector, train: Episodes, alpha: float, *, fraction: float = 0.2, seed: int = 0
) -> tuple[Detector, Calibration, Episodes]:
    """Refit a fresh copy of ``detector`` (same hyperparameters) on ``1 - fraction`` of ``train``
    and calibrate it on the held-out normals.

    Returns (the refitted detector with ``threshold_`` set, the calibration, the held-out
    cycles, e.g. for ``deploy.online``). The check that the held-out set is large enough for
    ``alpha`` comes before the (possibly long) refit.
    """
    alpha = check_alpha(alpha)
    fit_idx, cal_idx = holdout_split(len(train), fraction, seed)
    conformal_rank(len(cal_idx), alpha)
    fresh = type(detector)(**detector.get_params())
    fresh.fit(train[fit_idx])
    held = train[cal_idx]
    cal = Calibration.from_scores(
        fresh.score(held), alpha,
        {"kind": "holdout", "fraction": float(fraction), "seed": int(seed), "n_fit": len(fit_idx)},
    )
    return apply(fresh, cal), cal, held


def normals_calibrate(detector: Detector, normals: Episodes, alpha: float, source: dict[str, Any] | None = None) -> Calibration:
    """Calibrate ``detector`` (unchanged) on the normal cycles of ``normals`` (anomalies are ignored)."""
    alpha = check_alpha(alpha)
    cycles = normals[normals.normal]
    if len(cycles) == 0:
        raise DataError("the calibration data holds no normal cycles")
    conformal_rank(len(cycles), alpha)
    cal = Calibration.from_scores(detector.score(cycles), alpha, {"kind": "normals", **(source or {})})
    apply(detector, cal)
    return cal


def false_alarm_rate(scores: np.ndarray, threshold: float) -> float:
    """Share of ``scores`` strictly above ``threshold`` (the alarm rule)."""
    s = np.asarray(scores, dtype=np.float64)
    return float((s > threshold).mean()) if s.size else float("nan")
