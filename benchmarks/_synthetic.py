"""Random cycles of a realistic shape for the timing scripts (values do not affect the cost)."""

from __future__ import annotations

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.schema import NORMAL_CATEGORY


def random_cycles(n: int, n_steps: int, n_signals: int, seed: int, hz: float = 100.0) -> Episodes:
    """(n, n_steps, n_signals) unit-scale random walks, 90-100 % real steps, zero padding."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n, n_steps, n_signals), dtype=np.float32)
    x = np.cumsum(x, axis=1, dtype=np.float32) / np.float32(np.sqrt(n_steps))
    lengths = rng.integers(int(0.9 * n_steps), n_steps + 1, size=n)
    mask = np.arange(n_steps)[None, :] < lengths[:, None]
    x[~mask] = 0.0
    return Episodes(
        x=x,
        mask=mask,
        anomaly=np.zeros(n, dtype=bool),
        category=np.full(n, NORMAL_CATEGORY, dtype=np.int64),
        variant=np.full(n, -1, dtype=np.int64),
        sample_id=np.arange(n, dtype=np.int64),
        signal_names=tuple(f"s{i}" for i in range(n_signals)),
        hz=hz,
    )
