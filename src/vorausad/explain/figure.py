"""The paper's temporal-analysis figure for one cycle (its figure "temporal analysis").

Above: the chosen signals of the cycle (orange) and of its nearest normal training cycle (blue,
the neighbour 1-NN uses: smallest L1 distance between the standardised, zero-padded cycles), one
panel per signal, in standardised units. Below: the cycle's per-step curves (input gradient,
per-step score), each scaled from its minimum (0) to its maximum (1) so that they share one axis
(the legend gives each curve's range; dashed: a threshold from training normals). The ground-truth
event (onset to end; onset only: a line) is shaded where the data knows it. PNG via matplotlib's
Agg backend, written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vorausad._io import save_figure

_KIND_LABEL = {"gradient": "input gradient (l1 over signals)", "score": "per-step score"}


def plot_cycle(
    path: str | os.PathLike[str],
    *,
    x: np.ndarray,
    length: int,
    hz: float,
    signal_names: tuple[str, ...] | list[str],
    signals: list[int],
    curves: dict[str, np.ndarray],
    neighbour: np.ndarray | None = None,
    neighbour_length: int | None = None,
    onset: float | None = None,
    end: float | None = None,
    title: str = "",
    method: str = "",
    thresholds: dict[str, float] | None = None,
) -> Path:
    """Write the figure of one cycle.

    x: (T, S) the cycle (standardised), ``length`` its real steps; ``signals``: indices into S
    to draw; curves: kind -> (T,) per-step curve; neighbour: (T', S) the nearest normal training
    cycle with ``neighbour_length`` real steps (None: not drawn); onset / end in seconds (None or
    NaN: unknown); thresholds: kind -> threshold drawn as a dashed line (in the curve's scale).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_sig = max(1, len(signals))
    heights = [1.0] * n_sig + [1.4]
    fig, axes = plt.subplots(n_sig + 1, 1, figsize=(9.0, 1.5 * n_sig + 2.4), dpi=100, sharex=True,
                             gridspec_kw={"height_ratios": heights})
    t = np.arange(length) / float(hz)
    has_onset = onset is not None and np.isfinite(onset)
    has_end = end is not None and np.isfinite(end)

    def shade(ax: object) -> None:
        if has_onset and has_end and float(end) > float(onset):  # type: ignore[arg-type]
            ax.axvspan(float(onset), float(end), color="red", alpha=0.12, lw=0)  # type: ignore[attr-defined, arg-type]
        if has_onset:
            ax.axvline(float(onset), color="red", lw=1.0, alpha=0.7)  # type: ignore[attr-defined, arg-type]

    for row, s in enumerate(signals):
        ax = axes[row]
        if neighbour is not None and neighbour_length:
            tn = np.arange(neighbour_length) / float(hz)
            ax.plot(tn, neighbour[:neighbour_length, s], color="tab:blue", lw=0.9, label="nearest normal (training)")
        ax.plot(t, x[:length, s], color="tab:orange", lw=0.9, label="this cycle")
        ax.set_ylabel(signal_names[s], fontsize=7, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
        shade(ax)
        if row == 0:
            ax.legend(fontsize=7, loc="upper right")
    ax = axes[-1]
    colors = {"gradient": "tab:green", "score": "tab:purple"}
    for kind, curve in curves.items():
        c = np.asarray(curve[:length], dtype=np.float64)
        low, high = (float(c.min()), float(c.max())) if c.size else (0.0, 1.0)
        span = high - low if high > low else 1.0
        label = f"{method} {_KIND_LABEL.get(kind, kind)} ({low:.3g} … {high:.3g})".strip()
        ax.plot(t, (c - low) / span, color=colors.get(kind), lw=1.0, label=label)
        if thresholds and kind in thresholds:
            ax.axhline((thresholds[kind] - low) / span, color=colors.get(kind), lw=0.8, ls="--")
    shade(ax)
    ax.set_xlabel("time in cycle [s]")
    ax.set_ylabel("curve, min-max scaled", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
