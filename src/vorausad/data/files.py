"""Opening table files (parquet / CSV) with clear errors for missing or foreign files."""

from __future__ import annotations

import os
from collections.abc import Iterator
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
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{path} is not a readable parquet file: {str(exc).splitlines()[0]}") from None


def check_utf8(path: str | os.PathLike[str]) -> None:
    """``DataError`` naming the line and byte when the text file ``path`` is not UTF-8.

    pyarrow reads CSVs as UTF-8 only; a file saved in latin-1 / cp1252 (a spreadsheet's
    default on some systems) would otherwise fail deep inside with a decoding traceback, or be
    read with mangled names. A gzip file is checked after decompression.
    """
    import codecs
    import gzip

    p = Path(path)
    decoder = codecs.getincrementaldecoder("utf-8")()
    offset, lines = 0, 0
    opener = gzip.open if p.name.lower().endswith(".gz") else open
    try:
        with opener(p, "rb") as fh:
            for block in iter(lambda: fh.read(2**20), b""):
                try:
                    decoder.decode(block)
                except UnicodeDecodeError as exc:
                    bad = offset + exc.start
                    line = lines + block[: exc.start].count(b"\n") + 1
                    raise DataError(
                        f"{p} is not UTF-8 text (byte 0x{block[exc.start]:02x} at offset {bad}, line {line}); "
                        "save it as UTF-8 (e.g. iconv -f latin1 -t utf-8)"
                    ) from None
                offset += len(block)
                lines += block.count(b"\n")
            decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        raise DataError(f"{p} is not UTF-8 text (it ends inside a multi-byte character)") from None
    except (OSError, EOFError) as exc:
        raise DataError(f"cannot read {p}: {getattr(exc, 'strerror', None) or exc}") from None


def read_csv(path: str | os.PathLike[str]) -> pa.Table:
    """The whole CSV ``path`` as an arrow table (types inferred by pyarrow); UTF-8 is checked first."""
    import pyarrow.csv as pacsv

    check_utf8(path)
    try:
        return pacsv.read_csv(str(path))
    except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path} is not a readable CSV file: {str(exc).splitlines()[0]}") from None


def check_unique_columns(names: list[str], *, source: str) -> None:
    """``DataError`` naming the columns that appear more than once (which one would be used is a guess)."""
    seen: set[str] = set()
    dup: list[str] = []
    for n in names:
        if n in seen and n not in dup:
            dup.append(n)
        seen.add(n)
    if dup:
        raise DataError(f"{source} has duplicate column name(s): {', '.join(repr(d) for d in dup[:5])}; every column needs its own name")


def require_columns(names: list[str], required: list[str], *, source: str) -> None:
    """Raise ``DataError`` naming every required column that ``names`` lacks."""
    missing = [c for c in required if c not in names]
    if missing:
        raise DataError(f"{source} lacks required column(s): {', '.join(missing)}")


#: Files up to this size are hashed whole for ``file_fingerprint``.
FULL_HASH_BYTES = 64 * 2**20
_EDGE_BYTES = 2**20


def file_fingerprint(path: str | os.PathLike[str]) -> dict[str, object]:
    """A content fingerprint of a data file: its size and a BLAKE2b digest.

    Small files (up to 64 MiB: CSVs of your own cell, test fixtures) are hashed whole. Larger
    ones (the 1.8 GB voraus-AD file) are identified by their size, their first and last MiB
    and, for parquet, the whole footer: the footer holds the schema, every row group's row
    count, byte offsets and per-column min / max statistics and the key-value metadata, so a
    rewrite with other data changes it even where the size stays the same, and reading it
    costs milliseconds instead of seconds for a full hash. The modification time is left out
    on purpose: a copied or touched file with the same content is the same data.
    """
    import hashlib

    p = Path(path)
    table_kind(p)  # a missing file, a folder or a foreign file: the loaders' own messages
    try:
        size = p.stat().st_size
        h = hashlib.blake2b(digest_size=16)
        with p.open("rb") as fh:
            if size <= FULL_HASH_BYTES:
                for block in iter(lambda: fh.read(4 * 2**20), b""):
                    h.update(block)
                method = "blake2b of the whole file"
            else:
                h.update(fh.read(_EDGE_BYTES))
                fh.seek(size - _EDGE_BYTES)
                tail = fh.read(_EDGE_BYTES)
                h.update(tail)
                method = "blake2b of the first and last MiB"
                if tail[-4:] == b"PAR1":
                    footer = int.from_bytes(tail[-8:-4], "little")
                    if 0 < footer <= size - 12:
                        fh.seek(size - 8 - footer)
                        h.update(fh.read(footer))
                        method += " and the parquet footer"
    except OSError as exc:
        raise DataError(f"cannot read {p}: {exc.strerror or exc}") from None
    return {"bytes": size, "blake2b": h.hexdigest(), "method": method}


#: Key-value metadata of a parquet file that the loaders read as data (``data.voraus.EVENTS_KEY``:
#: the anomalies' ground-truth onsets and ends); other metadata (e.g. which simulator build wrote
#: the file) does not make two tables different.
DATA_METADATA_KEYS = (b"vorausad.events",)


def same_table(path_a: str | os.PathLike[str], path_b: str | os.PathLike[str], *, batch_rows: int = 65536) -> bool:
    """Whether two parquet files hold the same table: the same column names and types in the same
    order, the same values row by row (NaN equal to NaN, nulls at the same rows) and the same
    ``DATA_METADATA_KEYS``, whatever their row groups, compression and other key-value metadata
    (e.g. the same simulated set written by two builds of the simulator whose code differed only
    in comments or typing). Reads both files once, in batches of ``batch_rows``; raises
    ``DataError`` when either is not a readable parquet file.
    """
    a, b = open_parquet(path_a), open_parquet(path_b)
    sa, sb = a.schema_arrow, b.schema_arrow
    if sa.names != sb.names or [f.type for f in sa] != [f.type for f in sb] or a.metadata.num_rows != b.metadata.num_rows:
        return False
    ma, mb = sa.metadata or {}, sb.metadata or {}
    if any(ma.get(k) != mb.get(k) for k in DATA_METADATA_KEYS):
        return False
    try:
        for x, y in _aligned_batches(a.iter_batches(batch_size=batch_rows), b.iter_batches(batch_size=batch_rows)):
            if not all(_same_column(cx, cy) for cx, cy in zip(x.columns, y.columns, strict=True)):
                return False
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"cannot compare {path_a} with {path_b}: {str(exc).splitlines()[0]}") from None
    return True


def same_data_file(path: str | os.PathLike[str], recorded: dict[str, object] | None) -> bool:
    """Whether the file at ``path`` is still the one a run recorded: a parquet file whose
    fingerprint (``file_fingerprint``) equals ``recorded``, or any parquet file when nothing was
    recorded. False when it is gone or is not a parquet file."""
    p = Path(path)
    if not p.is_file():
        return False
    try:
        if table_kind(p) != "parquet":
            return False
        return recorded is None or file_fingerprint(p) == recorded
    except DataError:
        return False


def _same_column(x: pa.Array, y: pa.Array) -> bool:
    """Equal arrays, floats NaN-equal (Arrow's own equality counts NaN as unequal to itself)."""
    if x.equals(y):
        return True
    if not pa.types.is_floating(x.type):
        return False
    import numpy as np
    import pyarrow.compute as pc

    if not pc.is_null(x).equals(pc.is_null(y)):
        return False
    fx, fy = pc.fill_null(x, 0.0), pc.fill_null(y, 0.0)
    return bool(np.array_equal(fx.to_numpy(zero_copy_only=False), fy.to_numpy(zero_copy_only=False), equal_nan=True))


def _aligned_batches(xs: Iterator[pa.RecordBatch], ys: Iterator[pa.RecordBatch]) -> Iterator[tuple[pa.RecordBatch, pa.RecordBatch]]:
    """Pairs of batches of two streams of the same rows, cut to the same rows whatever the
    streams' own batch boundaries (row groups may cut them)."""
    x: pa.RecordBatch | None = None
    y: pa.RecordBatch | None = None
    while True:
        if x is None or len(x) == 0:
            x = next(xs, None)
        if y is None or len(y) == 0:
            y = next(ys, None)
        if x is None or y is None:
            return
        n = min(len(x), len(y))
        yield x.slice(0, n), y.slice(0, n)
        x, y = x.slice(n), y.slice(n)

