"""Which signals and which axis: l1 of a per-signal map over a window around the curve's peak.

For a cycle with per-step curve c: (T,) and per-signal map a: (T, S) (``curves.signal_map``):
the window is ``window_s`` seconds of real steps centred on the curve's peak (the argmax over
real steps, cut at the cycle's ends), and the attribution of signal s is
``sum over the window of |a[t, s]|``. Group attribution (``axis1`` ... ``axis6``, ``robot``, the
groups of ``schema.SIGNAL_GROUPS``) is the sum over the group's signals present in the data; the
top axis is the axis group with the largest attribution (the robot group is not an axis).

``edge_s`` (default 0: every real step) keeps the peak search away from the first and last
``edge_s`` seconds of each cycle (``search_mask``): MVT-Flow's convolutions pad a cycle by
replicating its first / last step, so the input gradient piles up there (the padding's copies
all feed back into that one step) whatever the cycle holds.
"""

from __future__ import annotations

import re

import numpy as np

from vorausad import schema

#: The signal groups attributed to: one per axis, then the robot level.
GROUPS: tuple[str, ...] = tuple(f"axis{a}" for a in range(1, schema.N_AXES + 1)) + ("robot",)
#: Default attribution window (seconds around the peak).
WINDOW_S = 1.0
_AXIS_SETTING = re.compile(r"^A([1-6])_")


def search_mask(mask: np.ndarray, edge: int) -> np.ndarray:
    """(N, T) ``mask`` without the first and last ``edge`` real steps of each cycle (prefix masks;
    a cycle with no more than ``2 * edge`` real steps keeps all of them)."""
    if edge <= 0:
        return mask
    length = mask.sum(axis=1)
    steps = np.arange(mask.shape[1])[None, :]
    inner = (steps >= edge) & (steps < (length - edge)[:, None])
    return np.where((length > 2 * edge)[:, None], mask & inner, mask)


def edge_steps(edge_s: float, hz: float) -> int:
    """``edge_s`` seconds as a number of steps at ``hz``."""
    return max(0, int(round(float(edge_s) * float(hz))))


def peak_step(curve: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N,) int64 step of each cycle's largest curve value over its real steps (curve: (N, T), mask: (N, T)).

    A cycle without real steps gets 0; ties go to the earliest step.
    """
    masked = np.where(mask, curve, -np.inf)
    return np.argmax(masked, axis=1).astype(np.int64)


def peak_window(curve: np.ndarray, mask: np.ndarray, half_width: int, edge: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(start (N,), stop (N,)) of the steps within ``half_width`` of each cycle's peak (searched
    ``edge`` steps away from the cycle's ends), inside its real steps."""
    peak = peak_step(curve, search_mask(mask, edge))
    length = mask.sum(axis=1)
    start = np.clip(peak - half_width, 0, None)
    stop = np.minimum(peak + half_width + 1, np.maximum(length, 1))
    return start.astype(np.int64), stop.astype(np.int64)


def signal_attribution(smap: np.ndarray, curve: np.ndarray, mask: np.ndarray, hz: float, window_s: float = WINDOW_S,
                       edge_s: float = 0.0) -> np.ndarray:
    """(N, S) float64: l1 over the window around the curve's peak of the map ``smap`` (N, T, S)."""
    half = max(0, int(round(window_s * float(hz) / 2.0)))
    start, stop = peak_window(curve, mask, half, edge_steps(edge_s, hz))
    steps = np.arange(smap.shape[1])[None, :]
    inside = (steps >= start[:, None]) & (steps < stop[:, None]) & mask
    return np.einsum("nt,nts->ns", inside.astype(np.float64), np.abs(smap).astype(np.float64, copy=False))


def group_attribution(attr: np.ndarray, signal_names: tuple[str, ...] | list[str]) -> np.ndarray:
    """(N, len(GROUPS)) float64: per-signal attribution ``attr`` (N, S) summed per group of ``GROUPS``."""
    pos = {name: i for i, name in enumerate(signal_names)}
    out = np.zeros((attr.shape[0], len(GROUPS)), dtype=np.float64)
    for g, group in enumerate(GROUPS):
        idx = [pos[s] for s in schema.SIGNAL_GROUPS[group] if s in pos]
        if idx:
            out[:, g] = attr[:, idx].sum(axis=1)
    return out


def top_axis(groups: np.ndarray) -> np.ndarray:
    """(N,) int64 axis 1..6 with the largest attribution (group attribution (N, 7)); 0 where all axes are 0."""
    axes = groups[:, : schema.N_AXES]
    best = np.argmax(axes, axis=1) + 1
    return np.where(axes.max(axis=1) > 0, best, 0).astype(np.int64)


def setting_axis(setting: int) -> int | None:
    """The axis (1..6) a setting id names (``A3_B``, ``A2_500G``, ``A5_MEDIUM`` ...), else None."""
    match = _AXIS_SETTING.match(schema.setting_name(int(setting)))
    return int(match.group(1)) if match else None


def top_signals(attr: np.ndarray, k: int) -> np.ndarray:
    """(k,) indices of the signals with the largest attribution ``attr`` (S,), largest first."""
    order = np.argsort(-attr, kind="stable")
    return order[: max(0, int(k))]
