"""Scoring a cycle row by row while it runs, for the detectors where that is exact.

A detector scores a whole cycle; a cell needs a number after every row. For a streaming
scorer, the *online score* after ``t`` rows is the detector's own cycle statistic computed on
what is known so far, and after the last row (``finish``) it is the detector's whole-cycle score
(up to float rounding; ``tests/test_deploy_online.py`` checks both):

* **1-NN** (``steps`` "union" or "test", ``score_reduce="sum"``, the paper's): the L1 distance
  of the first ``t`` rows to the first ``t`` rows of every training cycle, ``D_m(t)``, kept per
  training cycle and updated with one (M, S) absolute difference per row; the online score is
  ``min_m D_m(t)``, non-decreasing in ``t``. At the end "union" adds each training cycle's
  steps past the cycle's end (``sum |x_m|``), giving exactly ``NearestNeighborDetector.score``.
  Causal: no look-ahead. Cost per row: M x S (948 x 130 on the full set).
* **MVT-Flow**: its convolutions are centred ('same', replicate padding), so the per-step NLL at
  step ``tau`` needs the rows up to ``tau + delay``: each convolution of kernel ``k`` and
  dilation ``d`` looks ``(k - 1) d - (k - 1) d // 2`` steps ahead, and the subnetworks of a
  coupling block run one after the other, so the delay is ``2 * n_blocks * sum(look-ahead)``:
  96 steps (0.96 s at 100 Hz) for the paper's 4 blocks of kernel 13 / dilation 2. This is a
  **bounded-look-ahead streaming evaluation of the trained network**, not a causal variant: every
  intermediate column is computed once, as soon as the rows it needs have arrived, so a step's
  NLL is final ``delay`` rows after it and the numbers are those of the whole-cycle network. It
  costs no AUROC at the end of the cycle (the final score is the whole-cycle score) and costs
  ``delay`` rows of detection time; a causal variant would need retraining with one-sided
  kernels and give a different model. The online score is ``reduce_steps`` of the finalised
  per-step NLLs (the worst ``score_window_s`` window so far; before a full window, their mean).

Other detectors (PCA projects the whole flattened cycle; CAE, LSTM-VAE, GANF, HMM) have no exact
streaming form here and raise ``ConfigError`` in ``stream_scorer``.

Shapes: rows pushed are (S,) float32, standardised with the model's scaler, in the model's
signal order. ``trajectories`` computes the online scores of whole ``Episodes`` at every elapsed step and
at the end without the row loop (for calibration and evaluation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError
from vorausad.models.base import Detector

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class Trajectories:
    """Online scores of whole cycles, as a ``StreamScorer`` would report them.

    Attributes:
        live: (N, T) the score after ``t + 1`` rows, for ``t < length`` (NaN after the cycle's
            end and where no score exists yet, e.g. within the flow's look-ahead).
        final: (N,) the score after ``finish`` (the whole-cycle score).
        lengths: (N,) rows per cycle (cut to T).
    """

    live: np.ndarray
    final: np.ndarray
    lengths: np.ndarray

    def __len__(self) -> int:
        return int(self.live.shape[0])

    def __getitem__(self, index: object) -> Trajectories:
        return Trajectories(self.live[index], self.final[index], self.lengths[index])  # type: ignore[call-overload]


class StreamScorer(Protocol):
    """One cycle at a time: ``reset``, ``push`` rows, ``finish``."""

    #: rows a step's score waits for (0 = causal)
    delay: int
    n_signals: int

    def reset(self) -> None:
        """Start a new cycle."""

    def push(self, row: np.ndarray) -> float:
        """Add one (S,) row; the online score after it (NaN where none exists yet)."""

    def finish(self) -> float:
        """End the cycle; its whole-cycle score."""

    def top_signals(self, n: int = 3) -> list[tuple[int, float]]:
        """(signal index, contribution) of the ``n`` largest contributions at the latest scored step."""


# -- prefix statistics (shared by the streaming and the vectorised paths) ------------------------
class PrefixReducer:
    """``reduce_steps`` of a growing sequence of per-step scores, updated one step at a time.

    ``how``: "sum", "mean" or "window_max" (the largest mean over ``window`` consecutive steps;
    while fewer than ``window`` steps exist, their mean) — the same numbers as
    ``models.base.reduce_steps`` on the steps so far.
    """

    def __init__(self, how: str, window: int = 1) -> None:
        if how not in ("sum", "mean", "window_max"):
            raise ConfigError(f"unknown score_reduce '{how}'")
        self.how, self.window = how, max(1, int(window))
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self.total = 0.0
        self.best = -math.inf
        self._ring = np.zeros(self.window)
        self._wsum = 0.0

    def push(self, value: float) -> float:
        self.n += 1
        self.total += value
        if self.how == "window_max":
            i = (self.n - 1) % self.window
            self._wsum += value - self._ring[i]
            self._ring[i] = value
            if self.n >= self.window:
                self.best = max(self.best, self._wsum / self.window)
        return self.value

    @property
    def value(self) -> float:
        if self.n == 0:
            return math.nan
        if self.how == "sum":
            return self.total
        if self.how == "window_max" and self.n >= self.window:
            return self.best
        return self.total / self.n


def prefix_stats(steps: np.ndarray, lengths: np.ndarray, how: str, window: int = 1) -> np.ndarray:
    """(N, T) statistic of the first ``p`` steps (column ``p - 1``), frozen after each cycle's length.

    ``steps`` (N, T) per-step scores (0 on padding), ``lengths`` (N,) real steps per cycle.
    """
    n, t = steps.shape
    steps = np.asarray(steps, dtype=np.float64)
    c = np.cumsum(steps, axis=1)
    p = np.arange(1, t + 1)[None, :]
    if how == "sum":
        out = c.copy()
    else:
        out = c / p
        if how == "window_max":
            w = max(1, int(window))
            if w <= t:
                win = np.full((n, t), -np.inf)
                cz = np.concatenate([np.zeros((n, 1)), c], axis=1)
                win[:, w - 1 :] = (cz[:, w:] - cz[:, :-w]) / w
                best = np.maximum.accumulate(win, axis=1)
                out = np.where(p >= w, best, out)
    lengths = np.asarray(lengths, dtype=np.int64)
    last = out[np.arange(n), np.clip(lengths - 1, 0, t - 1)]
    out = np.where(p > lengths[:, None], last[:, None], out)
    return out


# -- 1-NN -----------------------------------------------------------------------------------------
class NearestNeighborStream:
    """Causal prefix 1-NN distance (see the module docstring); exact at the end of the cycle.

    Args:
        x_train: (M, T, S) float32 training cycles, 0 on padding (the detector's ``x_train_``).
        steps: "union" or "test" (the detector's ``steps``).
    """

    delay = 0

    def __init__(self, x_train: np.ndarray, steps: str = "union") -> None:
        self.x_train = x_train
        self.n_steps = int(x_train.shape[1])
        self.n_signals = int(x_train.shape[2])
        self.steps = steps
        # (T, M, S) time-major copy: a row's M x S block is contiguous, read front to back (the
        # cycle-major array strides it through the whole training set; p99 per row 0.53-0.77x
        # the cycle-major one's back to back or busy-wait paced: bench_online_latency.py)
        self._by_step = np.ascontiguousarray(x_train.transpose(1, 0, 2))
        # (M, T + 1) suffix sums of |x_m| per step: the "union" tail after any cycle length
        per_step = np.abs(x_train).sum(axis=2, dtype=np.float64)
        self._tail = np.concatenate([np.cumsum(per_step[:, ::-1], axis=1)[:, ::-1], np.zeros((len(x_train), 1))], axis=1)
        self.reset()

    def reset(self) -> None:
        self.t = 0
        self.dist = np.zeros(len(self.x_train), dtype=np.float64)
        self._last_diff: np.ndarray | None = None
        self._best = 0

    def push(self, row: np.ndarray) -> float:
        if self.t >= self.n_steps:  # past the training length: truncated, as fit_length does
            return float(self.dist[self._best])
        diff = np.abs(self._by_step[self.t] - row)  # (M, S)
        self.dist += diff.sum(axis=1, dtype=np.float64)
        self._best = int(np.argmin(self.dist))
        self._last_diff = diff[self._best]
        self.t += 1
        return float(self.dist[self._best])

    def finish(self) -> float:
        total = self.dist + (self._tail[:, min(self.t, self.n_steps)] if self.steps == "union" else 0.0)
        return float(total.min())

    def top_signals(self, n: int = 3) -> list[tuple[int, float]]:
        if self._last_diff is None:
            return []
        idx = np.argsort(self._last_diff)[::-1][:n]
        return [(int(i), float(self._last_diff[i])) for i in idx]


def prefix_nearest_distance(by_step: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(T,) float64 smallest prefix L1 distance of cycle ``x`` (T, S) to any training cycle after
    each row, from the time-major training set ``by_step`` (T, M, S): one batched ``torch.cdist``
    of the rows, then prefix sums over rows. 14x faster than the chunked element-wise difference
    of the (M, T, S) array it replaced, equal to 1e-8 relative
    (``benchmarks/bench_knn_trajectories.py``).
    """
    import torch

    d = torch.cdist(x[:, None, :], by_step, p=1.0)[:, 0, :]  # (T, M) per-row distances
    return d.double().cumsum(0).min(1).values


def _knn_trajectories(det: Detector, episodes: Episodes) -> Trajectories:
    """Online 1-NN scores: the prefix distance after each row, and the whole-cycle score."""
    import torch

    by_step = torch.from_numpy(np.ascontiguousarray(det.x_train_.transpose(1, 0, 2)))  # type: ignore[attr-defined]
    t_model = by_step.shape[0]
    ep = det._fit_length(episodes)
    lengths = ep.mask.sum(axis=1).astype(np.int64)
    out = np.full((len(ep), t_model), np.nan)
    for i in range(len(ep)):
        x = torch.from_numpy(np.where(ep.mask[i][:, None], ep.x[i], 0.0).astype(np.float32))
        out[i, : lengths[i]] = prefix_nearest_distance(by_step, x).numpy()[: lengths[i]]
    return Trajectories(out, np.asarray(det.score(episodes), dtype=np.float64), lengths)


# -- MVT-Flow -------------------------------------------------------------------------------------
class _Lazy:
    """A (length, C) array that grows row by row (time-major: one step's values are contiguous);
    ``n`` steps are known, ``final`` when complete."""

    def __init__(self, channels: int, capacity: int) -> None:
        self.buf = np.zeros((max(16, capacity), channels), dtype=np.float32)
        self.n = 0
        self.final = False

    def reset(self) -> None:
        self.n = 0
        self.final = False

    def reserve(self, k: int) -> np.ndarray:
        """The (k, C) rows after the known ones, to be written in place (then ``n += k``)."""
        if self.n + k > self.buf.shape[0]:
            grown = np.zeros((2 * (self.n + k), self.buf.shape[1]), dtype=np.float32)
            grown[: self.n] = self.buf[: self.n]
            self.buf = grown
        return self.buf[self.n : self.n + k]


class _Conv:
    """Conv1d ('same', replicate padding) evaluated on the steps whose inputs have arrived.

    The weight (O, C, k) is kept as (k * C, O), tap-major, so that the k input steps of one
    output step, gathered from the time-major buffer, are one contiguous vector.
    """

    def __init__(self, src: _Lazy, rows: np.ndarray | None, weight: np.ndarray, bias: np.ndarray, dilation: int,
                 relu: bool, capacity: int) -> None:
        o, c, k = weight.shape
        self.src, self.rows = src, rows
        self.w_t = np.ascontiguousarray(weight.transpose(2, 1, 0).reshape(k * c, o), dtype=np.float32)
        self.b = bias.astype(np.float32)
        self.k, self.d, self.relu = k, int(dilation), relu
        span = (k - 1) * self.d + 1
        self.left = (span - 1) // 2
        self.right = span - 1 - self.left
        self.offsets = np.arange(k) * self.d - self.left
        self.out = _Lazy(o, capacity)

    def step(self) -> None:
        src, out = self.src, self.out
        ready = src.n if src.final else src.n - self.right
        if ready <= out.n:
            if src.final:
                out.final = True
            return
        a, b = out.n, ready - out.n
        if self.k == 1:
            x = src.buf[a:ready] if self.rows is None else src.buf[a:ready, self.rows]
        elif b == 1 and a >= self.left and a + self.right < src.n:  # the usual step: one new output, no padding
            taps = src.buf[a + self.offsets]  # (k, C)
            x = (taps if self.rows is None else taps[:, self.rows]).reshape(1, -1)
        else:
            idx = np.arange(a, ready)[:, None] + self.offsets[None, :]  # (B, k)
            if a < self.left or ready + self.right > src.n:  # replicate padding at either end
                idx = np.clip(idx, 0, src.n - 1)
            x = src.buf[idx] if self.rows is None else src.buf[idx[:, :, None], self.rows[None, None, :]]
            x = x.reshape(b, -1)  # (B, k * C), tap-major as the weight
        y = out.reserve(b)
        np.matmul(x, self.w_t, out=y)
        y += self.b
        if self.relu:
            np.maximum(y, 0.0, out=y)
        out.n += b
        out.final = src.final


class _Couple:
    """``y = x * exp(s) + t`` with ``s = soft_clamp(s_raw)``; output columns ``[y, s]``."""

    def __init__(self, src: _Lazy, rows: np.ndarray, st: _Lazy, clamp: float, capacity: int) -> None:
        self.src, self.rows, self.st = src, rows, st
        self.c = len(rows)
        self.clamp = float(clamp)
        self.out = _Lazy(2 * self.c, capacity)

    def step(self) -> None:
        ready = min(self.src.n, self.st.n)
        if ready > self.out.n:
            a, c = self.out.n, self.c
            raw = self.st.buf[a:ready]
            out = self.out.reserve(ready - a)
            s = out[:, c:]
            np.divide(raw[:, :c], self.clamp, out=s)  # as the network divides
            np.arctan(s, out=s)
            s *= 2.0 * self.clamp / math.pi
            y = out[:, :c]
            np.exp(s, out=y)
            y *= self.src.buf[a:ready, self.rows]
            y += raw[:, c:]
            self.out.n = ready
        self.out.final = self.src.final and self.st.final and self.out.n == min(self.src.n, self.st.n)


class _Cat:
    """Block output ``cat(y1, y2)`` from the two coupling outputs."""

    def __init__(self, first: _Lazy, n1: int, second: _Lazy, n2: int, capacity: int) -> None:
        self.first, self.second, self.n1, self.n2 = first, second, n1, n2
        self.out = _Lazy(n1 + n2, capacity)

    def step(self) -> None:
        ready = min(self.first.n, self.second.n)
        if ready > self.out.n:
            a = self.out.n
            out = self.out.reserve(ready - a)
            out[:, : self.n1] = self.first.buf[a:ready, : self.n1]
            out[:, self.n1 :] = self.second.buf[a:ready, : self.n2]
            self.out.n = ready
        self.out.final = self.first.final and self.second.final and self.out.n == min(self.first.n, self.second.n)


class MVTFlowStream:
    """Bounded-look-ahead streaming evaluation of a trained MVT-Flow network (module docstring).

    Args:
        network: the detector's ``network_`` (``models.mvt_flow.network.MVTFlow``), fp32 weights.
        how, window: the detector's ``score_reduce`` and window in steps.
        capacity: expected cycle length in steps (buffers grow beyond it).

    Per-step NLL ``0.5 sum z^2 - sum log|det|`` in float32, the whole-cycle network's numbers
    up to float rounding.
    """

    def __init__(self, network: object, how: str = "window_max", window: int = 200, capacity: int = 2048) -> None:
        self.n_signals = int(network.n_signals)  # type: ignore[attr-defined]
        self.input = _Lazy(self.n_signals, capacity)
        self.stages: list[_Conv | _Couple | _Cat] = []
        self.log_scales: list[tuple[_Lazy, slice]] = []
        self.delay = 0
        h = self.input
        order = np.arange(self.n_signals)  # signal index of each row of h
        for block in network.blocks:  # type: ignore[attr-defined]
            perm = block.perm.numpy()
            n1, n2 = int(block.n1), int(block.n2)
            st1, ahead1 = self._subnet(block.g1, h, perm[:n1], capacity)
            c1 = _Couple(h, perm[n1:], st1, block.clamp, capacity)  # rows [y2; s1]
            self.stages.append(c1)
            st2, ahead2 = self._subnet(block.g2, c1.out, np.arange(n2), capacity)
            c2 = _Couple(h, perm[:n1], st2, block.clamp, capacity)  # rows [y1; s2]
            self.stages.append(c2)
            cat = _Cat(c2.out, n1, c1.out, n2, capacity)
            self.stages.append(cat)
            self.log_scales += [(c1.out, slice(n2, 2 * n2)), (c2.out, slice(n1, 2 * n1))]
            self.delay += ahead1 + ahead2
            order = order[perm]
            h = cat.out
        self.latent = h
        self.signal_of_row = order
        self.reducer = PrefixReducer(how, window)
        self.reset()

    def _subnet(self, subnet: object, src: _Lazy, rows: np.ndarray, capacity: int) -> tuple[_Lazy, int]:
        convs = list(subnet.convs)  # type: ignore[attr-defined]
        ahead = 0
        lazy: _Lazy = src
        sel: np.ndarray | None = rows
        for i, conv in enumerate(convs):
            w = conv.weight.detach().float().numpy()
            b = conv.bias.detach().float().numpy()
            stage = _Conv(lazy, sel, w, b, int(conv.dilation[0]), relu=i < len(convs) - 1, capacity=capacity)
            self.stages.append(stage)
            ahead += stage.right
            lazy, sel = stage.out, None
        return lazy, ahead

    def reset(self) -> None:
        self.input.reset()
        for s in self.stages:
            s.out.reset()
        self.reducer.reset()
        self.scored = 0
        self.steps: list[float] = []

    def _advance(self) -> float:
        for s in self.stages:
            s.step()
        ready = min([self.latent.n] + [lz.n for lz, _ in self.log_scales])
        value = self.reducer.value
        if ready > self.scored:
            a = self.scored
            z = self.latent.buf[a:ready].astype(np.float64)
            logdet = sum(lz.buf[a:ready, cols].astype(np.float64).sum(axis=1) for lz, cols in self.log_scales)
            nll = 0.5 * np.square(z).sum(axis=1) - logdet
            for v in nll:
                value = self.reducer.push(float(v))
            self.steps.extend(float(v) for v in nll)
            self.scored = ready
        return value

    def push(self, row: np.ndarray) -> float:
        self.input.reserve(1)[0] = row
        self.input.n += 1
        return self._advance()

    def finish(self) -> float:
        if self.input.n == 0:
            return math.nan
        self.input.final = True
        value = math.nan
        for _ in range(2):  # stages are in data-flow order: one pass flushes, the second confirms
            value = self._advance()
        return value

    def top_signals(self, n: int = 3) -> list[tuple[int, float]]:
        if self.scored == 0:
            return []
        z2 = 0.5 * np.square(self.latent.buf[self.scored - 1].astype(np.float64))
        idx = np.argsort(z2)[::-1][:n]
        return [(int(self.signal_of_row[i]), float(z2[i])) for i in idx]


def _flow_steps_fp32(det: Detector, episodes: Episodes) -> np.ndarray:
    """(N, T) per-step NLL of the flow in fp32 (the streaming path's precision), 0 on padding."""
    import torch

    net = det.network_  # type: ignore[attr-defined]
    net.eval()
    out = np.zeros(episodes.mask.shape)
    with torch.no_grad():
        for a in range(0, len(episodes), 16):
            x = torch.from_numpy(episodes.x[a : a + 16])
            m = torch.from_numpy(episodes.mask[a : a + 16])
            out[a : a + 16] = net.nll_steps(x, m).double().numpy()
    return out


def _flow_trajectories(det: Detector, episodes: Episodes, delay: int) -> Trajectories:
    """Online MVT-Flow scores after each row (steps finalised = rows - delay) and at the end."""
    det.check_compatible(episodes)
    steps = _flow_steps_fp32(det, episodes)
    lengths = episodes.mask.sum(axis=1).astype(np.int64)
    how, window = _flow_reduce(det)
    stats = prefix_stats(steps, lengths, how, window)  # column p - 1: after p finalised steps
    n, t = steps.shape
    rows = np.arange(1, t + 1)[None, :]
    p = np.broadcast_to(rows - delay, (n, t))
    live = np.full((n, t), np.nan)
    ok = (p >= 1) & (rows <= lengths[:, None])
    live[ok] = stats[np.nonzero(ok)[0], (p - 1)[ok]]
    final = stats[np.arange(n), np.clip(lengths - 1, 0, t - 1)]
    return Trajectories(live, final, lengths)


def _flow_reduce(det: Detector) -> tuple[str, int]:
    return str(det.score_reduce), det.score_window_steps()  # type: ignore[attr-defined]


# -- entry points ---------------------------------------------------------------------------------
def stream_scorer(det: Detector) -> StreamScorer:
    """The streaming scorer of a fitted detector; ``ConfigError`` where none is exact."""
    if det.name == "1nn":
        if det.score_reduce != "sum" or det.steps not in ("union", "test"):  # type: ignore[attr-defined]
            raise ConfigError("online scoring of 1nn needs score_reduce='sum' and steps 'union' or 'test' (the paper's)")
        return NearestNeighborStream(det.x_train_, det.steps)  # type: ignore[attr-defined]
    if det.name == "mvt-flow":
        how, window = _flow_reduce(det)
        return MVTFlowStream(det.network_, how, window, capacity=int(det.n_steps_) + 16)  # type: ignore[attr-defined]
    raise ConfigError(f"{det.name} has no exact online (row by row) score; use 1nn or mvt-flow for online scoring")


def trajectories(det: Detector, episodes: Episodes) -> Trajectories:
    """The online scores of each cycle after every row and at its end, as ``stream_scorer(det)``
    gives them, without the row loop (for calibration and evaluation).

    T is the model's training length for 1-NN (longer cycles are cut, as its scorer does) and
    the episodes' length for MVT-Flow.
    """
    if len(episodes) == 0:
        raise DataError("no cycles to score")
    scorer = stream_scorer(det)
    if det.name == "1nn":
        det.check_compatible(episodes)
        return _knn_trajectories(det, episodes)
    return _flow_trajectories(det, episodes, scorer.delay)
