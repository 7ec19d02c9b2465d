"""Trivial-statistics audit: how far does one simple per-cycle statistic get on a dataset?

A benchmark on which a one-line statistic rivals the methods measures the data, not the methods.
This audit scores every test cycle of an official-layout file with detectors that need no model:

- ``cycle length``: |z| of the number of rows against the training normals.
- ``signal means``, ``signal stds``, ``means + stds``, ``mins + maxs``, ``zero fractions``:
  per signal one statistic over the whole cycle (mean, std, min / max, fraction of exact zeros),
  z-scored with the mean and std of that statistic over the training normals, score = max |z|
  over the signals (signals constant over the training normals are left out).
- the published 108-feature detectors of a real-file analysis (litianke1994-droid /
  robot-anomaly-detection, docs/technical_report.md): per cycle six statistics (mean, std, min,
  max, RMS, 95 % quantile of |x|) of 18 channels (``motor_iq_i``, ``joint_velocity_i``,
  ``torque_sensor_a_i``); fitted on 570 training normals, a 5 % threshold at the 95 % quantile
  of the scores of 190 other training normals; ``108-feature max |z|`` (z against the 570) and
  ``108-feature PCA`` (squared reconstruction error of the standardised features with the
  principal components that explain 95 % of their variance). For these two the false-alarm rate
  of the threshold on the test normals is reported per normal setting (PRE_B, BETWEEN_A..C), as
  the analysis did on the real file.

``drift_profile`` shows *where* the test normals drift away from the training normals, on the same
108 features: per normal setting, the median |z| of each channel group's features (the real file:
motor currents 0.69 on held-out PRE_A, 0.97 PRE_B, 1.02 BETWEEN_A, 1.51 BETWEEN_B; joint
velocities 0.61-0.69 in every setting) and the features that carry the PCA detector's residual.
``format_trends`` shows *when*: the max |z| of each normal test setting along its sample ids
(the recording order within a setting) against the real file's, where PRE_B's drift grows along
the ids (rho +0.66) and each BETWEEN recording's falls (rho -0.32 to -0.67).

Every detector is reported with its AUROC per anomaly category against all test normals, the
mean over categories (the paper's protocol) and the pooled AUROC over all test cycles.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vorausad import schema
from vorausad.data._assemble import find_cycles
from vorausad.data.files import open_parquet, require_columns
from vorausad.errors import DataError
from vorausad.evaluate.auroc import per_category_auroc, roc_auc
from vorausad.evaluate.paper import spearman

#: The 18 channels of the published 108-feature analysis.
PUBLISHED_CHANNELS: tuple[str, ...] = schema.axis_signals(("motor_iq",)) + schema.axis_signals(("joint_velocity",)) + schema.axis_signals(("torque_sensor_a",))
#: Cycles the published analysis fitted on / calibrated its threshold on (both PRE_A).
PUBLISHED_FIT, PUBLISHED_CALIBRATION = 570, 190
#: Real-file numbers of that analysis (pooled ROC-AUC; false alarms at the 5 % threshold).
REAL_PUBLISHED: dict[str, dict[str, Any]] = {
    "108-feature max |z|": {"pooled": 0.829, "false_alarms": 0.253, "per_setting": {73: 0.20, 74: 0.11, 75: 0.82, 76: 0.16}},
    "108-feature PCA": {"pooled": 0.877, "false_alarms": 0.272, "per_setting": {73: 0.22, 74: 0.38, 75: 0.66, 76: 0.05}},
}
#: Real-file AUROC per anomaly category (each against all 419 test normals, the paper's protocol)
#: of the published two detectors. Computed from the analysis' per-cycle test scores
#: (reports/test_scores.csv of the same repository, commit 5cfbc83), rounded there to three
#: significant digits: docs/experiments/real-file-published-scores.txt, which also reproduces the
#: published pooled ROC-AUC (0.8295 / 0.8774) and false alarms per setting.
REAL_PER_CATEGORY: dict[str, dict[int, float]] = {
    "108-feature max |z|": {0: 0.856, 1: 0.901, 2: 0.788, 3: 0.629, 4: 0.638, 5: 0.966, 6: 0.784, 7: 0.777, 8: 0.992, 9: 0.475, 10: 0.995, 11: 0.713},
    "108-feature PCA": {0: 0.961, 1: 0.824, 2: 0.824, 3: 0.743, 4: 0.619, 5: 1.0, 6: 0.912, 7: 0.904, 8: 1.0, 9: 0.97, 10: 0.983, 11: 0.728},
}
#: Real-file median of the 108-feature max |z| per setting (0-71 anomalies, 73-76 test normals),
#: from the same per-cycle scores: how strongly each variant of an anomaly moves the published
#: features, in units of the training normals' spread.
REAL_SETTING_MEDIAN_MAX_Z: dict[int, float] = {
    0: 5.89, 1: 5.94, 2: 4.47, 3: 3.03, 4: 3.81, 5: 4.04, 6: 4.56, 7: 40.1, 8: 8.58, 9: 3.85, 10: 4.75, 11: 9.84, 12: 91.7, 13: 20.4,
    14: 4.48, 15: 4.49, 16: 4.01, 17: 4.82, 18: 4.47, 19: 3.86, 20: 3.83, 21: 4.8, 22: 3.97, 23: 28.8, 24: 14.5, 25: 8.21, 26: 7.04,
    27: 10.6, 28: 22.6, 29: 69.0, 30: 31.4, 31: 18.9, 32: 41.6, 33: 4.23, 34: 4.26, 35: 4.77, 36: 6.47, 37: 4.11, 38: 4.62, 39: 3.68,
    40: 3.59, 41: 3.75, 42: 4.54, 43: 3.29, 44: 4.0, 45: 5.58, 46: 4.0, 47: 3.62, 48: 4.1, 49: 6.06, 50: 5.03, 51: 5.75, 52: 6.47,
    53: 3.78, 54: 3.01, 55: 3.4, 56: 4.63, 57: 6.11, 58: 5.74, 59: 7.52, 60: 7.44, 61: 3.46, 62: 18.7, 63: 14.8, 64: 17.8, 65: 13.7,
    66: 11.8, 67: 7.56, 68: 6.54, 69: 10.4, 70: 9.03, 71: 3.38, 73: 3.38, 74: 3.22, 75: 4.85, 76: 3.07,
}
#: Real-file median |z| of the published features per channel group and setting (72 = the 190
#: held-out PRE_A cycles); the analysis gives the velocity features as a range over all settings.
REAL_DRIFT: dict[str, dict[int, float]] = {"motor_iq": {72: 0.69, 73: 0.97, 74: 1.02, 75: 1.51}}
REAL_VELOCITY_DRIFT_RANGE = (0.61, 0.69)
_STATS = ("mean", "std", "min", "max", "rms", "q95")
_GROUPS = ("motor_iq", "joint_velocity", "torque_sensor_a")
_COLUMN_CHUNK = 8


@dataclass(frozen=True)
class SettingTrend:
    """How the 108-feature max |z| of one normal test setting moves along the setting's sample ids
    (which follow the recording order within a setting, in the real file as in the simulated
    one): the median of the first, middle and last third of its cycles (``np.array_split`` of the
    cycles in sample-id order) and the Spearman correlation of the score with the sample id."""

    n: int
    thirds: tuple[float, float, float]
    spearman: float


#: The real file's trends, from the analysis' per-cycle max |z| scores in sample-id order
#: (docs/experiments/real-file-published-scores.txt): PRE_B's drift grows along the campaign while
#: each BETWEEN recording starts drifted and settles, as a recording that begins before the joints
#: have reached their operating temperature would.
REAL_SETTING_TREND: dict[int, SettingTrend] = {
    73: SettingTrend(319, (2.89, 3.40, 3.92), +0.66),
    74: SettingTrend(37, (3.39, 3.25, 3.00), -0.32),
    75: SettingTrend(44, (5.57, 4.57, 4.14), -0.67),
    76: SettingTrend(19, (3.33, 2.98, 2.82), -0.46),
}


def setting_trend(scores: np.ndarray, sample_id: np.ndarray) -> SettingTrend:
    """The ``SettingTrend`` of one setting's cycles. scores, sample_id: (N,), N >= 3, the ids
    distinct. Constant scores have no rank order: their Spearman rho is NaN."""
    scores, sample_id = np.asarray(scores, dtype=np.float64), np.asarray(sample_id)
    if scores.ndim != 1 or scores.shape != sample_id.shape:
        raise DataError(f"scores and sample ids must be (N,) arrays of one length, got {scores.shape} and {sample_id.shape}")
    if len(scores) < 3:
        raise DataError(f"a trend along the sample ids needs at least 3 cycles, got {len(scores)}")
    if len(np.unique(sample_id)) != len(sample_id):
        raise DataError("a trend along the sample ids needs distinct sample ids")
    ordered = scores[np.argsort(sample_id, kind="stable")]
    a, b, c = (float(np.median(part)) for part in np.array_split(ordered, 3))
    rho = float("nan") if np.ptp(ordered) == 0 else spearman(np.arange(len(ordered), dtype=np.float64), ordered)
    return SettingTrend(len(ordered), (a, b, c), rho)


@dataclass(frozen=True)
class CycleStatistics:
    """Per-cycle statistics of every machine signal of a file, in file order of the cycles.

    Attributes:
        sample_id, setting, category: (C,) per-cycle labels. anomaly: (C,) bool.
        length: (C,) rows per cycle. signals: (S,) signal names.
        mean, std, min, max, rms, zeros: (C, S) per-cycle statistics (zeros = fraction of exact 0).
        q95: (C, len(PUBLISHED_CHANNELS)) 95 % quantile of |x| of the published channels.
    """

    sample_id: np.ndarray
    setting: np.ndarray
    category: np.ndarray
    anomaly: np.ndarray
    length: np.ndarray
    signals: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    min: np.ndarray
    max: np.ndarray
    rms: np.ndarray
    zeros: np.ndarray
    q95: np.ndarray

    @property
    def train(self) -> np.ndarray:
        """(C,) bool: the training normals (setting PRE_A)."""
        return self.setting == schema.TRAIN_SETTING

    def column(self, stat: str, name: str) -> np.ndarray:
        """(C,) statistic ``stat`` of signal ``name`` (``q95`` only for the published channels)."""
        if stat == "q95":
            return self.q95[:, PUBLISHED_CHANNELS.index(name)]
        return getattr(self, stat)[:, self.signals.index(name)]


def cycle_statistics(path: str | os.PathLike[str]) -> CycleStatistics:
    """Read an official-layout parquet file column chunk by column chunk into per-cycle statistics."""
    pf = open_parquet(path)
    source = str(path)
    names = list(pf.schema_arrow.names)
    labels = ["sample", "anomaly", "category", "setting"]
    require_columns(names, labels + list(schema.MACHINE_SIGNALS), source=source)
    meta = pf.read(columns=labels)
    sample = meta.column("sample").to_numpy(zero_copy_only=False)
    cyc = find_cycles(sample, {c: meta.column(c).to_numpy(zero_copy_only=False) for c in labels[1:]}, source=source, min_rows=2)
    del meta
    n_cycles, n_sig = len(cyc), len(schema.MACHINE_SIGNALS)
    out = {k: np.empty((n_cycles, n_sig)) for k in ("mean", "std", "min", "max", "rms", "zeros")}
    q95 = np.empty((n_cycles, len(PUBLISHED_CHANNELS)))
    starts, lengths = cyc.start, cyc.length
    signals = schema.MACHINE_SIGNALS
    for lo in range(0, n_sig, _COLUMN_CHUNK):
        chunk = signals[lo : lo + _COLUMN_CHUNK]
        table = pf.read(columns=list(chunk))
        for j, name in enumerate(chunk):
            x = table.column(name).to_numpy().astype(np.float64, copy=False)
            if not np.isfinite(x).all():
                raise DataError(f"{source}: signal '{name}' has NaN or infinite values")
            k = lo + j
            total = np.add.reduceat(x, starts)
            sq = np.add.reduceat(x * x, starts)
            mean = total / lengths
            out["mean"][:, k] = mean
            out["std"][:, k] = np.sqrt(np.maximum(sq / lengths - mean**2, 0.0))
            out["rms"][:, k] = np.sqrt(sq / lengths)
            out["min"][:, k] = np.minimum.reduceat(x, starts)
            out["max"][:, k] = np.maximum.reduceat(x, starts)
            out["zeros"][:, k] = np.add.reduceat((x == 0.0).astype(np.float64), starts) / lengths
            if name in PUBLISHED_CHANNELS:
                a = np.abs(x)
                q95[:, PUBLISHED_CHANNELS.index(name)] = [np.quantile(a[s : s + n], 0.95) for s, n in zip(starts, lengths)]
        del table
    return CycleStatistics(
        sample_id=cyc.sample_id.astype(np.int64),
        setting=cyc.labels["setting"].astype(np.int64),
        category=cyc.labels["category"].astype(np.int64),
        anomaly=cyc.labels["anomaly"].astype(bool),
        length=lengths.astype(np.int64),
        signals=signals,
        q95=q95,
        **out,
    )


def _abs_z(train: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(|z| of ``test`` (M, F'), the (F,) mask of the F' features kept): z standardised with the
    mean / std of ``train`` (N, F); features constant over ``train`` are left out."""
    mu, sd = train.mean(0), train.std(0)
    keep = sd > 1e-12 * np.maximum(1.0, np.abs(mu))
    return np.abs((test[:, keep] - mu[keep]) / sd[keep]), keep


def max_abs_z(train: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Max over features of |z|, z standardised with the mean / std of ``train`` (fit rows, F feats).

    train: (N, F), test: (M, F) -> (M,). Features constant over ``train`` are left out.
    """
    z, keep = _abs_z(train, test)
    if not keep.any():
        return np.zeros(test.shape[0])
    return np.max(z, axis=1)


@dataclass(frozen=True)
class DecidingSignals:
    """Which signal decides a per-signal statistic's max |z| detector, per test group.

    Attributes:
        stat: the statistic (``mean``, ``std``, ``min``, ``max``, ``rms``, ``zeros``).
        groups: group name (``normal`` or an anomaly category's name) -> (its cycles, their median
            max |z|, the most frequent deciding signals with their counts, largest first).
        train_cv: signal -> std / |mean| of the statistic over the training normals, for the
            signals listed in ``groups``.
    """

    stat: str
    groups: dict[str, tuple[int, float, list[tuple[str, int]]]]
    train_cv: dict[str, float]


def deciding_signals(stats: CycleStatistics, stat: str = "std", top: int = 3, also: tuple[str, ...] = ()) -> DecidingSignals:
    """For the single-statistic detector of ``stat`` (max over signals of |z| against the training
    normals, as in ``run_audit``): per test group the ``top`` signals that most often give a
    cycle's maximum, so that a detector which is too strong can be traced to its signals.
    ``train_cv`` covers those signals and the ones named in ``also`` (to compare two files)."""
    unknown = [name for name in also if name not in stats.signals]
    if unknown:
        raise DataError(f"no such signal: {', '.join(unknown)}")
    values = getattr(stats, stat)
    z, keep = _abs_z(values[stats.train], values[~stats.train])
    if not keep.any():
        raise DataError(f"every signal's {stat} is constant over the training normals")
    names = np.asarray(stats.signals)[keep]
    winner = names[z.argmax(1)]
    best = z.max(1)
    category, anomaly = stats.category[~stats.train], stats.anomaly[~stats.train]
    groups: dict[str, tuple[int, float, list[tuple[str, int]]]] = {}
    for label, member in [("normal", ~anomaly)] + [(schema.category_name(c), anomaly & (category == c)) for c in sorted(set(category[anomaly].tolist()))]:
        found, counts = np.unique(winner[member], return_counts=True)
        order = np.argsort(-counts, kind="stable")[:top]
        groups[label] = (int(member.sum()), float(np.median(best[member])), [(str(found[i]), int(counts[i])) for i in order])
    listed = sorted({name for _, _, pairs in groups.values() for name, _ in pairs} | set(also))
    train = values[stats.train]
    cv = {name: float(train[:, stats.signals.index(name)].std() / max(abs(train[:, stats.signals.index(name)].mean()), 1e-12)) for name in listed}
    return DecidingSignals(stat, groups, cv)


def format_deciding(result: DecidingSignals) -> str:
    """The table of ``deciding_signals``: one line per test group, then the training spread."""
    lines = [f"signal {result.stat}s, max |z| detector: which signal decides (test group: cycles, median max |z|, deciding signals)"]
    lines += [f"  {label:28s} {n:4d}  {median:7.1f}  " + ", ".join(f"{name} {count}" for name, count in pairs) for label, (n, median, pairs) in result.groups.items()]
    lines.append(f"their {result.stat} over the training normals, std / |mean|:")
    lines += [f"  {name:28s} {cv:.3f}" for name, cv in result.train_cv.items()]
    return "\n".join(lines)


def pca_residual(train: np.ndarray, test: np.ndarray, variance: float = 0.95) -> np.ndarray:
    """Squared reconstruction error of standardised ``test`` with the components of ``train``
    that explain ``variance`` of its variance (scikit-learn's PCA). (N, F), (M, F) -> (M,)."""
    _, residual, _, _ = _standardised_residuals(train, test, variance)
    return (residual**2).sum(1)


def _standardised_residuals(train: np.ndarray, test: np.ndarray, variance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(z of ``test`` (M, F'), its PCA residual (M, F'), the (F,) mask of the F' features kept,
    the number of components): standardised with ``train``'s mean / std, features constant over
    ``train`` left out."""
    from sklearn.decomposition import PCA

    mu, sd = train.mean(0), train.std(0)
    keep = sd > 1e-12 * np.maximum(1.0, np.abs(mu))
    z_train = (train[:, keep] - mu[keep]) / sd[keep]
    z_test = (test[:, keep] - mu[keep]) / sd[keep]
    pca = PCA(n_components=variance, svd_solver="full").fit(z_train)
    return z_test, z_test - pca.inverse_transform(pca.transform(z_test)), keep, int(pca.n_components_)


def published_features(stats: CycleStatistics) -> np.ndarray:
    """(C, 108) mean, std, min, max, RMS and q95 |x| of the 18 published channels."""
    cols = [stats.column(stat, name) for stat in _STATS for name in PUBLISHED_CHANNELS]
    return np.stack(cols, 1)


def published_feature_names() -> tuple[str, ...]:
    """The 108 feature names in ``published_features`` order, ``"stat:signal"``."""
    return tuple(f"{stat}:{name}" for stat in _STATS for name in PUBLISHED_CHANNELS)


def published_split(stats: CycleStatistics, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(fit, calibration) cycle indices: the published 570 / 190 split of the training normals
    (scaled down for smaller files), drawn with ``seed``."""
    train_idx = np.flatnonzero(stats.train)
    order = np.random.default_rng(seed).permutation(train_idx)
    n_fit = min(PUBLISHED_FIT, int(round(len(order) * PUBLISHED_FIT / (PUBLISHED_FIT + PUBLISHED_CALIBRATION))))
    fit, calib = order[:n_fit], order[n_fit : n_fit + PUBLISHED_CALIBRATION]
    if len(calib) < 2:
        raise DataError("too few training normals for the published 570 / 190 split")
    return fit, calib


@dataclass(frozen=True)
class DriftProfile:
    """Where the normals of each setting drift from the training normals (``drift_profile``).

    Attributes:
        counts: setting -> cycles (72: the held-out training normals).
        median_abs_z: channel group (motor_iq, joint_velocity, torque_sensor_a) -> setting ->
            median |z| of the group's 36 features over the setting's cycles.
        top_residual: setting -> [(feature, share of the mean squared PCA residual)], largest first.
    """

    counts: dict[int, int]
    median_abs_z: dict[str, dict[int, float]]
    top_residual: dict[int, list[tuple[str, float]]]


def drift_profile(stats: CycleStatistics, *, seed: int = 0, top: int = 5, variance: float = 0.95) -> DriftProfile:
    """The drift of the held-out training normals and of every normal test setting on the
    published 108 features, z-scored against the 570 fitting cycles (``published_split``)."""
    fit, calib = published_split(stats, seed)
    feats = published_features(stats)
    z, residual, keep, _ = _standardised_residuals(feats[fit], feats, variance)
    names = np.array(published_feature_names())[keep]
    normal_test = ~stats.train & ~stats.anomaly
    groups = {g: np.array([n.split(":")[1].rsplit("_", 1)[0] == g for n in names]) for g in _GROUPS}
    selections = {schema.TRAIN_SETTING: calib}
    for s in schema.NORMAL_TEST_SETTINGS:
        idx = np.flatnonzero(normal_test & (stats.setting == s))
        if len(idx):
            selections[s] = idx
    counts = {s: len(idx) for s, idx in selections.items()}
    median = {g: {s: float(np.median(np.abs(z[np.ix_(idx, cols)]))) for s, idx in selections.items()}
              for g, cols in groups.items() if cols.any()}
    tops: dict[int, list[tuple[str, float]]] = {}
    for s, idx in selections.items():
        r2 = (residual[idx] ** 2).mean(0)
        order = np.argsort(r2)[::-1][:top]
        tops[s] = [(str(names[i]), float(r2[i] / r2.sum())) for i in order]
    return DriftProfile(counts, median, tops)


def format_drift(profile: DriftProfile) -> str:
    """The drift profile as text, next to the real file's numbers."""
    settings = list(profile.counts)
    label = {s: "PRE_A held-out" if s == schema.TRAIN_SETTING else schema.SETTINGS[s] for s in settings}
    lines = ["drift of the normals on the published 108 features (median |z| per channel group; real file in brackets):",
             "group".ljust(18) + "".join(f"{label[s][:16]:>19}" for s in settings)]
    for g, per in profile.median_abs_z.items():
        cells = []
        for s in settings:
            real = REAL_DRIFT.get(g, {}).get(s)
            if real is None and g == "joint_velocity":
                ref = f" ({REAL_VELOCITY_DRIFT_RANGE[0]:.2f}-{REAL_VELOCITY_DRIFT_RANGE[1]:.2f})"
            else:
                ref = f" ({real:.2f})" if real is not None else ""
            cells.append(f"{per[s]:.2f}{ref}")
        lines.append(g.ljust(18) + "".join(f"{c:>19}" for c in cells))
    lines.append("share of the PCA detector's residual, largest features:")
    for s in settings:
        lines.append(f"  {label[s]} ({profile.counts[s]}): " + ", ".join(f"{n} {v:.2f}" for n, v in profile.top_residual[s]))
    return "\n".join(lines)


@dataclass
class AuditRow:
    """One detector of the audit: per-category AUROC (ids -> [0, 1]), their mean, pooled AUROC,
    and for calibrated detectors the false-alarm rate of the test normals (overall, per setting)."""

    name: str
    auroc: dict[int, float]
    mean: float
    pooled: float
    false_alarms: float | None = None
    false_alarms_per_setting: dict[int, float] = field(default_factory=dict)
    #: median score of the test cycles per setting (kept for the published two).
    median_per_setting: dict[int, float] = field(default_factory=dict)
    #: per normal test setting with at least 3 cycles, the score's trend along the sample ids
    #: (kept for the published two).
    trend_per_setting: dict[int, SettingTrend] = field(default_factory=dict)


@dataclass
class Audit:
    """The audit of one file: its rows and the counts it used."""

    rows: list[AuditRow]
    n_train: int
    n_test_normal: int
    n_anomalous: int

    def row(self, name: str) -> AuditRow:
        return next(r for r in self.rows if r.name == name)

    @property
    def single_statistic_max(self) -> AuditRow:
        """The strongest of the single-statistic detectors (every row but the published two)."""
        single = [r for r in self.rows if r.name not in REAL_PUBLISHED]
        return max(single, key=lambda r: r.mean)


def _row(name: str, scores: np.ndarray, stats: CycleStatistics, test: np.ndarray) -> AuditRow:
    res = per_category_auroc(scores, stats.anomaly[test], stats.category[test], expected=schema.ANOMALY_CATEGORIES)
    pooled = roc_auc(stats.anomaly[test], scores)
    return AuditRow(name, dict(res.auroc), res.mean, pooled)


def single_statistic_detectors(stats: CycleStatistics) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    """Name -> feature matrix builder (C, F) of every single-statistic detector."""
    return {
        "cycle length": lambda idx: stats.length[idx, None].astype(np.float64),
        "signal means": lambda idx: stats.mean[idx],
        "signal stds": lambda idx: stats.std[idx],
        "means + stds": lambda idx: np.hstack([stats.mean[idx], stats.std[idx]]),
        "mins + maxs": lambda idx: np.hstack([stats.min[idx], stats.max[idx]]),
        "zero fractions": lambda idx: stats.zeros[idx],
    }


def run_audit(stats: CycleStatistics, *, seed: int = 0) -> Audit:
    """All audit detectors on ``stats``; ``seed`` draws the published 570 / 190 split of PRE_A."""
    train_idx = np.flatnonzero(stats.train)
    test_idx = np.flatnonzero(~stats.train)
    test = ~stats.train
    if len(train_idx) < 3:
        raise DataError(f"the audit needs at least 3 training normals (setting {schema.TRAIN_SETTING}), got {len(train_idx)}")
    if not (stats.anomaly[test].any() and (~stats.anomaly[test]).any()):
        raise DataError("the audit needs normal and anomalous test cycles")
    rows = []
    for name, features in single_statistic_detectors(stats).items():
        rows.append(_row(name, max_abs_z(features(train_idx), features(test_idx)), stats, test))

    feats = published_features(stats)
    fit, calib = published_split(stats, seed)
    normal_test = test_idx[~stats.anomaly[test_idx]]
    settings, normal_ids = stats.setting[normal_test], stats.sample_id[normal_test]
    test_settings = stats.setting[test_idx]
    for name, detector in (("108-feature max |z|", max_abs_z), ("108-feature PCA", pca_residual)):
        scored = detector(feats[fit], feats[np.r_[calib, test_idx]])
        calib_scores, scores = scored[: len(calib)], scored[len(calib) :]
        threshold = np.quantile(calib_scores, 0.95)
        row = _row(name, scores, stats, test)
        normal_scores = scores[~stats.anomaly[test_idx]]
        alarm = normal_scores > threshold
        row.false_alarms = float(alarm.mean())
        row.false_alarms_per_setting = {int(s): float(alarm[settings == s].mean()) for s in np.unique(settings)}
        row.median_per_setting = {int(s): float(np.median(scores[test_settings == s])) for s in np.unique(test_settings)}
        row.trend_per_setting = {
            int(s): setting_trend(normal_scores[settings == s], normal_ids[settings == s])
            for s in np.unique(settings) if (settings == s).sum() >= 3
        }
        rows.append(row)
    return Audit(rows, len(train_idx), int((~stats.anomaly[test]).sum()), int(stats.anomaly[test].sum()))


def format_audit(audit: Audit) -> str:
    """The audit as a text table (AUROC in %), with the real-file numbers of the published two."""
    cats = [c for c in schema.ANOMALY_CATEGORIES if any(c in r.auroc for r in audit.rows)]
    head = ["detector"] + [schema.CATEGORY_LABELS[c] for c in cats] + ["mean", "pooled"]
    width = max(len(r.name) for r in audit.rows) + 2
    lines = [
        f"trivial-statistics audit: {audit.n_train} training normals, {audit.n_test_normal} test normals, {audit.n_anomalous} anomalies",
        "".join([head[0].ljust(width)] + [f"{h[:9]:>10}" for h in head[1:]]),
    ]
    for r in audit.rows:
        vals = [100 * r.auroc.get(c, float("nan")) for c in cats] + [100 * r.mean, 100 * r.pooled]
        lines.append(r.name.ljust(width) + "".join(f"{v:10.1f}" for v in vals))
    lines.append("")
    lines.append("published 108-feature detectors (pooled ROC-AUC; false alarms of the PRE_A 5 % threshold on the test normals):")
    for name, real in REAL_PUBLISHED.items():
        r = audit.row(name)
        per = ", ".join(f"{schema.SETTINGS[s]} {v:.2f}" for s, v in sorted(r.false_alarms_per_setting.items()))
        real_per = ", ".join(f"{schema.SETTINGS[s]} {v:.2f}" for s, v in sorted(real["per_setting"].items()))
        lines.append(f"  {name}: pooled {r.pooled:.3f} (real {real['pooled']:.3f}); false alarms {r.false_alarms:.3f} (real {real['false_alarms']:.3f})")
        lines.append(f"    per setting: {per}" + (f" (real: {real_per})" if real_per else ""))
    lines.append("")
    lines.append("per category against the real file (published detectors; AUROC %, each category against all test normals):")
    lines.append("".join(["".ljust(width + 6)] + [f"{h[:9]:>10}" for h in head[1:-1]]))
    for name, real_auroc in REAL_PER_CATEGORY.items():
        r = audit.row(name)
        for label, values in (("sim", r.auroc), ("real", real_auroc)):
            vals = [100 * values.get(c, float("nan")) for c in cats]
            vals.append(float(np.nanmean(vals)))
            lines.append((name if label == "sim" else "").ljust(width) + label.ljust(6) + "".join(f"{v:10.1f}" for v in vals))
        agreement = real_agreement(r)
        lines.append(
            "".ljust(width) + f"Spearman rho {agreement.spearman:+.2f}, mean |sim - real| {agreement.mean_abs_difference:.1f} points, "
            f"largest: {', '.join(f'{schema.CATEGORY_LABELS[c]} {d:+.1f}' for c, d in agreement.largest)}"
        )
    best = audit.single_statistic_max
    lines.append(f"strongest single statistic: {best.name}, mean AUROC {100 * best.mean:.1f} %")
    return "\n".join(lines)


@dataclass(frozen=True)
class RealAgreement:
    """How one published detector's per-category AUROC on a file agrees with the real file's:
    rank correlation over the categories, mean absolute difference (AUROC points) and the three
    largest differences (category, sim minus real, points)."""

    spearman: float
    mean_abs_difference: float
    largest: tuple[tuple[int, float], ...]


def real_agreement(row: AuditRow) -> RealAgreement:
    """Compare ``row`` (one of the published two detectors) with ``REAL_PER_CATEGORY``."""
    real = REAL_PER_CATEGORY[row.name]
    cats = [c for c in real if c in row.auroc]
    sim = np.array([row.auroc[c] for c in cats])
    ref = np.array([real[c] for c in cats])
    diff = 100 * (sim - ref)
    order = np.argsort(-np.abs(diff))[:3]
    return RealAgreement(spearman(sim, ref), float(np.abs(diff).mean()), tuple((cats[i], float(diff[i])) for i in order))


def format_setting_medians(audit: Audit) -> str:
    """Per setting, the median 108-feature max |z| of the file's test cycles beside the real file's
    (``REAL_SETTING_MEDIAN_MAX_Z``) and their ratio: which variant of which anomaly the file makes
    too strong or too weak in the published features."""
    r = audit.row("108-feature max |z|")
    lines = ["median 108-feature max |z| per setting (test cycles):", f"{'setting':<28}{'sim':>8}{'real':>8}{'sim/real':>10}"]
    for s in sorted(set(r.median_per_setting) | set(REAL_SETTING_MEDIAN_MAX_Z)):
        sim, real = r.median_per_setting.get(s, float("nan")), REAL_SETTING_MEDIAN_MAX_Z.get(s, float("nan"))
        lines.append(f"{f'{s} {schema.setting_name(s)}'[:27]:<28}{sim:8.2f}{real:8.2f}{sim / real:10.2f}")
    return "\n".join(lines)


def format_trends(audit: Audit) -> str:
    """Per normal test setting, the 108-feature max |z| along the sample ids (``SettingTrend``)
    beside the real file's (``REAL_SETTING_TREND``)."""
    r = audit.row("108-feature max |z|")
    lines = ["108-feature max |z| of the test normals along their sample ids (medians of the thirds; Spearman rho with the id):",
             f"{'setting':<12}{'n':>5}{'thirds':>22}{'rho':>7}   real"]
    for s in sorted(set(r.trend_per_setting) | set(REAL_SETTING_TREND)):
        real = REAL_SETTING_TREND.get(s)
        ref = f"{real.n:>5} {' / '.join(f'{v:.2f}' for v in real.thirds):>20} {real.spearman:+6.2f}" if real else "-"
        sim = r.trend_per_setting.get(s)
        rho = "-" if sim is None or np.isnan(sim.spearman) else f"{sim.spearman:+.2f}"
        cells = f"{sim.n:>5}{' / '.join(f'{v:.2f}' for v in sim.thirds):>22}{rho:>7}" if sim else f"{'-':>5}{'-':>22}{'-':>7}"
        lines.append(f"{schema.setting_name(s)[:11]:<12}{cells}   {ref}")
    return "\n".join(lines)
