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

from typing import Any, ClassVar

import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import DataError
from vorausad.models._engine import TorchDetector
from vorausad.models.base import SCORE_REDUCTIONS
from vorausad.models.mvt_flow.network import MVTFlow
from vorausad.models.params import COMPILE_MODES, SEED, Choice, Device, Float, Int, IntTuple, Preset, Spec

_PRECISIONS = ("fp32", "bf16", "auto")
_CONVS = ("direct", "fft")
#: FFT length of the overlap-save convolution (``conv="fft"``): fastest of 64/128/256 here.
FFT_BLOCK = 128


class MVTFlowDetector(TorchDetector[MVTFlow]):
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
            (``network.fft_conv1d``); "direct" = a channels-last convolution
            (``network.direct_conv1d``). The same function up to float rounding (~1e-6 relative;
            equal AUROC in ``benchmarks/mvt_flow_conv_paths.py``). Used in fp32 only, i.e. where
            the CPU has no bf16 units: there FFT trained 1.4-1.5x faster than the channel-first
            direct convolution (2-core Intel Xeon and AVX2 AMD EPYC, ``benchmarks/bench_mvt_flow.py``).
            Against the time-major direct path, with malloc keeping freed memory, on the Zen 4
            EPYC in fp32: training x1.18, scoring x0.96 / x1.16 at batch 1 / 32; with the Zen 4
            restricted to AVX2 kernels (an emulation, not an AVX2-only CPU) x1.04 / x0.99 / x1.07.
            Ignored under autocast.
        score_reduce: "window_max" (default) = the largest mean NLL per step over
            ``score_window_s`` seconds; "mean" = the cycle's NLL per real step; "sum" = summed over
            the real steps (the score before; see the module docstring). Training is the same.
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps).
        device: "auto" (default: a CUDA GPU if there is one, else MPS, else the CPU), "cpu",
            "cuda", "cuda:N" or "mps" (``models._engine``). On a GPU, "auto" / "bf16" precision
            is bf16 autocast where the GPU supports it, with s, t, the affine steps and the
            log-det in fp32 as on the CPU.
        compile_mode: "off" (default), or a ``torch.compile`` mode ("default",
            "reduce-overhead", "max-autotune") for the loss and the per-step scores
            (``models._engine``; the same model up to float rounding).

    Learned state: see ``models._engine.TorchDetector``.
    """

    name: ClassVar[str] = "mvt-flow"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    supports_checkpoint: ClassVar[bool] = True
    any_length: ClassVar[bool] = True
    #: model files and runs from before ``score_reduce`` existed were scored by the sum over the steps
    file_defaults: ClassVar[dict[str, Any]] = {"score_reduce": "sum"}
    presets: ClassVar[dict[str, Preset]] = {
        "paper": Preset(note="the paper's setting (the constructor defaults)"),
        # Laptop / CI setting for the quick benchmark (~95 simulated training cycles at 100 Hz):
        # 3 blocks, hidden width 1 x S, two convolutions, batch 4 for more optimiser steps, 8
        # epochs, the FFT path. About 100 s on one core. Chosen among a handful of variants by
        # the NLL of a validation split of the *training* normals (never by test AUROC).
        "quick": Preset({
            "n_blocks": 3,
            "scale": 1,
            "n_hidden_layers": 0,
            "epochs": 8,
            "batch_size": 4,
            "lr": 2e-3,
            "decay_epochs": (6,),
            "conv": "fft",
        }, note="laptop / CI setting"),
        # The paper's network and protocol at a fifth of its training time: every second row
        # (50 Hz; the paper's frequency ablation saturates from 50 Hz) and 28 of its 70 epochs,
        # of which the first 11 at the full learning rate as in the paper (then x0.1 until
        # epoch 25, x0.01 after). The best of three settings with at least 5x less training on
        # the development set (simulator seed 1, full scale): 94.2 % against the paper preset's
        # 96.6 % there, 6.3x faster (the steps at 4 and 24 gave 93.6 %, 100 Hz for 14 epochs
        # 90.3 %), 2.4 points short of the 1-point goal on simulator version 4; on version 5's
        # development set 72.8 % against the paper preset's 71.9 %, 7.2x faster:
        # docs/experiments/mvt-flow-fast-preset.md.
        "fast": Preset({"epochs": 28, "decay_epochs": (11, 25)}, frequency_divider=2,
                       note="the paper's network at 50 Hz for 28 epochs: about 5x less training time"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "n_blocks": Int(low=1), "scale": Int(low=1), "kernels": IntTuple(low=1, length=3),
        "dilations": IntTuple(low=1, length=3), "n_hidden_layers": Int(low=0), "clamp": Float(gt=0),
        "epochs": Int(low=1), "batch_size": Int(low=1), "lr": Float(gt=0), "lr_decay": Float(gt=0),
        "decay_epochs": IntTuple(low=0), "seed": SEED, "validation_fraction": Float(ge=0, lt=1),
        "patience": Int(low=1, optional=True), "precision": Choice(_PRECISIONS), "conv": Choice(_CONVS),
        "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0), "device": Device(), "compile_mode": Choice(COMPILE_MODES),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    n_blocks: int
    scale: int
    kernels: tuple[int, int, int]
    dilations: tuple[int, int, int]
    n_hidden_layers: int
    clamp: float
    epochs: int
    batch_size: int
    lr: float
    lr_decay: float
    decay_epochs: tuple[int, ...]
    seed: int
    validation_fraction: float
    patience: int | None
    precision: str
    conv: str
    score_reduce: str
    score_window_s: float
    device: str
    compile_mode: str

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
        device: str = "auto",
        compile_mode: str = "off",
    ) -> None:
        self._init_params(locals())

    # -- network ------------------------------------------------------------------------------
    def _build(self, n_signals: int) -> MVTFlow:
        return MVTFlow(
            n_signals,
            n_blocks=self.n_blocks,
            scale=self.scale,
            kernels=self.kernels,
            dilations=self.dilations,
            n_hidden_layers=self.n_hidden_layers,
            clamp=self.clamp,
            perm_seed=self.seed,
        ).set_fft(FFT_BLOCK if self.conv == "fft" else None)

    # -- what the engine needs ----------------------------------------------------------------
    def _check_data(self, train: Episodes) -> None:
        if train.n_signals < 2:
            raise DataError(f"mvt-flow needs at least 2 signals, the data has {train.n_signals}")

    def _scheduler(self, opt: torch.optim.Optimizer) -> torch.optim.lr_scheduler.LRScheduler:
        return torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(self.decay_epochs), gamma=self.lr_decay)

    def _loss(self, net: MVTFlow, x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, float]:
        """Mean NLL per real element (steps x signals) of the batch."""
        n_el = float(m.sum()) * x.shape[2]
        return net.nll_steps(x, m).float().sum() / n_el, n_el

    def _step_scores(self, net: MVTFlow, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        return net.nll_steps(x, m).float()
