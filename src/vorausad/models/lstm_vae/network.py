"""The LSTM-VAE network (pure torch), after Park et al. 2018.

Per time step t: an encoder LSTM reads x_1..x_t (B, T, S) and gives the posterior
q(z_t | x_≤t) = N(μ_z, σ_z²) (latent size Z); a sample (or the mean) z_t goes through a
decoder LSTM whose output gives the Gaussian likelihood p(x_t | z_≤t) = N(μ_x, σ_x²) with
σ_x = softplus(·) + ``std_floor`` (the voraus-AD paper's lower bound 0.05 against collapsing
variances on constant signal sections). Prior: N(0, I) at every step.

Negative ELBO per step (nats)::

    -log N(x_t; μ_x, σ_x²) summed over signals + KL(N(μ_z, σ_z²) || N(0, I)) summed over Z
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

_LOG_2PI = math.log(2.0 * math.pi)


class LSTMVAE(nn.Module):
    """LSTM encoder/decoder VAE with a latent per time step.

    Args:
        n_signals: input size S.
        hidden_size: LSTM hidden units of encoder and decoder (paper: 128).
        latent_size: latent dimensions per step (paper: 32).
        n_layers: stacked LSTM layers in encoder and decoder.
        std_floor: lower bound added to the softplus of the output std (paper: 0.05).
    """

    def __init__(self, n_signals: int, hidden_size: int = 128, latent_size: int = 32, n_layers: int = 1, std_floor: float = 0.05) -> None:
        super().__init__()
        self.std_floor = float(std_floor)
        self.encoder = nn.LSTM(n_signals, hidden_size, num_layers=n_layers, batch_first=True)
        self.to_z = nn.Linear(hidden_size, 2 * latent_size)
        self.decoder = nn.LSTM(latent_size, hidden_size, num_layers=n_layers, batch_first=True)
        self.to_x = nn.Linear(hidden_size, 2 * n_signals)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, T, S) -> posterior mean and log-variance, each (B, T, Z)."""
        h, _ = self.encoder(x)
        mu, logvar = self.to_z(h).chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 8.0)

    def decode(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """z: (B, T, Z) -> output mean and std, each (B, T, S)."""
        h, _ = self.decoder(z)
        mu, pre_std = self.to_x(h).chunk(2, dim=-1)
        return mu, F.softplus(pre_std) + self.std_floor

    def neg_elbo(self, x: torch.Tensor, *, sample: bool, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, T, S) -> (negative log-likelihood (B, T), KL (B, T)) per step.

        ``sample=True`` draws z with the reparameterisation trick (training); ``False`` uses
        the posterior mean (deterministic scores).
        """
        mu_z, logvar_z = self.encode(x)
        if sample:
            eps = torch.randn(mu_z.shape, generator=generator, dtype=mu_z.dtype).to(mu_z.device)  # a CPU generator: the same draws on every device
            z = mu_z + eps * torch.exp(0.5 * logvar_z)
        else:
            z = mu_z
        mu_x, std_x = self.decode(z)
        nll = (0.5 * _LOG_2PI + torch.log(std_x) + 0.5 * ((x - mu_x) / std_x).square()).sum(-1)
        kl = 0.5 * (mu_z.square() + logvar_z.exp() - 1.0 - logvar_z).sum(-1)
        return nll, kl

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S) -> negative ELBO per step (B, T) at the posterior mean."""
        nll, kl = self.neg_elbo(x, sample=False)
        return nll + kl
