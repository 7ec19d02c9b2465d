"""MVT-Flow as a registered detector (registry name ``"mvt-flow"``).

Score of a cycle (``score_reduce="window_max"``, the default): the largest mean per-step
negative log-likelihood ``0.5 * sum z**2 - sum log|det|`` (no constant) over ``score_window_s``
seconds of consecutive real steps, i.e. the least likely two seconds of the cycle. Chosen by the
label-free length criterion (``evaluate.length``) on a simulated development set (simulator
seed 1, scale 0.5, 3-fold cross-fitting on the training normals, quick preset): the Spearman
correlation of the held-out training normals' scores with their lengths (folds 1 / 2 / 3) was
-0.89 / -0.96 / -0.98 for the sum over the real steps (the per-step NLL of a trained flow is
negative, about -310 nats: longer cycles looked more normal), -0.52 / -0.57 / -0.39 for the mean
per step (rest steps score far lower than motion steps, and longer cycles hold more rest),
-0.47 / -0.41 / -0.14 for the mean over the first steps up to the shortest training cycle,
-0.12 / -0.14 / +0.04 for the 95 % quantile of the per-step NLL, and -0.04 / 0.00 / +0.22 for the
2-second window maximum (pooled over the folds: -0.56, -0.30, -0.20, -0.06, +0.02); of the two
that meet |rho| <= 0.2 on average the window maximum is the closer to 0 when pooled
(``benchmarks/length_bias.py`` prints the correlations per detector). ``"mean"`` and ``"sum"`` stay
available. ``score_timesteps`` is the per-step NLL summed over signals (0 on padding). The training loss is the same NLL (with the 1/2, unlike the reference
code), summed over the batch and divided by the number of real elements (steps x signals) of the
batch, i.e. the mean per-element NLL: a well-scaled number whose minimiser is the score's.

Cycles of any length can be scored: the network is convolutional and exact under padding (see
``network``), so nothing is truncated to the training length.

The conventions every detector follows (presets, seeds, progress callback, ...) are written
down in ``vorausad.models.base``.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError, TrainingError
from vorausad.models import _torch
from vorausad.models._checkpoint import rng_state, set_rng_state
from vorausad.models._training import ProgressFn, restore_network
from vorausad.models.base import Detector, check_score_reduce, reduce_steps
from vorausad.models.mvt_flow.network import MVTFlow

_PRECISIONS = ("fp32", "bf16", "auto")
_CONVS = ("direct", "fft")
#: FFT length of the overlap-save convolution (``conv="fft"``): fastest of 64/128/256 here.
FFT_BLOCK = 128


class MVTFlowDetector(Detector):
    """The paper's normalizing flow for multivariate time series.

    Args:
        n_blocks: coupling blocks (paper: 4).
        scale: hidden channels = ``scale * S`` (paper: r = 2).
        kernels: kernel sizes of first / hidden / last convolution (paper: 13, 1, 1).
        dilations: dilations of first / hidden / last convolution (paper: 2, 1, 1).
        n_hidden_layers: hidden convolutions per subnetwork; 1 = the paper's three convolutions,
            0 = the reference code's default (two convolutions, 2.03 M parameters for 130 signals).
        clamp: soft-clamp bound of the log-scales (1.2).
        epochs: training epochs (70).
        batch_size: cycles per batch (32).
        lr: Adam learning rate (8e-4).
        lr_decay: factor applied at each of ``decay_epochs`` (0.1).
        decay_epochs: epochs (0-based index of the first epoch at the lower rate) (11, 61).
        seed: seed of initialisation, permutations, shuffling and the validation split (177).
        validation_fraction: share of the *training* normals held out to track a validation
            NLL per epoch (0 = none). The test split is never used for any choice.
        patience: with a validation split, stop after this many epochs without improvement and
            keep the best weights (None = train all epochs, keep the last weights).
        precision: "auto" (default) = bf16 where the CPU has native bf16 units
            (``_torch.bf16_fast()``: AVX-512 BF16 / AMX), fp32 elsewhere; "bf16" = bf16 autocast
            for the convolutions with s, t, the affine steps and the log-det in fp32 (also only
            where fast); "fp32". On a development set (simulator seed 1, scale 0.2, quick
            preset, seeds 177 / 178, 2-core Intel Xeon with AMX) bf16 gave mean AUROC 87.2 / 88.3
            against fp32's 87.9 / 88.5, training 2.1-2.4x faster.
        conv: "fft" (default) = the wide first convolution by overlap-save FFTs
            (``network.fft_conv1d``); "direct" = torch's Conv1d. The same function up to float
            rounding (~1e-6 relative; equal AUROC in ``benchmarks/mvt_flow_conv_paths.py``);
            FFT trains 1.4x faster on this project's 2-core CPU for kernel 13 / dilation 2
            (``benchmarks/bench_mvt_flow.py``). Ignored under bf16 autocast.
        score_reduce: "window_max" (default) = the largest mean NLL per step over
            ``score_window_s`` seconds; "mean" = the cycle's NLL per real step; "sum" = summed over
            the real steps (the score before; see the module docstring). Training is the same.
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps).
    """

    name: ClassVar[str] = "mvt-flow"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    supports_checkpoint: ClassVar[bool] = True
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "paper": {},
        # Laptop / CI setting for the quick benchmark (~95 simulated training cycles at 100 Hz):
        # 3 blocks, hidden width 1 x S, two convolutions, batch 4 for more optimiser steps, 8
        # epochs, the FFT path. About 100 s on one core. Chosen among a handful of variants by
        # the NLL of a validation split of the *training* normals (never by test AUROC).
        "quick": {
            "n_blocks": 3,
            "scale": 1,
            "n_hidden_layers": 0,
            "epochs": 8,
            "batch_size": 4,
            "lr": 2e-3,
            "decay_epochs": (6,),
            "conv": "fft",
        },
    }

    def __init__(
        self,
        *,
        n_blocks: int = 4,
        scale: int = 2,
        kernels: tuple[int, int, int] = (13, 1, 1),
        dilations: tuple[int, int, int] = (2, 1, 1),
        n_hidden_layers: int = 1,
        clamp: float = 1.2,
        epochs: int = 70,
        batch_size: int = 32,
        lr: float = 8e-4,
        lr_decay: float = 0.1,
        decay_epochs: tuple[int, ...] = (11, 61),
        seed: int = 177,
        validation_fraction: float = 0.0,
        patience: int | None = None,
        precision: str = "auto",
        conv: str = "fft",
        score_reduce: str = "window_max",
        score_window_s: float = 2.0,
    ) -> None:
        self.n_blocks = int(n_blocks)
        self.scale = int(scale)
        self.kernels = tuple(int(k) for k in kernels)
        self.dilations = tuple(int(d) for d in dilations)
        self.n_hidden_layers = int(n_hidden_layers)
        self.clamp = float(clamp)
        self.epochs = int(epochs)
        self.batch_size = int(batch_size)
        self.lr = float(lr)
        self.lr_decay = float(lr_decay)
        self.decay_epochs = tuple(int(e) for e in decay_epochs)
        self.seed = int(seed)
        self.validation_fraction = float(validation_fraction)
        self.patience = None if patience is None else int(patience)
        self.precision = str(precision)
        self.conv = str(conv)
        self.score_reduce = str(score_reduce)
        self.score_window_s = float(score_window_s)
        self._check_params()

    def _check_params(self) -> None:
        if len(self.kernels) != 3 or len(self.dilations) != 3:
            raise ConfigError("mvt-flow: kernels and dilations need three values (first, hidden, last)")
        if min(self.kernels) < 1 or min(self.dilations) < 1:
            raise ConfigError("mvt-flow: kernel sizes and dilations must be >= 1")
        self._require_at_least(1, "n_blocks", "scale", "epochs", "batch_size")
        if self.n_hidden_layers < 0:
            raise ConfigError(f"mvt-flow: n_hidden_layers must be >= 0, got {self.n_hidden_layers}")
        if not self.clamp > 0 or not self.lr > 0:
            raise ConfigError("mvt-flow: clamp and lr must be positive")
        if not 0.0 <= self.validation_fraction < 1.0:
            raise ConfigError(f"mvt-flow: validation_fraction must be in [0, 1), got {self.validation_fraction}")
        if self.patience is not None and self.patience < 1:
            raise ConfigError(f"mvt-flow: patience must be >= 1, got {self.patience}")
        if self.conv not in _CONVS:
            raise ConfigError(f"mvt-flow: conv must be one of {', '.join(_CONVS)}, got '{self.conv}'")
        if self.precision not in _PRECISIONS:
            raise ConfigError(f"mvt-flow: precision must be one of {', '.join(_PRECISIONS)}, got '{self.precision}'")
        check_score_reduce("mvt-flow", self.score_reduce)
        if not self.score_window_s > 0:
            raise ConfigError(f"mvt-flow: score_window_s must be > 0, got {self.score_window_s}")

    # -- network ------------------------------------------------------------------------------
    def _build(self, n_signals: int) -> MVTFlow:
        return MVTFlow(
            n_signals,
            n_blocks=self.n_blocks,
            scale=self.scale,
            kernels=self.kernels,  # type: ignore[arg-type]
            dilations=self.dilations,  # type: ignore[arg-type]
            n_hidden_layers=self.n_hidden_layers,
            clamp=self.clamp,
            perm_seed=self.seed,
        ).set_fft(FFT_BLOCK if self.conv == "fft" else None)

    def _use_bf16(self) -> bool:
        return self.precision in ("bf16", "auto") and _torch.bf16_fast()

    # -- training -------------------------------------------------------------------------------
    def fit(
        self, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None
    ) -> MVTFlowDetector:
        """Train on normal cycles ``train`` (x: (N, T, S)); returns self.

        ``checkpoint``: a file for the training state after every epoch; an interrupted fit
        called again with the same file, parameters and data continues where it stopped
        (see ``vorausad.models._checkpoint``). The file is removed when training ends.
        """
        self._remember_data(train)
        if train.n_signals < 2:
            raise DataError(f"mvt-flow needs at least 2 signals, the data has {train.n_signals}")
        _check_prefix_mask(train)
        gen = _torch.seed_everything(self.seed)
        net = self._build(train.n_signals)
        x_all, m_all = _torch.as_tensors(train)
        n = len(train)
        order = torch.randperm(n, generator=gen)
        n_val = int(round(self.validation_fraction * n)) if self.validation_fraction > 0 else 0
        if n_val == n:
            n_val = n - 1
        val_idx, tr_idx = order[:n_val], order[n_val:]
        bf16 = self._use_bf16()
        opt = torch.optim.Adam(net.parameters(), lr=self.lr)
        sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(self.decay_epochs), gamma=self.lr_decay)
        history: dict[str, list[float]] = {"loss": [], "val_loss": []}
        best_val, best_state, since_best = math.inf, None, 0
        ckpt = self._training_checkpoint(checkpoint, train)
        saved = None if ckpt is None else ckpt.load()
        first_epoch, stopped = 0, False
        if saved is not None:
            net.load_state_dict(saved["network"])
            opt.load_state_dict(saved["optimizer"])
            sched.load_state_dict(saved["scheduler"])
            set_rng_state(gen, saved["rng"])
            history = {k: [float(v) for v in vals] for k, vals in saved["history"].items()}
            best_val, best_state, since_best = float(saved["best_val"]), saved["best_state"], int(saved["since_best"])
            first_epoch, stopped = int(saved["epoch"]), bool(saved["stopped"])
            if progress is not None and first_epoch:
                progress(first_epoch, self.epochs, {k: v[-1] for k, v in history.items() if v})
        self.resumed_seconds_ = 0.0 if ckpt is None else ckpt.prior_seconds
        start = time.perf_counter() - self.resumed_seconds_
        net.train()
        for epoch in range(first_epoch, self.epochs):
            if stopped:
                break
            total, count = 0.0, 0
            for bidx in _torch.batches(len(tr_idx), self.batch_size, shuffle=True, generator=gen):
                idx = tr_idx[bidx]
                x, m = _crop(x_all[idx], m_all[idx])
                with _torch.autocast(bf16):
                    nll = net.nll_steps(x, m)
                n_el = float(m.sum()) * x.shape[2]
                loss = nll.float().sum() / n_el
                if not bool(torch.isfinite(loss.detach())):
                    raise TrainingError(
                        f"mvt-flow training diverged: the loss became {float(loss.detach())} in epoch {epoch + 1}/{self.epochs}"
                        f" (lr {opt.param_groups[0]['lr']:g}); try a smaller lr or clamp"
                    )
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.detach()) * n_el
                count += int(n_el)
            sched.step()
            history["loss"].append(total / max(count, 1))
            info = {"loss": history["loss"][-1]}
            if n_val:
                val = self._mean_nll(net, x_all[val_idx], m_all[val_idx], bf16)
                history["val_loss"].append(val)
                info["val_loss"] = val
                if val < best_val:
                    best_val, since_best = val, 0
                    best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                else:
                    since_best += 1
                net.train()
            stopped = self.patience is not None and bool(n_val) and since_best >= self.patience
            if ckpt is not None:
                ckpt.save({
                    "network": net.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "rng": rng_state(gen), "history": history, "best_val": best_val, "best_state": best_state,
                    "since_best": since_best, "epoch": epoch + 1, "stopped": stopped,
                })
            if progress is not None:
                progress(epoch + 1, self.epochs, info)
        if self.patience is not None and best_state is not None:
            net.load_state_dict(best_state)
        net.eval()
        self.network_ = net
        self.history_ = history
        self.train_seconds_ = time.perf_counter() - start
        self.precision_used_ = "bf16" if bf16 else "fp32"
        if ckpt is not None:
            ckpt.remove()
        return self

    def _mean_nll(self, net: MVTFlow, x: torch.Tensor, m: torch.Tensor, bf16: bool) -> float:
        net.eval()
        total, count = 0.0, 0
        with torch.no_grad():
            for bidx in _torch.batches(len(x), self.batch_size, shuffle=False):
                xb, mb = _crop(x[bidx], m[bidx])
                with _torch.autocast(bf16):
                    total += float(net.nll_steps(xb, mb).float().sum())
                count += int(mb.sum()) * xb.shape[2]
        return total / max(count, 1)

    # -- scoring --------------------------------------------------------------------------------
    def _steps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) float64 per-step NLL of ``episodes``, 0 on padding."""
        self.check_compatible(episodes)
        _check_prefix_mask(episodes)
        x_all, m_all = _torch.as_tensors(episodes)
        out = np.zeros(episodes.mask.shape, dtype=np.float64)
        bf16 = self._use_bf16()
        net = self.network_
        net.eval()
        with torch.no_grad():
            for bidx in _torch.batches(len(episodes), self.batch_size, shuffle=False):
                x, m = _crop(x_all[bidx], m_all[bidx])
                with _torch.autocast(bf16):
                    nll = net.nll_steps(x, m).float()
                out[bidx.numpy(), : x.shape[1]] = nll.numpy()
        return out

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) per-cycle NLL (``score_reduce``: worst window, per step or summed); higher = more anomalous."""
        window = max(1, int(round(self.score_window_s * float(self.hz_))))
        return reduce_steps(self._steps(episodes), episodes.mask, self.score_reduce, window)

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) per-step NLL summed over signals; 0 on padding."""
        return self._steps(episodes)

    # -- persistence ----------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        extra = {
            "history": self.history_,
            "train_seconds": self.train_seconds_,
            "precision_used": self.precision_used_,
        }
        return _torch.numpy_state(self.network_), extra

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        self.network_ = restore_network(self._build, len(self.signal_names_), arrays)
        self.history_ = dict(extra.get("history", {"loss": [], "val_loss": []}))
        self.train_seconds_ = float(extra.get("train_seconds", float("nan")))
        self.precision_used_ = str(extra.get("precision_used", "fp32"))


def _crop(x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop trailing steps that are padding in every cycle of the batch (exact: see network)."""
    longest = int(m.sum(dim=1).max()) if m.numel() else 0
    if 0 < longest < m.shape[1]:
        return x[:, :longest], m[:, :longest]
    return x, m


def _check_prefix_mask(episodes: Episodes) -> None:
    """The flow treats each cycle as real steps followed by padding; reject masks with holes."""
    lengths = episodes.mask.sum(axis=1)
    prefix = np.arange(episodes.n_steps)[None, :] < lengths[:, None]
    bad = np.flatnonzero((prefix != episodes.mask).any(axis=1))
    if bad.size:
        raise DataError(
            f"cycle {int(episodes.sample_id[bad[0]])} has padding between real time steps; "
            "mvt-flow needs each cycle's real steps first, then padding"
        )
