"""The simulated *development* set of the tuning scripts: never the benchmark's data (seed 0)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from vorausad.data import load_voraus
from vorausad.data.episodes import Dataset
from vorausad.simulate import SIMULATOR_VERSION, simulate_dataset
from vorausad.simulate.dataset import source_fingerprint


def option_problem(seed: int, scale: float) -> str | None:
    """What is wrong with a development set's ``--seed`` / ``--scale`` (None if nothing): the
    scripts' one error line, before anything is simulated."""
    if seed < 0:
        return f"--seed must be >= 0, got {seed}"
    if seed == 0:
        return "seed 0 is the benchmark's data; pick another seed for a development set"
    if not (math.isfinite(scale) and scale > 0):
        return f"--scale must be > 0, got {scale}"
    return None


def development_set(seed: int, scale: float) -> Dataset:
    """The simulated dataset of ``seed`` / ``scale``, generated once into the temp folder and reused.

    Exits with one line when ``seed`` is 0, the seed of the benchmark's data; prints its size.
    """
    if seed == 0:
        raise SystemExit("error: seed 0 is the benchmark's data; pick another seed for a development set")
    folder = Path(tempfile.gettempdir()) / "vorausad-dev"
    # the simulator's version and code fingerprint in the name: a changed simulator never reuses it
    path = folder / f"sim-v{SIMULATOR_VERSION}-{source_fingerprint()}-seed{seed}-scale{scale:g}.parquet"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        simulate_dataset(path, scale=scale, seed=seed, workers=2)
    ds = load_voraus(path)
    print(f"development set {path.name}: {len(ds.train)} training, {len(ds.test)} test cycles")
    return ds
