"""Long table -> padded, masked, standardised ``Episodes``: the machinery both loaders share.

A long table has one row per time step and a column naming the cycle (``sample``). The
functions here (1) find the cycles and check their labels, (2) stream the signal columns into
preallocated float32 arrays (one pass, no float64 copy of the whole table), (3) handle
non-finite values by an explicit policy, and (4) standardise with statistics of training rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pyarrow as pa

from vorausad.data.episodes import Dataset, Scaler
from vorausad.errors import ConfigError, DataError

NanPolicy = Literal["error", "drop-cycle", "interpolate"]
NAN_POLICIES: tuple[str, ...] = ("error", "drop-cycle", "interpolate")


@dataclass(frozen=True)
class Cycles:
    """Where each cycle's rows are in the table, and its per-cycle labels.

    Attributes:
        sample_id: (C,) cycle ids in table order.
        start: (C,) first row of each cycle.
        length: (C,) number of rows of each cycle.
        labels: column name -> (C,) value of that per-cycle label.
    """

    sample_id: np.ndarray
    start: np.ndarray
    length: np.ndarray
    labels: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.sample_id.shape[0])


def find_cycles(
    sample: np.ndarray,
    labels: Mapping[str, np.ndarray],
    *,
    source: str,
    min_rows: int,
) -> Cycles:
    """Split rows into cycles by ``sample`` and check that each label is constant per cycle.

    sample: (R,) cycle id per row; rows of a cycle must be contiguous.
    labels: name -> (R,) per-row values that must not change within a cycle.
    """
    if sample.shape[0] == 0:
        raise DataError(f"{source} has no rows")
    change = np.flatnonzero(sample[1:] != sample[:-1]) + 1
    start = np.concatenate([[0], change]).astype(np.int64)
    length = np.diff(np.concatenate([start, [sample.shape[0]]])).astype(np.int64)
    ids = sample[start]
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        bad = uniq[counts > 1][0]
        raise DataError(
            f"{source}: the rows of cycle {bad} are not contiguous (they appear in {counts[counts > 1][0]} separate blocks)"
        )
    short = np.flatnonzero(length < min_rows)
    if short.size:
        i = short[0]
        raise DataError(
            f"{source}: cycle {ids[i]} has {length[i]} rows, fewer than the minimum of {min_rows} (min_rows / --min-rows)"
        )
    per_cycle: dict[str, np.ndarray] = {}
    for name, values in labels.items():
        first = values[start]
        row_first = np.repeat(first, length)
        same = (values == row_first) | (_isnan(values) & _isnan(row_first))
        if not same.all():
            row = int(np.flatnonzero(~same)[0])
            cyc = int(np.searchsorted(start, row, side="right") - 1)
            n_vals = len(np.unique(values[start[cyc] : start[cyc] + length[cyc]]))
            raise DataError(f"{source}: label '{name}' varies within cycle {ids[cyc]} ({n_vals} different values)")
        per_cycle[name] = first
    return Cycles(sample_id=ids, start=start, length=length, labels=per_cycle)


def _isnan(values: np.ndarray) -> np.ndarray:
    if values.dtype.kind == "f":
        return np.isnan(values)
    return np.zeros(values.shape, dtype=bool)


def check_numeric(schema: pa.Schema, names: Sequence[str], *, source: str) -> None:
    """Raise ``DataError`` naming the first signal column that is not numeric."""
    for name in names:
        typ = schema.field(name).type
        if not (pa.types.is_floating(typ) or pa.types.is_integer(typ) or pa.types.is_decimal(typ)):
            raise DataError(f"{source}: signal column '{name}' is not numeric ({typ})")


def steps_after_divider(length: np.ndarray, divider: int) -> np.ndarray:
    """(C,) rows kept per cycle when keeping every ``divider``-th row from each cycle's start."""
    return (length + divider - 1) // divider


@dataclass
class Plan:
    """Where each cycle goes: ``split[c]`` in {0, 1, ...} or -1 (skipped), ``row[c]`` its index there."""

    split: np.ndarray
    row: np.ndarray


def stream_into(
    batches: Iterable[pa.RecordBatch],
    cycles: Cycles,
    plan: Plan,
    outputs: Sequence[np.ndarray],
    *,
    signal_names: Sequence[str],
    divider: int,
    nan_policy: NanPolicy,
    source: str,
) -> np.ndarray:
    """Copy every kept row of ``batches`` into ``outputs[plan.split[c]][plan.row[c], step]``.

    batches: record batches holding exactly ``signal_names`` as columns, in table order.
    outputs: float32 arrays (N_k, T, S), filled with NaN where nothing is written.
    Returns (C,) bool, True for cycles that held a non-finite value (only when the policy allows).
    """
    if nan_policy not in NAN_POLICIES:
        raise ConfigError(f"unknown NaN policy '{nan_policy}' (choose from {', '.join(NAN_POLICIES)})")
    n_cycles = len(cycles)
    n_rows = int(cycles.start[-1] + cycles.length[-1])
    row_cycle = np.repeat(np.arange(n_cycles, dtype=np.int32), cycles.length)
    row_pos = (np.arange(n_rows, dtype=np.int64) - np.repeat(cycles.start, cycles.length)).astype(np.int32)
    n_steps = outputs[0].shape[1] if outputs else 0
    n_sig = len(signal_names)
    bad = np.zeros(n_cycles, dtype=bool)
    offset = 0
    for batch in batches:
        b = batch.num_rows
        rc = row_cycle[offset : offset + b]
        rp = row_pos[offset : offset + b]
        offset += b
        keep = (plan.split[rc] >= 0) & (rp % divider == 0) & (rp // divider < n_steps)
        if not keep.any():
            continue
        vals = np.empty((int(keep.sum()), n_sig), dtype=np.float32)
        with np.errstate(over="ignore"):  # beyond float32 becomes inf here and is reported below
            for j in range(n_sig):
                col = batch.column(j).to_numpy(zero_copy_only=False)
                vals[:, j] = col[keep]
        finite = np.isfinite(vals)
        if not finite.all():
            rows, cols = np.nonzero(~finite)
            cyc_ids = rc[keep][rows]
            if nan_policy == "error":
                raw = batch.column(int(cols[0])).to_numpy(zero_copy_only=False)[keep][rows[0]]
                if np.isnan(vals[rows[0], cols[0]]):
                    what = "NaN"
                elif np.isfinite(float(raw)):  # finite in the file, beyond float32 (|x| > 3.4e38)
                    what = f"value {float(raw):g} (beyond the float32 range of ±3.4e38)"
                else:
                    what = "infinite value"
                raise DataError(
                    f"{source}: {what} in cycle {cycles.sample_id[cyc_ids[0]]}, signal '{signal_names[cols[0]]}' "
                    f"({len(np.unique(cyc_ids))} cycle(s) affected in this block; choose --nan-policy drop-cycle or interpolate)"
                )
            bad[np.unique(cyc_ids)] = True
            vals[~finite] = np.nan
        kc, kp = rc[keep], rp[keep] // divider
        for k, out in enumerate(outputs):
            sel = plan.split[kc] == k
            if sel.any():
                out[plan.row[kc[sel]], kp[sel]] = vals[sel]
    if offset != n_rows:
        raise DataError(f"{source}: signal columns have {offset} rows, label columns {n_rows}")
    return bad


def interpolate_gaps(x: np.ndarray, mask: np.ndarray, sample_id: np.ndarray, signal_names: Sequence[str], source: str) -> None:
    """Fill NaN at real steps by linear interpolation in time, per cycle and signal (in place).

    x: (N, T, S) float32 with NaN gaps; mask: (N, T). A signal that is NaN on every step of a
    cycle cannot be interpolated and raises ``DataError``.
    """
    for i in range(x.shape[0]):
        t_real = int(mask[i].sum())
        cyc = x[i, :t_real]
        holes = np.isnan(cyc)
        if not holes.any():
            continue
        for s in np.flatnonzero(holes.any(axis=0)).tolist():
            good = ~holes[:, s]
            if not good.any():
                raise DataError(f"{source}: signal '{signal_names[s]}' of cycle {sample_id[i]} has no finite value to interpolate from")
            steps = np.arange(t_real)
            cyc[holes[:, s], s] = np.interp(steps[holes[:, s]], steps[good], cyc[good, s])


def fit_scaler(x: np.ndarray, mask: np.ndarray, signal_names: Sequence[str], chunk: int = 64) -> Scaler:
    """Per-signal mean/std over the real rows of ``x`` (N, T, S); constant signals get std 1.

    Accumulates in float64 around a per-signal shift (the first real row) for accuracy.
    """
    n, _, s = x.shape
    real = mask.sum()
    if real == 0:
        raise DataError("the training split has no real time steps")
    first = np.argwhere(mask)[0]
    shift = x[first[0], first[1]].astype(np.float64)
    total = np.zeros(s)
    total_sq = np.zeros(s)
    for i in range(0, n, chunk):
        rows = x[i : i + chunk][mask[i : i + chunk]].astype(np.float64) - shift
        total += rows.sum(axis=0)
        total_sq += np.square(rows).sum(axis=0)
    mean_shifted = total / real
    var = np.maximum(total_sq / real - mean_shifted**2, 0.0)
    std = np.sqrt(var)
    mean = mean_shifted + shift
    tiny = std <= 1e-12 * np.maximum(1.0, np.abs(mean))
    std[tiny] = 1.0
    return Scaler(mean=mean, std=std, signal_names=tuple(signal_names))


def standardise_inplace(x: np.ndarray, mask: np.ndarray, scaler: Scaler, chunk: int = 64) -> None:
    """x <- (x - mean) / std on real rows, 0 on padding; in place, chunked over cycles."""
    mean = scaler.mean.astype(np.float32)
    inv = (1.0 / scaler.std).astype(np.float32)
    for i in range(0, x.shape[0], chunk):
        part = x[i : i + chunk]
        part -= mean
        part *= inv
        part[~mask[i : i + chunk]] = 0.0


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_real(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and bool(np.isfinite(float(v)))


def check_load_options(*, signals: object, frequency_divider: object, train_fraction: object, seed: object,
                       nan_policy: object, min_rows: object, train_share: object = 0.5, with_events: object = False) -> None:
    """``ConfigError`` naming the first loader option of the wrong type or out of range.

    Both loaders call it first, so that a bad option is named before any file is read (and
    never ends as a ``TypeError`` deep inside numpy).
    """
    if not (signals is None or isinstance(signals, str)
            or (isinstance(signals, (list, tuple)) and all(isinstance(s, str) for s in signals))):
        raise ConfigError(f"signals must be a group name, a signal name / glob or a list of them, got {signals!r}")
    if not _is_int(frequency_divider) or int(frequency_divider) < 1:  # type: ignore[call-overload]
        raise ConfigError(f"frequency_divider must be an integer >= 1, got {frequency_divider!r}")
    if not _is_real(train_fraction) or not 0.0 < float(train_fraction) <= 1.0:  # type: ignore[arg-type]
        raise ConfigError(f"train_fraction must be a number in (0, 1], got {train_fraction!r}")
    if not _is_real(train_share) or not 0.0 < float(train_share) < 1.0:  # type: ignore[arg-type]
        raise ConfigError(f"train_share must be a number in (0, 1), got {train_share!r}")
    if not _is_int(seed) or int(seed) < 0:  # type: ignore[call-overload]
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if not isinstance(nan_policy, str) or nan_policy not in NAN_POLICIES:
        raise ConfigError(f"unknown NaN policy {nan_policy!r} (choose from {', '.join(NAN_POLICIES)})")
    if not _is_int(min_rows) or int(min_rows) < 1:  # type: ignore[call-overload]
        raise ConfigError(f"min_rows must be an integer >= 1, got {min_rows!r}")
    if not isinstance(with_events, bool):
        raise ConfigError(f"with_events must be True or False, got {with_events!r}")


def check_rate(hz: object) -> None:
    """``ConfigError`` unless a given sample rate ``hz`` is None or a finite number > 0."""
    if hz is None:
        return
    if isinstance(hz, bool) or not isinstance(hz, (int, float, np.integer, np.floating)) or not np.isfinite(float(hz)) or float(hz) <= 0:
        raise ConfigError(f"hz must be a finite number > 0 (samples per second), got {hz!r}")


def check_time_order(time: np.ndarray, cycles: Cycles, source: str) -> None:
    """``DataError`` when the time column is not finite or goes backwards within a cycle.

    A new cycle may start at any time (each cycle's clock may restart at 0); within a cycle
    equal stamps are allowed (a logger's resolution), a step back is not: it means swapped or
    reversed rows, and the rate inferred from them would be wrong.
    """
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise DataError(f"{source}: the time column holds {time[bad[0]]} (row {int(bad[0])})")
    back = np.flatnonzero(np.diff(time) < 0) + 1
    if back.size:
        starts = set(cycles.start.tolist())
        inner = [r for r in back.tolist() if r not in starts]
        if inner:
            cyc = int(np.searchsorted(cycles.start, inner[0], side="right") - 1)
            raise DataError(f"{source}: time goes backwards within cycle {cycles.sample_id[cyc]} (row {inner[0]})")


#: Cycles whose median time steps differ by more than this share are refused as mixed rates.
RATE_TOLERANCE = 0.05


def check_uniform_rate(time: np.ndarray, cycles: Cycles, source: str) -> float | None:
    """The median per-cycle rate in Hz (None when no cycle has a positive time step).

    ``DataError`` naming two cycles when the cycles' own rates (1 / median positive time step)
    differ by more than ``RATE_TOLERANCE``: a table that mixes e.g. 100 Hz and 500 Hz cycles
    would otherwise be padded into one array with one ``hz`` and every duration would be wrong
    for some of them.
    """
    dt = np.diff(time)
    rates = np.full(len(cycles), np.nan)
    for c in range(len(cycles)):
        lo, n = int(cycles.start[c]), int(cycles.length[c])
        steps = dt[lo : lo + n - 1]
        steps = steps[steps > 0]
        if steps.size:
            rates[c] = 1.0 / float(np.median(steps))
    known = np.flatnonzero(np.isfinite(rates))
    if known.size == 0:
        return None
    lo, hi = known[np.argmin(rates[known])], known[np.argmax(rates[known])]
    if rates[hi] > rates[lo] * (1.0 + RATE_TOLERANCE):
        raise DataError(
            f"{source}: the cycles have different sample rates: cycle {cycles.sample_id[lo]} {rates[lo]:.4g} Hz, "
            f"cycle {cycles.sample_id[hi]} {rates[hi]:.4g} Hz; resample them to one rate (or split the file)"
        )
    return float(np.median(rates[known]))


def check_label_agreement(category: np.ndarray | None, anomaly: np.ndarray, sample_id: np.ndarray, source: str, *,
                          normal_id: int = 12, strict: bool = False) -> None:
    """``DataError`` naming a cycle whose ``anomaly`` flag contradicts its ``category`` (per-cycle arrays).

    Refused everywhere: an anomalous cycle in the NORMAL category (id ``normal_id`` or the name
    "normal"), and a category value given to normal and to anomalous cycles alike. With
    ``strict`` (the official layout, where NORMAL is the only normal category) a normal cycle
    in an anomaly category is refused too.
    """
    if category is None:
        return
    cat = np.asarray(category)
    key: np.ndarray
    if cat.dtype.kind in "iuf":
        is_normal_cat = cat == normal_id
        key = cat.astype(np.float64)
    else:
        text = np.char.lower(np.char.strip(cat.astype(str)))
        is_normal_cat = text == "normal"
        key = text
    hit = np.flatnonzero(anomaly & is_normal_cat)
    if hit.size:
        i = int(hit[0])
        raise DataError(f"{source}: cycle {sample_id[i]} is labelled anomalous (anomaly=True) but its category is NORMAL "
                        f"({category[i]!r}); {hit.size} cycle(s) like it")
    if strict:
        hit = np.flatnonzero(~anomaly & ~is_normal_cat)
        if hit.size:
            i = int(hit[0])
            raise DataError(f"{source}: cycle {sample_id[i]} is labelled normal (anomaly=False) but its category is "
                            f"{category[i]!r}, not NORMAL ({normal_id}); {hit.size} cycle(s) like it")
    both = np.intersect1d(key[anomaly], key[~anomaly])
    if both.size:
        value = both[0]
        a = int(np.flatnonzero(anomaly & (key == value))[0])
        n = int(np.flatnonzero(~anomaly & (key == value))[0])
        raise DataError(f"{source}: category {category[a]!r} labels both anomalous cycles (e.g. {sample_id[a]}) and normal "
                        f"cycles (e.g. {sample_id[n]}); a category must be normal or anomalous")


def estimate_hz(time: np.ndarray, cycles: Cycles) -> float:
    """Sample rate from the median positive time step within cycles.

    Loggers jitter (voraus-AD's 100 Hz file steps about 0.01006 s), so a rate within 3 % of a
    nominal value (1, 2, 2.5 or 5 times a power of ten: 10, 50, 100, 500 Hz ...) is snapped to it.
    """
    dt = np.diff(time)
    same = np.ones(dt.shape, dtype=bool)
    same[cycles.start[1:] - 1] = False
    steps = dt[same & (dt > 0)]
    if steps.size == 0:
        raise DataError("cannot infer the sample rate: the time column never increases within a cycle")
    hz = 1.0 / float(np.median(steps))
    decade = 10.0 ** np.floor(np.log10(hz))
    for nominal in (decade, 2 * decade, 2.5 * decade, 5 * decade, 10 * decade):
        if abs(hz - nominal) <= 0.03 * nominal:
            return float(nominal)
    return hz


def build_dataset(
    *,
    batches: Iterable[pa.RecordBatch],
    cycles: Cycles,
    is_train: np.ndarray,
    anomaly: np.ndarray,
    category: np.ndarray,
    variant: np.ndarray,
    signal_names: Sequence[str],
    hz: float,
    divider: int,
    train_fraction: float,
    seed: int,
    nan_policy: NanPolicy,
    source: str,
    category_names: Mapping[int, str],
    onset: np.ndarray | None = None,
    end: np.ndarray | None = None,
    info: Mapping[str, object] | None = None,
) -> Dataset:
    """Assemble train / test ``Episodes`` from a table's cycles (see module docstring).

    is_train, anomaly, category, variant, onset, end: (C,) per cycle, in table order.
    Cycles are padded to the longest (selected) training cycle; longer test cycles are truncated.
    """
    from vorausad.data.episodes import Episodes

    if not isinstance(divider, (int, np.integer)) or divider < 1:
        raise ConfigError(f"frequency_divider must be an integer >= 1, got {divider!r}")
    if not 0.0 < float(train_fraction) <= 1.0:
        raise ConfigError(f"train_fraction must be in (0, 1], got {train_fraction!r}")
    if nan_policy not in NAN_POLICIES:
        raise ConfigError(f"unknown NaN policy '{nan_policy}' (choose from {', '.join(NAN_POLICIES)})")
    train_idx = np.flatnonzero(is_train)
    if train_idx.size == 0:
        raise DataError(f"{source}: the train split is empty")
    if train_idx.size and anomaly[train_idx].any():
        bad = cycles.sample_id[train_idx[anomaly[train_idx]][0]]
        raise DataError(f"{source}: training cycle {bad} is labelled anomalous; the train split must hold normal cycles only")
    if train_fraction < 1.0:
        k = max(1, int(round(train_fraction * train_idx.size)))
        rng = np.random.default_rng(seed)
        train_idx = np.sort(rng.choice(train_idx, size=k, replace=False))
    test_idx = np.flatnonzero(~is_train)
    steps = steps_after_divider(cycles.length, divider)
    n_steps = int(steps[train_idx].max())
    n_sig = len(signal_names)

    split = np.full(len(cycles), -1, dtype=np.int8)
    row = np.zeros(len(cycles), dtype=np.int64)
    split[train_idx], row[train_idx] = 0, np.arange(train_idx.size)
    split[test_idx], row[test_idx] = 1, np.arange(test_idx.size)
    x_train = np.full((train_idx.size, n_steps, n_sig), np.nan, dtype=np.float32)
    x_test = np.full((test_idx.size, n_steps, n_sig), np.nan, dtype=np.float32)
    bad = stream_into(
        batches, cycles, Plan(split, row), [x_train, x_test],
        signal_names=signal_names, divider=divider, nan_policy=nan_policy, source=source,
    )
    ar = np.arange(n_steps)
    mask_train = ar[None, :] < steps[train_idx, None]
    mask_test = ar[None, :] < steps[test_idx, None]

    notes: list[str] = []
    if bad.any():
        if nan_policy == "drop-cycle":
            notes.append(f"dropped {int(bad.sum())} cycle(s) with non-finite values: {cycles.sample_id[bad][:10].tolist()}")
            keep_tr, keep_te = ~bad[train_idx], ~bad[test_idx]
            if not keep_tr.any():
                raise DataError(f"{source}: every training cycle holds non-finite values; nothing left after drop-cycle")
            train_idx, x_train, mask_train = train_idx[keep_tr], x_train[keep_tr], mask_train[keep_tr]
            test_idx, x_test, mask_test = test_idx[keep_te], x_test[keep_te], mask_test[keep_te]
        else:
            notes.append(f"interpolated non-finite values in {int(bad.sum())} cycle(s)")
            interpolate_gaps(x_train, mask_train, cycles.sample_id[train_idx], signal_names, source)
            interpolate_gaps(x_test, mask_test, cycles.sample_id[test_idx], signal_names, source)

    scaler = fit_scaler(x_train, mask_train, signal_names)
    standardise_inplace(x_train, mask_train, scaler)
    standardise_inplace(x_test, mask_test, scaler)
    out_hz = float(hz) / divider
    names = dict(category_names)

    def episodes(idx: np.ndarray, x: np.ndarray, mask: np.ndarray) -> Episodes:
        return Episodes(
            x=x,
            mask=mask,
            anomaly=anomaly[idx].astype(bool),
            category=category[idx].astype(np.int64),
            variant=variant[idx].astype(np.int64),
            sample_id=cycles.sample_id[idx].astype(np.int64),
            signal_names=tuple(signal_names),
            hz=out_hz,
            onset=None if onset is None else onset[idx].astype(np.float64),
            end=None if end is None else end[idx].astype(np.float64),
            category_names=names,
        )

    src = dict(info or {})
    src.update(
        {
            "frequency_divider": int(divider),
            "train_fraction": float(train_fraction),
            "seed": int(seed),
            "nan_policy": nan_policy,
            "n_steps": n_steps,
            "truncated_test_cycles": int((steps[test_idx] > n_steps).sum()),
            "notes": notes,
        }
    )
    return Dataset(
        train=episodes(train_idx, x_train, mask_train),
        test=episodes(test_idx, x_test, mask_test),
        scaler=scaler,
        source=src,
    )
