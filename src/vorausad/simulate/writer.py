"""Write simulated cycles in the official voraus-AD parquet layout, streaming and atomically.

Layout: a pandas-style ``index`` int64 column (global row number), then ``schema.ALL_COLUMNS`` in
order with the official dtypes. Ground truth goes into the file's key-value metadata under
``vorausad.events`` (JSON list of ``{"sample", "onset", "end"}``), never into extra columns.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vorausad.errors import DataError
from vorausad.schema import ALL_COLUMNS, INDEX_COLUMN, MACHINE_SIGNALS, META_DTYPES, NORMAL_CATEGORY, SIGNAL_DTYPE
from vorausad.simulate.cycle import CycleResult

EVENTS_KEY = b"vorausad.events"
SIMULATOR_KEY = b"vorausad.simulator"


def arrow_schema() -> pa.Schema:
    """The official arrow schema: ``index`` + the 137 columns (138 fields)."""
    fields = [pa.field(INDEX_COLUMN, pa.int64())]
    for name in ALL_COLUMNS:
        dtype = META_DTYPES.get(name, SIGNAL_DTYPE)
        fields.append(pa.field(name, pa.from_numpy_dtype(np.dtype(dtype))))
    return pa.schema(fields)


def _pandas_metadata(schema: pa.Schema) -> bytes:
    cols = [
        {"field_name": f.name, "metadata": None, "name": f.name, "numpy_type": np.dtype(f.type.to_pandas_dtype()).name, "pandas_type": _pandas_type(f.type)}
        for f in schema
    ]
    meta = {
        "column_indexes": [{"field_name": None, "metadata": None, "name": None, "numpy_type": "object", "pandas_type": "mixed-integer"}],
        "columns": cols,
        "creator": {"library": "vorausad", "version": "simulate"},
        "index_columns": [INDEX_COLUMN],
        "pandas_version": "2.0.0",
        "partition_columns": [],
    }
    return json.dumps(meta).encode()


def _pandas_type(t: pa.DataType) -> str:
    if pa.types.is_boolean(t):
        return "bool"
    if pa.types.is_floating(t):
        return "float64"
    return str(np.dtype(t.to_pandas_dtype()))


def cycle_table(cycle: CycleResult, start_index: int, schema: pa.Schema) -> pa.Table:
    """One cycle as an arrow table in the official layout; rows start at ``start_index``."""
    n = cycle.n_rows
    anomaly = cycle.category != NORMAL_CATEGORY
    action = cycle.action.astype(np.uint8)
    cols: list[pa.Array] = [
        pa.array(np.arange(start_index, start_index + n, dtype=np.int64)),
        pa.array(cycle.time.astype(np.float64)),
        pa.array(np.full(n, cycle.sample, np.int64)),
        pa.array(np.full(n, anomaly, np.bool_)),
        pa.array(np.full(n, cycle.category, np.int64)),
        pa.array(np.full(n, cycle.setting, np.int64)),
        pa.array(action),
        pa.array((action % 2 == 1).astype(np.int64)),
    ]
    cols += [pa.array(np.ascontiguousarray(cycle.signals[name], dtype=np.float64)) for name in MACHINE_SIGNALS]
    return pa.Table.from_arrays(cols, schema=schema)


def check_writable(out: Path) -> None:
    """Raise DataError when ``out``'s folder is missing or cannot be written."""
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise DataError(f"cannot write {out}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise DataError(f"cannot write {out}: folder {folder} is not writable")
    if out.is_dir():
        raise DataError(f"cannot write {out}: it is a folder")


def write_cycles(out: Path, groups: Iterable[list[CycleResult]], *, extra_metadata: dict[bytes, bytes] | None = None) -> Path:
    """Stream groups of cycles (one row group each) to ``out`` via a temp file + ``os.replace``.

    An interrupted run leaves only the temp file (removed on error), never a half ``out``.
    """
    out = Path(out)
    check_writable(out)
    schema = arrow_schema()
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent if str(out.parent) else ".")
    os.close(fd)
    tmp = Path(tmp_name)
    events: list[dict] = []
    try:
        # dictionary encoding only pays off for the label columns; on the float signals it
        # costs most of the write time and makes the file larger
        labels = [name for name in META_DTYPES if name != "time"]
        writer = pq.ParquetWriter(tmp, schema, compression="snappy", store_schema=False, use_dictionary=labels)
        try:
            row = 0
            for group in groups:
                tables = []
                for cycle in group:
                    tables.append(cycle_table(cycle, row, schema))
                    row += cycle.n_rows
                    if cycle.category != NORMAL_CATEGORY:
                        events.append({"sample": int(cycle.sample), "onset": _num(cycle.onset), "end": _num(cycle.end)})
                if tables:
                    writer.write_table(pa.concat_tables(tables), row_group_size=sum(t.num_rows for t in tables))
            meta = {b"pandas": _pandas_metadata(schema), EVENTS_KEY: json.dumps(events).encode()}
            meta.update(extra_metadata or {})
            writer.add_key_value_metadata(meta)
        finally:
            writer.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def _num(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else round(float(x), 6)


def read_events(path: str | os.PathLike) -> list[dict]:
    """The ground-truth events stored in a simulated file (empty list for other files)."""
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(EVENTS_KEY)
    return [] if raw is None else json.loads(raw)
