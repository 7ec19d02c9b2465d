"""Wall time of the simulator for a whole dataset (default: the full 100 Hz set, 2,122 cycles).

    python benchmarks/bench_simulate.py [--scale 1.0] [--hz 100] [--workers 2] [--out FILE]

Prints the cycle count, total wall time, seconds per cycle and per worker, rows and file size.
The target of issue 3 is <= 180 s for ``--scale 1.0 --hz 100 --workers 2`` on the 2-core
development machine. Without ``--out`` the file goes to a temporary folder and is deleted.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from vorausad.simulate import simulate_dataset
from vorausad.simulate.dataset import total_cycles


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--hz", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    n = total_cycles(args.scale)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / "sim.parquet"
        last = [0.0]

        def progress(done: int, total: int) -> None:
            now = time.perf_counter()
            if now - last[0] > 10 or done == total:
                print(f"  {done}/{total} cycles, {now - start:.0f} s", flush=True)
                last[0] = now

        start = time.perf_counter()
        simulate_dataset(out, scale=args.scale, hz=args.hz, seed=args.seed, workers=args.workers, force=True, progress=progress)
        elapsed = time.perf_counter() - start
        meta = pq.ParquetFile(out).metadata
        size = out.stat().st_size / 2**20
    print(f"simulate --scale {args.scale:g} --hz {args.hz} --workers {args.workers}: {n} cycles in {elapsed:.1f} s")
    print(f"  {elapsed / n * 1000:.1f} ms per cycle wall, {elapsed * args.workers / n * 1000:.1f} ms per cycle per worker")
    print(f"  {meta.num_rows} rows, {meta.num_row_groups} row groups, {size:.0f} MiB")


if __name__ == "__main__":
    main()
