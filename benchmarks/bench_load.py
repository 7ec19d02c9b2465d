"""Load time and peak memory of ``load_voraus`` on a full-size official-layout file, against
a plain ``pandas.read_parquet`` baseline measured in the same run.

    python benchmarks/bench_load.py [--file FILE] [--cycles 2122] [--rows-per-cycle 1100]

Without ``--file`` it uses the simulator's full-scale 100 Hz default when one is cached, else it
synthesises a file of the official size by repeating the real 4-cycle fixture (every cycle
tiled to ``--rows-per-cycle`` rows; labels and settings as in the fixture, ids made unique).
Each measurement runs in a fresh child process so that its peak RSS (``ru_maxrss``) is its own;
the ratio lines compare ``load_voraus`` with the baseline. The baseline only reads the table
into a DataFrame: it does no padding, masking or scaling, so it is a lower bound for any
pandas-based loader.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FIXTURE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def synthesise(out: Path, n_cycles: int, rows_per_cycle: int) -> Path:
    """Write ``n_cycles`` cycles in the official layout by tiling the fixture's cycles."""
    base = pq.read_table(FIXTURE)
    samples = base.column("sample").to_numpy()
    cycles = [base.filter(pa.array(samples == s)) for s in np.unique(samples)]
    # 948 train-like cycles first (setting 72), the rest test-like, as in the real file
    train = [c for c in cycles if c.column("setting")[0].as_py() == 72]
    test = [c for c in cycles if c.column("setting")[0].as_py() != 72]
    schema = base.schema
    row = 0
    with pq.ParquetWriter(out, schema) as writer:
        group = []
        for i in range(n_cycles):
            src = train[i % len(train)] if i < 948 else test[i % len(test)]
            reps = int(np.ceil(rows_per_cycle / src.num_rows))
            t = pa.concat_tables([src] * reps).slice(0, rows_per_cycle - (i % 150))
            n = t.num_rows
            t = t.set_column(t.column_names.index("index"), "index", pa.array(np.arange(row, row + n, dtype=np.int64)))
            t = t.set_column(t.column_names.index("sample"), "sample", pa.array(np.full(n, i, dtype=np.int64)))
            t = t.set_column(t.column_names.index("time"), "time", pa.array(np.arange(n) * 0.01))
            row += n
            group.append(t)
            if len(group) == 64:
                writer.write_table(pa.concat_tables(group))
                group = []
        if group:
            writer.write_table(pa.concat_tables(group))
    return out


def child(kind: str, path: str) -> None:
    import resource

    t0 = time.perf_counter()
    if kind == "vorausad":
        from vorausad.data import load_voraus

        ds = load_voraus(path)
        out_bytes = ds.train.x.nbytes + ds.test.x.nbytes + ds.train.mask.nbytes + ds.test.mask.nbytes
        shape = [list(ds.train.x.shape), list(ds.test.x.shape)]
    else:
        import pandas as pd

        df = pd.read_parquet(path)
        out_bytes = int(df.memory_usage(index=True, deep=False).sum())
        shape = list(df.shape)
    dt = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"kind": kind, "seconds": dt, "peak_rss": peak, "result_bytes": out_bytes, "shape": shape}))


def measure(kind: str, path: Path) -> dict:
    res = subprocess.run([sys.executable, __file__, "--child", kind, str(path)], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", type=Path)
    ap.add_argument("--cycles", type=int, default=2122)
    ap.add_argument("--rows-per-cycle", type=int, default=1164)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    path = args.file
    tmp = None
    if path is None:
        from vorausad.simulate import default_path

        cached = default_path(scale=1.0, hz=100, seed=0)
        path = cached if cached.is_file() else None
    if path is None:
        tmp = tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR"))
        path = Path(tmp.name) / "synthetic-100hz.parquet"
        t0 = time.perf_counter()
        synthesise(path, args.cycles, args.rows_per_cycle)
        print(f"synthesised {path.name}: {pq.ParquetFile(path).metadata.num_rows:,} rows, "
              f"{path.stat().st_size / 2**20:.0f} MiB in {time.perf_counter() - t0:.1f} s")
    rows = pq.ParquetFile(path).metadata.num_rows
    print(f"file: {path} ({rows:,} rows)")
    base = measure("pandas", path)
    ours = measure("vorausad", path)
    for r in (base, ours):
        print(f"{r['kind']:>9}: {r['seconds']:6.1f} s, peak RSS {r['peak_rss'] / 2**30:5.2f} GiB, "
              f"result {r['result_bytes'] / 2**30:5.2f} GiB, shape {r['shape']}")
    print(f"time ratio vorausad / pandas.read_parquet: {ours['seconds'] / base['seconds']:.2f}")
    print(f"peak-memory ratio vorausad / pandas.read_parquet: {ours['peak_rss'] / base['peak_rss']:.2f}")
    print(f"vorausad peak RSS / its returned float32 arrays: {ours['peak_rss'] / ours['result_bytes']:.2f}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
