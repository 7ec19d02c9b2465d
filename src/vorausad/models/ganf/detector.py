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

Scores: ``score_timesteps`` = per-step negative log-density summed over signals (0 on
padding); ``score`` = those per-step scores reduced by ``score_reduce``: by default the largest
mean over ``score_window_s`` (2 s) of consecutive real steps, the least likely two seconds of the
cycle, as MVT-Flow's; ``"mean"`` over the real steps and ``"sum"`` (the cycle's negative
log-likelihood) stay available. The training loss is the per-step score averaged over steps and
signals.

Why the window: a trained GANF's per-step NLL at rest lies far below its NLL in motion, so the
mean falls as a cycle holds more rest. The label-free length check (``evaluate.length``: the
Spearman correlation of held-out training normals' scores with their lengths, limit +-0.2) on a
simulated development set (simulator version 20, seed 1, full scale, paper preset, one 80/20
split of the training normals, 190 held out; ``benchmarks/length_bias.py --seed 1 --scale 1.0
--methods ganf --preset paper``): mean -0.55 (test normals -0.51), sum -0.90, 2-second window
maximum -0.07 (-0.09). The same check at the quick preset on versions 2 and 4 had found the mean
length-free (-0.09 / -0.05): a short training leaves rest and motion scoring alike. The
development set's mean AUROC, shown and not used to choose: mean 69.1 %, window maximum 61.9 %.

Padded steps are zeroed before the network, so padding values and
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

import torch

from vorausad.data.episodes import Episodes
from vorausad.models._engine import ProgressFn, TorchDetector
from vorausad.models._torch import deterministic_cpu
from vorausad.models.base import SCORE_REDUCTIONS
from vorausad.models.ganf.network import GANFNet
from vorausad.models.params import COMPILE_MODES, SEED, Choice, Device, Float, Int, Preset, Spec

# ``progress(done_epochs, planned_epochs, {"loss": mean NLL, "h": h(A)})`` after every epoch;
# ``planned_epochs`` = max_outer × epochs_per_solve + final_epochs, raised when ``rho`` grows.


class GANFDetector(TorchDetector[GANFNet]):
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
        score_reduce: "window_max" (default) = the largest mean over ``score_window_s`` seconds
            of consecutive real steps, "mean" = the per-step score averaged over the cycle's
            real steps, "sum" = summed over them (``models.base.reduce_steps``).
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps).
        precision: "fp32" (default), "bf16" or "auto" (``models._engine``).
        device: "auto", "cpu", "cuda", "cuda:N" or "mps".
        compile_mode: "off" (default), or a ``torch.compile`` mode ("default",
            "reduce-overhead", "max-autotune") for the loss and the per-step scores
            (``models._engine``; the same model up to float rounding).

    Learned state: ``network_`` (``GANFNet``), ``outer_history_`` (per outer iteration: rho,
    alpha, h, mean NLL), ``h_`` (final acyclicity value), ``n_epochs_`` (epochs run), and the
    rest of ``models._engine.TorchDetector``.
    """

    name: ClassVar[str] = "ganf"
    deterministic: ClassVar[bool] = False
    #: model files and runs from before ``score_reduce`` existed were scored by the sum over the steps
    file_defaults: ClassVar[dict[str, Any]] = {"score_reduce": "sum"}
    presets: ClassVar[dict[str, Preset]] = {
        # ~100 cycles × 1100 steps × 130 signals in well under a minute on 2 cores.
        "quick": Preset({"hidden_size": 16, "patch_len": 20, "max_outer": 2, "final_epochs": 1, "batch_size": 16},
                        note="laptop / CI setting"),
        "paper": Preset(note="GANF's published SWaT settings (the constructor defaults)"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "hidden_size": Int(low=1), "n_blocks": Int(low=1), "n_hidden": Int(low=1), "patch_len": Int(low=1),
        "clamp": Float(gt=0), "lr": Float(gt=0), "weight_decay": Float(ge=0), "batch_size": Int(low=1),
        "max_outer": Int(low=0), "epochs_per_solve": Int(low=1), "final_epochs": Int(low=0),
        "rho_init": Float(gt=0), "alpha_init": Float(), "rho_max": Float(gt=0), "h_tol": Float(ge=0),
        "progress_rate": Float(gt=0, le=1), "grad_clip": Float(ge=0), "seed": SEED,
        "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0), "precision": Choice(("fp32", "bf16", "auto")), "device": Device(), "compile_mode": Choice(COMPILE_MODES),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    hidden_size: int
    n_blocks: int
    n_hidden: int
    patch_len: int
    clamp: float
    lr: float
    weight_decay: float
    batch_size: int
    max_outer: int
    epochs_per_solve: int
    final_epochs: int
    rho_init: float
    alpha_init: float
    rho_max: float
    h_tol: float
    progress_rate: float
    grad_clip: float
    seed: int
    score_reduce: str
    score_window_s: float
    precision: str
    device: str
    compile_mode: str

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
        score_reduce: str = "window_max",
        score_window_s: float = 2.0,
        precision: str = "fp32",
        device: str = "auto",
        compile_mode: str = "off",
    ) -> None:
        self._init_params(locals())

    def _build(self, n_signals: int, adjacency_init: torch.Tensor | None = None) -> GANFNet:
        return GANFNet(n_signals, self.patch_len, self.hidden_size, self.n_blocks, self.n_hidden, self.clamp, adjacency_init)

    # -- the augmented Lagrangian as hooks of the training engine -----------------------------
    # "solve" phases (a fresh optimiser per sub-problem, epochs_per_solve epochs, rho x10 while
    # h did not shrink enough), then the "final" epochs with one more fresh optimiser. The state
    # ``_al`` goes into every checkpoint, so a stop anywhere in it resumes exactly.
    def _deterministic(self) -> None:
        deterministic_cpu()

    def _init_network(self, n_signals: int, generator: torch.Generator) -> GANFNet:
        init = torch.empty(n_signals, n_signals)
        torch.nn.init.xavier_uniform_(init, generator=generator)
        net = self._build(n_signals, init.abs())
        net.project()
        self.h_init_ = float(net.acyclicity().detach())
        return net

    def _begin_training(self, net: GANFNet) -> None:
        self._al: dict[str, Any] = {
            "phase": "solve" if self.max_outer > 0 else "final", "outer": 0, "rho": self.rho_init,
            "alpha": self.alpha_init, "h_prev": math.inf, "solve_epoch": 0, "final_epoch": 0,
            "planned": self.max_outer * self.epochs_per_solve + self.final_epochs,
        }
        self.outer_history_: list[dict[str, float]] = []

    def _optimizer(self, net: GANFNet) -> torch.optim.Optimizer:
        others = [p for n, p in net.named_parameters() if n != "adjacency"]
        return torch.optim.Adam(
            [{"params": others, "weight_decay": self.weight_decay}, {"params": [net.adjacency], "weight_decay": 0.0}],
            lr=self.lr,
        )

    def _loss(self, net: GANFNet, x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean negative log-density per real step and signal."""
        n_real = m.sum() * x.shape[2]
        return -net(x, m).sum() / n_real.clamp_min(1), n_real

    def _objective(self, net: GANFNet, loss: torch.Tensor) -> torch.Tensor:
        h = net.acyclicity()
        return loss + self._al["alpha"] * h + 0.5 * self._al["rho"] * h * h

    def _after_backward(self, net: GANFNet) -> None:
        if self.grad_clip > 0:
            others = [p for n, p in net.named_parameters() if n != "adjacency"]
            torch.nn.utils.clip_grad_value_(others, self.grad_clip)

    def _after_step(self, net: GANFNet) -> None:
        net.project()

    def _end_epoch(self, net: GANFNet, loss: float, info: dict[str, float]) -> bool:
        st = self._al
        fresh_optimizer = False
        if st["phase"] == "solve":
            st["solve_epoch"] += 1
            if st["solve_epoch"] >= self.epochs_per_solve:
                st["solve_epoch"], fresh_optimizer = 0, True
                h = float(net.acyclicity().detach())
                if h > self.progress_rate * st["h_prev"] and st["rho"] < self.rho_max:
                    st["rho"] *= 10.0  # solve the same sub-problem again with a stiffer penalty
                    st["planned"] += self.epochs_per_solve
                else:
                    st["h_prev"] = h
                    st["alpha"] += st["rho"] * h
                    self.outer_history_.append({"outer": st["outer"], "rho": st["rho"], "alpha": st["alpha"], "h": h, "nll": loss})
                    st["outer"] += 1
                    if h <= self.h_tol or st["rho"] >= self.rho_max or st["outer"] >= self.max_outer:
                        st["phase"] = "final"
        else:
            st["final_epoch"] += 1
        info["h"] = float(net.acyclicity().detach())
        return fresh_optimizer

    def _training_done(self, epochs_done: int) -> bool:
        return self._al["phase"] == "final" and self._al["final_epoch"] >= self.final_epochs

    def _planned_epochs(self, epochs_done: int) -> int:
        return int(self._al["planned"])

    def _regime_state(self) -> dict[str, Any]:
        return {"al": dict(self._al), "outer_history": list(self.outer_history_)}

    def _load_regime_state(self, state: dict[str, Any]) -> None:
        self._al = dict(state["al"])
        self.outer_history_ = list(state["outer_history"])

    def fit(
        self, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None
    ) -> GANFDetector:
        """Train the flow and the graph on the normal cycles ``train`` (the engine's ``fit``)."""
        super().fit(train, progress=progress, checkpoint=checkpoint)
        self.h_ = float(self.network_.acyclicity().detach())
        self.n_epochs_ = len(self.history_["loss"])
        return self

    # -- scores ---------------------------------------------------------------------------------
    def _step_scores(self, net: GANFNet, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """(B, T) negative log-density per step, summed over signals (in float64)."""
        return -net(x, m).double().sum(dim=2)

    @property
    def adjacency_(self) -> Any:
        """(S, S) learned adjacency, ``A[i, j]`` = weight of the edge ``j -> i``."""
        return self.network_.adjacency_matrix().detach().cpu().numpy().copy()

    # -- state ----------------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        arrays, extra = super()._get_state()
        extra.update({"outer_history": self.outer_history_, "h": self.h_, "h_init": self.h_init_, "n_epochs": self.n_epochs_})
        return arrays, extra

    def _set_state(self, arrays: dict[str, Any], extra: dict[str, Any]) -> None:
        if not isinstance(extra.get("history"), dict):  # model files before the engine: "history" was per outer iteration
            extra = {**extra, "outer_history": extra.get("history", []), "history": {"loss": [], "val_loss": []}}
        super()._set_state(arrays, extra)
        self.outer_history_ = list(extra.get("outer_history", []))
        self.h_ = float(extra.get("h", float(self.network_.acyclicity().detach())))
        self.h_init_ = float(extra.get("h_init", math.nan))
        self.n_epochs_ = int(extra.get("n_epochs", len(self.history_["loss"])))
