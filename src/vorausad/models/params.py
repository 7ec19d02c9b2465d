"""Declarative hyperparameters and typed presets.

Each detector lists its hyperparameters once, as a table ``hyperparameters: {name: spec}``
next to its constructor; ``Detector._init_params`` converts every constructor argument through
its spec and raises ``ConfigError`` naming the parameter for anything else. So a value is
checked and converted exactly once, when the detector is made, whether it comes from Python,
a preset, ``--param key=value`` on the command line or a saved ``model.json``: ``epochs=1.5``,
``lr=-1``, ``batch_size="8"``, ``True`` for a number or ``NaN`` are refused instead of being
truncated, misread or carried into a training run.

A ``Preset`` is a named set of constructor arguments plus the data rate it expects
(``frequency_divider``: the paper ran LSTM-VAE on every 10th row): a field, not a magic key
inside the arguments.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from vorausad.errors import ConfigError


def _is_int(value: Any) -> bool:
    """True for ints and integral floats (1.0 from JSON), never for bools."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int):
        return True
    return isinstance(value, float) and math.isfinite(value) and value.is_integer()


def _describe_range(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    def num(v: float) -> str:
        return str(v) if isinstance(v, int) else f"{v:g}"

    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {num(low)}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {num(high)}")
    return " and ".join(parts)


class Spec:
    """How one hyperparameter is checked and converted; ``convert`` raises ``ValueError`` with the reason."""

    optional: bool = False

    def convert(self, value: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, owner: str, name: str, value: Any) -> Any:
        if value is None:
            if self.optional:
                return None
            raise ConfigError(f"{owner}: {name} must be {self.what()}, got None")
        try:
            return self.convert(value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{owner}: {name} must be {self.what()}, got {value!r}{_reason(exc)}") from None

    def what(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError


def _reason(exc: Exception) -> str:
    text = str(exc)
    return f" ({text})" if text else ""


@dataclass(frozen=True)
class Int(Spec):
    """An integer in [low, high]; integral floats (from JSON) are accepted, 1.5 / True / "8" are not."""

    low: int | None = None
    high: int | None = None
    optional: bool = False
    #: refuse integral floats too (where 1.0 would mean something else, e.g. PCA's share 100 %)
    strict: bool = False

    def convert(self, value: Any) -> int:
        if not _is_int(value) or (self.strict and isinstance(value, float)):
            raise ValueError("")
        v = int(value)
        if (self.low is not None and v < self.low) or (self.high is not None and v > self.high):
            raise ValueError("")
        return v

    def what(self) -> str:
        rng = _describe_range(self.low, self.high, False, False)
        return "an integer" + (f" {rng}" if rng else "") + (" or null" if self.optional else "")


@dataclass(frozen=True)
class Float(Spec):
    """A finite number in a range (``gt``/``ge`` below, ``lt``/``le`` above)."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    optional: bool = False

    def convert(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError("")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError("not finite")
        if (self.gt is not None and not v > self.gt) or (self.ge is not None and not v >= self.ge):
            raise ValueError("")
        if (self.lt is not None and not v < self.lt) or (self.le is not None and not v <= self.le):
            raise ValueError("")
        return v

    def what(self) -> str:
        low = self.gt if self.gt is not None else self.ge
        high = self.lt if self.lt is not None else self.le
        rng = _describe_range(low, high, self.gt is not None, self.lt is not None)
        return "a finite number" + (f" {rng}" if rng else "") + (" or null" if self.optional else "")


@dataclass(frozen=True)
class Choice(Spec):
    """One of a fixed set of strings."""

    options: tuple[str, ...] = ()
    optional: bool = False

    def convert(self, value: Any) -> str:
        if not isinstance(value, str) or value not in self.options:
            raise ValueError("")
        return value

    def what(self) -> str:
        return "one of " + ", ".join(self.options)


@dataclass(frozen=True)
class IntTuple(Spec):
    """A tuple of integers >= ``low`` (a list from JSON becomes a tuple); ``length`` fixes the size."""

    low: int = 1
    length: int | None = None
    min_length: int = 0
    optional: bool = False

    def convert(self, value: Any) -> tuple[int, ...]:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ValueError("")
        items = list(value)
        if not all(_is_int(v) and int(v) >= self.low for v in items):
            raise ValueError("")
        if (self.length is not None and len(items) != self.length) or len(items) < self.min_length:
            raise ValueError("")
        return tuple(int(v) for v in items)

    def what(self) -> str:
        size = f"{self.length} " if self.length is not None else ""
        return f"a list of {size}integers >= {self.low}"


@dataclass(frozen=True)
class Device(Spec):
    """A torch device name: ``auto``, ``cpu``, ``cuda``, ``cuda:N`` or ``mps`` (availability is checked when used)."""

    optional: bool = False

    def convert(self, value: Any) -> str:
        if not isinstance(value, str):
            raise ValueError("")
        v = value.strip().lower()
        if v in ("auto", "cpu", "cuda", "mps"):
            return v
        if v.startswith("cuda:") and v[5:].isdigit():
            return v
        raise ValueError("")

    def what(self) -> str:
        return "auto, cpu, cuda, cuda:N or mps"


def check_params(owner: str, specs: Mapping[str, Spec], values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` converted through ``specs`` (every key needs a spec; ``ConfigError`` names the first bad one)."""
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ConfigError(f"{owner}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(specs)})")
    return {name: specs[name](owner, name, value) for name, value in values.items()}


@dataclass(frozen=True)
class Preset:
    """A named setting of a detector.

    Attributes:
        params: constructor arguments on top of the defaults.
        frequency_divider: keep every n-th row of the data (1 = the full rate).
        note: what the setting is for / where it comes from.
    """

    params: Mapping[str, Any] = field(default_factory=dict)
    frequency_divider: int = 1
    note: str = ""

    def __post_init__(self) -> None:
        if not _is_int(self.frequency_divider) or int(self.frequency_divider) < 1:
            raise ValueError(f"frequency_divider must be an integer >= 1, got {self.frequency_divider!r}")
        if "frequency_divider" in self.params:
            raise ValueError("frequency_divider is a field of the preset, not a constructor argument")


#: The preset names every detector answers to. ``quick``: small settings for laptops / CI;
#: ``paper``: the paper's settings; ``fast``: the paper's protocol at a fraction of its training
#: time -- a detector without a ``fast`` entry of its own (the cheap baselines) uses its
#: ``paper`` one (``PRESET_FALLBACK``).
PRESET_NAMES = ("quick", "paper", "fast")
PRESET_FALLBACK = {"fast": "paper"}


def preset_setting(owner: str, presets: Mapping[str, Preset], name: str) -> Preset:
    """The ``Preset`` of ``name`` in a detector's ``presets`` (with ``PRESET_FALLBACK``);
    ``ConfigError`` for a name that is none of them."""
    if name in presets:
        return presets[name]
    if name in PRESET_FALLBACK and PRESET_FALLBACK[name] in presets:
        return presets[PRESET_FALLBACK[name]]
    raise ConfigError(f"{owner} has no preset '{name}' (choose {', '.join(sorted(set(presets) | set(PRESET_FALLBACK)))})")


@dataclass(frozen=True)
class _Odd(Spec):
    inner: Spec = field(default_factory=Int)
    optional: bool = False

    def convert(self, value: Any) -> Any:
        v = self.inner.convert(value)
        if v % 2 != 1:
            raise ValueError("")
        return v

    def what(self) -> str:
        return "a positive odd integer"


def check_odd(inner: Spec) -> Spec:
    """``inner`` with the extra condition that the value is odd (kernel sizes that keep the length)."""
    return _Odd(inner)


@dataclass(frozen=True)
class AnyOf(Spec):
    """The first of ``specs`` that accepts the value (e.g. an integer count or a fraction)."""

    specs: tuple[Spec, ...] = ()
    optional: bool = False

    def convert(self, value: Any) -> Any:
        for spec in self.specs:
            try:
                return spec.convert(value)
            except (TypeError, ValueError):
                continue
        raise ValueError("")

    def what(self) -> str:
        return " or ".join(spec.what() for spec in self.specs)


#: A random seed: 0 .. 2**32 - 1 (what numpy's legacy seeding, hmmlearn and ``vorausad train
#: --seed`` take; torch would take more).
SEED = Int(low=0, high=2**32 - 1)
#: ``compile_mode`` of the torch detectors: "off", or a ``torch.compile`` mode (``models._engine``).
COMPILE_MODES = ("off", "default", "reduce-overhead", "max-autotune")
