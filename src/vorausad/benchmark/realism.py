"""Realism report: simulated normal cycles against the real ones, statistic by statistic.

The real reference is the fixture (``../shared/data/voraus-ad-fixture-4samples.parquet``): the
first second of three real normal cycles, two of the training setting PRE_A and one of PRE_B.
Every statistic is computed over the same window (the first ``WINDOW_ROWS`` rows, the fixture's
first second) on the real trio and on many simulated trios drawn the same way (two PRE_A cycles
and one PRE_B cycle of a simulated file); the report says at which percentile of the simulated
distribution the real value falls, and counts a signal as matched when it lies in the 5-95 %
band.

Per signal (130 signals):
- ``mean spread``: (max - min) over the trio of the window means, in units of the trio's mean
  within-window std (how much normal cycles differ from each other, relative to their motion
  and noise).
- ``std spread``: the same for the window stds.
- ``zero fraction``: fraction of exact zeros in the window (mean over the trio).
- ``quantisation``: log10 of the smallest positive step between the sorted distinct values of a
  window (median over the trio); NaN for a constant window.
- ``residual lag-1 AC``: lag-1 autocorrelation of the high-pass residual ``x - moving average
  over 5 rows`` (median over the trio): white noise gives -0.30, smooth or correlated noise more.
- ``residual repeat``: how far that residual's fine structure in the first move repeats from
  cycle to cycle: the correlation of two windows' residuals over ``REPEAT_ROWS``, aligned by the
  shift of at most ``REPEAT_MAX_LAG`` rows that correlates best, for the two most alike windows
  of the trio (the largest of its three pairs). White noise gives about +0.27 for one pair (the
  best of seven shifts of 35 rows) and +0.37 for the trio's best pair; a structure that every
  cycle repeats, up to 1 (the fixture's torque sensors: +0.85...+0.95 between cycles 1702 and
  1703).

Per axis, for ``torque_sensor_a_i``: the share of the residual's power spectrum (Welch, 32-row
segments) in each of the bands of ``PSD_BANDS``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow.compute as pc
from scipy.ndimage import uniform_filter1d
from scipy.signal import welch

from vorausad import schema
from vorausad.data._assemble import find_cycles
from vorausad.data.files import open_parquet, require_columns
from vorausad.errors import DataError

#: Rows of the common window: the fixture's real cycles hold the first 99-100 rows of a cycle.
WINDOW_ROWS = 99
#: The fixture's normal cycles by setting: two of PRE_A (72) and one of PRE_B (73).
TRIO_SETTINGS = (schema.TRAIN_SETTING, schema.TRAIN_SETTING, 73)
#: Frequency bands (Hz) of the torque-sensor power spectrum at 100 Hz.
PSD_BANDS: tuple[tuple[float, float], ...] = ((0.0, 5.0), (5.0, 15.0), (15.0, 30.0), (30.0, 51.0))
SIGNAL_STATISTICS = ("mean spread", "std spread", "zero fraction", "quantisation", "residual lag-1 AC", "residual repeat")
#: Rows over which ``residual repeat`` compares windows: the fixture's first move accelerates from
#: row 52-55 on, and the 5-row moving average of the residual needs two rows on each side.
REPEAT_ROWS = slice(56, 97)
#: Largest shift (rows) by which ``residual repeat`` aligns two windows: the recorder's first row
#: falls at another moment of the motion in every cycle (the fixture's 1703 runs one row ahead of
#: 1702, 755 two rows behind).
REPEAT_MAX_LAG = 3
PSD_SIGNALS = schema.axis_signals(("torque_sensor_a",))

#: Signal groups of the report, by stem.
GROUPS: dict[str, tuple[str, ...]] = {
    "positions": ("target_position", "motor_position", "joint_position"),
    "velocities": ("target_velocity", "motor_velocity", "joint_velocity"),
    "accelerations": ("target_acceleration",),
    "model": ("target_torque", "computed_inertia", "computed_torque"),
    "torques": ("motor_torque", "torque_sensor_a", "torque_sensor_b"),
    "currents": ("motor_iq", "motor_id", "robot_current", "io_current", "system_current"),
    "powers": ("power_motor_el", "power_motor_mech", "power_load_mech"),
    "voltages": ("motor_voltage", "supply_voltage", "brake_voltage", "robot_voltage"),
}


def group_of(signal: str) -> str:
    """The report group of a machine signal."""
    stem = schema.signal_stem(signal)
    return next(g for g, stems in GROUPS.items() if stem in stems)


def read_windows(
    path: str | os.PathLike[str], *, settings: tuple[int, ...] = (72, 73), per_setting: int | None = None, ends: int | None = None, seed: int = 0
) -> dict[int, np.ndarray]:
    """The first ``WINDOW_ROWS`` rows of the normal cycles of ``settings`` in a file.

    Returns setting -> (K, WINDOW_ROWS, 130) float64 windows of the 130 machine signals, in the
    file's order; with ``per_setting``, a seeded random choice of at most that many cycles of each
    setting; with ``ends``, the first and the last ``ends`` cycles of each (all of them where a
    setting has at most 2 x ``ends``).
    """
    if per_setting is not None and ends is not None:
        raise ValueError("give per_setting or ends, not both")
    for name, value in (("per_setting", per_setting), ("ends", ends)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    pf = open_parquet(path)
    source = str(path)
    require_columns(list(pf.schema_arrow.names), ["sample", "setting", "category"] + list(schema.MACHINE_SIGNALS), source=source)
    meta = pf.read(columns=["sample", "setting", "category"])
    sample = meta.column("sample").to_numpy(zero_copy_only=False)
    cyc = find_cycles(sample, {"setting": meta.column("setting").to_numpy(zero_copy_only=False)}, source=source, min_rows=1)
    category = meta.column("category").to_numpy(zero_copy_only=False)[cyc.start]
    rng = np.random.default_rng(seed)
    chosen: dict[int, np.ndarray] = {}
    for s in settings:
        idx = np.flatnonzero((cyc.labels["setting"] == s) & (category == schema.NORMAL_CATEGORY) & (cyc.length >= WINDOW_ROWS))
        if len(idx) == 0:
            raise DataError(f"{source} has no normal cycle of setting {schema.SETTINGS.get(s, s)} with {WINDOW_ROWS} rows")
        if per_setting is not None and len(idx) > per_setting:
            idx = np.sort(rng.choice(idx, per_setting, replace=False))
        if ends is not None and len(idx) > 2 * ends:
            idx = np.concatenate([idx[:ends], idx[-ends:]])
        chosen[s] = idx
    rows = {s: (cyc.start[idx][:, None] + np.arange(WINDOW_ROWS)).ravel() for s, idx in chosen.items()}
    out = {s: np.empty((len(idx), WINDOW_ROWS, len(schema.MACHINE_SIGNALS))) for s, idx in chosen.items()}
    for lo in range(0, len(schema.MACHINE_SIGNALS), 16):
        names = list(schema.MACHINE_SIGNALS[lo : lo + 16])
        table = pf.read(columns=names)
        for s, r in rows.items():
            part = table.take(pc.cast(np.asarray(r), "int64"))
            for j, name in enumerate(names):
                out[s][:, :, lo + j] = part.column(name).to_numpy().reshape(len(chosen[s]), WINDOW_ROWS)
    return out


@dataclass(frozen=True)
class WindowStats:
    """Per-window statistics of K windows: each (K, 130) except ``psd`` (K, 6, len(PSD_BANDS))
    and ``move_residual`` (K, rows of ``REPEAT_ROWS``, 130), the high-pass residual in the first
    move, from which ``trio_values`` compares windows pairwise."""

    mean: np.ndarray
    std: np.ndarray
    zeros: np.ndarray
    quant: np.ndarray
    ac1: np.ndarray
    psd: np.ndarray
    move_residual: np.ndarray


def _min_step(x: np.ndarray) -> float:
    u = np.unique(x)
    if len(u) < 2:
        return np.nan
    return float(np.log10(np.diff(u).min()))


def _require_windows(windows: np.ndarray, min_rows: int) -> None:
    """Raise ValueError unless ``windows`` is (K, >= min_rows, 130) machine signals."""
    if windows.ndim != 3 or windows.shape[1] < min_rows or windows.shape[2] != len(schema.MACHINE_SIGNALS):
        raise ValueError(f"windows must be (K, >= {min_rows}, {len(schema.MACHINE_SIGNALS)}), got {windows.shape}")


def highpass_residual(x: np.ndarray) -> np.ndarray:
    """x: (K, W, ...) less its 5-row moving average along axis 1 (edges padded with the nearest
    row): the report's high-pass residual, the signal's noise and fine structure."""
    return x - uniform_filter1d(x, 5, axis=1, mode="nearest")


def window_stats(windows: np.ndarray) -> WindowStats:
    """Statistics of windows (K, W, S) of the 130 machine signals."""
    k, _, s = windows.shape
    quant = np.array([[_min_step(windows[i, :, j]) for j in range(s)] for i in range(k)])
    full = highpass_residual(windows)
    resid = full[:, 2:-2]
    r0, r1 = resid[:, :-1], resid[:, 1:]
    num = ((r0 - r0.mean(1, keepdims=True)) * (r1 - r1.mean(1, keepdims=True))).sum(1)
    den = np.sqrt(((r0 - r0.mean(1, keepdims=True)) ** 2).sum(1) * ((r1 - r1.mean(1, keepdims=True)) ** 2).sum(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        ac1 = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    cols = [schema.MACHINE_SIGNALS.index(n) for n in PSD_SIGNALS]
    freq, power = welch(resid[:, :, cols], fs=100.0, nperseg=32, axis=1)
    total = power.sum(1)
    bands = np.stack([power[:, (freq >= lo) & (freq < hi)].sum(1) for lo, hi in PSD_BANDS], -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        psd = bands / total[:, :, None]
    return WindowStats(windows.mean(1), windows.std(1), (windows == 0.0).mean(1), quant, ac1, psd, full[:, REPEAT_ROWS])


def best_lag_correlation(a: np.ndarray, b: np.ndarray, max_lag: int = REPEAT_MAX_LAG) -> np.ndarray:
    """a, b: (P, T, S) pairs of series -> (P, S): the largest Pearson correlation of ``a[:, L:T-L]``
    with ``b`` shifted by -L...+L rows (L = ``max_lag``); NaN where every shift meets a constant
    series."""
    t = a.shape[1]
    if b.shape != a.shape or t <= 2 * max_lag + 2:
        raise ValueError(f"need two equal (P, T, S) arrays with T > {2 * max_lag + 2}, got {a.shape} and {b.shape}")
    x = a[:, max_lag : t - max_lag]
    x = x - x.mean(1, keepdims=True)
    sx = (x**2).sum(1)
    best = np.full((a.shape[0], a.shape[2]), -np.inf)
    for lag in range(-max_lag, max_lag + 1):
        y = b[:, max_lag + lag : t - max_lag + lag]
        y = y - y.mean(1, keepdims=True)
        den = np.sqrt(sx * (y**2).sum(1))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = np.where(den > 0, (x * y).sum(1) / np.where(den > 0, den, 1.0), -np.inf)
        best = np.maximum(best, corr)
    return np.where(np.isinf(best), np.nan, best)


def _trio_repeat(move_residual: np.ndarray, trio: np.ndarray, chunk: int = 256) -> np.ndarray:
    """(D, 130) ``residual repeat`` of trios (D, 3): the best pair's best-lag correlation."""
    out = np.empty((len(trio), move_residual.shape[2]))
    pairs = ((0, 1), (0, 2), (1, 2))
    for lo in range(0, len(trio), chunk):
        part = trio[lo : lo + chunk]
        corr = np.stack([best_lag_correlation(move_residual[part[:, i]], move_residual[part[:, j]]) for i, j in pairs])
        with np.errstate(invalid="ignore"):
            out[lo : lo + chunk] = np.where(np.isnan(corr).all(0), np.nan, np.nanmax(np.where(np.isnan(corr), -np.inf, corr), 0))
    return out


def _nanmedian(x: np.ndarray) -> np.ndarray:
    """Median over axis 1 ignoring NaN (NaN where all are NaN), without the all-NaN warning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(x, axis=1)


def trio_values(stats: WindowStats, trio: np.ndarray) -> dict[str, np.ndarray]:
    """The report's statistics of trios of windows: ``trio`` (D, 3) indices -> name -> (D, F)."""
    m, sd = stats.mean[trio], stats.std[trio]
    scale = sd.mean(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_spread = np.where(scale > 0, np.ptp(m, axis=1) / np.where(scale > 0, scale, 1.0), np.where(np.ptp(m, axis=1) > 0, np.inf, 0.0))
        std_spread = np.where(scale > 0, np.ptp(sd, axis=1) / np.where(scale > 0, scale, 1.0), 0.0)
    out = {
        "mean spread": mean_spread,
        "std spread": std_spread,
        "zero fraction": stats.zeros[trio].mean(1),
        "quantisation": _nanmedian(stats.quant[trio]),
        "residual lag-1 AC": _nanmedian(stats.ac1[trio]),
        "residual repeat": _trio_repeat(stats.move_residual, trio),
    }
    psd = _nanmedian(stats.psd[trio])  # (D, 6, B)
    for b, (lo, hi) in enumerate(PSD_BANDS):
        out[f"psd {lo:g}-{min(hi, 50):g} Hz"] = psd[:, :, b]
    return out


#: Values closer than this count as equal (ties) when ranking the real value: the quantisation
#: statistic is a log10 step, and 0.005 there is a 1 % difference of the step; an
#: autocorrelation from 95 rows has a sampling error of about 0.1, of which 0.02 is a fifth (the
#: correlation of ``residual repeat``, from 35 rows, has one of about 0.17: 0.02 is well inside
#: it); a band's share of the spectrum and a zero fraction are resolved to 0.01 and 0.005.
TIE_TOLERANCE = {"quantisation": 0.005, "residual lag-1 AC": 0.02, "residual repeat": 0.02, "zero fraction": 0.005}
PSD_TIE = 0.01


def percentile(real: np.ndarray, sim: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Mid-rank percentile (0-100) of each real value (F,) among the simulated draws (D, F).

    Draws within ``tol`` of the real value count as ties. NaN (undefined, e.g. a constant
    window) is a value of its own: a NaN real value sits at 50 when at least half of the draws
    are NaN too, else at 0; NaN draws are ignored otherwise.
    """
    out = np.empty(real.shape)
    for j, r in enumerate(real):
        col = sim[:, j]
        nan = np.isnan(col)
        if np.isnan(r):
            out[j] = 50.0 if nan.mean() >= 0.5 else 0.0
            continue
        col = col[~nan]
        if len(col) == 0:
            out[j] = 0.0
            continue
        equal = (np.abs(col - r) <= tol).sum()
        below = (col < r - tol).sum()
        out[j] = 100.0 * (below + 0.5 * equal) / len(col)
    return out


@dataclass
class RealismReport:
    """Percentile of the real value per statistic and signal, with the real and simulated values.

    ``percentiles`` / ``real`` / ``sim_median``: statistic -> (F,); ``names``: statistic -> (F,)
    names of the signals (the 130 machine signals, or the six torque sensors for the spectrum).
    """

    percentiles: dict[str, np.ndarray]
    real: dict[str, np.ndarray]
    sim_median: dict[str, np.ndarray]
    names: dict[str, tuple[str, ...]]
    n_draws: int
    n_sim_cycles: dict[int, int]
    #: the trios' PRE_A and PRE_B windows from the recordings' ends (``realism_report``), or None: random
    ends: int | None = None

    def inside(self, stat: str, lo: float = 5.0, hi: float = 95.0) -> np.ndarray:
        p = self.percentiles[stat]
        return (p >= lo) & (p <= hi)

    def fraction_inside(self, stat: str) -> float:
        return float(self.inside(stat).mean())


def realism_report(
    real: dict[int, np.ndarray], sim: dict[int, np.ndarray], *, draws: int = 2000, seed: int = 0, ends: int | None = None
) -> RealismReport:
    """Compare the real trio (setting -> windows, as ``read_windows``) with simulated trios.

    The simulated trios are two PRE_A windows and one PRE_B window drawn at random, or, with
    ``ends``, where the fixture's cycles lie in the recording: one of the first ``ends`` PRE_A
    windows, one of the last ``ends`` and one of the first ``ends`` PRE_B windows, in the order
    the windows are given (``read_windows`` keeps the file's order). The fixture's cycles 755,
    1702 and 1703 are the first and the last training normal and the first PRE_B one, so its
    spreads include the drift over the whole training recording, which random pairs mostly miss.
    """
    def trio_index(windows: dict[int, np.ndarray]) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        offsets, k = {}, 0
        for s in sorted(windows):
            offsets[s] = k + np.arange(len(windows[s]))
            k += len(windows[s])
        return np.concatenate([windows[s] for s in sorted(windows)]), offsets

    real_all, real_off = trio_index(real)
    sim_all, sim_off = trio_index(sim)
    for s in TRIO_SETTINGS:
        need = TRIO_SETTINGS.count(s)
        if len(real_off.get(s, ())) < need or len(sim_off.get(s, ())) < need:
            raise DataError(f"the realism report needs {need} normal cycles of setting {schema.SETTINGS[s]} in both the real and the simulated data")
    real_trio = np.array([[real_off[72][0], real_off[72][1], real_off[73][0]]])
    rng = np.random.default_rng(seed)
    if ends is not None:
        if ends < 1:
            raise ValueError(f"ends must be at least 1, got {ends}")
        if len(sim_off[72]) < 2 * ends or len(sim_off[73]) < ends:
            raise DataError(f"trios from the first and last {ends} cycles need at least {2 * ends} PRE_A and {ends} PRE_B normal cycles")
        first, last, pre_b_first = sim_off[72][:ends], sim_off[72][-ends:], sim_off[73][:ends]
        sim_trio = np.stack([rng.choice(first, draws), rng.choice(last, draws), rng.choice(pre_b_first, draws)], 1)
    else:
        pre_a = np.array([rng.choice(sim_off[72], 2, replace=False) for _ in range(draws)])
        pre_b = rng.choice(sim_off[73], draws)[:, None]
        sim_trio = np.hstack([pre_a, pre_b])
    real_vals = trio_values(window_stats(real_all), real_trio)
    sim_vals = trio_values(window_stats(sim_all), sim_trio)
    pct: dict[str, np.ndarray] = {}
    rv: dict[str, np.ndarray] = {}
    med: dict[str, Any] = {}
    names: dict[str, Any] = {}
    for stat in real_vals:
        r, drawn = real_vals[stat][0], sim_vals[stat]
        pct[stat] = percentile(r, drawn, PSD_TIE if stat.startswith("psd") else TIE_TOLERANCE.get(stat, 0.0))
        rv[stat] = r
        med[stat] = _nanmedian(np.where(np.isinf(drawn), np.nan, drawn).T)
        names[stat] = PSD_SIGNALS if stat.startswith("psd") else schema.MACHINE_SIGNALS
    return RealismReport(pct, rv, med, names, draws, {s: len(v) for s, v in sim.items()}, ends)


def format_report(report: RealismReport, *, per_signal: bool = False) -> str:
    """Text summary: per statistic the share of signals inside the 5-95 % band, per group too."""
    if report.ends is not None:
        where = f"one of the first and one of the last {report.ends} PRE_A cycles and one of the first {report.ends} PRE_B cycles, as the fixture's cycles lie"
    else:
        where = f"at random from {report.n_sim_cycles.get(72, 0)} PRE_A and {report.n_sim_cycles.get(73, 0)} PRE_B cycles"
    lines = [f"realism report: real fixture trio (2 PRE_A + 1 PRE_B, first {WINDOW_ROWS} rows) vs {report.n_draws} simulated trios ({where})"]
    groups = list(GROUPS)
    lines.append(f"{'statistic':<22}{'inside':>8}  " + "".join(f"{g[:10]:>11}" for g in groups))
    for stat in report.percentiles:
        inside = report.inside(stat)
        names = report.names[stat]
        cells = []
        for g in groups:
            sel = np.array([group_of(n) == g for n in names])
            cells.append(f"{inside[sel].mean() * 100:10.0f}%" if sel.any() else f"{'':>11}")
        lines.append(f"{stat:<22}{inside.mean() * 100:7.0f}%  " + "".join(cells))
    psd = [s for s in report.percentiles if s.startswith("psd")]
    inside_psd = np.concatenate([report.inside(s) for s in psd])
    lines.append(f"{'torque spectrum (all)':<22}{inside_psd.mean() * 100:7.0f}%")
    worst = min(report.percentiles, key=report.fraction_inside)
    lines.append(f"lowest: {worst} {report.fraction_inside(worst) * 100:.0f} % of signals inside the simulator's 5-95 % band")
    if per_signal:
        for stat in report.percentiles:
            lines.append(f"\n{stat}: signal, real, simulated median, percentile of the real value")
            for n, r, m, p in zip(report.names[stat], report.real[stat], report.sim_median[stat], report.percentiles[stat]):
                flag = "" if 5 <= p <= 95 else "  <-- outside"
                lines.append(f"  {n:<24}{r:12.4g}{m:12.4g}{p:7.1f}{flag}")
    return "\n".join(lines)


#: Rows of the windows over which the following error is read: the fixture's first move
#: accelerates at a constant rate there (it starts at rows 52-53), so the error of a tracking
#: delay is the target velocity times that delay.
FOLLOWING_ROWS = slice(80, WINDOW_ROWS)


def following_lag(windows: np.ndarray, measured: str = "motor_position") -> np.ndarray:
    """How far a measured position trails its target, as a time (s) per window and axis.

    windows: (K, WINDOW_ROWS, 130) machine signals (``read_windows``). The following error
    ``measured_i - target_position_i``, less its mean at rest (rows 30-44: the encoder's offset),
    is fitted over ``FOLLOWING_ROWS`` by least squares as ``-lag * target_velocity_i``; an axis
    whose target does not move there gives NaN. Returns (K, 6) lags in s.
    """
    _require_windows(windows, FOLLOWING_ROWS.stop)
    out = np.full((windows.shape[0], 6), np.nan)
    for a in range(6):
        x = windows[:, :, schema.MACHINE_SIGNALS.index(f"{measured}_{a + 1}")]
        t = windows[:, :, schema.MACHINE_SIGNALS.index(f"target_position_{a + 1}")]
        v = windows[:, FOLLOWING_ROWS, schema.MACHINE_SIGNALS.index(f"target_velocity_{a + 1}")]
        e = x - t
        e = (e - e[:, 30:45].mean(1, keepdims=True))[:, FOLLOWING_ROWS]
        vv = (v * v).sum(1)
        ok = vv > 1e-8
        out[ok, a] = -(e[ok] * v[ok]).sum(1) / vv[ok]
    return out


#: Rows of the windows at rest (every target stands: the fixture's first moves start at rows 52-53).
REST_ROWS = slice(0, 45)
#: One count of the 20-bit joint encoders (rad).
JOINT_COUNT = 2 * np.pi / 2**20


def joint_reading_coupling(windows: np.ndarray) -> np.ndarray:
    """How the joint velocity shares the joint encoder's reading noise, at rest.

    windows: (K, WINDOW_ROWS, 130) machine signals. Over ``REST_ROWS`` (the positions' steps
    from row 0 to row 45), per window and axis: the std of the row-to-row steps of
    ``joint_position_i`` in encoder counts, and the correlation of ``joint_velocity_i`` on rows
    1-44 with the step into its row and with the step out of it (a velocity formed from the same
    reading as the position: about +0.5 and -0.5; an independent one: 0). Returns (K, 6, 3); a
    correlation is NaN where the velocity or the steps are constant (or NaN).
    """
    _require_windows(windows, REST_ROWS.stop + 1)
    out = np.full((windows.shape[0], 6, 3), np.nan)
    for a in range(6):
        pos = windows[:, : REST_ROWS.stop + 1, schema.MACHINE_SIGNALS.index(f"joint_position_{a + 1}")]
        vel = windows[:, 1 : REST_ROWS.stop, schema.MACHINE_SIGNALS.index(f"joint_velocity_{a + 1}")]
        step = np.diff(pos, axis=1) / JOINT_COUNT  # step k: from row k to row k + 1
        out[:, a, 0] = step.std(1)
        for j, steps in ((1, step[:, :-1]), (2, step[:, 1:])):  # into rows 1..44, out of them
            for k in range(len(windows)):
                if vel[k].std() > 0 and steps[k].std() > 0:
                    out[k, a, j] = np.corrcoef(vel[k], steps[k])[0, 1]
    return out


#: Rows of the first move's cruise in the common window (the moves start at rows 52-53 and end
#: their acceleration ramp by row 61).
CRUISE_ROWS = slice(62, 97)


def rest_slope(windows: np.ndarray, axis: int) -> float:
    """Least-squares slope of motor_torque_axis on motor_iq_axis at rest (``REST_ROWS``), an
    intercept per window, pooled over the windows (K, >= 45, 130); NaN where the current is
    constant at rest."""
    tau = windows[:, REST_ROWS, schema.MACHINE_SIGNALS.index(f"motor_torque_{axis}")]
    iq = windows[:, REST_ROWS, schema.MACHINE_SIGNALS.index(f"motor_iq_{axis}")]
    tau, iq = tau - tau.mean(1, keepdims=True), iq - iq.mean(1, keepdims=True)
    den = float((iq * iq).sum())
    return float((tau * iq).sum()) / den if den > 0 else float("nan")


def current_torque_split(windows: np.ndarray) -> np.ndarray:
    """How the logged motor_torque and motor_iq share their noise, per axis.

    windows: (K, WINDOW_ROWS, 130) machine signals. Returns (6, 4): the largest deviation (Nm)
    of motor_torque_i from a straight line in motor_iq_i at rest (``REST_ROWS``, a slope and an
    intercept per window; one reading of one current logged twice: float32 rounding, about
    1e-6); then over ``CRUISE_ROWS``, pooled over the windows, the std of motor_iq_i's high-pass
    residual (``highpass_residual``, A), the std of motor_torque_i's divided by the slope at rest
    (A), and their correlation (1 for one reading; the fixture: 0.43-0.85). Columns 1-3 are NaN
    for an axis whose current is constant at rest (no slope) or whose cruise holds a NaN; the
    correlation is NaN for a constant residual.
    """
    _require_windows(windows, CRUISE_ROWS.stop + 2)
    out = np.full((6, 4), np.nan)
    for a in range(6):
        tau = windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_torque_{a + 1}")]
        iq = windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_iq_{a + 1}")]
        t0 = tau[:, REST_ROWS] - tau[:, REST_ROWS].mean(1, keepdims=True)
        i0 = iq[:, REST_ROWS] - iq[:, REST_ROWS].mean(1, keepdims=True)
        var = (i0 * i0).sum(1)
        slopes = np.where(var > 0, (t0 * i0).sum(1) / np.where(var > 0, var, 1.0), 0.0)
        deviation = np.abs(t0 - slopes[:, None] * i0)
        if np.isfinite(deviation).any():
            out[a, 0] = np.nanmax(deviation)
        slope = rest_slope(windows, a + 1)
        ri = highpass_residual(iq)[:, CRUISE_ROWS].ravel()
        rt = highpass_residual(tau)[:, CRUISE_ROWS].ravel()
        if not (np.isfinite(slope) and slope != 0.0 and np.isfinite(ri).all() and np.isfinite(rt).all()):
            continue  # no slope at rest or a NaN in the cruise: only the deviation at rest
        rt = rt / slope
        out[a, 1], out[a, 2] = ri.std(), rt.std()
        if ri.std() > 0 and rt.std() > 0:
            out[a, 3] = np.corrcoef(ri, rt)[0, 1]
    return out


def motor_velocity_noise(windows: np.ndarray) -> np.ndarray:
    """(6,) per axis, the median over the windows (K, WINDOW_ROWS, 130) of the std of
    motor_velocity_i's high-pass residual (``highpass_residual``) over ``CRUISE_ROWS``: the logged
    motor velocity's noise while the first move cruises (rad/s; the fixture: 0.0017-0.0033 on
    every axis)."""
    _require_windows(windows, CRUISE_ROWS.stop + 2)
    out = np.empty(6)
    for a in range(6):
        x = windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_velocity_{a + 1}")]
        out[a] = np.median(highpass_residual(x)[:, CRUISE_ROWS].std(1))
    return out


#: Rows after a target's first step over which ``start_overshoot`` compares the motor with it.
START_ROWS = 15


def start_overshoot(windows: np.ndarray) -> np.ndarray:
    """How far each motor runs ahead of its target as the first move starts.

    windows: (K, WINDOW_ROWS, 130). From the row before each axis's target first moves, over
    ``START_ROWS`` rows: the largest lead of motor_position_i's travel over target_position_i's, in
    the direction of the move, as a share of the target's travel over those rows. Returns (K, 6),
    0 where the motor only trails (the fixture: every axis, every cycle), NaN where the target does
    not move in the window early enough. A motor that static friction lets go of with the loop's
    wound-up torque catches up and passes its target (version 13's wrists: medians 0.12-0.19 over
    cycles, development seed 1).
    """
    _require_windows(windows, WINDOW_ROWS)
    out = np.full((windows.shape[0], 6), np.nan)
    for a in range(6):
        target = windows[:, :, schema.MACHINE_SIGNALS.index(f"target_position_{a + 1}")]
        motor = windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_position_{a + 1}")]
        for k in range(len(windows)):
            steps = np.flatnonzero(np.diff(target[k]) != 0.0)
            if len(steps) == 0 or steps[0] + START_ROWS >= WINDOW_ROWS:
                continue
            lo = steps[0]
            rows = slice(lo, lo + START_ROWS + 1)
            t = target[k, rows] - target[k, lo]
            m = motor[k, rows] - motor[k, lo]
            total = t[-1]
            if total == 0.0:
                continue
            out[k, a] = max(0.0, float(np.max((m - t) * np.sign(total))) / abs(total))
    return out


#: Rows of the first move in the common window (it starts at rows 52-53; to row 97).
MOVE_ROWS = slice(56, 98)
#: The motor encoders' gear ratio: the motor angle is this times the logged motor_position.
GEAR_RATIO = 101


def _sinusoid_fit(y: np.ndarray, phase: np.ndarray, nuisance: np.ndarray) -> tuple[float, float, float]:
    """Least squares of y (n,) on sin(phase), cos(phase) (n,) and the ``nuisance`` columns (n, m).
    Returns (c_sin, c_cos, share of y's variance about its nuisance fit that the sinusoid explains;
    NaN where that variance is 0)."""
    about = y - nuisance @ np.linalg.lstsq(nuisance, y, rcond=None)[0] if len(y) else y
    total = float((about**2).sum())
    if total == 0.0:
        return float("nan"), float("nan"), float("nan")
    design = np.column_stack([np.sin(phase), np.cos(phase), nuisance])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    share = 1.0 - float(((y - design @ coef) ** 2).sum()) / total
    return float(coef[0]), float(coef[1]), share


def ripple_compensation_fit(windows: np.ndarray, axis: int, order: float, slope: float) -> tuple[float, float, float]:
    """One sinusoid of the motor angle fitted to ``motor_torque - slope x motor_iq`` of one axis.

    windows: (K, WINDOW_ROWS, 130); ``axis`` 1-6. Over ``MOVE_ROWS`` of every window (rows with a
    NaN left out), least squares of the difference on ``sin(order x theta)``, ``cos(order x
    theta)`` and a constant, with ``theta`` = ``GEAR_RATIO`` x motor_position_axis, one set of
    coefficients for all windows. Returns (c_sin, c_cos, share of the difference's variance that
    the sinusoid and the constant explain; NaN where the difference is constant). A drive's
    ripple compensation (a current that is a function of the motor angle, left out of the torque
    estimate) gives the same coefficients in every window; noise gives a share near 0.
    """
    _require_windows(windows, MOVE_ROWS.stop)
    if not 1 <= axis <= 6:
        raise ValueError(f"axis must be 1-6, got {axis}")
    tau = windows[:, MOVE_ROWS, schema.MACHINE_SIGNALS.index(f"motor_torque_{axis}")].ravel()
    iq = windows[:, MOVE_ROWS, schema.MACHINE_SIGNALS.index(f"motor_iq_{axis}")].ravel()
    phase = order * GEAR_RATIO * windows[:, MOVE_ROWS, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")].ravel()
    diff = tau - slope * iq
    keep = np.isfinite(diff) & np.isfinite(phase)
    diff, phase = diff[keep], phase[keep]
    return _sinusoid_fit(diff, phase, np.ones((len(diff), 1)))


def angle_sinusoid_fit(windows: np.ndarray, signal: str, axis: int, order: float) -> tuple[float, float, float]:
    """One sinusoid of the motor angle fitted to a logged signal of one axis.

    windows: (K, WINDOW_ROWS, 130); ``signal`` a per-axis stem (``motor_id``); ``axis`` 1-6. Over
    ``MOVE_ROWS`` of every window (rows with a NaN left out), least squares of ``signal_axis`` on
    ``sin(order x theta)``, ``cos(order x theta)`` (``theta`` = ``GEAR_RATIO`` x
    motor_position_axis; one pair of coefficients for all windows) and a constant per window.
    Returns (c_sin, c_cos, share of the variance about the windows' constants that the sinusoid
    explains; NaN where that variance is 0).
    """
    _require_windows(windows, MOVE_ROWS.stop)
    if not 1 <= axis <= 6:
        raise ValueError(f"axis must be 1-6, got {axis}")
    y = windows[:, MOVE_ROWS, schema.MACHINE_SIGNALS.index(f"{signal}_{axis}")]
    phase = order * GEAR_RATIO * windows[:, MOVE_ROWS, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")]
    window = np.broadcast_to(np.arange(len(y))[:, None], y.shape)
    keep = np.isfinite(y) & np.isfinite(phase)
    y, phase, window = y[keep], phase[keep], window[keep]
    return _sinusoid_fit(y, phase, np.eye(len(windows))[window])


#: Rows of the first move over which ``transmission_error_fit`` reads the gears (past its start).
GEAR_ROWS = slice(60, 98)


def transmission_error_fit(windows: np.ndarray, axis: int, order: float) -> tuple[float, float, float]:
    """A strain-wave gear's transmission error: one sinusoid of the motor angle in the output
    angle less the motor angle.

    windows: (K, WINDOW_ROWS, 130); ``axis`` 1-6. Over ``GEAR_ROWS``, least squares of
    joint_position_axis - motor_position_axis (both joint side, rad) on sin / cos of ``order`` x
    ``GEAR_RATIO`` x motor_position_axis (one pair of coefficients for all windows) and a quadratic
    in time per window (the gear's deflection under the move's torque). Returns (c_sin, c_cos,
    share of the variance about the quadratics that the sinusoid explains; NaN where it is 0 or a
    row holds a NaN).
    """
    _require_windows(windows, GEAR_ROWS.stop)
    if not 1 <= axis <= 6:
        raise ValueError(f"axis must be 1-6, got {axis}")
    motor = windows[:, GEAR_ROWS, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")]
    y = windows[:, GEAR_ROWS, schema.MACHINE_SIGNALS.index(f"joint_position_{axis}")] - motor
    if not (np.isfinite(y).all() and np.isfinite(motor).all()):
        return float("nan"), float("nan"), float("nan")
    k, t = y.shape
    time = np.linspace(-1.0, 1.0, t)
    trend = np.concatenate([np.kron(np.eye(k), power[:, None]) for power in (np.ones(t), time, time * time)], axis=1)
    return _sinusoid_fit(y.ravel(), order * GEAR_RATIO * motor.ravel(), trend)


def _step_ratio(windows: np.ndarray, measured: str, axis: int, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ratio, |target step|), each (K, len(rows)): the step of ``measured`` into row r + 1 over
    the target position's step a row earlier (the logged motion is a row late), for axis index
    ``axis`` (0-5); the bus slips' criterion of ``bus_slip_rows`` and ``first_slip_rows``."""
    x = np.diff(windows[:, :, schema.MACHINE_SIGNALS.index(f"{measured}_{axis + 1}")], axis=1)
    t = np.diff(windows[:, :, schema.MACHINE_SIGNALS.index(f"target_position_{axis + 1}")], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = x[:, rows] / t[:, rows - 1]
    return ratio, np.abs(t[:, rows - 1])


def bus_slip_rows(windows: np.ndarray, measured: str = "motor_position") -> np.ndarray:
    """The row at which each axis's measured position slips by a bus tick in the first move.

    windows: (K, WINDOW_ROWS, 130). The recorder's period (10.066 ms) is not a whole number of
    bus ticks (2 ms), so about every 30 rows one row's step of a drive's measured position spans
    one tick more: over the steps into rows 71-98 (the first move, past its start) the step of
    ``measured_i`` against the target's step one row earlier (the logged motion is a row late)
    is 20 % longer on that row. Returns (K, 6) the row of the longest step where it is over 12 %
    longer than the target's, else -1 (no slip in those rows, or the axis moves less than 50
    counts a row there).
    """
    _require_windows(windows, WINDOW_ROWS)
    rows = np.arange(70, WINDOW_ROWS - 1)
    out = np.full((windows.shape[0], 6), -1)
    for a in range(6):
        ratio, target_step = _step_ratio(windows, measured, a, rows)
        moving = target_step.min(1) > 50 * JOINT_COUNT
        excess = ratio - 1.0
        best = np.argmax(np.where(np.isfinite(excess), excess, -np.inf), axis=1)
        ok = moving & (excess[np.arange(len(excess)), best] > 0.12)
        out[ok, a] = rows[best[ok]] + 1  # the step into row r + 1
    return out


def first_slip_rows(windows: np.ndarray, first: int = 63, last: int = 92) -> np.ndarray:
    """(K, 6) the first row in ``first``-``last`` into which each drive's measured motor position
    steps over 12 % further than its target did a row earlier (a bus tick's slip, the criterion
    of ``bus_slip_rows``), -1 where there is none. From row 63 the fixture's first move's start no
    longer passes the criterion (the simulated axis 4's does up to row 64)."""
    _require_windows(windows, last + 1)
    rows = np.arange(first - 1, last)
    out = np.full((windows.shape[0], 6), -1)
    for a in range(6):
        ratio, target_step = _step_ratio(windows, "motor_position", a, rows)
        slip = (ratio > 1.12) & (target_step > 50 * JOINT_COUNT)
        hit = slip.any(1)
        out[hit, a] = rows[np.argmax(slip[hit], 1)] + 1
    return out


def slip_row_fit(rows: np.ndarray, outlier_rows: float = 10.0) -> tuple[np.ndarray, float, float, float]:
    """The simulator's bus-phase constants from first slip rows (K, 6) of K >= 2 recordings
    (``first_slip_rows``, all found): rows within ``outlier_rows`` of their axis's median are fitted
    as a row per axis plus a shift per recording common to the drives plus a rest per drive
    (least squares); returns (rows per axis (6,), the common shift's std, the rest's std, the
    share of the other rows, drives whose phase was set anew). The common shift's variance is the
    recordings' shifts' less the rest's share of it."""
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 6 or rows.shape[0] < 2 or (rows < 0).any():
        raise ValueError(f"rows must be (K >= 2, 6) found slip rows, got {rows.shape}")
    keep = np.abs(rows - np.median(rows, axis=0)) <= outlier_rows
    per_axis = np.array([rows[keep[:, a], a].mean() for a in range(6)])
    shift = np.zeros(len(rows))
    for _ in range(200):  # alternating least squares of the two-way layout with gaps
        shift = np.array([np.mean((rows[k] - per_axis)[keep[k]]) for k in range(len(rows))])
        shift -= shift.mean()
        per_axis = np.array([np.mean((rows[:, a] - shift)[keep[:, a]]) for a in range(6)])
    rest = (rows - per_axis - shift[:, None])[keep]
    own = float(np.sqrt((rest**2).sum() / (keep.sum() - 6 - (len(rows) - 1))))
    common = float(np.sqrt(max(np.var(shift, ddof=1) - np.mean(own**2 / keep.sum(1)), 0.0)))
    return per_axis, common, own, float(1.0 - keep.mean())


def target_torque_events(windows: np.ndarray, k: float = 3.0) -> tuple[list[tuple[int, int, int, np.ndarray]], list[int]]:
    """target_torque's one-row events: rows where every axis of a group departs from the mean of
    its two neighbour rows together.

    windows: (K, W, 130). Per window and group of ``sensors.TARGET_EVENT_GROUPS`` (axes 2-4, and
    axes 1, 5 and 6; 0-based there), over the rows where any
    axis of the group has a target velocity (first and last row left out): the deviation ``d`` of
    each axis from its neighbours' mean, scaled by its robust spread over those rows (1.4826 x
    the median absolute deviation); an event is a row where every axis of the group exceeds
    ``k`` and the group's smallest scaled deviation peaks (above the row before, at least the
    row after), so that the neighbours of a one-row jump, which deviate by half as much the
    other way, do not count. Returns (events: (window, group, row, ``d`` over the axis's velocity
    term ``sensors.TARGET_TORQUE_PER_VELOCITY`` x target velocity (3,)), moving rows per group).
    """
    from vorausad.simulate.sensors import TARGET_EVENT_GROUPS, TARGET_TORQUE_PER_VELOCITY

    _require_windows(windows, 3)
    col = schema.MACHINE_SIGNALS.index
    events: list[tuple[int, int, int, np.ndarray]] = []
    moving_rows = [0] * len(TARGET_EVENT_GROUPS)
    for w, window in enumerate(windows):
        for g, axes in enumerate(TARGET_EVENT_GROUPS):
            x = window[:, [col(f"target_torque_{a + 1}") for a in axes]]
            qd = window[:, [col(f"target_velocity_{a + 1}") for a in axes]]
            d = np.zeros_like(x)
            d[1:-1] = x[1:-1] - 0.5 * (x[:-2] + x[2:])
            moving = (qd != 0.0).any(1)
            moving[[0, -1]] = False
            moving_rows[g] += int(moving.sum())
            if moving.sum() < 10:
                continue
            spread = 1.4826 * np.median(np.abs(d[moving] - np.median(d[moving], 0)), 0)
            if (spread <= 0).any():
                continue
            z = (np.abs(d) / spread).min(1)
            peak = np.zeros(len(x), dtype=bool)
            peak[1:-1] = (z[1:-1] > z[:-2]) & (z[1:-1] >= z[2:])
            term = TARGET_TORQUE_PER_VELOCITY[list(axes)] * qd
            for r in np.flatnonzero(moving & (z > k) & peak):
                with np.errstate(invalid="ignore", divide="ignore"):
                    events.append((w, g, int(r), d[r] / term[r]))
    return events, moving_rows
