"""CAE: convolutional autoencoder with the L2 reconstruction error as anomaly score.

Paper setting (voraus-AD, section "CAE", adapting the SWVAE of Chen et al. to 130 signals):
1-D convolutions over time, signals as channels; encoder and decoder have 3 layers each with
kernel size 7, stride 2 and 220 hidden channels (transposed convolutions in the decoder); the
latent space has 200 dimensions; Adam, learning rate 5.2e-4, multiplied by 0.1 after 55 of 60
epochs. These are the constructor defaults; batch size 32 (the paper's MVT-Flow setting; the
CAE's is not given).

Choices made here (not fixed by the paper):

* "Latent 200" is read as the channel count of the encoder's last convolution: the latent
  code is 200 values per position at T/8 positions (a fully convolutional autoencoder, which
  also fits the paper's 0.43 ms inference time). ReLU between layers, linear latent and output.
* Training loss: mean squared error over the real (unpadded) time steps and all signals.
* Score: sum of squared errors over the real steps and signals (the squared L2 norm of the
  masked residual; the same ranking as the L2 norm); ``score_timesteps`` is that error per step,
  summed over signals. Padding never enters loss or score; test cycles are padded or cut to the
  training length first, so extra padding changes no score.
* A non-finite loss stops training with ``TrainingError`` naming the epoch.
"""

from __future__ import annotations

import os
from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError
from vorausad.models._torch import as_tensors, numpy_state, seed_everything
from vorausad.models._training import ProgressFn, masked_step_scores, restore_network, train_epochs
from vorausad.models.base import Detector, check_score_reduce, reduce_steps
from vorausad.models.cae.network import ConvAutoencoder


class CAEDetector(Detector):
    """Convolutional autoencoder; score = squared L2 reconstruction error over real steps.

    Args:
        hidden_channels: channels of the hidden convolutions (paper: 220).
        latent_channels: channels of the latent code (paper: 200).
        n_layers: convolutions in the encoder and in the decoder (paper: 3).
        kernel_size: odd kernel size of every convolution (paper: 7).
        epochs: training epochs (paper: 60).
        lr: Adam learning rate (paper: 5.2e-4).
        lr_decay_epoch: epoch after which the learning rate is multiplied by ``lr_decay``
            (paper: 55); ``None`` for no decay.
        lr_decay: the decay factor (paper: 0.1).
        batch_size: cycles per training batch.
        seed: random seed of initialisation and batch order.
        score_reduce: "mean" (default) = the per-step score averaged over the cycle's real
            steps (length-free), "sum" = summed over them (``models.base.reduce_steps``).

    Learned state: ``network_`` (a ``ConvAutoencoder``), ``loss_history_`` (mean loss per epoch).
    """

    name: ClassVar[str] = "cae"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    supports_checkpoint: ClassVar[bool] = True
    #: "quick": a narrow network, 3 epochs at a higher learning rate, no decay (seconds on the
    #: small simulated set).
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "quick": {"hidden_channels": 64, "latent_channels": 64, "epochs": 3, "lr": 2e-3, "lr_decay_epoch": None},
        "paper": {},
    }

    def __init__(
        self,
        *,
        hidden_channels: int = 220,
        latent_channels: int = 200,
        n_layers: int = 3,
        kernel_size: int = 7,
        epochs: int = 60,
        lr: float = 5.2e-4,
        lr_decay_epoch: int | None = 55,
        lr_decay: float = 0.1,
        batch_size: int = 32,
        seed: int = 0,
        score_reduce: str = "mean",
    ) -> None:
        self.hidden_channels = hidden_channels
        self.latent_channels = latent_channels
        self.n_layers = n_layers
        self.kernel_size = kernel_size
        self.epochs = epochs
        self.lr = lr
        self.lr_decay_epoch = lr_decay_epoch
        self.lr_decay = lr_decay
        self.batch_size = batch_size
        self.seed = seed
        self.score_reduce = score_reduce

    def _check_params(self) -> None:
        self._require_at_least(1, "hidden_channels", "latent_channels", "n_layers", "epochs", "batch_size")
        check_score_reduce("cae", str(self.score_reduce))
        try:
            odd = int(self.kernel_size) >= 1 and int(self.kernel_size) % 2 == 1
        except (TypeError, ValueError):
            odd = False
        if not odd:
            raise ConfigError(f"cae: kernel_size must be a positive odd number, got {self.kernel_size}")
        self._require_positive("lr")

    def _build(self, n_signals: int) -> ConvAutoencoder:
        return ConvAutoencoder(
            n_signals,
            hidden_channels=int(self.hidden_channels),
            latent_channels=int(self.latent_channels),
            n_layers=int(self.n_layers),
            kernel_size=int(self.kernel_size),
        )

    # -- fit ------------------------------------------------------------------------------------
    def fit(
        self, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None
    ) -> CAEDetector:
        """Train the autoencoder on the normal cycles of ``train``."""
        self._check_params()
        self._remember_data(train)
        gen = seed_everything(int(self.seed))
        net = self._build(train.n_signals)
        opt = torch.optim.Adam(net.parameters(), lr=float(self.lr))
        milestones = [] if self.lr_decay_epoch is None else [int(self.lr_decay_epoch)]
        sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=milestones, gamma=float(self.lr_decay))
        x_all, m_all = as_tensors(train)
        n_sig = train.n_signals

        def batch_loss(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            x, m = x_all[idx], m_all[idx].unsqueeze(-1)
            x = x * m
            n_real = m.sum() * n_sig
            return ((net(x) - x).square() * m).sum() / n_real.clamp_min(1), n_real

        ckpt = self._training_checkpoint(checkpoint, train)
        self.loss_history_: list[float] = train_epochs(
            "cae", net, opt, len(train), batch_loss,
            epochs=int(self.epochs), batch_size=int(self.batch_size), generator=gen, scheduler=sched, progress=progress,
            checkpoint=ckpt,
        )
        self.resumed_seconds_ = 0.0 if ckpt is None else ckpt.prior_seconds
        self.network_ = net
        return self

    # -- score ----------------------------------------------------------------------------------
    def _errors(self, episodes: Episodes) -> np.ndarray:
        """(N, T) squared reconstruction error per real step, summed over signals."""
        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        net = self.network_
        net.eval()

        def step_error(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
            return (net(x) - x).to(torch.float64).square().sum(-1) * m

        return masked_step_scores(episodes, max(int(self.batch_size), 1), step_error)

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) squared reconstruction error per real step, summed over signals (or summed over
        the steps too: ``score_reduce``)."""
        return reduce_steps(self._errors(episodes), episodes.mask, str(self.score_reduce))

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) squared reconstruction error per step (summed over signals); 0 on padding."""
        return self._errors(episodes)

    # -- persistence ----------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return numpy_state(self.network_), {"loss_history": list(self.loss_history_)}

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        self.network_ = restore_network(self._build, len(self.signal_names_), arrays)
        self.loss_history_ = [float(v) for v in extra.get("loss_history", [])]
