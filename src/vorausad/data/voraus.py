"""Reader of the official voraus-AD parquet files (``voraus-ad-dataset-100hz.parquet`` / ``-500hz``).

Train = cycles with setting 72 (PRE_A), test = all other cycles. Cycles are padded to the
longest training cycle (test cycles longer than that are truncated) and carry a mask; the
frequency divider keeps every k-th row of each cycle, counted from the cycle's start. Signals
are standardised with statistics of the (selected) training rows only.

Refused with a ``DataError`` naming the column, cycle or row (the reference loader accepts them
and computes on): duplicate column names, a time column that is not finite or goes backwards
within a cycle (swapped or reversed rows would also give a wrong sample rate), cycles whose
sample rates differ by more than 5 %, and an ``anomaly`` flag that contradicts the category
(anomalous in NORMAL, or normal in an anomaly category: such a cycle would make a "Normal" row
in the results table or count an anomaly as a normal).

Differences from the reference loader, on purpose: longer test cycles are truncated (batching
works), padding is masked (it never counts in a loss or score), the divider is applied per cycle
(not on the global row index), and no pandas DataFrame of float64 copies is built: the signal
columns are streamed in record batches into the float32 output arrays.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa

from vorausad import schema
from vorausad.data._assemble import (
    NanPolicy,
    build_dataset,
    check_label_agreement,
    check_load_options,
    check_numeric,
    check_time_order,
    check_uniform_rate,
    estimate_hz,
    find_cycles,
)
from vorausad.data.episodes import Dataset
from vorausad.data.files import check_unique_columns, open_parquet, require_columns
from vorausad.data.signals import SignalSpec, resolve_signals
from vorausad.errors import DataError

#: Schema-metadata key under which the simulator stores per-cycle ground truth (onset / end).
EVENTS_KEY = b"vorausad.events"
_LABEL_COLUMNS = ["sample", "anomaly", "category", "setting"]
_BATCH_ROWS = 65_536


def load_voraus(
    path: str | os.PathLike[str],
    *,
    signals: SignalSpec = "machine",
    frequency_divider: int = 1,
    train_fraction: float = 1.0,
    seed: int = 0,
    with_events: bool = False,
    nan_policy: NanPolicy = "error",
    min_rows: int = 16,
) -> Dataset:
    """Load an official-layout voraus-AD parquet file.

    Args:
        path: the parquet file (real or simulated, same layout).
        signals: a group name from ``schema.SIGNAL_GROUPS`` ("machine" = all 130), signal
            names or globs (list or comma-separated string).
        frequency_divider: keep every k-th row of each cycle (10 turns 100 Hz into 10 Hz).
        train_fraction: seeded random fraction of the training cycles to keep (ablation).
        seed: seed of that subset.
        with_events: also read per-cycle ground-truth onset / end (seconds) where the file has
            them (simulated files); otherwise ``onset`` / ``end`` are ``None``.
        nan_policy: what to do with NaN / inf in signals: "error" (default; names cycle and
            signal), "drop-cycle", or "interpolate" (linear in time within the cycle).
        min_rows: cycles with fewer rows are an error.

    Returns:
        ``Dataset`` with ``train`` / ``test`` ``Episodes``: x (N, T, S) float32, mask (N, T).
    """
    check_load_options(signals=signals, frequency_divider=frequency_divider, train_fraction=train_fraction, seed=seed,
                       nan_policy=nan_policy, min_rows=min_rows, with_events=with_events)
    pf = open_parquet(path)
    source = str(path)
    arrow_schema = pf.schema_arrow
    names = list(arrow_schema.names)
    check_unique_columns(names, source=source)
    require_columns(names, _LABEL_COLUMNS + ["time"], source=source)
    available = [s for s in schema.MACHINE_SIGNALS if s in names]
    if not available:
        raise DataError(f"{source} has none of the 130 voraus-AD machine signals; for your own data use load_episodes")
    chosen = resolve_signals(signals, available, source=source)
    check_numeric(arrow_schema, chosen, source=source)

    try:
        meta = pf.read(columns=_LABEL_COLUMNS + ["time"])
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{source} is damaged: its label columns cannot be read ({str(exc).splitlines()[0]})") from None
    sample = meta.column("sample").to_numpy(zero_copy_only=False)
    labels = {c: meta.column(c).to_numpy(zero_copy_only=False) for c in ("anomaly", "category", "setting")}
    cycles = find_cycles(sample, labels, source=source, min_rows=min_rows)
    time = meta.column("time").to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    if not np.isfinite(time).all():
        row = int(np.flatnonzero(~np.isfinite(time))[0])
        raise DataError(f"{source}: the time column holds {time[row]} (row {row})")
    check_time_order(time, cycles, source)
    check_uniform_rate(time, cycles, source)
    hz = estimate_hz(time, cycles)
    check_label_agreement(cycles.labels["category"], cycles.labels["anomaly"].astype(bool), cycles.sample_id, source,
                          normal_id=schema.NORMAL_CATEGORY, strict=True)
    del meta, sample, labels, time

    setting = cycles.labels["setting"].astype(np.int64)
    is_train = setting == schema.TRAIN_SETTING
    if not is_train.any():
        raise DataError(f"{source}: the train split is empty (no cycle has setting {schema.TRAIN_SETTING} PRE_A)")
    onset = end = None
    if with_events:
        onset, end = _read_events(arrow_schema.metadata or {}, cycles.sample_id, source)

    stat = Path(path).stat()
    info = {"path": str(Path(path).resolve()), "format": "voraus", "bytes": stat.st_size, "mtime": stat.st_mtime,
            "signals": signals if isinstance(signals, str) or signals is None else list(signals), "file_hz": hz}
    try:
        return build_dataset(
            batches=pf.iter_batches(batch_size=_BATCH_ROWS, columns=list(chosen)),
            cycles=cycles,
            is_train=is_train,
            anomaly=cycles.labels["anomaly"].astype(bool),
            category=cycles.labels["category"].astype(np.int64),
            variant=setting,
            signal_names=chosen,
            hz=hz,
            divider=frequency_divider,
            train_fraction=train_fraction,
            seed=seed,
            nan_policy=nan_policy,
            source=source,
            category_names=dict(schema.CATEGORIES),
            onset=onset,
            end=end,
            info=info,
        )
    except (pa.ArrowException, OSError) as exc:  # a damaged data page (parquet has no checksums), found while streaming
        raise DataError(f"{source} is damaged: its signal columns cannot be read ({str(exc).splitlines()[0]})") from None


def _read_events(metadata: dict[bytes, bytes], sample_id: np.ndarray, source: str) -> tuple[np.ndarray, np.ndarray]:
    """(C,) onset and end seconds per cycle from the schema metadata (NaN where absent)."""
    onset = np.full(sample_id.shape, np.nan)
    end = np.full(sample_id.shape, np.nan)
    raw = metadata.get(EVENTS_KEY)
    if raw is None:
        return onset, end
    try:
        events = json.loads(raw)
        pos = {int(s): i for i, s in enumerate(sample_id)}
        for ev in events:
            i = pos.get(int(ev["sample"]))
            if i is None:
                continue
            onset[i] = np.nan if ev.get("onset") is None else float(ev["onset"])
            end[i] = np.nan if ev.get("end") is None else float(ev["end"])
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{source}: corrupt ground-truth events in the file metadata ({exc})") from None
    return onset, end
