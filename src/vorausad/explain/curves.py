"""Per-step curves and per-step, per-signal maps of a fitted detector.

Curve kinds (``curve_kinds``):

- ``"score"``: the detector's ``score_timesteps`` (every detector with ``has_timestep_scores``):
  MVT-Flow's per-step NLL, 1-NN's per-step L1 distance to the nearest training cycle, PCA's and
  CAE's per-step reconstruction error, ...
- ``"gradient"``: the paper's input gradient (section "Temporal analysis", eq. "gradient"), for
  the torch detectors (MVT-Flow, CAE, LSTM-VAE, GANF): ``g = d L / d x`` of the cycle's loss
  ``L = sum over real steps of the per-step score`` (for MVT-Flow the cycle NLL
  ``0.5 * ||z||^2 - sum s``, the paper's eq. "loss") with respect to the *standardised* input
  x: (T, S), then ``sum_s |g[t, s]|`` per step. Computed in fp32 (no bf16 autocast, whatever the
  detector's ``precision``), 0 on padding. Because MVT-Flow fills its padding with the last real
  step before every convolution, the gradient is the one of the cycle standing alone.

Per-signal maps (``signal_map``), (N, T, S), what the attribution sums over a window:
``"gradient"``: ``|g|``; ``"score"`` of 1-NN: ``|x - x_nn|`` (the per-step distance before the
sum over signals); ``"score"`` of PCA: the squared reconstruction residual per element. The
other detectors' per-step scores have no per-signal decomposition here (``None``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.models.base import Detector, fit_length

CURVE_KINDS = ("score", "gradient")

StepFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def curve_kinds(detector: Detector) -> list[str]:
    """The curve kinds ``detector`` offers (``"score"`` where it has per-step scores, ``"gradient"`` for torch ones)."""
    from vorausad.models._engine import TorchDetector

    kinds = []
    if detector.has_timestep_scores:
        kinds.append("score")
    if isinstance(detector, TorchDetector):
        kinds.append("gradient")
    return kinds


def step_gradient(step_scores: StepFn, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(gradient (B, T, S), per-step scores (B, T)) of ``L = sum_t mask * step_scores(x, mask)``.

    x: (B, T, S) with padding zeroed, mask: (B, T) bool; ``step_scores`` returns (B, T). Each
    cycle's gradient is its own (cycles of a batch do not interact); the gradient is 0 on padding.
    Works in the dtype of ``x`` (the tests use float64 for finite differences).
    """
    leaf = x.detach().clone().requires_grad_(True)
    with torch.enable_grad():
        steps = step_scores(leaf, mask)
        total = (steps * mask.to(steps.dtype)).sum()
        (grad,) = torch.autograd.grad(total, leaf)
    return grad * mask.unsqueeze(-1).to(grad.dtype), steps.detach()


def input_gradient(detector: Any, episodes: Episodes, *, batch_size: int | None = None) -> np.ndarray:
    """(N, T, S) float64 gradient of each cycle's summed per-step score w.r.t. its standardised input.

    ``detector``: a fitted torch detector (``models._engine.TorchDetector``). T is the data's
    length; steps the network did not see (past the training length of a fixed-length network)
    and padding get 0.
    """
    from vorausad.models import _torch
    from vorausad.models._engine import TorchDetector

    if not isinstance(detector, TorchDetector):
        raise TypeError(f"{detector.name} is not a torch detector: it has no input gradient")
    detector.check_compatible(episodes)
    prepared = detector._prepare(episodes)
    net = detector.network_.to("cpu")
    net.eval()
    x_all, m_all = _torch.as_tensors(prepared)
    n, t, s = episodes.x.shape
    out = np.zeros((n, t, s), dtype=np.float64)
    bs = int(batch_size) if batch_size else int(getattr(detector, "batch_size", 16))
    cpu = torch.device("cpu")
    for bidx in _torch.batches(len(prepared), bs, shuffle=False):
        x, m = detector._batch(x_all, m_all, bidx, cpu)
        grad, _ = step_gradient(lambda xx, mm: detector._step_scores(net, xx, mm).float(), x, m)
        k = min(t, grad.shape[1])
        out[bidx.numpy(), :k] = grad[:, :k].to(torch.float64).numpy()
    out[~episodes.mask] = 0.0
    return out


def nn_residual(detector: Any, episodes: Episodes) -> tuple[np.ndarray, np.ndarray]:
    """(|x - x_nn| (N, T, S) float64 on the data's time axis, nearest training cycle index (N,)) of a 1-NN detector."""
    idx, _ = detector.neighbors(episodes)
    fitted = fit_length(episodes, detector.n_steps_)
    diff = np.abs(fitted.x.astype(np.float64) - detector.x_train_[idx].astype(np.float64))
    diff[~fitted.mask] = 0.0
    return _to_length(diff, episodes.n_steps), idx


def pca_residual(detector: Any, episodes: Episodes) -> np.ndarray:
    """(N, T, S) float64 squared reconstruction residual per element of a fitted PCA detector."""
    fitted = fit_length(episodes, detector.n_steps_)
    n, t, s = fitted.x.shape
    mean = torch.from_numpy(detector.mean_)
    comps = torch.from_numpy(detector.components_)
    out = np.zeros((n, t, s), dtype=np.float64)
    bs = int(getattr(detector, "batch_size", 256))
    with torch.no_grad():
        for a in range(0, n, bs):
            x = torch.from_numpy(np.ascontiguousarray(fitted.x[a : a + bs])).reshape(-1, t * s) - mean
            resid = x - (x @ comps.T) @ comps
            out[a : a + bs] = resid.reshape(-1, t, s).to(torch.float64).square().numpy()
    out[~fitted.mask] = 0.0
    return _to_length(out, episodes.n_steps)


def signal_map(detector: Detector, episodes: Episodes, kind: str, *, gradient: np.ndarray | None = None) -> np.ndarray | None:
    """(N, T, S) per-step, per-signal map of curve ``kind`` (see the module docstring), or None.

    ``gradient`` may pass ``input_gradient(detector, episodes)`` computed before.
    """
    if kind == "gradient":
        return np.abs(gradient if gradient is not None else input_gradient(detector, episodes))
    if kind != "score":
        raise ValueError(f"unknown curve kind {kind!r} (choose {', '.join(CURVE_KINDS)})")
    if detector.name == "1nn":
        return nn_residual(detector, episodes)[0]
    if detector.name == "pca":
        return pca_residual(detector, episodes)
    return None


def per_step_curves(detector: Detector, episodes: Episodes, kinds: list[str] | None = None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray | None]]:
    """(curves kind -> (N, T) float64, maps kind -> (N, T, S) or None) of ``detector`` on ``episodes``.

    ``kinds`` defaults to ``curve_kinds(detector)``; the curves are 0 on padding.
    """
    kinds = curve_kinds(detector) if kinds is None else list(kinds)
    curves: dict[str, np.ndarray] = {}
    maps: dict[str, np.ndarray | None] = {}
    for kind in kinds:
        if kind == "score" and detector.name == "1nn":  # one neighbour search for both (score_timesteps = its sum)
            maps[kind] = nn_residual(detector, episodes)[0]
            curves[kind] = maps[kind].sum(axis=2)  # type: ignore[union-attr]
        elif kind == "score":
            curves[kind] = np.asarray(detector.score_timesteps(episodes), dtype=np.float64)
            maps[kind] = signal_map(detector, episodes, "score")
        elif kind == "gradient":
            grad = np.abs(input_gradient(detector, episodes))
            curves[kind] = grad.sum(axis=2)
            maps[kind] = grad
        else:
            raise ValueError(f"unknown curve kind {kind!r} (choose {', '.join(CURVE_KINDS)})")
        curves[kind][~episodes.mask] = 0.0
    return curves, maps


def _to_length(a: np.ndarray, t: int) -> np.ndarray:
    """``a`` (N, T', ...) cut or zero-padded to T steps."""
    if a.shape[1] == t:
        return a
    out = np.zeros((a.shape[0], t, *a.shape[2:]), dtype=a.dtype)
    k = min(t, a.shape[1])
    out[:, :k] = a[:, :k]
    return out
