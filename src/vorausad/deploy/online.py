"""A threshold per elapsed time that keeps the whole-cycle false-alarm rate of online alarms at alpha.

The online score ``s(t)`` of a cycle (``deploy.streaming``) moves with the phase of the cycle
(the flow's NLL is low at rest and high in motion; the prefix 1-NN distance grows), so one fixed
level would either alarm late or alarm on every normal motion. Here the level follows the
normal cycles: ``h(t) = mu(t) + q * sigma(t)``, where ``mu`` and ``sigma`` are the mean and
standard deviation of normal online scores at elapsed step ``t`` and ``q`` is set by split
conformal prediction on the *largest standardised excursion* of each normal cycle,

    r(c) = max_t (s_c(t) - mu(t)) / sigma(t),

so an online alarm (``s(t) > h(t)`` at any ``t`` of the cycle, its end included) happens exactly
when ``r(c) > q``, and ``P(alarm on a normal cycle) <= alpha`` as for the whole-cycle threshold.
To keep the calibration cycles exchangeable with a new one, ``mu`` / ``sigma`` come from one
seeded part of the calibration cycles (``shape_fraction``) and ``q`` from the rest.

``s(t)`` after a cycle's end is its whole-cycle score (the stream is flushed), so ``r`` also
looks at the end of the cycle. ``sigma`` is floored at 5 % of its median over time, so that a
phase where all normal cycles agree (the first steps of the prefix distance) cannot alarm on
rounding. Steps where no normal cycle has a score yet (the flow's look-ahead) have no threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vorausad.deploy.conformal import check_alpha, conformal_rank, conformal_threshold
from vorausad.deploy.streaming import Trajectories
from vorausad.errors import DataError

_SIGMA_FLOOR = 0.05


def _none_nan(values: np.ndarray) -> list[float | None]:
    return [None if not math.isfinite(v) else float(v) for v in values]


def _nan_none(values: list[float | None]) -> np.ndarray:
    return np.array([math.nan if v is None else float(v) for v in values], dtype=np.float64)


@dataclass
class OnlineThreshold:
    """Per-elapsed-step threshold ``h(t) = mu(t) + q * sigma(t)`` of one model.

    Attributes:
        alpha: target false-alarm rate per normal cycle.
        mu, sigma: (T,) mean / floored std of normal online scores after ``t + 1`` rows (NaN
            where there is none).
        q: the conformal quantile of the standardised maxima.
        delay: rows a step's score waits for (the scorer's look-ahead).
        hz: rows per second (the model's rate).
        n_shape, n_conformal: calibration cycles used for ``mu``/``sigma`` and for ``q``.
    """

    alpha: float
    mu: np.ndarray
    sigma: np.ndarray
    q: float
    delay: int
    hz: float
    n_shape: int
    n_conformal: int

    @property
    def n_steps(self) -> int:
        return int(self.mu.size)

    def level(self) -> np.ndarray:
        """(T,) the threshold ``h(t)`` (NaN where there is none)."""
        return self.mu + self.q * self.sigma

    def _z(self, live: np.ndarray) -> np.ndarray:
        t = min(live.shape[1], self.n_steps)
        z = (live[:, :t] - self.mu[:t]) / self.sigma[:t]
        return np.where(np.isfinite(z), z, -np.inf)

    def end_level(self, lengths: np.ndarray) -> np.ndarray:
        """(N,) ``min_{t >= length - 1} h(t)``: the level a finished cycle's final score is held to."""
        level = np.where(np.isfinite(self.level()), self.level(), np.inf)
        suffix_min = np.minimum.accumulate(level[::-1])[::-1]
        return suffix_min[np.clip(np.asarray(lengths) - 1, 0, self.n_steps - 1)]

    def excursion(self, tr: Trajectories) -> np.ndarray:
        """(N,) ``r(c)``: the largest standardised online score of each cycle, its end included."""
        live = self._z(np.atleast_2d(tr.live)).max(axis=1)
        zf = (tr.final[:, None] - self.mu[None, :]) / self.sigma[None, :]
        after = np.arange(self.n_steps)[None, :] >= (np.asarray(tr.lengths)[:, None] - 1)
        zf = np.where(after & np.isfinite(zf), zf, -np.inf).max(axis=1)
        return np.maximum(live, zf)

    def alarm_step(self, tr: Trajectories) -> np.ndarray:
        """(N,) first elapsed step ``t`` (0-based: after ``t + 1`` rows) where the cycle alarms
        online; ``length - 1`` where only its final score alarms; -1 for no alarm."""
        live = np.atleast_2d(tr.live)
        t = min(live.shape[1], self.n_steps)
        hit = live[:, :t] > self.level()[:t]  # NaN compares False
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        at_end = tr.final > self.end_level(tr.lengths)
        return np.where(first >= 0, first, np.where(at_end, np.asarray(tr.lengths) - 1, -1))

    def alarm_at_end(self, final: float, length: int) -> bool:
        """Whether a finished cycle of ``length`` rows alarms by its whole-cycle score ``final``
        (it stands for the online score from its last row on; ``excursion`` looks there too)."""
        return bool(math.isfinite(final) and final > float(self.end_level(np.array([length]))[0]))

    def threshold_at(self, step: int) -> float:
        """``h`` after ``step + 1`` rows; past the calibrated length, the last value."""
        i = min(max(int(step), 0), self.n_steps - 1)
        return float(self.level()[i])

    def to_json(self) -> dict[str, Any]:
        return {
            "alpha": self.alpha, "q": self.q, "delay": self.delay, "hz": self.hz,
            "n_shape": self.n_shape, "n_conformal": self.n_conformal,
            "mu": _none_nan(self.mu), "sigma": _none_nan(self.sigma),
        }

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> OnlineThreshold:
        return cls(
            alpha=float(obj["alpha"]), mu=_nan_none(obj["mu"]), sigma=_nan_none(obj["sigma"]), q=float(obj["q"]),
            delay=int(obj["delay"]), hz=float(obj["hz"]), n_shape=int(obj["n_shape"]), n_conformal=int(obj["n_conformal"]),
        )


def fit_shape(tr: Trajectories) -> tuple[np.ndarray, np.ndarray]:
    """(mu, sigma) per elapsed step of normal online scores; sigma floored (module docstring).

    After a cycle's end its final score stands for its online score (as in ``excursion``).
    """
    t = np.arange(tr.live.shape[1])[None, :]
    traj = np.where(t >= np.asarray(tr.lengths)[:, None], tr.final[:, None], tr.live)
    finite = np.isfinite(traj)
    count = finite.sum(axis=0)
    filled = np.where(finite, traj, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = filled.sum(axis=0) / count
        var = (np.where(finite, traj - mu, 0.0) ** 2).sum(axis=0) / np.maximum(count - 1, 1)
    sigma = np.sqrt(var)
    ok = count > 0
    positive = sigma[ok & (sigma > 0)]
    floor = _SIGMA_FLOOR * float(np.median(positive)) if positive.size else 1.0
    sigma = np.where(ok, np.maximum(sigma, max(floor, 1e-12)), np.nan)
    mu = np.where(ok, mu, np.nan)
    return mu, sigma


def fit_online_threshold(traj: Trajectories, alpha: float, *, delay: int, hz: float, shape_fraction: float = 0.3,
                         seed: int = 0) -> OnlineThreshold:
    """Calibrate ``OnlineThreshold`` on the online scores of normal calibration cycles."""
    alpha = check_alpha(alpha)
    n = len(traj)
    n_shape = int(round(n * float(shape_fraction)))
    if n_shape < 2 or n - n_shape < 1:
        raise DataError(f"online calibration needs more cycles: {n} cycles, {n_shape} of them for the shape")
    conformal_rank(n - n_shape, alpha)
    perm = np.random.default_rng(int(seed)).permutation(n)
    mu, sigma = fit_shape(traj[perm[:n_shape]])
    online = OnlineThreshold(alpha, mu, sigma, math.nan, int(delay), float(hz), n_shape, n - n_shape)
    r = online.excursion(traj[perm[n_shape:]])
    if not np.isfinite(r).all():
        raise DataError("some calibration cycles have no online score at any step")
    online.q = conformal_threshold(r, alpha)
    return online


@dataclass
class DetectionTimes:
    """Online alarms of labelled cycles against their ground-truth onsets.

    Attributes:
        alarm_s: (N,) elapsed seconds of the first online alarm (NaN: none).
        delay_s: (N,) alarm time minus onset (NaN: no alarm or no onset); negative = before onset.
        online_alarm: (N,) bool, the cycle alarmed online. whole_alarm: (N,) bool at its end.
    """

    alarm_s: np.ndarray
    delay_s: np.ndarray
    online_alarm: np.ndarray
    whole_alarm: np.ndarray


def detection_times(online: OnlineThreshold, traj: Trajectories, onset: np.ndarray | None,
                    whole_scores: np.ndarray, whole_threshold: float) -> DetectionTimes:
    """Time to detect per cycle: the first online alarm (elapsed time) against ``onset`` (s)."""
    step = online.alarm_step(traj)
    alarm_s = np.where(step >= 0, (step + 1) / online.hz, np.nan)
    onset = np.full(len(step), np.nan) if onset is None else np.asarray(onset, dtype=np.float64)
    return DetectionTimes(alarm_s, alarm_s - onset, step >= 0, np.asarray(whole_scores) > whole_threshold)
