"""The core data types: ``Episodes`` (a batch of padded cycles) and ``Dataset`` (train + test)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vorausad.schema import NORMAL_CATEGORY


@dataclass(frozen=True)
class Episodes:
    """Cycles of one split, padded to a common length.

    Attributes:
        x: (N, T, S) float32 signals (standardised when produced by a loader; padding is 0).
        mask: (N, T) bool, True on real time steps, False on padding.
        anomaly: (N,) bool, per-cycle label.
        category: (N,) int64 category id (12 = normal in the official schema).
        variant: (N,) int64 setting / variant id (-1 where the source has none).
        sample_id: (N,) int64 id of the cycle in its source file.
        signal_names: (S,) names of the signals, in the order of the last axis of ``x``.
        hz: sample rate in Hz after any frequency divider.
        onset: (N,) float64 ground-truth anomaly onset in seconds, NaN where unknown / normal.
        end: (N,) float64 ground-truth anomaly end in seconds, NaN where unknown / open-ended.
        category_names: id -> name for the categories of this data.
    """

    x: np.ndarray
    mask: np.ndarray
    anomaly: np.ndarray
    category: np.ndarray
    variant: np.ndarray
    sample_id: np.ndarray
    signal_names: tuple[str, ...]
    hz: float
    onset: np.ndarray | None = None
    end: np.ndarray | None = None
    category_names: dict[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n, t, s = self.x.shape
        if self.x.dtype != np.float32:
            raise TypeError(f"x must be float32, got {self.x.dtype}")
        if self.mask.shape != (n, t) or self.mask.dtype != np.bool_:
            raise ValueError(f"mask must be bool of shape {(n, t)}, got {self.mask.dtype} {self.mask.shape}")
        for name in ("anomaly", "category", "variant", "sample_id"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape {(n,)}, got {getattr(self, name).shape}")
        for name in ("onset", "end"):
            arr = getattr(self, name)
            if arr is not None and arr.shape != (n,):
                raise ValueError(f"{name} must have shape {(n,)}, got {arr.shape}")
        if len(self.signal_names) != s:
            raise ValueError(f"{len(self.signal_names)} signal names for {s} signals")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def __getitem__(self, index: Any) -> Episodes:
        """Select cycles by integer array, boolean mask or slice; always returns ``Episodes``."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return replace(
            self,
            x=self.x[index],
            mask=self.mask[index],
            anomaly=self.anomaly[index],
            category=self.category[index],
            variant=self.variant[index],
            sample_id=self.sample_id[index],
            onset=None if self.onset is None else self.onset[index],
            end=None if self.end is None else self.end[index],
        )

    @property
    def n_signals(self) -> int:
        return int(self.x.shape[2])

    @property
    def n_steps(self) -> int:
        return int(self.x.shape[1])

    @property
    def lengths(self) -> np.ndarray:
        """(N,) number of real time steps per cycle."""
        return self.mask.sum(axis=1)

    @property
    def normal(self) -> np.ndarray:
        """(N,) bool, True for normal cycles."""
        return ~self.anomaly

    def select_signals(self, names: tuple[str, ...] | list[str]) -> Episodes:
        """The same cycles with only ``names`` (in the given order)."""
        pos = {n: i for i, n in enumerate(self.signal_names)}
        missing = [n for n in names if n not in pos]
        if missing:
            raise KeyError(f"signals not present: {', '.join(missing)}")
        idx = [pos[n] for n in names]
        return replace(self, x=np.ascontiguousarray(self.x[:, :, idx]), signal_names=tuple(names))

    def category_name(self, category: int) -> str:
        return self.category_names.get(int(category), f"CATEGORY_{int(category)}")


@dataclass(frozen=True)
class Scaler:
    """Per-signal standardisation fitted on training rows only.

    Attributes:
        mean: (S,) float64 mean of each signal over the real training rows.
        std: (S,) float64 standard deviation; signals constant in training get 1.0.
        signal_names: (S,) names the statistics belong to.
    """

    mean: np.ndarray
    std: np.ndarray
    signal_names: tuple[str, ...]

    def transform(self, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """x: (N, T, S) raw -> (N, T, S) float32 standardised, padding set to 0."""
        out = ((x - self.mean) / self.std).astype(np.float32, copy=False)
        out[~mask] = 0.0
        return out

    def to_json(self) -> dict[str, Any]:
        return {"signal_names": list(self.signal_names), "mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Scaler:
        return cls(
            mean=np.asarray(obj["mean"], dtype=np.float64),
            std=np.asarray(obj["std"], dtype=np.float64),
            signal_names=tuple(obj["signal_names"]),
        )


@dataclass(frozen=True)
class Dataset:
    """A train split (normal cycles) and a test split, standardised with ``scaler``.

    Attributes:
        train: the training cycles (all normal).
        test: the test cycles (normal and anomalous).
        scaler: statistics used for standardisation, fitted on ``train`` rows only.
        source: where the data came from (path, options, file size) so results can name it.
    """

    train: Episodes
    test: Episodes
    scaler: Scaler
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def signal_names(self) -> tuple[str, ...]:
        return self.train.signal_names

    @property
    def hz(self) -> float:
        return self.train.hz


def is_normal_category(category: int) -> bool:
    return int(category) == NORMAL_CATEGORY
