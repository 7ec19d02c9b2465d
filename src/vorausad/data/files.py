"""Opening table files (parquet / CSV) with clear errors for missing or foreign files."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import pyarrow as pa
import pyarrow.parquet as pq

from vorausad.errors import DataError

TableKind = Literal["parquet", "csv"]


def table_kind(path: str | os.PathLike[str]) -> TableKind:
    """'parquet' or 'csv' for ``path``, by content; ``DataError`` for anything else or a missing file."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"file not found: {p}")
    if p.is_dir():
        raise DataError(f"{p} is a folder, not a data file")
    try:
        with p.open("rb") as fh:
            head = fh.read(4)
            if head == b"PAR1":
                fh.seek(-4, os.SEEK_END)
                if fh.read(4) != b"PAR1":
                    raise DataError(f"{p} is a truncated or corrupt parquet file")
                return "parquet"
    except OSError as exc:
        raise DataError(f"cannot read {p}: {exc.strerror}") from None
    name = p.name.lower()
    if name.endswith((".csv", ".csv.gz", ".txt")):
        return "csv"
    raise DataError(f"{p} is neither a parquet file nor a CSV file (.csv)")


def open_parquet(path: str | os.PathLike[str]) -> pq.ParquetFile:
    """A ``ParquetFile`` for ``path``; every failure becomes a one-line ``DataError``."""
    if table_kind(path) != "parquet":
        raise DataError(f"{path} is not a parquet file")
    try:
        # pre_buffer=False: pyarrow's default pre-buffering reads ahead the selected columns of
        # every row group while iter_batches streams, which for a full voraus-AD file holds the
        # whole compressed file in memory (1.8 GiB measured); without it the stream stays small.
        return pq.ParquetFile(str(path), pre_buffer=False)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path} is not a readable parquet file: {str(exc).splitlines()[0]}") from None


def read_csv(path: str | os.PathLike[str]) -> pa.Table:
    """The whole CSV ``path`` as an arrow table (types inferred by pyarrow)."""
    import pyarrow.csv as pacsv

    try:
        return pacsv.read_csv(str(path))
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path} is not a readable CSV file: {str(exc).splitlines()[0]}") from None


def require_columns(names: list[str], required: list[str], *, source: str) -> None:
    """Raise ``DataError`` naming every required column that ``names`` lacks."""
    missing = [c for c in required if c not in names]
    if missing:
        raise DataError(f"{source} lacks required column(s): {', '.join(missing)}")
