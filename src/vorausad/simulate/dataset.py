"""The simulated dataset: cycle counts per scale, seeding, worker processes and the cache.

Counts at ``scale``: round(948 s) train normals (setting 72, PRE_A), the real file's test
normals per setting scaled (PRE_B 319, BETWEEN_A 37, BETWEEN_B 44, BETWEEN_C 19), and
max(3, round(n_c s)) anomalies of each category c with the paper's n_c, spread over the
category's official settings. The recording order and the drift between sessions come from
``sessions``. Every cycle draws from its own
``SeedSequence(seed, spawn_key=(sample,))``; cycles are simulated in fixed batches of
``BATCH_CYCLES`` in sample order (one row group each), so the file does not depend on the number
of worker processes.
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing as mp
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypedDict

import numpy as np

from vorausad.errors import ConfigError, DataError
from vorausad.schema import (
    ANOMALY_CATEGORIES,
    NORMAL_CATEGORY,
    NORMAL_TEST_SETTINGS,
    PAPER_TEST_COUNTS,
    PAPER_TRAIN_NORMALS,
    TRAIN_SETTING,
)
from vorausad.simulate.anomalies import CATEGORY_SETTINGS
from vorausad.simulate.cycle import SUBSTEPS_FOR_HZ, CycleResult, CycleSpec, simulate_cycles
from vorausad.simulate.sessions import recording_blocks, session_conditions
from vorausad.simulate.writer import SIMULATOR_KEY, check_writable, write_cycles

#: Bump when the simulated data changes; it is part of the cache file name.
SIMULATOR_VERSION = "21"
BATCH_CYCLES = 32
SUPPORTED_HZ = tuple(SUBSTEPS_FOR_HZ)

Progress = Callable[[int, int], None]


class Counts(TypedDict):
    """Cycle counts of a dataset: train normals, test normals, anomalies per category."""

    train: int
    test_normal: int
    anomalies: dict[int, int]


#: Test normals per setting in the real file (PRE_B, BETWEEN_A, BETWEEN_B, BETWEEN_C).
REAL_TEST_NORMALS: dict[int, int] = {73: 319, 74: 37, 75: 44, 76: 19}


def cycle_counts(scale: float) -> Counts:
    """Number of train normals, test normals and anomalies per category at ``scale``."""
    return {
        "train": max(3, int(round(PAPER_TRAIN_NORMALS * scale))),
        "test_normal": sum(test_normal_counts(scale).values()),
        "anomalies": {c: max(3, int(round(PAPER_TEST_COUNTS[c] * scale))) for c in ANOMALY_CATEGORIES},
    }


def test_normal_counts(scale: float) -> dict[int, int]:
    """Test normals per normal setting at ``scale``: the real file's 319 / 37 / 44 / 19 scaled
    (at least 3 PRE_B and 1 of each BETWEEN setting)."""
    return {s: max(3 if s == NORMAL_TEST_SETTINGS[0] else 1, int(round(n * scale))) for s, n in REAL_TEST_NORMALS.items()}


def total_cycles(scale: float) -> int:
    """Number of cycles of the dataset at ``scale``."""
    counts = cycle_counts(scale)
    return counts["train"] + counts["test_normal"] + sum(counts["anomalies"].values())


def plan_cycles(scale: float = 1.0, *, hz: int = 100, seed: int = 0) -> list[CycleSpec]:
    """All cycles of the dataset, sorted by sample id (the file's row order).

    Recording order follows the paper: the train normals first, then the test normals and
    anomaly variants in blocks (``sessions.recording_blocks``); each cycle carries the state of
    the cell when it was recorded (``sessions.session_conditions``). Sample ids follow the real
    file's order (its published per-cycle tables): the anomalies first, by category and setting,
    then the training normals, then the test normals by setting (PRE_B, BETWEEN_A..C); within a
    setting in recording order (E: the real PRE_B cycles' published max |z| rises along their
    ids, as a drift in time would; versions 1-8 used a random permutation).
    """
    _check(scale, hz)
    counts = cycle_counts(scale)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31 - 1,)))
    variants: list[tuple[int, int, int]] = []
    for c in ANOMALY_CATEGORIES:
        settings = [int(x) for x in rng.permutation(CATEGORY_SETTINGS[c])]
        n = counts["anomalies"][c]
        per = [len(range(i, n, len(settings))) for i in range(len(settings))]
        variants += [(c, settings[i], per[i]) for i in range(len(settings)) if per[i] > 0]
    blocks = recording_blocks(counts["train"], test_normal_counts(scale), variants, rng)
    conditions = session_conditions(blocks, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31 - 2,))))
    recording = [(b.category, b.setting, cond) for b, conds in zip(blocks, conditions) for cond in conds]
    def rank(i: int) -> tuple[int, int, int, int]:
        category, setting, _ = recording[i]
        block = 0 if category != NORMAL_CATEGORY else (1 if setting == TRAIN_SETTING else 2)
        return block, category if block == 0 else 0, setting, i

    ids = np.empty(len(recording), dtype=np.int64)
    ids[sorted(range(len(recording)), key=rank)] = np.arange(len(recording))
    specs = [
        CycleSpec(int(ids[i]), c, s, np.random.SeedSequence(seed, spawn_key=(int(ids[i]),)), hz, cond, i)
        for i, (c, s, cond) in enumerate(recording)
    ]
    return sorted(specs, key=lambda spec: spec.sample)


def _check(scale: float, hz: int) -> None:
    if hz not in SUPPORTED_HZ:
        raise ConfigError(f"unsupported sample rate {hz} Hz; choose one of {', '.join(map(str, SUPPORTED_HZ))}")
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise ConfigError(f"scale must be a positive number, got {scale}")


def check_options(out: Path, *, scale: float, hz: int, workers: int, force: bool) -> None:
    """Raise ConfigError / DataError for bad options before any simulation starts."""
    _check(scale, hz)
    if int(workers) < 1:
        raise ConfigError(f"workers must be at least 1, got {workers}")
    if out.exists() and not force:
        raise DataError(f"{out} already exists (use --force / force=True to overwrite)")
    check_writable(out)


def _run_batch(specs: list[CycleSpec]) -> list[CycleResult]:
    return simulate_cycles(specs)


def _batches(specs: list[CycleSpec]) -> list[list[CycleSpec]]:
    return [specs[i : i + BATCH_CYCLES] for i in range(0, len(specs), BATCH_CYCLES)]


def _results(specs: list[CycleSpec], workers: int, progress: Progress | None) -> Iterator[list[CycleResult]]:
    batches = _batches(specs)
    total, done = len(specs), 0
    if progress:
        progress(0, total)
    if workers <= 1 or len(batches) <= 1:
        iterator: Iterator[list[CycleResult]] = map(_run_batch, batches)
        pool = None
    else:
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        pool = mp.get_context(method).Pool(min(workers, len(batches)))
        iterator = pool.imap(_run_batch, batches)
    try:
        for group in iterator:
            done += len(group)
            if progress:
                progress(done, total)
            yield group
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()


def simulate_dataset(
    out: str | os.PathLike,
    *,
    scale: float = 1.0,
    hz: int = 100,
    seed: int = 0,
    workers: int = 1,
    force: bool = False,
    progress: Progress | None = None,
) -> Path:
    """Simulate the dataset at ``scale`` and write it to ``out`` in the official layout.

    Raises ConfigError for an unsupported ``hz``, ``scale <= 0`` or ``workers < 1``; DataError
    when ``out`` exists (without ``force``) or cannot be written.
    """
    out = Path(out)
    check_options(out, scale=scale, hz=hz, workers=workers, force=force)
    specs = plan_cycles(scale, hz=hz, seed=seed)
    meta = {SIMULATOR_KEY: f"version={SIMULATOR_VERSION} code={source_fingerprint()} scale={scale:g} hz={hz} seed={seed}".encode()}
    return write_cycles(out, _results(specs, int(workers), progress), extra_metadata=meta)


def cache_dir() -> Path:
    """``$VORAUSAD_CACHE`` if set, else ``~/.cache/vorausad``."""
    env = os.environ.get("VORAUSAD_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "vorausad"


@functools.cache
def source_fingerprint() -> str:
    """12 hex digits of a SHA-256 over the simulator's own source files and assets.

    Part of the cache file name, so a cached dataset is never reused after the simulator's code
    changed (even when nobody remembered to bump ``SIMULATOR_VERSION``).
    """
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256(SIMULATOR_VERSION.encode())
    for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".urdf", ".json", ".yaml")):
        digest.update(f.relative_to(root).as_posix().encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()[:12]


def default_path(*, scale: float = 0.1, hz: int = 100, seed: int = 0) -> Path:
    """Where the cached default dataset for these settings lives (keyed by the simulator's code)."""
    return cache_dir() / f"voraus-sim-v{SIMULATOR_VERSION}-{source_fingerprint()}-scale{scale:g}-{hz}hz-seed{seed}.parquet"


def default_dataset(*, scale: float = 0.1, hz: int = 100, seed: int = 0, progress: Progress | None = None) -> Path:
    """The cached simulated dataset, generated on first use (2 worker processes) and reused."""
    _check(scale, hz)
    path = default_path(scale=scale, hz=hz, seed=seed)
    if path.is_file():
        return path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"cannot create the cache folder {path.parent}: {exc.strerror}") from exc
    return simulate_dataset(path, scale=scale, hz=hz, seed=seed, workers=2, force=True, progress=progress)
