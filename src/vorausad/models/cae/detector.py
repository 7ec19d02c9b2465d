"""CAE: convolutional autoencoder with the L2 reconstruction error as anomaly score.

Paper setting (voraus-AD, section "CAE", adapting the SWVAE of Chen et al. to 130 signals):
1-D convolutions over time, signals as channels; encoder and decoder have 3 layers each with
kernel size 7, stride 2 and 220 hidden channels (transposed convolutions in the decoder); the
latent space has 200 dimensions; Adam, learning rate 5.2e-4, multiplied by 0.1 after 55 of 60
epochs. These are the constructor defaults; batch size 32 (the paper's MVT-Flow setting; the
CAE's is not given).

Choices made here (not fixed by the paper):

* "The latent space has 200 dimensions" is read as a code of 200 numbers per cycle
  (``bottleneck="vector"``, the default): the three convolutions keep 220 channels, a linear
  layer maps their flattened output to the code and another maps it back (``network``). The
  network is built for the training length, to which every cycle is padded or cut anyway.
  ``bottleneck="conv"`` is the fully convolutional reading (200 channels at each of T / 8
  positions, the default before 2026-12-24): its code grows with the cycle
  (about 25 numbers per step for 130 signals), so it can carry a slow change of the whole cycle
  through to the reconstruction. At the paper preset it scored 64.4 % on the development set
  (simulator seed 1, scale 0.3) against the vector code's 68.9 %, and 66.4 % against 73.7 % on
  the benchmark's full set (version 10, seed 0; docs/experiments/cae-bottleneck.md). ReLU
  between layers, linear code and output.
* Training loss: mean squared error over the real (unpadded) time steps and all signals.
* Score: sum of squared errors over the real steps and signals (the squared L2 norm of the
  masked residual; the same ranking as the L2 norm); ``score_timesteps`` is that error per step,
  summed over signals. Padding never enters loss or score; test cycles are padded or cut to the
  training length first, so extra padding changes no score.
* A non-finite loss stops training with ``TrainingError`` naming the epoch.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import torch

from vorausad.data.episodes import Episodes
from vorausad.models._engine import TorchDetector
from vorausad.models.base import SCORE_REDUCTIONS
from vorausad.models.cae.network import BOTTLENECKS, ConvAutoencoder, vector_code_parameters
from vorausad.models.params import COMPILE_MODES, SEED, Choice, Device, Float, Int, Preset, Spec, check_odd


class CAEDetector(TorchDetector[ConvAutoencoder]):
    """Convolutional autoencoder; score = squared L2 reconstruction error over real steps.

    Args:
        hidden_channels: channels of the hidden convolutions (paper: 220).
        latent_channels: size of the code (paper: 200): numbers per cycle for the "vector"
            bottleneck, channels per coded step for "conv".
        n_layers: convolutions in the encoder and in the decoder (paper: 3).
        kernel_size: odd kernel size of every convolution (paper: 7).
        bottleneck: "vector" (default: one code of ``latent_channels`` numbers per cycle) or
            "conv" (``latent_channels`` channels per coded position); see ``network``.
        epochs: training epochs (paper: 60).
        lr: Adam learning rate (paper: 5.2e-4).
        lr_decay_epoch: epoch after which the learning rate is multiplied by ``lr_decay``
            (paper: 55); ``None`` for no decay.
        lr_decay: the decay factor (paper: 0.1).
        batch_size: cycles per training batch.
        seed: random seed of initialisation and batch order.
        score_reduce: "mean" (default) = the per-step score averaged over the cycle's real
            steps (length-free), "sum" = summed over them, "window_max" = the largest mean over
            ``score_window_s`` seconds of consecutive real steps (``models.base.reduce_steps``).
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps
            at the training rate).
        precision: "fp32" (default), "bf16" or "auto" (bf16 autocast where the device has fast
            bf16 units; ``models._engine``).
        device: "auto" (a CUDA GPU if there is one, else MPS, else the CPU), "cpu", "cuda",
            "cuda:N" or "mps".
        compile_mode: "off" (default), or a ``torch.compile`` mode ("default",
            "reduce-overhead", "max-autotune") for the loss and the per-step scores
            (``models._engine``; the same model up to float rounding).

    Learned state: ``network_`` (a ``ConvAutoencoder``) and the rest of
    ``models._engine.TorchDetector`` (``history_["loss"]``: mean loss per epoch).
    """

    name: ClassVar[str] = "cae"
    deterministic: ClassVar[bool] = False
    #: "quick": a narrow network, 3 epochs at a higher learning rate, no decay (seconds on the
    #: small simulated set).
    presets: ClassVar[dict[str, Preset]] = {
        "quick": Preset({"hidden_channels": 64, "latent_channels": 64, "epochs": 3, "lr": 2e-3, "lr_decay_epoch": None},
                        note="laptop / CI setting"),
        "paper": Preset(note="the paper's setting (the constructor defaults)"),
    }
    #: model files written before ``bottleneck`` existed hold the convolutional code, and those from
    #: before ``score_reduce`` existed were scored by the sum over the steps
    file_defaults: ClassVar[dict[str, Any]] = {"bottleneck": "conv", "score_reduce": "sum"}
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "hidden_channels": Int(low=1), "latent_channels": Int(low=1), "n_layers": Int(low=1),
        "kernel_size": check_odd(Int(low=1)), "bottleneck": Choice(BOTTLENECKS), "epochs": Int(low=1), "lr": Float(gt=0),
        "lr_decay_epoch": Int(low=0, optional=True), "lr_decay": Float(gt=0), "batch_size": Int(low=1),
        "seed": SEED, "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0), "precision": Choice(("fp32", "bf16", "auto")),
        "device": Device(), "compile_mode": Choice(COMPILE_MODES),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    hidden_channels: int
    latent_channels: int
    n_layers: int
    kernel_size: int
    bottleneck: str
    epochs: int
    lr: float
    lr_decay_epoch: int | None
    lr_decay: float
    batch_size: int
    seed: int
    score_reduce: str
    score_window_s: float
    precision: str
    device: str
    compile_mode: str

    def __init__(
        self,
        *,
        hidden_channels: int = 220,
        latent_channels: int = 200,
        n_layers: int = 3,
        kernel_size: int = 7,
        bottleneck: str = "vector",
        epochs: int = 60,
        lr: float = 5.2e-4,
        lr_decay_epoch: int | None = 55,
        lr_decay: float = 0.1,
        batch_size: int = 32,
        seed: int = 0,
        score_reduce: str = "mean",
        score_window_s: float = 2.0,
        precision: str = "fp32",
        device: str = "auto",
        compile_mode: str = "off",
    ) -> None:
        self._init_params(locals())

    #: Above this many parameters in the vector code's two linear layers, ``fit`` warns: they grow
    #: with the cycle length (12.6 M for the paper's setting at 1,137 steps of 100 Hz; a 30 s
    #: cycle at 1 kHz would need 330 M, with gradients and Adam state about 5 GiB).
    LARGE_CODE_PARAMETERS: ClassVar[int] = 100_000_000

    def code_parameters(self, n_steps: int) -> int:
        """Parameters of the vector code's two linear layers for cycles of ``n_steps`` steps
        (0 for the convolutional code)."""
        if self.bottleneck != "vector":
            return 0
        return vector_code_parameters(self.hidden_channels, self.latent_channels, self.n_layers, n_steps)

    def _check_data(self, train: Episodes) -> None:
        n = self.code_parameters(train.n_steps)
        if n > self.LARGE_CODE_PARAMETERS:
            warnings.warn(
                f"cae: the vector code for cycles of {train.n_steps} steps has {n / 1e6:.0f} M parameters"
                f" (memory about {16 * n / 2**30:.1f} GiB with Adam); bottleneck='conv' or a lower sample"
                " rate keeps it small",
                stacklevel=3,
            )

    def _build(self, n_signals: int) -> ConvAutoencoder:
        return ConvAutoencoder(
            n_signals,
            hidden_channels=self.hidden_channels,
            latent_channels=self.latent_channels,
            n_layers=self.n_layers,
            kernel_size=self.kernel_size,
            bottleneck=self.bottleneck,
            n_steps=getattr(self, "n_steps_", None),  # set by fit / load before any build
        )

    def _scheduler(self, opt: torch.optim.Optimizer) -> torch.optim.lr_scheduler.LRScheduler:
        milestones = [] if self.lr_decay_epoch is None else [self.lr_decay_epoch]
        return torch.optim.lr_scheduler.MultiStepLR(opt, milestones=milestones, gamma=self.lr_decay)

    def _loss(self, net: ConvAutoencoder, x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean squared error over the real steps and all signals."""
        mm = m.unsqueeze(-1)
        n_real = mm.sum() * x.shape[2]
        return ((net(x) - x).square() * mm).sum() / n_real.clamp_min(1), n_real

    def _step_scores(self, net: ConvAutoencoder, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """(B, T) squared reconstruction error per step, summed over signals."""
        return (net(x) - x).to(torch.float64).square().sum(-1) * m
