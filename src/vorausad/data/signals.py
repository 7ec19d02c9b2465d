"""Resolve a user's signal selection (group name, signal names, globs) against a table's columns."""

from __future__ import annotations

import fnmatch
from collections.abc import Sequence

from vorausad.errors import ConfigError, DataError
from vorausad.schema import SIGNAL_GROUPS, close_matches

SignalSpec = str | Sequence[str] | None


def resolve_signals(spec: SignalSpec, available: Sequence[str], *, source: str = "the data") -> tuple[str, ...]:
    """The signal names selected by ``spec``, in the order of ``available``.

    ``spec`` is ``None`` (all of ``available``), a group name from ``schema.SIGNAL_GROUPS``
    (``"machine"``, ``"mechanical"``, ``"axis2"``, ...), or one or more signal names / globs
    (``"torque_sensor_*"``), given as a list or as one comma-separated string. Each entry must
    match at least one signal; unknown ones raise ``ConfigError`` with close matches.
    """
    avail = list(available)
    if spec is None:
        return tuple(avail)
    items = [p.strip() for p in spec.split(",")] if isinstance(spec, str) else [str(p) for p in spec]
    items = [p for p in items if p]
    if not items:
        raise ConfigError("no signals selected (empty selection)")
    chosen: set[str] = set()
    for item in items:
        if item in SIGNAL_GROUPS:
            group = SIGNAL_GROUPS[item]
            missing = [s for s in group if s not in avail]
            if missing:
                raise DataError(
                    f"signal group '{item}' needs {len(missing)} signal(s) that {source} lacks, e.g. {', '.join(missing[:3])}"
                )
            chosen.update(group)
        elif any(ch in item for ch in "*?["):
            hits = fnmatch.filter(avail, item)
            if not hits:
                raise ConfigError(f"signal pattern '{item}' matches no signal of {source}")
            chosen.update(hits)
        elif item in avail:
            chosen.add(item)
        else:
            hint = close_matches(item, avail + list(SIGNAL_GROUPS))
            extra = f" (did you mean {', '.join(hint)}?)" if hint else f" (groups: {', '.join(SIGNAL_GROUPS)})"
            raise ConfigError(f"unknown signal or signal group '{item}'{extra}")
    return tuple(s for s in avail if s in chosen)
