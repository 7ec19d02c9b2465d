"""A dataset's summary: cycles per split and category, signals, lengths, sample rate."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from vorausad import schema
from vorausad.data.episodes import Dataset, Episodes
from vorausad.data.files import table_kind


def detect_format(path: str | os.PathLike[str]) -> str:
    """'voraus' for a parquet file in the official layout, else 'generic'."""
    if table_kind(path) == "parquet":
        from vorausad.data.files import open_parquet

        names = set(open_parquet(path).schema_arrow.names)
        if {"sample", "setting", "anomaly", "category", "time"} <= names and names & set(schema.MACHINE_SIGNALS):
            return "voraus"
    return "generic"


def load_any(path: str | os.PathLike[str], *, fmt: str = "auto", **options: Any) -> Dataset:
    """Load ``path`` with ``load_voraus`` or ``load_episodes`` (``fmt``: auto, voraus, generic)."""
    from vorausad.data.generic import load_episodes
    from vorausad.data.voraus import load_voraus
    from vorausad.errors import ConfigError

    if fmt not in ("auto", "voraus", "generic"):
        raise ConfigError(f"unknown data format '{fmt}' (choose auto, voraus or generic)")
    kind = detect_format(path) if fmt == "auto" else fmt
    if kind == "voraus":
        return load_voraus(path, **options)
    if options.get("signals") == "machine":
        options = {**options, "signals": None}
    return load_episodes(path, **options)


def _lengths(ep: Episodes) -> dict[str, float]:
    if len(ep) == 0:
        return {"min": 0, "median": 0, "max": 0}
    ln = ep.lengths
    return {"min": int(ln.min()), "median": float(np.median(ln)), "max": int(ln.max())}


def summarize(ds: Dataset) -> dict[str, Any]:
    """JSON-compatible summary of ``ds`` (what ``vorausad data info`` prints)."""
    cats: dict[str, dict[str, int]] = {}
    for split, ep in (("train", ds.train), ("test", ds.test)):
        for c in np.unique(ep.category):
            name = ep.category_name(int(c))
            cats.setdefault(name, {"id": int(c), "train": 0, "test": 0})
            cats[name][split] = int((ep.category == c).sum())
    return {
        "source": ds.source.get("path"),
        "hz": ds.hz,
        "n_signals": len(ds.signal_names),
        "signals": list(ds.signal_names),
        "train": {"cycles": len(ds.train), "normal": int(ds.train.normal.sum()), "steps": _lengths(ds.train)},
        "test": {
            "cycles": len(ds.test),
            "normal": int(ds.test.normal.sum()),
            "anomalous": int(ds.test.anomaly.sum()),
            "steps": _lengths(ds.test),
        },
        "padded_steps": ds.train.n_steps,
        "truncated_test_cycles": ds.source.get("truncated_test_cycles", 0),
        "categories": dict(sorted(cats.items(), key=lambda kv: kv[1]["id"])),
        "notes": ds.source.get("notes", []),
    }


def file_rows(path: str | os.PathLike[str]) -> int:
    """Number of rows of a parquet file (metadata only)."""
    return int(pq.ParquetFile(str(path)).metadata.num_rows)
