"""Timing helpers: wall-clock timers and inference milliseconds per cycle."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from vorausad.data.episodes import Episodes


@dataclass
class Timer:
    """``with Timer() as t: ...`` then ``t.seconds``."""

    seconds: float = float("nan")
    _start: float = 0.0

    def __enter__(self) -> Timer:
        self._start = time.perf_counter()
        return self

    def __exit__(self, *exc: object) -> None:
        self.seconds = time.perf_counter() - self._start


def inference_ms_per_cycle(detector: object, episodes: Episodes, *, batch_size: int | None = None, repeats: int = 1, warmup: int = 0) -> float:
    """Median over ``repeats`` of the wall time of ``detector.score`` per cycle, in ms.

    ``batch_size`` scores the cycles in chunks of that many (1 = one cycle at a time, as an
    online monitor would); None scores everything in one call (the detector batches itself).
    """
    n = len(episodes)
    if n == 0:
        raise ValueError("no cycles to time")
    chunks = [episodes] if batch_size is None else [episodes[np.arange(s, min(n, s + batch_size))] for s in range(0, n, batch_size)]
    for _ in range(warmup):
        detector.score(chunks[0])  # type: ignore[attr-defined]
    times = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        for chunk in chunks:
            detector.score(chunk)  # type: ignore[attr-defined]
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1000.0 / n
