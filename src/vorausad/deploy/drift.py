"""Recalibration for a new recording session from its first few normal cycles.

A calibrated threshold holds for normals like the calibration ones; a cell that was powered on
again (new sensor zeros, new current offsets) or runs at another temperature is not like them,
and a 1 % threshold can flag most of its normal cycles. Two corrections, from the first ``k``
cycles of the new session, which the engineer confirms as normal:

* ``offsets``: the per-signal mean of those cycles' standardised rows is the session's offset
  from the training data (whose standardised rows have mean 0 by construction); subtracting it
  moves a zero error or a current offset back. In the model folder it becomes a shifted scaler
  mean (``scaler.mean + offset * scaler.std``), so every later command uses it.
* ``shift``: the threshold moves by the median score of those cycles minus the median
  calibration score (a location shift of the normal score distribution); the online threshold
  moves at every elapsed time ``t`` by the median of those cycles' online scores at ``t`` minus
  its ``mu(t)`` (a drift need not move the online score alike at rest and in motion).

The offsets assume the session differs by constant offsets; MVT-Flow, whose likelihood rests
on exact values at rest (zero velocities, quantised levels), scores offset-corrected cycles far
*worse* (on the simulated set its NLL rose by about 230 nats), so ``vorausad calibrate
--session`` shifts only the threshold unless ``--offsets`` is given. Neither is a conformal
guarantee (``k`` is far below the ``1 / alpha`` cycles it would need); the
false-alarm rates they give after ``k`` cycles are measured on the simulator's sessions by
``benchmarks/drift_recalibration.py``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from vorausad.data.episodes import Episodes, Scaler
from vorausad.deploy.conformal import Calibration
from vorausad.deploy.online import OnlineThreshold
from vorausad.deploy.streaming import trajectories
from vorausad.errors import DataError
from vorausad.models.base import Detector


@dataclass(frozen=True)
class Recalibration:
    """What ``recalibrate`` found in a session's first cycles.

    Attributes:
        k: cycles used. offset: (S,) per-signal offset in standardised units (zeros without
        ``offsets``). threshold: the new threshold. shift: new minus old threshold.
        online_shift: (T,) shift of the online threshold per elapsed step (None without an
        online calibration or without ``shift``).
    """

    k: int
    offset: np.ndarray
    threshold: float
    shift: float
    online_shift: np.ndarray | None = None


def session_offset(first: Episodes) -> np.ndarray:
    """(S,) mean of the real standardised rows of ``first`` per signal."""
    if len(first) == 0 or not first.mask.any():
        raise DataError("recalibration needs at least one cycle with real rows")
    rows = first.x[first.mask]  # (rows, S)
    return rows.mean(axis=0, dtype=np.float64)


def remove_offset(episodes: Episodes, offset: np.ndarray) -> Episodes:
    """``episodes`` with ``offset`` (S,) subtracted from the real rows (padding stays 0)."""
    x = episodes.x - offset.astype(np.float32)[None, None, :]
    x[~episodes.mask] = 0.0
    return replace(episodes, x=np.ascontiguousarray(x, dtype=np.float32))


def recalibrate(detector: Detector, calibration: Calibration, first: Episodes, *, offsets: bool = True,
                shift: bool = True) -> Recalibration:
    """The session corrections from its first cycles ``first`` (normal, in recording order)."""
    k = len(first)
    if k == 0:
        raise DataError("recalibration needs at least one normal cycle of the new session")
    if first.anomaly.any():
        raise DataError("the cycles used for recalibration must be normal")
    offset = session_offset(first) if offsets else np.zeros(first.n_signals)
    scored = remove_offset(first, offset) if offsets else first
    delta = float(np.median(detector.score(scored)) - np.median(calibration.scores)) if shift else 0.0
    online_shift = None
    if shift and calibration.online is not None:
        online_shift = _online_shift(detector, OnlineThreshold.from_json(calibration.online), scored, delta)
    return Recalibration(k, offset, calibration.threshold + delta, delta, online_shift)


def _online_shift(detector: Detector, online: OnlineThreshold, first: Episodes, fallback: float) -> np.ndarray:
    """(T,) median over ``first`` of (online score at t - mu(t)); ``fallback`` where undefined."""
    tr = trajectories(detector, first)
    t = np.arange(tr.live.shape[1])[None, :]
    traj = np.where(t >= tr.lengths[:, None], tr.final[:, None], tr.live)
    n = min(traj.shape[1], online.n_steps)
    full = np.full(online.n_steps, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps (the look-ahead)
        full[:n] = np.nanmedian(traj[:, :n] - online.mu[:n], axis=0)
    full[n:] = full[n - 1] if n else fallback
    return np.where(np.isfinite(full), full, fallback)


def shifted_scaler(scaler: Scaler, offset: np.ndarray) -> Scaler:
    """The scaler that standardises a session's raw rows with its offset removed."""
    return Scaler(mean=scaler.mean + offset * scaler.std, std=scaler.std.copy(), signal_names=scaler.signal_names)


def apply_recalibration(calibration: Calibration, rec: Recalibration, source: dict[str, object] | None = None) -> Calibration:
    """A copy of ``calibration`` with the new threshold and a record of the recalibration.

    The online threshold (if any) moves by ``rec.online_shift`` (or by ``rec.shift`` where that
    is missing).
    """
    online = None
    if calibration.online is not None:
        online = dict(calibration.online)
        per_t = rec.online_shift if rec.online_shift is not None else np.full(len(online["mu"]), rec.shift)
        online["mu"] = [None if v is None else float(v) + float(d) for v, d in zip(online["mu"], per_t)]
    record = {"k": rec.k, "shift": rec.shift, "threshold_before": calibration.threshold,
              "offset": rec.offset.tolist(), **(source or {})}
    return Calibration(calibration.alpha, rec.threshold, calibration.scores + rec.shift, dict(calibration.source), online, record)
