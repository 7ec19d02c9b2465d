"""LSTM-VAE (Park et al., IEEE RA-L 2018) with the negative ELBO as anomaly score.

Paper setting (voraus-AD, section "LSTM-VAE", the authors' reimplementation): LSTM encoder
and decoder with 128 hidden units, latent dimension 32, Gaussian output whose standard
deviation is ``softplus(·) + 0.05`` (the lower bound stops the model from over-fitting
constant signal sections with tiny variances), 90 epochs, learning rate 1e-3 (Adam). The
LSTM struggled with 130 signals at 100 Hz, so the paper evaluated it at 10 Hz: the "paper"
preset has ``frequency_divider=10`` (the benchmark and ``vorausad train`` load the data with
it); the constructor itself works at whatever rate the data has.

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

from typing import Any, ClassVar

import torch

from vorausad.models._engine import TorchDetector
from vorausad.models.base import SCORE_REDUCTIONS
from vorausad.models.lstm_vae.network import LSTMVAE
from vorausad.models.params import COMPILE_MODES, SEED, Choice, Device, Float, Int, Preset, Spec


class LSTMVAEDetector(TorchDetector[LSTMVAE]):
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
            steps (length-free), "sum" = summed over them, "window_max" = the largest mean over
            ``score_window_s`` seconds of consecutive real steps (``models.base.reduce_steps``).
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps
            at the training rate).
        precision: "fp32" (default), "bf16" or "auto" (``models._engine``).
        device: "auto", "cpu", "cuda", "cuda:N" or "mps".
        compile_mode: "off" (default), or a ``torch.compile`` mode ("default",
            "reduce-overhead", "max-autotune") for the loss and the per-step scores
            (``models._engine``; the same model up to float rounding).

    Learned state: ``network_`` (an ``LSTMVAE``) and the rest of
    ``models._engine.TorchDetector`` (``history_["loss"]``: mean loss per epoch).
    """

    name: ClassVar[str] = "lstm-vae"
    deterministic: ClassVar[bool] = False
    #: both presets run at 10 Hz like the paper; "quick" trains 3 epochs.
    #: model files and runs from before ``score_reduce`` existed were scored by the sum over the steps
    file_defaults: ClassVar[dict[str, Any]] = {"score_reduce": "sum"}
    presets: ClassVar[dict[str, Preset]] = {
        "quick": Preset({"epochs": 3}, frequency_divider=10, note="laptop / CI setting at the paper's 10 Hz"),
        "paper": Preset(frequency_divider=10, note="the paper's setting: the constructor defaults at 10 Hz"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "hidden_size": Int(low=1), "latent_size": Int(low=1), "n_layers": Int(low=1), "std_floor": Float(gt=0),
        "epochs": Int(low=1), "lr": Float(gt=0), "batch_size": Int(low=1), "seed": SEED,
        "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0), "precision": Choice(("fp32", "bf16", "auto")), "device": Device(), "compile_mode": Choice(COMPILE_MODES),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    hidden_size: int
    latent_size: int
    n_layers: int
    std_floor: float
    epochs: int
    lr: float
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
        hidden_size: int = 128,
        latent_size: int = 32,
        n_layers: int = 1,
        std_floor: float = 0.05,
        epochs: int = 90,
        lr: float = 1e-3,
        batch_size: int = 32,
        seed: int = 0,
        score_reduce: str = "mean",
        score_window_s: float = 2.0,
        precision: str = "fp32",
        device: str = "auto",
        compile_mode: str = "off",
    ) -> None:
        self._init_params(locals())

    def _build(self, n_signals: int) -> LSTMVAE:
        return LSTMVAE(
            n_signals,
            hidden_size=self.hidden_size,
            latent_size=self.latent_size,
            n_layers=self.n_layers,
            std_floor=self.std_floor,
        )

    def _loss(self, net: LSTMVAE, x: torch.Tensor, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Negative ELBO (one reparameterised sample) averaged over the real steps."""
        nll, kl = net.neg_elbo(x, sample=True, generator=self._generator)
        n_real = m.sum()
        return ((nll + kl) * m).sum() / n_real.clamp_min(1), n_real

    def _step_scores(self, net: LSTMVAE, x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """(B, T) negative ELBO per step at the posterior mean."""
        return net(x).to(torch.float64) * m
