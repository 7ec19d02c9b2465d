"""GANF: graph-augmented normalizing flow (Dai & Chen, ICLR 2022), fit / score wrapper.

Written from the paper's description (not from its repository). The joint density of the S
signals of a cycle factorises over a learned Bayesian network (a DAG with weighted adjacency
``A``), ``p(X) = prod_i p(X_i | X_parents(i))``; each factor is autoregressive in time:
a shared LSTM encodes each signal's history, a graph convolution mixes a signal's own hidden
state with its parents' (weighted by ``A``), and a conditional MAF gives the density of the
next values. See ``network.GANFNet`` for the exact equations.

Training: negative log-likelihood (mean over real steps and signals) plus the acyclicity
constraint ``h(A) = tr(exp(A * A)) - S = 0`` handled by an augmented Lagrangian: the objective
``NLL + alpha * h + rho / 2 * h**2`` is minimised for ``epochs_per_solve`` epochs; when
``h`` did not shrink below ``progress_rate`` times its previous value, ``rho`` grows ×10 and the
sub-problem is solved again; then ``alpha += rho * h``. The outer loop stops after
``max_outer`` iterations, when ``h <= h_tol`` or when ``rho >= rho_max``; ``final_epochs``
more epochs follow with the last multipliers. ``A`` starts as ``|xavier_uniform|`` with a zero
diagonal and is projected to [0, 1] (zero diagonal) after each step; a fresh Adam optimiser
(weight decay on the network, none on ``A``) is made per sub-problem; gradients of the
network are clipped by value.

Scores: ``score`` = negative log-likelihood of the cycle, summed over its real steps and all
signals; ``score_timesteps`` = per-step negative log-density summed over signals (0 on
padding); the two are consistent (the time sum of one is the other) and the training loss is
the same quantity averaged. Padded steps are zeroed before the network, so padding values and
extra padding never change a score.

Settings. The voraus-AD paper ran GANF with "hyperparameters from their experiments with
SWaT". GANF's published SWaT settings, used here as defaults (``presets["paper"]``): 1 MAF
block, hidden size 32, 1 hidden layer per MADE, no batch norm, Adam lr 2e-3, weight decay
5e-4, 1 epoch per sub-problem, at most 20 outer iterations, ``rho`` from 1 to at most 1e16,
``alpha`` from 0, ``h_tol`` 1e-4, progress rate 0.5, no L1 penalty on ``A``, gradient value
clip 1, 30 final epochs. GANF's SWaT batch of 512 windows becomes 8 whole cycles here
(``batch_size``). An epoch over 948 cycles is far fewer optimiser steps than an epoch over
SWaT's sliding windows, and GANF trained with the same epoch counts is then undertrained: on a
simulated development set (seed 1, never the benchmark's data) the training NLL per step and
signal was still falling fast after 14 epochs (``benchmarks/ganf_training_length.py``: 1.49 ->
-0.35, mean AUROC 58.0 -> 72.3 %), and with 6 epochs (``--batch-sizes 32 8``) batch 8 reached
NLL -0.39 / AUROC 69.1 % against 0.75 / 66.0 % for batch 32 in the same time (94 s each).
On the full-scale simulated benchmark the paper preset gave 63.0 % mean AUROC with batch 32
and 64.0 % with batch 8 (paper, real data: 79.9 %): more steps alone do not close the gap.

Choices made for 130 signals × ~1100 steps on a 2-core CPU (documented deviations):

* **Tokens of ``patch_len`` steps** (default 20 = 0.2 s at 100 Hz). GANF runs the LSTM per
  time step; here the LSTM steps over tokens of P consecutive values of one signal (1100
  steps -> 55 LSTM steps), and the MAF models the P values of a token jointly and
  autoregressively in time, so every step still gets its own exact conditional log-density
  (with 1 block: ``log p(x_t | x_<t within the token, condition)``). One training batch of 32
  cycles × 1100 steps × 130 signals (forward + backward, 1 thread) took 2.4 s with P = 20,
  6.7 s with P = 10; P = 1 (GANF's per-step form) is far slower still. With P = 20 a paper
  epoch over 948 cycles takes about 75-120 s, and a paper run (at most 20 outer iterations,
  each ``rho`` increase one more epoch, 30 final epochs: about 40-65 epochs) one to two hours
  on this CPU.
* **Whole cycles** instead of sliding windows: the history is the whole cycle so far.
* **No model selection**: GANF picked its best epoch on a validation split; here training
  never looks at any other data, the final model is used.
* **Log-scale soft clamp** (``clamp``, default 5): constant signal stretches would otherwise
  let the density diverge.

``presets["quick"]``: hidden 16, at most 2 outer iterations, 1 final epoch, batch 16 (about
10-20 s on 100 cycles × 1100 steps × 130 signals, 1 thread). Inference (1 thread, one cycle
of 1100 × 130, ``benchmarks/bench_ganf_hmm.py``): about 16 ms (quick) and 19 ms (paper
architecture) per cycle.
"""

from __future__ import annotations

import math
import os
from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError
from vorausad.models._checkpoint import rng_state, set_rng_state
from vorausad.models._torch import as_tensors, batches, deterministic_cpu, numpy_state, seed_everything
from vorausad.models._training import ProgressFn, check_finite_loss, restore_network
from vorausad.models.base import Detector, check_score_reduce, reduce_steps
from vorausad.models.ganf.network import GANFNet

# ``progress(done_epochs, planned_epochs, {"loss": mean NLL, "h": h(A)})`` after every epoch;
# ``planned_epochs`` = max_outer × epochs_per_solve + final_epochs, raised when ``rho`` grows.


class GANFDetector(Detector):
    """Graph-augmented normalizing flow; score = negative log-likelihood of the cycle.

    Args:
        hidden_size: LSTM / graph convolution / MADE width H.
        n_blocks: MADE blocks in the conditional MAF.
        n_hidden: hidden layers per MADE.
        patch_len: P, consecutive steps of one signal per LSTM / flow token.
        clamp: soft bound of the MADE log-scales.
        lr: Adam learning rate (network and adjacency).
        weight_decay: Adam weight decay on the network (not on ``A``).
        batch_size: cycles per training / scoring batch.
        max_outer: maximum outer (multiplier-update) iterations of the augmented Lagrangian.
        epochs_per_solve: epochs per sub-problem solve.
        final_epochs: epochs after the outer loop, with the last ``alpha`` / ``rho``.
        rho_init: initial penalty weight ``rho``.
        alpha_init: initial multiplier ``alpha``.
        rho_max: largest penalty weight.
        h_tol: stop the outer loop once ``h(A) <= h_tol``.
        progress_rate: ``rho`` grows ×10 while ``h`` > ``progress_rate`` × previous ``h``.
        grad_clip: clip network gradients to [-grad_clip, grad_clip] (0 = off).
        seed: seeds initialisation and batch order.
        score_reduce: "mean" (default) = the per-step score averaged over the cycle's real
            steps (length-free), "sum" = summed over them (``models.base.reduce_steps``).

    Learned state: ``net_`` (``GANFNet``), ``history_`` (per outer iteration: rho, alpha, h,
    mean NLL), ``h_`` (final acyclicity value), ``n_epochs_`` (epochs run).
    """

    name: ClassVar[str] = "ganf"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    supports_checkpoint: ClassVar[bool] = True
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        # ~100 cycles × 1100 steps × 130 signals in well under a minute on 2 cores.
        "quick": {"hidden_size": 16, "patch_len": 20, "max_outer": 2, "final_epochs": 1, "batch_size": 16},
        "paper": {},
    }

    def __init__(
        self,
        *,
        hidden_size: int = 32,
        n_blocks: int = 1,
        n_hidden: int = 1,
        patch_len: int = 20,
        clamp: float = 5.0,
        lr: float = 2e-3,
        weight_decay: float = 5e-4,
        batch_size: int = 8,
        max_outer: int = 20,
        epochs_per_solve: int = 1,
        final_epochs: int = 30,
        rho_init: float = 1.0,
        alpha_init: float = 0.0,
        rho_max: float = 1e16,
        h_tol: float = 1e-4,
        progress_rate: float = 0.5,
        grad_clip: float = 1.0,
        seed: int = 0,
        score_reduce: str = "mean",
    ) -> None:
        self.hidden_size = hidden_size
        self.n_blocks = n_blocks
        self.n_hidden = n_hidden
        self.patch_len = patch_len
        self.clamp = clamp
        self.lr = lr
        self.weight_decay = weight_decay
        self.batch_size = batch_size
        self.max_outer = max_outer
        self.epochs_per_solve = epochs_per_solve
        self.final_epochs = final_epochs
        self.rho_init = rho_init
        self.alpha_init = alpha_init
        self.rho_max = rho_max
        self.h_tol = h_tol
        self.progress_rate = progress_rate
        self.grad_clip = grad_clip
        self.seed = seed
        self.score_reduce = score_reduce

    def _check_params(self) -> None:
        self._require_at_least(1, "hidden_size", "n_blocks", "n_hidden", "patch_len", "batch_size", "epochs_per_solve")
        self._require_at_least(0, "max_outer", "final_epochs")
        self._require_positive("clamp", "lr", "rho_init", "rho_max")
        if not 0 < float(self.progress_rate) <= 1:
            raise ConfigError(f"ganf: progress_rate must be in (0, 1], got {self.progress_rate}")
        check_score_reduce("ganf", str(self.score_reduce))

    def _make_net(self, n_signals: int, adjacency_init: torch.Tensor | None = None) -> GANFNet:
        return GANFNet(
            n_signals,
            int(self.patch_len),
            int(self.hidden_size),
            int(self.n_blocks),
            int(self.n_hidden),
            float(self.clamp),
            adjacency_init,
        )

    # -- fit ------------------------------------------------------------------------------------
    def fit(
        self, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None
    ) -> GANFDetector:
        """Train the flow and the graph on the normal cycles ``train``.

        ``checkpoint``: a file for the training state after every epoch (network, optimiser,
        augmented-Lagrangian state, random generators); a fit called again with the same file,
        parameters and data continues where it stopped (``vorausad.models._checkpoint``).
        """
        self._check_params()
        self._remember_data(train)
        gen = seed_everything(int(self.seed))
        deterministic_cpu()
        s = train.n_signals
        init = torch.empty(s, s)
        torch.nn.init.xavier_uniform_(init, generator=gen)
        net = self._make_net(s, init.abs())
        net.project()
        x, mask = as_tensors(train)
        self.net_ = net
        self.n_epochs_ = 0
        self.history_: list[dict[str, float]] = []
        planned = int(self.max_outer) * int(self.epochs_per_solve) + int(self.final_epochs)
        self.h_init_ = float(net.acyclicity().detach())
        # The augmented Lagrangian as a resumable state machine: "solve" phases (a fresh optimiser
        # per sub-problem, epochs_per_solve epochs, rho x10 while h did not shrink enough), then
        # the "final" epochs with one more fresh optimiser.
        st: dict[str, Any] = {"phase": "solve" if int(self.max_outer) > 0 else "final", "outer": 0,
                              "rho": float(self.rho_init), "alpha": float(self.alpha_init), "h_prev": math.inf,
                              "solve_epoch": 0, "final_epoch": 0, "loss": math.nan}
        opt: torch.optim.Optimizer | None = None
        ckpt = self._training_checkpoint(checkpoint, train)
        saved = None if ckpt is None else ckpt.load()
        if saved is not None:
            net.load_state_dict(saved["network"])
            if saved["optimizer"] is not None:
                opt = self._optimizer(net)
                opt.load_state_dict(saved["optimizer"])
            set_rng_state(gen, saved["rng"])
            st, self.history_ = saved["state"], saved["history"]
            self.n_epochs_, planned = int(saved["epoch"]), int(saved["planned"])
            if progress is not None and self.n_epochs_:
                progress(self.n_epochs_, max(planned, self.n_epochs_), {"loss": st["loss"], "h": float(net.acyclicity().detach())})
        self.resumed_seconds_ = 0.0 if ckpt is None else ckpt.prior_seconds
        while st["phase"] != "done":
            if st["phase"] == "solve":
                opt = opt or self._optimizer(net)
                st["loss"] = self._epoch(net, opt, x, mask, st["rho"], st["alpha"], gen)
                st["solve_epoch"] += 1
                if st["solve_epoch"] >= int(self.epochs_per_solve):
                    st["solve_epoch"], opt = 0, None
                    h = float(net.acyclicity().detach())
                    if h > float(self.progress_rate) * st["h_prev"] and st["rho"] < float(self.rho_max):
                        st["rho"] *= 10.0  # solve the same sub-problem again with a stiffer penalty
                        planned += int(self.epochs_per_solve)
                    else:
                        st["h_prev"] = h
                        st["alpha"] += st["rho"] * h
                        self.history_.append({"outer": st["outer"], "rho": st["rho"], "alpha": st["alpha"], "h": h, "nll": st["loss"]})
                        st["outer"] += 1
                        if h <= float(self.h_tol) or st["rho"] >= float(self.rho_max) or st["outer"] >= int(self.max_outer):
                            st["phase"] = "final"
            elif st["final_epoch"] < int(self.final_epochs):
                opt = opt or self._optimizer(net)
                st["loss"] = self._epoch(net, opt, x, mask, st["rho"], st["alpha"], gen)
                st["final_epoch"] += 1
            else:
                st["phase"] = "done"
                continue
            if ckpt is not None:
                ckpt.save({
                    "network": net.state_dict(), "optimizer": None if opt is None else opt.state_dict(),
                    "rng": rng_state(gen), "state": st, "history": self.history_, "epoch": self.n_epochs_, "planned": planned,
                })
            if progress is not None:
                progress(self.n_epochs_, max(planned, self.n_epochs_), {"loss": st["loss"], "h": float(net.acyclicity().detach())})
        net.eval()
        self.h_ = float(net.acyclicity().detach())
        if ckpt is not None:
            ckpt.remove()
        return self

    def _optimizer(self, net: GANFNet) -> torch.optim.Optimizer:
        others = [p for n, p in net.named_parameters() if n != "adjacency"]
        return torch.optim.Adam(
            [{"params": others, "weight_decay": float(self.weight_decay)}, {"params": [net.adjacency], "weight_decay": 0.0}],
            lr=float(self.lr),
        )

    def _epoch(
        self,
        net: GANFNet,
        opt: torch.optim.Optimizer,
        x: torch.Tensor,
        mask: torch.Tensor,
        rho: float,
        alpha: float,
        gen: torch.Generator,
    ) -> float:
        """One pass over the training cycles; returns the mean NLL per step and signal."""
        net.train()
        clip = float(self.grad_clip)
        total, count = 0.0, 0.0
        others = [p for n, p in net.named_parameters() if n != "adjacency"]
        for idx in batches(len(x), int(self.batch_size), shuffle=True, generator=gen):
            xb, mb = x[idx], mask[idx]
            n_real = mb.sum() * x.shape[2]
            nll = -net(xb, mb).sum() / n_real.clamp_min(1)
            h = net.acyclicity()
            loss = nll + alpha * h + 0.5 * rho * h * h
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if clip > 0:
                torch.nn.utils.clip_grad_value_(others, clip)
            opt.step()
            net.project()
            value = float(nll.detach())
            check_finite_loss("ganf", value, self.n_epochs_)
            total += value * float(n_real)
            count += float(n_real)
        self.n_epochs_ += 1
        return total / max(count, 1.0)

    # -- score ----------------------------------------------------------------------------------
    @torch.no_grad()
    def _log_density(self, episodes: Episodes) -> np.ndarray:
        """(N, T, S) float64 log-density per step and signal (0 on padding)."""
        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        x, mask = as_tensors(episodes)
        self.net_.eval()
        out = np.zeros(x.shape, dtype=np.float64)
        for idx in batches(len(x), int(self.batch_size), shuffle=False):
            out[idx.numpy()] = self.net_(x[idx], mask[idx]).double().numpy()
        return out

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) negative log-likelihood per real step, summed over signals (or summed over the
        steps too: ``score_reduce``)."""
        return reduce_steps(self.score_timesteps(episodes), episodes.mask, str(self.score_reduce))

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) negative log-density per step, summed over signals (0 on padding)."""
        return -self._log_density(episodes).sum(axis=2)

    @property
    def adjacency_(self) -> np.ndarray:
        """(S, S) learned adjacency, ``A[i, j]`` = weight of the edge ``j -> i``."""
        return self.net_.adjacency_matrix().detach().numpy().copy()

    # -- state ----------------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        extra = {"history": self.history_, "h": self.h_, "h_init": self.h_init_, "n_epochs": self.n_epochs_}
        return numpy_state(self.net_), extra

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        net = restore_network(self._make_net, len(self.signal_names_), arrays)
        self.net_ = net
        self.history_ = list(extra.get("history", []))
        self.h_ = float(extra.get("h", float(net.acyclicity().detach())))
        self.h_init_ = float(extra.get("h_init", math.nan))
        self.n_epochs_ = int(extra.get("n_epochs", 0))
