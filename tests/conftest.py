"""Shared test fixtures: tiny synthetic ``Episodes`` / ``Dataset`` objects and an official-layout parquet.

Use from any test (the fixtures return factory functions, so one test can build several sets)::

    def test_x(make_episodes):
        ep = make_episodes(n_normal=8, n_anomalous=6, n_steps=40, n_signals=6, seed=0)

Stable signature (other test files depend on it)::

    make_episodes(n_normal=8, n_anomalous=6, n_steps=48, n_signals=6, seed=0, *,
                  n_categories=3, ragged=False, hz=100.0, magnitude=6.0) -> Episodes

Normal cycles are smooth and correlated across signals: a few sinusoids with a cycle-specific
small phase / amplitude jitter, mixed into the signals by one fixed random matrix (the same
"machine" for every seed), plus small noise, roughly standardised. Anomalous cycle ``i`` gets
category ``i % n_categories`` (ids 0..n_categories-1) and a clear deviation on a few signals:
category 0 a spike (a few steps), 1 an offset over a window, 2 a doubled amplitude over a window,
3+ a noise burst. Normals have category 12. ``ragged=True`` gives lengths between 75 % and 100 %
of ``n_steps`` (zero padding, mask False).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vorausad import schema
from vorausad.data.episodes import Dataset, Episodes, Scaler

_N_LATENT = 3


def _signal_names(n_signals: int) -> tuple[str, ...]:
    if n_signals <= len(schema.MACHINE_SIGNALS):
        return tuple(schema.MACHINE_SIGNALS[:n_signals])
    return tuple(f"signal_{i}" for i in range(n_signals))


def _normal_block(rng: np.random.Generator, n: int, n_steps: int, n_signals: int) -> np.ndarray:
    """(n, n_steps, n_signals) smooth correlated normal cycles."""
    machine = np.random.default_rng(12345 + n_signals)  # the same "robot" for every seed
    mixing = machine.normal(size=(_N_LATENT, n_signals)) / np.sqrt(_N_LATENT)
    freqs = np.array([1.0, 2.0, 3.0])[:_N_LATENT]
    t = np.linspace(0.0, 1.0, n_steps, endpoint=False)
    phase = rng.normal(scale=0.05, size=(n, _N_LATENT, 1))
    amp = 1.0 + rng.normal(scale=0.05, size=(n, _N_LATENT, 1))
    latent = amp * np.sin(2 * np.pi * freqs[None, :, None] * t[None, None, :] + phase)  # (n, L, T)
    x = np.einsum("nlt,ls->nts", latent, mixing)
    x += rng.normal(scale=0.05, size=x.shape)
    return x


def episodes_factory(
    n_normal: int = 8,
    n_anomalous: int = 6,
    n_steps: int = 48,
    n_signals: int = 6,
    seed: int = 0,
    *,
    n_categories: int = 3,
    ragged: bool = False,
    hz: float = 100.0,
    magnitude: float = 6.0,
) -> Episodes:
    """Normal cycles first, then anomalous ones; see the module docstring."""
    rng = np.random.default_rng(seed)
    n = n_normal + n_anomalous
    x = _normal_block(rng, n, n_steps, n_signals)
    category = np.full(n, schema.NORMAL_CATEGORY, dtype=np.int64)
    onset = np.full(n, np.nan)
    end = np.full(n, np.nan)
    n_hit = max(1, n_signals // 3)
    for j in range(n_anomalous):
        i = n_normal + j
        cat = j % max(1, n_categories)
        category[i] = cat
        sig = rng.choice(n_signals, size=n_hit, replace=False)
        start = int(rng.integers(n_steps // 8, n_steps // 2))
        width = max(2, n_steps // 4) if cat else 3
        stop = min(n_steps, start + width)
        if cat == 0:
            x[i, start:stop, sig] += magnitude
        elif cat == 1:
            x[i, start:stop, sig] += magnitude / 2
        elif cat == 2:
            x[i, start:stop, sig] *= 3.0
            x[i, start:stop, sig] += magnitude / 3
        else:
            # x[i, start:stop, sig] would put the indexed signal axis first: index the (steps, signals)
            # view of cycle i instead, so the (steps, n_hit) burst lands where it was drawn for.
            x[i, start:stop][:, sig] += rng.normal(scale=magnitude / 2, size=(stop - start, n_hit))
        onset[i] = start / hz
        end[i] = stop / hz
    if ragged:
        lengths = rng.integers(int(np.ceil(0.75 * n_steps)), n_steps + 1, size=n)
        # keep every anomaly inside its cycle
        for i in range(n_normal, n):
            lengths[i] = max(lengths[i], int(np.ceil(end[i] * hz)))
    else:
        lengths = np.full(n, n_steps)
    mask = np.arange(n_steps)[None, :] < lengths[:, None]
    x = x.astype(np.float32)
    x[~mask] = 0.0
    return Episodes(
        x=x,
        mask=mask,
        anomaly=category != schema.NORMAL_CATEGORY,
        category=category,
        variant=np.full(n, -1, dtype=np.int64),
        sample_id=np.arange(n, dtype=np.int64) + 1000 * (seed % 1000),
        signal_names=_signal_names(n_signals),
        hz=float(hz),
        onset=onset,
        end=end,
        category_names=dict(schema.CATEGORIES),
    )


def dataset_factory(
    n_train: int = 12,
    n_test_normal: int = 8,
    n_anomalous: int = 9,
    n_steps: int = 48,
    n_signals: int = 6,
    seed: int = 0,
    *,
    n_categories: int = 3,
    ragged: bool = False,
) -> Dataset:
    """A ``Dataset`` with ``n_train`` normal training cycles and a mixed test split (identity scaler)."""
    train = episodes_factory(n_train, 0, n_steps, n_signals, seed, ragged=ragged)
    test = episodes_factory(n_test_normal, n_anomalous, n_steps, n_signals, seed + 10_000, n_categories=n_categories, ragged=ragged)
    names = train.signal_names
    scaler = Scaler(mean=np.zeros(len(names)), std=np.ones(len(names)), signal_names=names)
    return Dataset(train=train, test=test, scaler=scaler, source={"path": "<synthetic>", "seed": seed})


def write_official_parquet(
    path: Path,
    *,
    n_train: int = 6,
    n_test_normal: int = 4,
    anomalies_per_category: int = 1,
    categories: tuple[int, ...] = (0, 1, 2),
    n_steps: int = 40,
    seed: int = 0,
) -> Path:
    """Write a small file in the official voraus-AD layout (137 columns + ``index``), 100 Hz.

    Train cycles have setting 72, test normals 73, anomalies setting 0; all 130 machine signals
    are filled with smooth correlated values in physical-looking scales.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    n_anom = anomalies_per_category * len(categories)
    n_normal = n_train + n_test_normal
    ep = episodes_factory(n_normal, n_anom, n_steps, len(schema.MACHINE_SIGNALS), seed, n_categories=len(categories))
    rng = np.random.default_rng(seed + 1)
    scale = rng.uniform(0.5, 20.0, size=len(schema.MACHINE_SIGNALS))
    offset = rng.uniform(-5.0, 5.0, size=len(schema.MACHINE_SIGNALS))
    cols: dict[str, list[np.ndarray]] = {c: [] for c in (schema.INDEX_COLUMN, *schema.ALL_COLUMNS)}
    row = 0
    for i in range(len(ep)):
        t = n_steps
        is_anom = bool(ep.anomaly[i])
        cat = categories[int(ep.category[i])] if is_anom else schema.NORMAL_CATEGORY
        setting = 0 if is_anom else (schema.TRAIN_SETTING if i < n_train else schema.NORMAL_TEST_SETTINGS[0])
        cols[schema.INDEX_COLUMN].append(np.arange(row, row + t, dtype=np.int64))
        cols["time"].append(np.arange(t, dtype=np.float64) * 0.01)
        cols["sample"].append(np.full(t, i, dtype=np.int64))
        cols["anomaly"].append(np.full(t, is_anom, dtype=bool))
        cols["category"].append(np.full(t, cat, dtype=np.int64))
        cols["setting"].append(np.full(t, setting, dtype=np.int64))
        cols["action"].append((np.arange(t) * 15 // t).astype(np.uint8))
        cols["active"].append(np.ones(t, dtype=np.int64))
        values = ep.x[i].astype(np.float64) * scale + offset
        for s, name in enumerate(schema.MACHINE_SIGNALS):
            cols[name].append(values[:, s])
        row += t
    table = pa.table({c: np.concatenate(v) for c, v in cols.items()})
    path = Path(path)
    pq.write_table(table, path)
    return path


def assert_padding_changes_no_score(
    det,
    test: Episodes,
    *,
    garbage: float,
    extra_steps: int,
    extra_value: float,
    rtol: float = 0.0,
    single: int | None = None,
) -> np.ndarray:
    """The padding contract of a fitted detector on ragged ``test``; returns ``det.score(test)``.

    Per-step scores are 0 on padding; ``garbage`` written into the padding, ``extra_steps`` more
    padded steps holding ``extra_value`` at the end, and (with ``single``) scoring that cycle
    alone leave every score unchanged (exactly when ``rtol`` is 0).
    """
    assert (~test.mask).any(), "the test set needs padding"

    def same(a: np.ndarray, b: np.ndarray) -> None:
        if rtol:
            np.testing.assert_allclose(a, b, rtol=rtol)
        else:
            np.testing.assert_array_equal(a, b)

    base = det.score(test)
    if det.has_timestep_scores:
        assert np.all(det.score_timesteps(test)[~test.mask] == 0)
    x = test.x.copy()
    x[~test.mask] = garbage
    same(det.score(replace(test, x=x)), base)
    n, _, s = test.x.shape
    longer = replace(
        test,
        x=np.concatenate([test.x, np.full((n, extra_steps, s), extra_value, np.float32)], axis=1),
        mask=np.concatenate([test.mask, np.zeros((n, extra_steps), bool)], axis=1),
    )
    same(det.score(longer), base)
    if single is not None:
        same(det.score(test[[single]]), base[[single]])
    return base


@pytest.fixture
def padding_contract() -> Callable[..., np.ndarray]:
    """``assert_padding_changes_no_score(det, test, *, garbage, extra_steps, extra_value, rtol=0, single=None)``."""
    return assert_padding_changes_no_score


@pytest.fixture
def make_episodes() -> Callable[..., Episodes]:
    """The factory ``episodes_factory`` (see the module docstring)."""
    return episodes_factory


@pytest.fixture
def make_dataset() -> Callable[..., Dataset]:
    """The factory ``dataset_factory``: a tiny train/test ``Dataset``."""
    return dataset_factory


@pytest.fixture
def official_parquet(tmp_path: Path) -> Path:
    """A tiny parquet file in the official layout (6 train, 4 test normals, 3 anomaly categories)."""
    return write_official_parquet(tmp_path / "tiny.parquet")


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Run the test with one torch thread (small networks are faster and reproducible so)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
