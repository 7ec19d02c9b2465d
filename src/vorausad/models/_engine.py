"""One training engine for the torch detectors (MVT-Flow, CAE, LSTM-VAE, GANF).

``TorchDetector`` owns everything around a network: seeding, the device and the precision,
the epoch loop over shuffled batches, the learning-rate schedule, the check for a non-finite
loss, an optional validation split of the training normals with early stopping, the per-epoch
checkpoint that makes training resumable bit for bit (``_checkpoint``), progress reports,
training time, scoring in batches without gradients, and device-independent saving. A
detector gives only what is its own:

* ``_build(n_signals)``: the pure torch network;
* ``_loss(net, x, m)``: the mean training loss of a batch and the number of elements it
  averages over (x: (B, T, S) with padding zeroed, m: (B, T) bool);
* ``_step_scores(net, x, m)``: (B, T) per-step anomaly scores, 0 on padding;
* optionally ``_optimizer`` / ``_scheduler`` (default: Adam at ``lr``, no schedule), and for
  training regimes that are not a fixed number of epochs (GANF's augmented Lagrangian) the
  hooks ``_objective``, ``_after_backward``, ``_after_step``, ``_end_epoch``, ``_training_done``,
  ``_planned_epochs`` and the regime's checkpointable state ``_regime_state`` /
  ``_load_regime_state``.

Devices: every torch detector has ``device`` ("auto" | "cpu" | "cuda" | "cuda:N" | "mps",
``_torch.resolve_device``; an unavailable one is a ``ConfigError``) and ``precision``
("fp32" | "bf16" | "auto": autocast to bf16 on CUDA GPUs that support it and on CPUs with bf16
units, ``_torch.amp_dtype``; the detector's network keeps whatever must stay in fp32 in fp32).
Weights are saved from the CPU, so a model trained on a GPU scores on a CPU, and a checkpoint
written on one device continues on another (``device`` is not part of its key).

Compilation: ``compile_mode`` ("off" | "default" | "reduce-overhead" | "max-autotune") runs the
detector's ``_loss`` (training and validation) and ``_step_scores`` (scoring) through
``torch.compile`` in that mode, with dynamic shapes (batches are cut to their longest cycle).
The network and its saved weights are the same objects as without it, so checkpoints, model
files and resumes do not depend on it (``models.base.RUNTIME_PARAMS``); results agree with the
uncompiled run up to float rounding. The first batch of each shape pays the compile time.

Training with ``validation_fraction`` > 0 (detectors that offer it) holds out that share of
the training normals, reports their mean loss per epoch as ``val_loss`` and, with
``patience``, stops after that many epochs without improvement and keeps the best weights.
Detectors that offer the split draw its random order from the seeded generator even when the
share is 0, so a seed always means the same batches.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import DataError, TrainingError
from vorausad.models import _torch
from vorausad.models._checkpoint import rng_state, set_rng_state
from vorausad.models.base import Detector, reduce_steps

#: The ``torch.compile`` backend (the tests trace with "eager", which checks the tracing without
#: generating code).
COMPILE_BACKEND = "inductor"

#: ``progress(done_epochs, total_epochs, info)`` after every epoch; ``info`` holds at least
#: ``"loss"`` (the epoch's mean training loss), some detectors add more (``"val_loss"``, ``"h"``).
ProgressFn = Callable[[int, int, dict[str, float]], None]

T = TypeVar("T", bound="TorchDetector[Any]")
M = TypeVar("M", bound=torch.nn.Module)
#: the detector's network type
N = TypeVar("N", bound=torch.nn.Module)


class TorchDetector(Detector, Generic[N]):
    """Base class of the torch detectors: the training engine (see the module docstring).

    Subclasses set, as hyperparameters, at least ``epochs``, ``batch_size``, ``lr``, ``seed``,
    ``device``, ``precision`` and ``compile_mode``; ``validation_fraction`` / ``patience`` where they offer a
    validation split.

    Learned state set by ``fit``: ``network_``, ``history_`` ({"loss": [...], "val_loss": [...]}
    per epoch), ``train_seconds_`` (including time before a resume), ``resumed_seconds_``,
    ``precision_used_`` ("fp32" / "bf16"), ``device_used_``.
    """

    supports_checkpoint: ClassVar[bool] = True
    has_timestep_scores: ClassVar[bool] = True
    #: True where the network is exact under trailing padding (convolutions that never see the
    #: padding, causal recurrences): training batches are cut to their longest real cycle and
    #: cycles of any length are scored. False: cycles are padded or cut to the training length.
    any_length: ClassVar[bool] = False

    epochs: int
    batch_size: int
    lr: float
    seed: int
    device: str
    precision: str

    # -- what a detector gives -----------------------------------------------------------------
    network_: N

    def _build(self, n_signals: int) -> N:
        raise NotImplementedError

    def _init_network(self, n_signals: int, generator: torch.Generator) -> N:
        """The network to train (default ``_build``; GANF draws its initial graph from ``generator``)."""
        return self._build(n_signals)

    def _loss(self, net: N, x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | float]:
        """(mean training loss of the batch, number of elements it averages over)."""
        raise NotImplementedError

    def _step_scores(self, net: N, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """(B, T) per-step anomaly scores, 0 on padding."""
        raise NotImplementedError

    def _optimizer(self, net: N) -> torch.optim.Optimizer:
        return torch.optim.Adam(net.parameters(), lr=float(self.lr))

    def _scheduler(self, opt: torch.optim.Optimizer) -> torch.optim.lr_scheduler.LRScheduler | None:
        return None

    # hooks of training regimes beyond "epochs times the same loss" (GANF)
    def _begin_training(self, net: N) -> None:
        """Called once before the first epoch of a fresh (not resumed) run."""

    def _objective(self, net: N, loss: torch.Tensor) -> torch.Tensor:
        """What is minimised (default: the loss itself; GANF adds its acyclicity penalty)."""
        return loss

    def _after_backward(self, net: N) -> None:
        """After ``backward``, before the optimiser step (e.g. gradient clipping)."""

    def _after_step(self, net: N) -> None:
        """After each optimiser step (e.g. a projection of constrained parameters)."""

    def _end_epoch(self, net: N, loss: float, info: dict[str, float]) -> bool:
        """After each epoch (``loss``: its mean training loss); True = start a fresh optimiser."""
        return False

    def _training_done(self, epochs_done: int) -> bool:
        return epochs_done >= int(self.epochs)

    def _planned_epochs(self, epochs_done: int) -> int:
        return int(self.epochs)

    def _regime_state(self) -> dict[str, Any]:
        """The regime's own state for the checkpoint (numbers, strings, lists, dicts)."""
        return {}

    def _load_regime_state(self, state: dict[str, Any]) -> None:
        """Restore what ``_regime_state`` returned."""

    # -- runtime ---------------------------------------------------------------------------------
    def _device(self) -> torch.device:
        return _torch.resolve_device(str(getattr(self, "device", "cpu")))

    def _amp(self, device: torch.device) -> torch.dtype | None:
        return _torch.amp_dtype(str(getattr(self, "precision", "fp32")), device)

    def _compiled(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` through ``torch.compile`` in ``compile_mode``, or ``fn`` itself when "off"."""
        mode = str(getattr(self, "compile_mode", "off"))
        if mode == "off":
            return fn
        return torch.compile(fn, mode=None if mode == "default" else mode, dynamic=True, backend=COMPILE_BACKEND)

    def _offers_validation(self) -> bool:
        return "validation_fraction" in self.hyperparameters

    def _prepare(self, episodes: Episodes) -> Episodes:
        """``episodes`` as the network takes them (the training length unless ``any_length``)."""
        if self.any_length:
            _check_prefix_mask(episodes, self.name)
            return episodes
        return self._fit_length(episodes)

    # -- training ---------------------------------------------------------------------------------
    def fit(self: T, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None) -> T:
        """Train on the normal cycles ``train`` (x: (N, T, S)); returns self.

        ``progress(done, total, info)`` is called after every epoch. ``checkpoint``: a file for
        the training state after every epoch; a fit called again with the same file, parameters
        and data continues where it stopped, and ends with the same weights as an uninterrupted
        run (``models._checkpoint``). The file is removed when training ends.
        """
        self._remember_data(train)
        self._check_data(train)
        _torch.retain_freed_memory()
        if self.any_length:
            _check_prefix_mask(train, self.name)
        device = self._device()
        amp = self._amp(device)
        gen = _torch.seed_everything(int(self.seed))
        self._generator = gen  # for losses that sample (LSTM-VAE's reparameterisation)
        self._deterministic()
        net = self._init_network(train.n_signals, gen).to(device)
        x_all, m_all = _torch.as_tensors(train)
        n = len(train)
        if self._offers_validation():
            order = torch.randperm(n, generator=gen)
            fraction = float(getattr(self, "validation_fraction", 0.0))
            n_val = min(int(round(fraction * n)), n - 1) if fraction > 0 else 0
        else:
            order, n_val = torch.arange(n), 0
        val_idx, tr_idx = order[:n_val], order[n_val:]
        patience = getattr(self, "patience", None)

        first = self._optimizer(net)
        sched = self._scheduler(first)
        opt: torch.optim.Optimizer | None = first
        history: dict[str, list[float]] = {"loss": [], "val_loss": []}
        best_val, best_state, since_best = math.inf, None, 0
        epoch, stopped = 0, False
        ckpt = self._training_checkpoint(checkpoint, train)
        saved = None if ckpt is None else ckpt.load()
        if saved is not None:
            net.load_state_dict(saved["network"])
            self._load_regime_state(saved.get("regime", {}))
            if saved["optimizer"] is None:
                opt = None
            else:
                opt = opt or self._optimizer(net)
                opt.load_state_dict(saved["optimizer"])
            if sched is not None and saved.get("scheduler") is not None:
                sched.load_state_dict(saved["scheduler"])
            set_rng_state(gen, saved["rng"])
            history = {k: [float(v) for v in vals] for k, vals in saved["history"].items()}
            best_val, best_state, since_best = float(saved["best_val"]), saved["best_state"], int(saved["since_best"])
            epoch, stopped = int(saved["epoch"]), bool(saved["stopped"])
            if progress is not None and epoch:
                info = {k: v[-1] for k, v in history.items() if v}
                progress(epoch, max(self._planned_epochs(epoch), epoch), info)
        else:
            self._begin_training(net)
        loss_fn = self._compiled(self._loss)
        self.resumed_seconds_ = 0.0 if ckpt is None else ckpt.prior_seconds
        start = time.perf_counter() - self.resumed_seconds_
        while not stopped and not self._training_done(epoch):
            if opt is None:
                opt = self._optimizer(net)
            net.train()
            total, weight = 0.0, 0.0
            for bidx in _torch.batches(len(tr_idx), int(self.batch_size), shuffle=True, generator=gen):
                x, m = self._batch(x_all, m_all, tr_idx[bidx], device)
                with _torch.autocast(amp, device):
                    loss, n_el = loss_fn(net, x, m)
                loss = loss.float()
                objective = self._objective(net, loss)
                if not bool(torch.isfinite(objective.detach())):
                    raise TrainingError(
                        f"{self.name} training diverged: the loss became {float(objective.detach())} in epoch"
                        f" {epoch + 1}/{self._planned_epochs(epoch)} (lr {opt.param_groups[0]['lr']:g}); try a smaller lr"
                    )
                opt.zero_grad(set_to_none=True)
                objective.backward()
                self._after_backward(net)
                opt.step()
                self._after_step(net)
                w = float(n_el)
                total += float(loss.detach()) * w
                weight += w
            if sched is not None:
                sched.step()
            epoch += 1
            history["loss"].append(total / max(weight, 1.0))
            info = {"loss": history["loss"][-1]}
            if self._end_epoch(net, history["loss"][-1], info):
                opt = None
            if n_val:
                val = self._mean_loss(net, x_all, m_all, val_idx, device, amp, loss_fn)
                history["val_loss"].append(val)
                info["val_loss"] = val
                if val < best_val:
                    best_val, since_best = val, 0
                    best_state = {k: v.detach().to("cpu", copy=True) for k, v in net.state_dict().items()}
                else:
                    since_best += 1
            stopped = patience is not None and bool(n_val) and since_best >= int(patience)
            if ckpt is not None:
                ckpt.save({
                    "network": _cpu_state(net), "optimizer": None if opt is None else _cpu(opt.state_dict()),
                    "scheduler": None if sched is None else sched.state_dict(), "rng": rng_state(gen),
                    "history": history, "best_val": best_val, "best_state": best_state, "since_best": since_best,
                    "epoch": epoch, "stopped": stopped, "regime": self._regime_state(),
                })
            if progress is not None:
                progress(epoch, max(self._planned_epochs(epoch), epoch), info)
        if patience is not None and best_state is not None:
            net.load_state_dict(best_state)
        net.eval()
        self.network_ = net.to("cpu") if device.type != "cpu" else net
        self.history_ = history
        self.train_seconds_ = time.perf_counter() - start
        self.precision_used_ = "bf16" if amp == torch.bfloat16 else "fp32"
        self.device_used_ = str(device)
        if ckpt is not None:
            ckpt.remove()
        return self

    def _check_data(self, train: Episodes) -> None:
        """Detector-specific checks of the training data (``DataError``)."""

    def _deterministic(self) -> None:
        """GANF asks torch for deterministic kernels; the others run as torch chooses."""

    def _batch(
        self, x_all: torch.Tensor, m_all: torch.Tensor, idx: torch.Tensor, device: torch.device
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, T', S) with padding zeroed, m: (B, T') of the cycles ``idx`` on ``device``."""
        x, m = x_all[idx], m_all[idx]
        if self.any_length:
            x, m = _crop(x, m)
        x = x * m.unsqueeze(-1)
        if device.type != "cpu":
            x, m = x.to(device, non_blocking=True), m.to(device, non_blocking=True)
        return x, m

    def _mean_loss(
        self, net: N, x_all: torch.Tensor, m_all: torch.Tensor, idx: torch.Tensor,
        device: torch.device, amp: torch.dtype | None, loss_fn: Callable[..., Any],
    ) -> float:
        """Mean loss of the cycles ``idx`` (eval mode, no gradients) by ``loss_fn`` (``_loss``,
        compiled or not), weighted like training."""
        net.eval()
        total, weight = 0.0, 0.0
        with torch.no_grad():
            for bidx in _torch.batches(len(idx), int(self.batch_size), shuffle=False):
                x, m = self._batch(x_all, m_all, idx[bidx], device)
                with _torch.autocast(amp, device):
                    loss, n_el = loss_fn(net, x, m)
                total += float(loss.float()) * float(n_el)
                weight += float(n_el)
        net.train()
        return total / max(weight, 1.0)

    # -- scoring ---------------------------------------------------------------------------------
    def _prepared_steps(self, episodes: Episodes) -> tuple[np.ndarray, np.ndarray]:
        """(N, T') float64 per-step scores (0 on padding) and the (N, T') mask they belong to.

        T' is the data's length for ``any_length`` networks and the training length otherwise.
        """
        self.check_compatible(episodes)
        _torch.retain_freed_memory()
        prepared = self._prepare(episodes)
        device = self._device()
        amp = self._amp(device)
        net = self.network_.to(device)
        net.eval()
        x_all, m_all = _torch.as_tensors(prepared)
        out = np.zeros(prepared.mask.shape, dtype=np.float64)
        steps_fn = self._compiled(self._step_scores)
        try:
            with torch.no_grad():
                for bidx in _torch.batches(len(prepared), int(self.batch_size), shuffle=False):
                    x, m = self._batch(x_all, m_all, bidx, device)
                    with _torch.autocast(amp, device):
                        steps = steps_fn(net, x, m)
                    out[bidx.numpy(), : x.shape[1]] = steps.to(torch.float64).cpu().numpy()
        finally:
            if device.type != "cpu":
                self.network_ = net.to("cpu")
        return out, prepared.mask

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) anomaly score per cycle: the per-step scores reduced by ``score_reduce``."""
        steps, mask = self._prepared_steps(episodes)
        return reduce_steps(steps, mask, str(getattr(self, "score_reduce", "mean")), self.score_window_steps())

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) per-step anomaly scores on the data's time axis; 0 on padding (and on steps
        past the training length where the network takes that length only)."""
        steps, _ = self._prepared_steps(episodes)
        t = episodes.n_steps
        if steps.shape[1] == t:
            return steps
        out = np.zeros(episodes.mask.shape, dtype=np.float64)
        k = min(t, steps.shape[1])
        out[:, :k] = steps[:, :k]
        return out

    def _train_info(self) -> dict[str, Any]:
        return {
            "history": self.history_, "train_seconds": self.train_seconds_,
            "precision_used": self.precision_used_, "device_used": getattr(self, "device_used_", "cpu"),
        }

    def _load_train_info(self, extra: dict[str, Any]) -> None:
        history = extra.get("history")
        if not isinstance(history, dict):  # model files before the engine kept a list of losses
            history = {"loss": [float(v) for v in extra.get("loss_history", [])], "val_loss": []}
        self.history_ = {k: [float(v) for v in vals] for k, vals in history.items()}
        self.train_seconds_ = float(extra.get("train_seconds", float("nan")))
        self.precision_used_ = str(extra.get("precision_used", "fp32"))
        self.device_used_ = str(extra.get("device_used", "cpu"))

    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return _torch.numpy_state(self.network_), self._train_info()

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        self.network_ = restore_network(self._build, len(self.signal_names_), arrays)
        self._load_train_info(extra)


def _cpu(obj: Any) -> Any:
    """``obj`` (nested dicts / lists of tensors) with every tensor on the CPU."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _cpu(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_cpu(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_cpu(v) for v in obj)
    return obj


def _cpu_state(net: N) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu() for k, v in net.state_dict().items()}


def _crop(x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop trailing steps that are padding in every cycle of the batch."""
    longest = int(m.sum(dim=1).max()) if m.numel() else 0
    if 0 < longest < m.shape[1]:
        return x[:, :longest], m[:, :longest]
    return x, m


def _check_prefix_mask(episodes: Episodes, name: str) -> None:
    """Any-length networks treat a cycle as real steps followed by padding; reject masks with holes."""
    lengths = episodes.mask.sum(axis=1)
    prefix = np.arange(episodes.n_steps)[None, :] < lengths[:, None]
    bad = np.flatnonzero((prefix != episodes.mask).any(axis=1))
    if bad.size:
        raise DataError(
            f"cycle {int(episodes.sample_id[bad[0]])} has padding between real time steps; "
            f"{name} needs each cycle's real steps first, then padding"
        )


def restore_network(build: Callable[[int], M], n_signals: int, arrays: dict[str, np.ndarray]) -> M:
    """A network from ``build(n_signals)`` with the saved ``arrays`` loaded, in eval mode."""
    net = build(n_signals)
    _torch.load_numpy_state(net, arrays)
    net.eval()
    return net


__all__ = ["ProgressFn", "TorchDetector", "restore_network"]
