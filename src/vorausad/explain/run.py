"""Explain a set of cycles with a fitted detector and write the results (what ``vorausad explain`` runs).

``analyse`` computes, chunk by chunk (the per-signal maps of a full-scale cycle are large), the
per-step curves, the per-signal attribution and the group attribution of every cycle.
``explain_to_folder`` selects cycles, analyses them, finds each one's nearest normal training
cycle, and writes into ``out``:

- ``curves.parquet``: one row per (cycle, real step, curve kind): ``sample, category,
  category_name, step, time, kind, value`` (time = step / hz in seconds);
- ``attribution.csv``: per cycle and kind, the attribution of every signal group and the top
  signals (``attribution.GROUPS``; window ``window_s`` around the curve's peak);
- ``figures/<sample>.png``: the paper's figure per cycle (``figure.plot_cycle``);
- with events: ``localisation.json`` / ``localisation.md`` (``localise``), the thresholds from
  normal cycles the caller names (held out from the model's training), or peaks only.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vorausad._io import atomic_path, atomic_write_text
from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError
from vorausad.explain.attribution import (
    GROUPS,
    WINDOW_S,
    edge_steps,
    group_attribution,
    search_mask,
    signal_attribution,
    top_axis,
    top_signals,
)
from vorausad.explain.curves import curve_kinds, per_step_curves
from vorausad.explain.localise import CurveSet, localisation_markdown, localisation_rows, smooth, step_threshold
from vorausad.models.base import Detector

#: Cycles per chunk of ``analyse`` (bounds the memory of the per-signal maps).
CHUNK = 32


@dataclass
class Analysis:
    """Curves and attributions of N cycles.

    curves: kind -> (N, T) per-step curve (0 on padding); signals: kind -> (N, S) attribution
    (None where the kind has no per-signal map); groups: kind -> (N, len(GROUPS)) or None.
    """

    curves: dict[str, np.ndarray] = field(default_factory=dict)
    signals: dict[str, np.ndarray | None] = field(default_factory=dict)
    groups: dict[str, np.ndarray | None] = field(default_factory=dict)


def analyse(detector: Detector, episodes: Episodes, *, kinds: list[str] | None = None, window_s: float = WINDOW_S,
            chunk: int = CHUNK, edge_s: float = 0.0) -> Analysis:
    """Curves, signal and group attribution of every cycle of ``episodes`` (see ``Analysis``)."""
    kinds = curve_kinds(detector) if kinds is None else list(kinds)
    if not kinds:
        raise ConfigError(f"{detector.name} has neither per-step scores nor an input gradient: nothing to explain")
    parts: list[Analysis] = []
    for a in range(0, len(episodes), max(1, chunk)):
        ep = episodes[a : a + chunk]
        curves, maps = per_step_curves(detector, ep, kinds)
        part = Analysis(curves=curves)
        for kind in kinds:
            smap = maps[kind]
            if smap is None:
                part.signals[kind] = part.groups[kind] = None
                continue
            attr = signal_attribution(smap, curves[kind], ep.mask, ep.hz, window_s, edge_s)
            part.signals[kind] = attr
            part.groups[kind] = group_attribution(attr, ep.signal_names)
        parts.append(part)
    out = Analysis()
    for kind in kinds:
        out.curves[kind] = np.concatenate([p.curves[kind] for p in parts])
        sig = [p.signals[kind] for p in parts]
        out.signals[kind] = None if any(s is None for s in sig) else np.concatenate(sig)  # type: ignore[arg-type]
        grp = [p.groups[kind] for p in parts]
        out.groups[kind] = None if any(g is None for g in grp) else np.concatenate(grp)  # type: ignore[arg-type]
    return out


def select_cycles(episodes: Episodes, *, samples: list[int] | None = None, category: str | None = None) -> Episodes:
    """The cycles of ``episodes`` with the given sample ids or category (name, label or id); all without either.

    ``ConfigError`` naming an unknown sample id or category; ``DataError`` when nothing is selected.
    """
    from vorausad import schema

    if samples is not None and category is not None:
        raise ConfigError("give --samples or --category, not both")
    if samples is not None:
        pos = {int(s): i for i, s in enumerate(episodes.sample_id)}
        missing = [s for s in samples if s not in pos]
        if missing:
            raise ConfigError(f"sample id(s) not in the data: {', '.join(map(str, missing[:5]))}")
        return episodes[np.array([pos[s] for s in samples], dtype=np.int64)]
    if category is not None:
        names = {**dict(schema.CATEGORIES), **episodes.category_names}
        wanted: int | None = None
        key = category.strip()
        for cid, name in names.items():
            if key.lower() in (name.lower(), schema.CATEGORY_LABELS.get(cid, "").lower(), str(cid)):
                wanted = int(cid)
        if wanted is None:
            hint = schema.close_matches(key.upper(), list(names.values()))
            raise ConfigError(f"unknown category '{category}'" + (f" (did you mean {', '.join(hint)}?)" if hint else ""))
        sel = episodes.category == wanted
        if not sel.any():
            raise DataError(f"the data has no cycle of category {names.get(wanted, wanted)}")
        return episodes[np.flatnonzero(sel)]
    return episodes


def nearest_training(detector: Detector, train: Episodes, episodes: Episodes) -> tuple[np.ndarray, Episodes]:
    """(index (N,) of each cycle's nearest normal training cycle, the training cycles it indexes).

    The distance 1-NN uses (``models.knn``, its default: L1 between the zero-padded standardised
    cycles); a 1-NN ``detector`` answers with its own training cycles.
    """
    from vorausad.models.knn import NearestNeighborDetector

    if detector.name == "1nn" and isinstance(detector, NearestNeighborDetector):
        idx, _ = detector.neighbors(episodes)
        n = len(detector.x_train_)
        stored = Episodes(x=detector.x_train_, mask=detector.mask_train_, anomaly=np.zeros(n, bool),
                          category=np.full(n, 12, np.int64), variant=np.full(n, -1, np.int64),
                          sample_id=np.arange(n, dtype=np.int64), signal_names=detector.signal_names_, hz=detector.hz_)
        return idx, stored
    knn = NearestNeighborDetector().fit(train)
    return knn.neighbors(episodes)[0], train


def curves_table(episodes: Episodes, curves: dict[str, np.ndarray]) -> Any:
    """A pyarrow table of the real steps of every curve: sample, category, category_name, step, time, kind, value."""
    import pyarrow as pa

    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("sample", "category", "category_name", "step", "time", "kind", "value")}
    hz = float(episodes.hz)
    for kind, curve in curves.items():
        n_idx, t_idx = np.nonzero(episodes.mask)
        cols["sample"].append(episodes.sample_id[n_idx].astype(np.int64))
        cols["category"].append(episodes.category[n_idx].astype(np.int64))
        cols["category_name"].append(np.array([episodes.category_name(int(c)) for c in episodes.category], dtype=object)[n_idx])
        cols["step"].append(t_idx.astype(np.int32))
        cols["time"].append(t_idx / hz)
        cols["kind"].append(np.full(len(n_idx), kind, dtype=object))
        cols["value"].append(curve[n_idx, t_idx].astype(np.float64))
    return pa.table({k: (np.concatenate(v) if v else np.array([])) for k, v in cols.items()})


def write_parquet(table: Any, path: str | os.PathLike[str]) -> Path:
    """Write a pyarrow table atomically."""
    import pyarrow.parquet as pq

    with atomic_path(path, suffix=".tmp.parquet") as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def thresholds_from_normals(detector: Detector, normals: Episodes, kinds: list[str], q: float, edge_s: float = 0.0,
                            smooth_s: float = 0.0) -> dict[str, float]:
    """kind -> the ``q``-th percentile of the per-step curve (smoothed over ``smooth_s`` seconds) over
    the real steps of ``normals`` (those ``edge_s`` seconds away from the cycles' ends)."""
    if len(normals) == 0:
        raise DataError("no normal cycles to set the localisation thresholds on")
    if normals.anomaly.any():
        raise DataError("the threshold cycles must be normal")
    curves = analyse(detector, normals, kinds=kinds).curves
    mask = search_mask(normals.mask, edge_steps(edge_s, normals.hz))
    width = edge_steps(smooth_s, normals.hz)
    return {k: step_threshold(smooth(curves[k], normals.mask, width), mask, q) for k in kinds}


def explain_to_folder(
    detector: Detector,
    episodes: Episodes,
    out: str | os.PathLike[str],
    *,
    train: Episodes | None = None,
    threshold_normals: Episodes | None = None,
    events: bool = False,
    n_signals: int = 3,
    signals: list[str] | None = None,
    window_s: float = WINDOW_S,
    quantile: float = 99.0,
    max_figures: int = 50,
    edge_s: float = 0.0,
    smooth_s: float = 0.0,
) -> dict[str, Any]:
    """Explain ``episodes`` with ``detector`` and write the files of the module docstring into ``out``.

    ``train``: normal training cycles for the figure's nearest neighbour (None: no neighbour
    drawn, except for 1-NN, which has its own); ``threshold_normals``: normal cycles the model
    was *not* fitted on, for the crossing threshold of the localisation (None: peaks only);
    ``signals``: names to draw (default: the ``n_signals`` top-attributed signals of the first
    kind with an attribution); ``max_figures``: at most this many figures (the first cycles);
    ``edge_s``: peaks, crossings and thresholds are searched that far from the cycles' ends;
    ``smooth_s``: the localisation smooths the curves first (``localise.smooth``; files and figures
    keep the raw curves).
    Returns a summary (paths, thresholds, counts).
    """
    if signals:
        missing = [name for name in signals if name not in episodes.signal_names]
        if missing:  # before any computing
            raise ConfigError(f"signal(s) not in the data: {', '.join(missing[:5])}")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    kinds = curve_kinds(detector)
    analysis = analyse(detector, episodes, kinds=kinds, window_s=window_s, edge_s=edge_s)
    summary: dict[str, Any] = {"detector": detector.name, "n_cycles": len(episodes), "kinds": kinds, "files": []}
    summary["files"].append(str(write_parquet(curves_table(episodes, analysis.curves), folder / "curves.parquet")))
    summary["files"].append(str(_write_attribution(episodes, analysis, folder / "attribution.csv", edge_s)))
    thresholds: dict[str, float] = {}
    if threshold_normals is not None:
        thresholds = thresholds_from_normals(detector, threshold_normals, kinds, quantile, edge_s, smooth_s)
        summary["thresholds"] = thresholds
    if events:
        if episodes.onset is None:
            raise DataError("the data has no ground-truth events (onset / end): --events needs a simulated file")
        width = edge_steps(smooth_s, episodes.hz)
        sets = [CurveSet(f"{detector.name} {k}", smooth(analysis.curves[k], episodes.mask, width), thresholds.get(k),
                         analysis.groups.get(k)) for k in kinds]
        rows = localisation_rows(sets, episodes, edge_s=edge_s)
        if not rows:
            raise DataError("--events: no selected cycle has a ground-truth onset or an axis in its setting id "
                            "(simulated files store onsets; the real file has none)")
        md = localisation_markdown(rows)
        atomic_write_text(folder / "localisation.md", md)
        atomic_write_text(folder / "localisation.json", json.dumps({"rows": rows, "thresholds": thresholds,
                                                                     "threshold_quantile": quantile}, indent=2))
        summary["files"] += [str(folder / "localisation.md"), str(folder / "localisation.json")]
        summary["localisation"] = md
    n_fig = min(len(episodes), max(0, int(max_figures)))
    if n_fig:
        summary["files"] += [str(p) for p in _figures(detector, episodes[:n_fig], analysis, folder / "figures", train,
                                                      n_signals, signals, thresholds if not smooth_s else {})]
    return summary


def _chosen_signals(episodes: Episodes, analysis: Analysis, i: int, n_signals: int, signals: list[str] | None) -> list[int]:
    if signals:
        pos = {s: j for j, s in enumerate(episodes.signal_names)}
        missing = [s for s in signals if s not in pos]
        if missing:
            raise ConfigError(f"signal(s) not in the data: {', '.join(missing[:5])}")
        return [pos[s] for s in signals]
    for attr in analysis.signals.values():
        if attr is not None:
            return [int(j) for j in top_signals(attr[i], n_signals)]
    return list(range(min(n_signals, episodes.n_signals)))


def _figures(detector: Detector, episodes: Episodes, analysis: Analysis, folder: Path, train: Episodes | None,
             n_signals: int, signals: list[str] | None, thresholds: dict[str, float]) -> list[Path]:
    from vorausad.explain.figure import plot_cycle

    idx: np.ndarray | None = None
    ref: Episodes | None = None
    if train is not None or detector.name == "1nn":
        idx, ref = nearest_training(detector, train if train is not None else episodes, episodes)
    paths = []
    lengths = episodes.lengths
    for i in range(len(episodes)):
        sample = int(episodes.sample_id[i])
        cat = episodes.category_name(int(episodes.category[i]))
        nb = nbl = None
        if idx is not None and ref is not None:
            j = int(idx[i])
            nb, nbl = ref.x[j], int(ref.mask[j].sum())
        onset = None if episodes.onset is None else float(episodes.onset[i])
        end = None if episodes.end is None else float(episodes.end[i])
        title = f"cycle {sample} ({cat}, setting {int(episodes.variant[i])})"
        if onset is not None and np.isfinite(onset):
            title += f": event at {onset:.2f} s"
        paths.append(plot_cycle(
            folder / f"{sample}.png", x=episodes.x[i], length=int(lengths[i]), hz=episodes.hz, signal_names=episodes.signal_names,
            signals=_chosen_signals(episodes, analysis, i, n_signals, signals),
            curves={k: c[i] for k, c in analysis.curves.items()}, neighbour=nb, neighbour_length=nbl,
            onset=onset, end=end, title=title, method=detector.name, thresholds=thresholds,
        ))
    return paths


def _write_attribution(episodes: Episodes, analysis: Analysis, path: Path, edge_s: float = 0.0) -> Path:
    """CSV: sample, category_name, kind, peak_time, top_axis, one column per group, top_signals."""
    import csv
    import io

    from vorausad.explain.attribution import peak_step

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["sample", "category_name", "setting", "kind", "peak_time", "top_axis", *GROUPS, "top_signals"])
    for kind, curve in analysis.curves.items():
        peaks = peak_step(curve, search_mask(episodes.mask, edge_steps(edge_s, episodes.hz))) / float(episodes.hz)
        groups = analysis.groups.get(kind)
        attr = analysis.signals.get(kind)
        axes = top_axis(groups) if groups is not None else None
        for i in range(len(episodes)):
            top = "" if attr is None else ";".join(episodes.signal_names[j] for j in top_signals(attr[i], 5))
            w.writerow([int(episodes.sample_id[i]), episodes.category_name(int(episodes.category[i])), int(episodes.variant[i]), kind,
                        f"{peaks[i]:.3f}", "" if axes is None else int(axes[i]),
                        *(["" for _ in GROUPS] if groups is None else [f"{v:.6g}" for v in groups[i]]), top])
    return atomic_write_text(path, buf.getvalue())
