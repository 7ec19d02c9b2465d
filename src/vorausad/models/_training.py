"""Training and scoring loops shared by the torch-based detectors (cae, lstm-vae, ganf, mvt-flow, pca)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import TrainingError
from vorausad.models._checkpoint import TrainingCheckpoint, rng_state, set_rng_state
from vorausad.models._torch import as_tensors, batches, load_numpy_state

#: ``progress(done_epochs, total_epochs, info)`` after every epoch; ``info`` holds at least
#: ``"loss"`` (the epoch's mean training loss), some detectors add more (``"val_loss"``, ``"h"``).
ProgressFn = Callable[[int, int, dict[str, float]], None]

#: ``batch_loss(idx) -> (loss, weight)``: the mean loss of the training cycles ``idx`` and the
#: number of real elements it averages over (the epoch mean is weighted by it).
BatchLossFn = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]

M = TypeVar("M", bound=torch.nn.Module)


def check_finite_loss(name: str, value: float, epoch: int) -> None:
    """Raise ``TrainingError`` when the training loss ``value`` of 0-based ``epoch`` is not finite."""
    if not np.isfinite(value):
        raise TrainingError(f"{name}: the training loss became {value} in epoch {epoch + 1}")


def train_epochs(
    name: str,
    net: torch.nn.Module,
    opt: torch.optim.Optimizer,
    n: int,
    batch_loss: BatchLossFn,
    *,
    epochs: int,
    batch_size: int,
    generator: torch.Generator,
    scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
    progress: ProgressFn | None = None,
    checkpoint: TrainingCheckpoint | None = None,
) -> list[float]:
    """Plain minibatch training over ``range(n)``; returns the weighted mean loss per epoch.

    Each epoch shuffles the cycles with ``generator``, takes one optimiser step per batch,
    stops with ``TrainingError`` at the first non-finite loss, steps ``scheduler`` (if any)
    and reports to ``progress``. With ``checkpoint`` the state is saved after every epoch, a
    saved state is continued from, and the file is removed at the end. ``net`` is left in
    eval mode.
    """
    history: list[float] = []
    first_epoch = 0
    saved = None if checkpoint is None else checkpoint.load()
    if saved is not None:
        net.load_state_dict(saved["network"])
        opt.load_state_dict(saved["optimizer"])
        if scheduler is not None:
            scheduler.load_state_dict(saved["scheduler"])
        set_rng_state(generator, saved["rng"])
        history = [float(v) for v in saved["history"]]
        first_epoch = int(saved["epoch"])
        if progress is not None and first_epoch:
            progress(first_epoch, epochs, {"loss": history[-1]})
    net.train()
    for epoch in range(first_epoch, epochs):
        total, weight = 0.0, 0.0
        for idx in batches(n, batch_size, shuffle=True, generator=generator):
            loss, n_real = batch_loss(idx)
            if not torch.isfinite(loss):
                check_finite_loss(name, loss.item(), epoch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * float(n_real)
            weight += float(n_real)
        if scheduler is not None:
            scheduler.step()
        history.append(total / max(weight, 1.0))
        if checkpoint is not None:
            checkpoint.save({
                "network": net.state_dict(), "optimizer": opt.state_dict(),
                "scheduler": None if scheduler is None else scheduler.state_dict(),
                "rng": rng_state(generator), "history": history, "epoch": epoch + 1,
            })
        if progress is not None:
            progress(epoch + 1, epochs, {"loss": history[-1]})
    net.eval()
    if checkpoint is not None:
        checkpoint.remove()
    return history


def masked_step_scores(
    episodes: Episodes, batch_size: int, step_score: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
) -> np.ndarray:
    """(N, T) float64 per-step scores, batch by batch, without gradients.

    ``step_score(x, m)`` gets x: (B, T, S) with padded steps zeroed and m: (B, T) bool, and
    returns (B, T) scores (it must zero the padded steps itself).
    """
    x_all, m_all = as_tensors(episodes)
    out = np.zeros(m_all.shape, dtype=np.float64)
    with torch.no_grad():
        for idx in batches(len(episodes), batch_size, shuffle=False):
            m = m_all[idx]
            x = x_all[idx] * m.unsqueeze(-1)
            out[idx.numpy()] = step_score(x, m).numpy()
    return out


def restore_network(build: Callable[[int], M], n_signals: int, arrays: dict[str, np.ndarray]) -> M:
    """A network from ``build(n_signals)`` with the saved ``arrays`` loaded, in eval mode."""
    net = build(n_signals)
    load_numpy_state(net, arrays)
    net.eval()
    return net
