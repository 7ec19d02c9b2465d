"""Your own robot's data: a long table (parquet or CSV) -> the same ``Dataset``.

Layout: one row per time step. Required columns: ``sample`` (cycle id; a cycle's rows are
contiguous) and ``time`` (seconds, or a timestamp; non-decreasing within a cycle). Optional
per-cycle label columns: ``anomaly`` (bool or 0/1), ``category`` (int or string), ``variant``
(int), ``split`` ("train" / "test"). Every other column is a signal and must be numeric,
unless ``signals`` selects a subset (names, globs or a voraus-AD group name).

Split rule when there is no ``split`` column: the first ``train_share`` (default 70 %) of the
normal cycles, in the order they appear in the file (like a cell that records its training
data first), form the train split; the remaining normal cycles and all anomalous cycles form
the test split. Without an ``anomaly`` column every cycle counts as normal.

Labels must agree: a category value given to both normal and anomalous cycles, or an
anomalous cycle in the category NORMAL (id 12 / the name "normal"), is an error naming the
cycle (a table with contradicting labels would give a "normal" row with a meaningless AUROC).
All cycles must have the same sample rate (median time step within 5 %), and time must not go
backwards within a cycle.

Category ids: integer categories are kept; string categories of anomalous cycles get ids
0..K-1 in sorted order and normal cycles get id K named "NORMAL". Without a ``category``
column, anomalous cycles get 0 ("ANOMALY") and normal ones 1 ("NORMAL").
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from vorausad import schema
from vorausad.data._assemble import (
    NanPolicy,
    build_dataset,
    check_label_agreement,
    check_load_options,
    check_numeric,
    check_rate,
    check_time_order,
    check_uniform_rate,
    estimate_hz,
    find_cycles,
)
from vorausad.data.episodes import Dataset
from vorausad.data.files import check_unique_columns, read_csv, require_columns, table_kind
from vorausad.data.signals import SignalSpec, resolve_signals
from vorausad.errors import ConfigError, DataError

_BATCH_ROWS = 65_536


def load_episodes(
    path: str | os.PathLike[str],
    *,
    signals: SignalSpec = None,
    sample_column: str = "sample",
    time_column: str = "time",
    anomaly_column: str = "anomaly",
    category_column: str = "category",
    variant_column: str = "variant",
    split_column: str = "split",
    train_share: float = 0.7,
    frequency_divider: int = 1,
    train_fraction: float = 1.0,
    seed: int = 0,
    nan_policy: NanPolicy = "error",
    min_rows: int = 16,
    hz: float | None = None,
) -> Dataset:
    """Load a generic long table of robot cycles (see the module docstring for the layout).

    Args:
        path: parquet or CSV file.
        signals: None (every non-label column), or names / globs / a voraus-AD group name.
        train_share: share of normal cycles (in file order) that train, when there is no split column.
        hz: sample rate; inferred from the time column when None. A given rate must be a finite
            number > 0 (``ConfigError``); the cycles' own rates must agree with each other
            either way (``DataError`` naming two cycles that differ).
        Other arguments as in ``load_voraus``.
    """
    source = str(path)
    check_load_options(signals=signals, frequency_divider=frequency_divider, train_fraction=train_fraction, seed=seed,
                       nan_policy=nan_policy, min_rows=min_rows, train_share=train_share)
    check_rate(hz)
    kind = table_kind(path)
    if kind == "parquet":
        from vorausad.data.files import open_parquet

        check_unique_columns(list(open_parquet(path).schema_arrow.names), source=source)
    try:
        table = pq.read_table(str(path)) if kind == "parquet" else read_csv(path)
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{source} is not a readable parquet file: {str(exc).splitlines()[0]}") from None
    names = list(table.column_names)
    check_unique_columns(names, source=source)
    if table.num_rows == 0:
        raise DataError(f"{source} has no rows")
    require_columns(names, [sample_column, time_column], source=source)
    if not 0.0 < train_share < 1.0:
        raise ConfigError(f"train_share must be in (0, 1), got {train_share!r}")
    label_cols = {sample_column, time_column, anomaly_column, category_column, variant_column, split_column}
    reserved = label_cols | set(schema.META_COLUMNS) | {schema.INDEX_COLUMN}
    candidates = [c for c in names if c not in reserved]
    if signals is None:
        chosen = tuple(candidates)
        if not chosen:
            raise DataError(f"{source} has no signal columns (only {', '.join(names)})")
    else:
        chosen = resolve_signals(signals, candidates, source=source)
    check_numeric(table.schema, chosen, source=source)

    sample = _column(table, sample_column, source)
    if sample.dtype.kind not in "iuO" and sample.dtype.kind != "U":
        if sample.dtype.kind == "f" and np.all(np.mod(sample, 1) == 0):
            sample = sample.astype(np.int64)
    time = _time_seconds(table, time_column, source)
    per_row: dict[str, np.ndarray] = {}
    if anomaly_column in names:
        per_row["anomaly"] = _anomaly(table, anomaly_column, source)
    if category_column in names:
        per_row["category"] = _column(table, category_column, source)
    if variant_column in names:
        per_row["variant"] = _column(table, variant_column, source)
    if split_column in names:
        per_row["split"] = _split(table, split_column, source)
    cycles = find_cycles(sample, per_row, source=source, min_rows=min_rows)
    check_time_order(time, cycles, source)
    n = len(cycles)

    anomaly = cycles.labels.get("anomaly", np.zeros(n, dtype=bool)).astype(bool)
    check_label_agreement(cycles.labels.get("category"), anomaly, cycles.sample_id, source)
    category, category_names = _categories(cycles.labels.get("category"), anomaly)
    variant = cycles.labels["variant"].astype(np.int64) if "variant" in cycles.labels else np.full(n, -1, dtype=np.int64)
    if "split" in cycles.labels:
        is_train = cycles.labels["split"]
    else:
        normal_idx = np.flatnonzero(~anomaly)
        is_train = np.zeros(n, dtype=bool)
        is_train[normal_idx[: int(np.floor(train_share * normal_idx.size))]] = True
    if not is_train.any():
        raise DataError(f"{source}: the train split is empty (no normal cycle to train on)")
    measured = check_uniform_rate(time, cycles, source)
    rate = float(hz) if hz is not None else estimate_hz(time, cycles)
    if hz is None and measured is None:
        raise DataError(f"{source}: cannot infer the sample rate: the time column never increases within a cycle (pass hz=...)")
    sample_ids = cycles.sample_id
    if sample_ids.dtype.kind not in "iu":
        sample_ids = np.arange(n, dtype=np.int64)  # string ids: number cycles in file order
        cycles = type(cycles)(sample_id=sample_ids, start=cycles.start, length=cycles.length, labels=cycles.labels)
    stat = Path(path).stat()
    return build_dataset(
        batches=table.select(list(chosen)).to_batches(max_chunksize=_BATCH_ROWS),
        cycles=cycles,
        is_train=is_train,
        anomaly=anomaly,
        category=category,
        variant=variant,
        signal_names=chosen,
        hz=rate,
        divider=frequency_divider,
        train_fraction=train_fraction,
        seed=seed,
        nan_policy=nan_policy,
        source=source,
        category_names=category_names,
        info={"path": str(Path(path).resolve()), "format": f"generic-{kind}", "bytes": stat.st_size, "mtime": stat.st_mtime,
              "split_rule": "split column" if "split" in cycles.labels else f"first {train_share:.0%} of normal cycles"},
    )


def _column(table: pa.Table, name: str, source: str) -> np.ndarray:
    col = table.column(name)
    if col.null_count:
        raise DataError(f"{source}: column '{name}' has {col.null_count} empty value(s)")
    return col.to_numpy(zero_copy_only=False)


def _time_seconds(table: pa.Table, name: str, source: str) -> np.ndarray:
    col = table.column(name)
    if pa.types.is_timestamp(col.type):
        ns = pc.cast(col, pa.timestamp("ns")).cast(pa.int64()).to_numpy(zero_copy_only=False)
        return (ns - ns[0]) / 1e9
    if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
        raise DataError(f"{source}: time column '{name}' is not numeric or a timestamp ({col.type})")
    return _column(table, name, source).astype(np.float64)


def _anomaly(table: pa.Table, name: str, source: str) -> np.ndarray:
    values = _column(table, name, source)
    if values.dtype == bool:
        return values
    if values.dtype.kind in "iuf" and np.isin(values, (0, 1)).all():
        return values.astype(bool)
    raise DataError(f"{source}: column '{name}' must be boolean or 0/1")


def _split(table: pa.Table, name: str, source: str) -> np.ndarray:
    values = np.char.lower(_column(table, name, source).astype(str))
    unknown = sorted(set(np.unique(values)) - {"train", "test"})
    if unknown:
        raise DataError(f"{source}: column '{name}' must hold 'train' or 'test', found {', '.join(unknown[:3])}")
    return values == "train"


def _categories(raw: np.ndarray | None, anomaly: np.ndarray) -> tuple[np.ndarray, dict[int, str]]:
    n = anomaly.shape[0]
    if raw is None:
        return np.where(anomaly, 0, 1).astype(np.int64), {0: "ANOMALY", 1: "NORMAL"}
    if raw.dtype.kind in "iu" or (raw.dtype.kind == "f" and np.all(np.mod(raw, 1) == 0)):
        ids = raw.astype(np.int64)
        names = {int(i): schema.CATEGORIES.get(int(i), f"CATEGORY_{int(i)}") for i in np.unique(ids)}
        return ids, names
    text = raw.astype(str)
    labels = sorted(set(text[anomaly].tolist()))
    ids = np.full(n, len(labels), dtype=np.int64)
    for k, lab in enumerate(labels):
        ids[(text == lab) & anomaly] = k
    names = {k: lab for k, lab in enumerate(labels)}
    names[len(labels)] = "NORMAL"
    return ids, names
