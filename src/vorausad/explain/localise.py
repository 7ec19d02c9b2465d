"""Localisation measured against ground truth: onset errors, hit rates, the top-attributed axis.

Per curve (e.g. MVT-Flow's input gradient) and per anomaly category:

- onset categories (the simulator stores an onset: collisions, misgrip, losing the can, can
  weight, invalid gripping position): the signed error ``t_pred - onset`` in seconds of the
  curve's **peak** (argmax over the real steps) and of its **first crossing** of a threshold set
  on *training* normals (``step_threshold``: the ``q``-th percentile of the per-step curve over
  the real steps of held-out training normals); median, inter-quartile range, and the hit rate
  ``|error| <= tolerance`` (0.5 s) over all cycles of the category (a cycle whose curve never
  crosses counts as a miss; ``no crossing`` says how many). ``in event`` is the share of peaks
  inside ``[onset - tolerance, end + tolerance]`` (end = onset where the event has no end).
- axis categories (the setting id names the axis: friction, miscommutation, additional axis
  weight): the share of cycles whose top-attributed axis (``attribution.top_axis``) is the
  setting's axis (chance: 1 in 6).

``edge_s`` keeps the search for peaks and crossings away from the cycles' first / last seconds
(see ``attribution``). Step ``t`` is at ``t / hz`` seconds from the cycle's first row (the simulator's ground truth is
counted from the cycle start; its first row lies less than one sample period after it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.explain.attribution import edge_steps, peak_step, search_mask, setting_axis, top_axis

TOLERANCE_S = 0.5
THRESHOLD_QUANTILE = 99.0


@dataclass(frozen=True)
class CurveSet:
    """One curve to evaluate: (N, T) ``curve`` of the evaluated cycles, its training-normal threshold
    (None: no crossing columns) and its group attribution (N, 7) (None: no axis column)."""

    label: str
    curve: np.ndarray
    threshold: float | None = None
    groups: np.ndarray | None = None


def step_threshold(curve: np.ndarray, mask: np.ndarray, q: float = THRESHOLD_QUANTILE) -> float:
    """The ``q``-th percentile of the per-step curve (N, T) over the real steps (mask (N, T)) of normal cycles."""
    values = curve[mask]
    if values.size == 0:
        raise ValueError("no real steps to set a threshold on")
    return float(np.percentile(values, q))


def first_crossing(curve: np.ndarray, mask: np.ndarray, threshold: float) -> np.ndarray:
    """(N,) int64 first real step whose curve value exceeds ``threshold``; -1 where none does."""
    above = (curve > threshold) & mask
    first = np.argmax(above, axis=1)
    return np.where(above.any(axis=1), first, -1).astype(np.int64)


def _stats(err: np.ndarray, n: int, tolerance: float) -> dict[str, float | int | None]:
    """median, q25, q75 of the finite errors and the hit rate over ``n`` cycles."""
    ok = err[np.isfinite(err)]
    if ok.size == 0:
        return {"median_s": None, "q25_s": None, "q75_s": None, "hit": 0.0 if n else None}
    return {
        "median_s": float(np.median(ok)),
        "q25_s": float(np.percentile(ok, 25)),
        "q75_s": float(np.percentile(ok, 75)),
        "hit": float((np.abs(ok) <= tolerance).sum() / n) if n else None,
    }


def localisation_rows(sets: list[CurveSet], episodes: Episodes, *, tolerance_s: float = TOLERANCE_S,
                      edge_s: float = 0.0) -> list[dict[str, object]]:
    """One row per (category, curve) of the anomalous cycles of ``episodes`` (see the module docstring).

    ``episodes`` must carry ``onset`` / ``end`` (``load_voraus(..., with_events=True)``); each
    curve set's arrays are over the same cycles in the same order. ``edge_s``: peaks and crossings
    are searched at least this far from the cycle's ends (``attribution.search_mask``).
    """
    hz = float(episodes.hz)
    onset = episodes.onset if episodes.onset is not None else np.full(len(episodes), np.nan)
    end = episodes.end if episodes.end is not None else np.full(len(episodes), np.nan)
    axes = np.array([setting_axis(int(v)) or 0 for v in episodes.variant], dtype=np.int64)
    rows: list[dict[str, object]] = []
    cats = [int(c) for c in np.unique(episodes.category[episodes.anomaly])]
    for cat in cats:
        sel = episodes.anomaly & (episodes.category == cat)
        has_onset = sel & np.isfinite(onset)
        has_axis = sel & (axes > 0)
        if not has_onset.any() and not has_axis.any():
            continue
        for cs in sets:
            row: dict[str, object] = {"category": cat, "category_name": episodes.category_name(cat), "curve": cs.label,
                                      "n": int(sel.sum()), "n_onset": int(has_onset.sum()), "n_axis": int(has_axis.sum())}
            if has_onset.any():
                idx = np.flatnonzero(has_onset)
                mask = search_mask(episodes.mask[idx], edge_steps(edge_s, hz))
                t_peak = peak_step(cs.curve[idx], mask) / hz
                err = t_peak - onset[idx]
                row["peak"] = _stats(err, len(idx), tolerance_s)
                stop = np.where(np.isfinite(end[idx]), end[idx], onset[idx])
                row["peak_in_event"] = float(((t_peak >= onset[idx] - tolerance_s) & (t_peak <= stop + tolerance_s)).mean())
                if cs.threshold is not None:
                    cross = first_crossing(cs.curve[idx], mask, cs.threshold)
                    t_cross = np.where(cross >= 0, cross / hz, np.nan)
                    row["crossing"] = _stats(t_cross - onset[idx], len(idx), tolerance_s)
                    row["no_crossing"] = int((cross < 0).sum())
            if has_axis.any() and cs.groups is not None:
                idx = np.flatnonzero(has_axis)
                row["axis_right"] = float((top_axis(cs.groups[idx]) == axes[idx]).mean())
            rows.append(row)
    return rows


def _pct(v: object) -> str:
    return "–" if v is None else f"{100 * float(v):.0f}"  # type: ignore[arg-type]


def _err(st: object) -> str:
    if not isinstance(st, dict) or st.get("median_s") is None:
        return "–"
    return f"{st['median_s']:+.2f} [{st['q25_s']:+.2f}, {st['q75_s']:+.2f}]"


def localisation_markdown(rows: list[dict[str, object]], *, tolerance_s: float = TOLERANCE_S) -> str:
    """The onset table and the axis table of ``localisation_rows`` as Markdown."""
    lines = [
        f"Onset error in seconds (median [IQR] of t_pred − onset) and hit rate (|error| ≤ {tolerance_s:g} s, share of all "
        "cycles of the category); crossing = first step above the threshold set on held-out training normals.",
        "",
        "| category | curve | n | peak error s | peak hit % | peak in event % | crossing error s | crossing hit % | no crossing |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if "peak" not in r:
            continue
        cross = r.get("crossing")
        lines.append(
            f"| {r['category_name']} | {r['curve']} | {r['n_onset']} | {_err(r['peak'])} | {_pct(r['peak']['hit'])} | "  # type: ignore[index]
            f"{_pct(r.get('peak_in_event'))} | {_err(cross)} | {_pct(cross['hit']) if isinstance(cross, dict) else '–'} | "
            f"{r.get('no_crossing', '–')} |"
        )
    axis_rows = [r for r in rows if "axis_right" in r]
    if axis_rows:
        lines += ["", "Top-attributed axis (l1 of the per-signal map within the attribution window, 1 s by default, "
                  "around the curve's peak, summed per axis) = the axis the setting names; chance 17 %.", "",
                  "| category | curve | n | top axis right % |", "|---|---|---:|---:|"]
        for r in axis_rows:
            lines.append(f"| {r['category_name']} | {r['curve']} | {r['n_axis']} | {_pct(r['axis_right'])} |")
    return "\n".join(lines) + "\n"


def summary_markdown(rows: list[dict[str, object]]) -> str:
    """A compact view of ``localisation_rows``: categories x curves, cells ``peak hit % / crossing hit %``
    (onset categories), then ``top axis right %`` (axis categories)."""
    curves = list(dict.fromkeys(str(r["curve"]) for r in rows))
    cats = list(dict.fromkeys(str(r["category_name"]) for r in rows))
    by = {(str(r["category_name"]), str(r["curve"])): r for r in rows}
    lines = ["| category | n | " + " | ".join(curves) + " |", "|---|---:|" + "---:|" * len(curves)]
    axis_lines = list(lines)
    for cat in cats:
        first = next(r for r in rows if str(r["category_name"]) == cat)
        onset_cells, axis_cells = [], []
        for c in curves:
            r = by.get((cat, c), {})
            peak, cross = r.get("peak"), r.get("crossing")
            onset_cells.append("–" if not isinstance(peak, dict) else
                               f"{_pct(peak['hit'])} / {_pct(cross['hit']) if isinstance(cross, dict) else '–'}")
            axis_cells.append(_pct(r.get("axis_right")) if "axis_right" in r else "–")
        if any(isinstance(by.get((cat, c), {}).get("peak"), dict) for c in curves):
            lines.append(f"| {cat} | {first['n_onset']} | " + " | ".join(onset_cells) + " |")
        if any("axis_right" in by.get((cat, c), {}) for c in curves):
            axis_lines.append(f"| {cat} | {first['n_axis']} | " + " | ".join(axis_cells) + " |")
    out = "Hit rate within the tolerance of the onset, % of the category's cycles: peak / first crossing.\n\n"
    out += "\n".join(lines) + "\n"
    if len(axis_lines) > 2:
        out += "\nTop-attributed axis = the setting's axis, % (chance 17; – = no per-signal map).\n\n" + "\n".join(axis_lines) + "\n"
    return out


def smooth(curve: np.ndarray, mask: np.ndarray, width: int) -> np.ndarray:
    """(N, T) centred moving average of ``curve`` over ``width`` steps, over real steps only (0 on padding).

    The paper's suggestion for finding the unusual parts ("a simple peak detection after
    smoothing"); ``width <= 1`` returns the curve unchanged.
    """
    if width <= 1:
        return curve
    m = mask.astype(np.float64)
    c = np.where(mask, curve, 0.0)
    half = width // 2
    pad = ((0, 0), (half + 1, width - half))
    cs = np.cumsum(np.pad(c, pad), axis=1)
    cm = np.cumsum(np.pad(m, pad), axis=1)
    t = curve.shape[1]
    lo = np.arange(t) + 1
    hi = lo + width
    total = cs[:, hi - 1] - cs[:, lo - 1]
    count = cm[:, hi - 1] - cm[:, lo - 1]
    return np.where(mask, total / np.maximum(count, 1.0), 0.0)
