"""``vorausad simulate``: write a simulated voraus-AD file in the official layout."""

from __future__ import annotations

from pathlib import Path

import click

from vorausad._io import check_writable, output_lock, remove_stale_temps
from vorausad.cli._common import FiniteFloatRange, err_console, progress, user_errors


@click.command("simulate")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Parquet file to write.")
@click.option("--scale", default=1.0, show_default=True, type=FiniteFloatRange(min=0.0, min_open=True, max=100.0),
              help="Fraction of the paper's cycle counts (every category keeps >= 3), at most 100.")
@click.option("--hz", default=100, show_default=True, type=int, help="Sample rate of the file: 100 or 500.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1), help="Random seed (same seed, same file).")
@click.option("--workers", default=1, show_default=True, type=int, help="Worker processes.")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@user_errors
def simulate(out: Path, scale: float, hz: int, seed: int, workers: int, force: bool) -> None:
    """Simulate the pick-and-place cell (normal cycles and all 12 anomaly types) into OUT."""
    from vorausad.simulate import simulate_dataset
    from vorausad.simulate.dataset import check_options, total_cycles

    check_writable(out)  # a real probe (and free space) before minutes of simulation
    check_options(out, scale=scale, hz=hz, workers=workers, force=force)
    total = total_cycles(scale)
    lock = output_lock(out, what="vorausad simulate")  # one simulation per output file at a time
    try:
        remove_stale_temps(out)  # the temp file of a simulation that was killed (none runs now)
        with progress() as bar:
            task = bar.add_task("simulating", total=total)

            def report(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            path = simulate_dataset(out, scale=scale, hz=hz, seed=seed, workers=workers, force=force, progress=report)
    finally:
        lock.release()
    err_console.print(f"wrote {path} ({total} cycles, {hz} Hz, seed {seed})")
