"""LSTM-VAE (Park et al., IEEE RA-L 2018) with the negative ELBO as anomaly score.

Paper setting (voraus-AD, section "LSTM-VAE", the authors' reimplementation): LSTM encoder
and decoder with 128 hidden units, latent dimension 32, Gaussian output whose standard
deviation is ``softplus(·) + 0.05`` (the lower bound stops the model from over-fitting
constant signal sections with tiny variances), 90 epochs, learning rate 1e-3 (Adam). The
LSTM struggled with 130 signals at 100 Hz, so the paper evaluated it at 10 Hz: the "paper"
preset carries ``"frequency_divider": 10`` (the benchmark runner loads the data with it);
the constructor itself works at whatever rate the data has.

Choices made here (not fixed by the paper):

* One latent z_t per time step, prior N(0, I) at every step (Park et al. use a
  progress-dependent prior; the voraus-AD paper does not say it kept it).
* Training loss: the negative ELBO (one reparameterised sample) averaged over the real steps.
* Score: the negative ELBO summed over the real steps, with z_t at the posterior mean so that
  scores are deterministic; ``score_timesteps`` is the per-step negative ELBO (0 on padding).
* The LSTMs are causal, so trailing padding never changes the terms of real steps; test
  cycles are padded or cut to the training length first.
* Batch size 32 (not given in the paper); log-variance of q(z) clamped to [-12, 8] for
  numerical safety. A non-finite loss stops training with ``TrainingError`` naming the epoch.
"""

from __future__ import annotations

import os
from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.models._torch import as_tensors, numpy_state, seed_everything
from vorausad.models._training import ProgressFn, masked_step_scores, restore_network, train_epochs
from vorausad.models.base import Detector, check_score_reduce, reduce_steps
from vorausad.models.lstm_vae.network import LSTMVAE


class LSTMVAEDetector(Detector):
    """LSTM-VAE; score = negative ELBO over the real time steps.

    Args:
        hidden_size: LSTM hidden units (paper: 128).
        latent_size: latent dimensions per step (paper: 32).
        n_layers: stacked LSTM layers in encoder and decoder.
        std_floor: lower bound added to the softplus output std (paper: 0.05).
        epochs: training epochs (paper: 90).
        lr: Adam learning rate (paper: 1e-3).
        batch_size: cycles per training batch.
        seed: random seed of initialisation, batch order and latent samples.
        score_reduce: "mean" (default) = the per-step score averaged over the cycle's real
            steps (length-free), "sum" = summed over them (``models.base.reduce_steps``).

    Learned state: ``network_`` (an ``LSTMVAE``), ``loss_history_`` (mean loss per epoch).
    """

    name: ClassVar[str] = "lstm-vae"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    supports_checkpoint: ClassVar[bool] = True
    #: both presets run at 10 Hz like the paper; "quick" trains 3 epochs.
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "quick": {"epochs": 3, "frequency_divider": 10},
        "paper": {"frequency_divider": 10},
    }

    def __init__(
        self,
        *,
        hidden_size: int = 128,
        latent_size: int = 32,
        n_layers: int = 1,
        std_floor: float = 0.05,
        epochs: int = 90,
        lr: float = 1e-3,
        batch_size: int = 32,
        seed: int = 0,
        score_reduce: str = "mean",
    ) -> None:
        self.hidden_size = hidden_size
        self.latent_size = latent_size
        self.n_layers = n_layers
        self.std_floor = std_floor
        self.epochs = epochs
        self.lr = lr
        self.batch_size = batch_size
        self.seed = seed
        self.score_reduce = score_reduce

    def _check_params(self) -> None:
        self._require_at_least(1, "hidden_size", "latent_size", "n_layers", "epochs", "batch_size")
        self._require_positive("std_floor", "lr")
        check_score_reduce("lstm-vae", str(self.score_reduce))

    def _build(self, n_signals: int) -> LSTMVAE:
        return LSTMVAE(
            n_signals,
            hidden_size=int(self.hidden_size),
            latent_size=int(self.latent_size),
            n_layers=int(self.n_layers),
            std_floor=float(self.std_floor),
        )

    # -- fit ------------------------------------------------------------------------------------
    def fit(
        self, train: Episodes, *, progress: ProgressFn | None = None, checkpoint: str | os.PathLike[str] | None = None
    ) -> LSTMVAEDetector:
        """Train the VAE on the normal cycles of ``train``."""
        self._check_params()
        self._remember_data(train)
        gen = seed_everything(int(self.seed))
        net = self._build(train.n_signals)
        opt = torch.optim.Adam(net.parameters(), lr=float(self.lr))
        x_all, m_all = as_tensors(train)

        def batch_loss(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            m = m_all[idx]
            x = x_all[idx] * m.unsqueeze(-1)
            nll, kl = net.neg_elbo(x, sample=True, generator=gen)
            n_real = m.sum()
            return ((nll + kl) * m).sum() / n_real.clamp_min(1), n_real

        ckpt = self._training_checkpoint(checkpoint, train)
        self.loss_history_: list[float] = train_epochs(
            "lstm-vae", net, opt, len(train), batch_loss,
            epochs=int(self.epochs), batch_size=int(self.batch_size), generator=gen, progress=progress,
            checkpoint=ckpt,
        )
        self.resumed_seconds_ = 0.0 if ckpt is None else ckpt.prior_seconds
        self.network_ = net
        return self

    # -- score ----------------------------------------------------------------------------------
    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) negative ELBO per step at the posterior mean; 0 on padding."""
        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        net = self.network_
        net.eval()

        def step_neg_elbo(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
            return net(x).to(torch.float64) * m

        return masked_step_scores(episodes, max(int(self.batch_size), 1), step_neg_elbo)

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) negative ELBO per real step (or summed over the steps: ``score_reduce``)."""
        return reduce_steps(self.score_timesteps(episodes), episodes.mask, str(self.score_reduce))

    # -- persistence ----------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return numpy_state(self.network_), {"loss_history": list(self.loss_history_)}

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        self.network_ = restore_network(self._build, len(self.signal_names_), arrays)
        self.loss_history_ = [float(v) for v in extra.get("loss_history", [])]
