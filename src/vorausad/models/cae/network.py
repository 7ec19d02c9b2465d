"""The convolutional autoencoder network (pure torch): 1-D convolutions over time.

x: (B, T, S) -> reconstruction (B, T, S). Signals are channels. Encoder: ``n_layers``
Conv1d layers (kernel ``kernel_size``, stride 2, 'same'-style zero padding ``kernel_size // 2``)
``S -> hidden -> ... -> latent``, ReLU between layers; the output of the last one is the latent
code, ``latent_channels`` values per position at T / 2**n_layers positions. Decoder: the
mirror image with ConvTranspose1d (stride 2, output_padding 1, so each layer doubles the
length) ``latent -> hidden -> ... -> S``, ReLU between layers and a linear output; the result
is cropped to T.
"""

from __future__ import annotations

import torch
from torch import nn


class ConvAutoencoder(nn.Module):
    """1-D convolutional autoencoder.

    Args:
        n_signals: input channels S.
        hidden_channels: channels of the hidden layers (paper: 220).
        latent_channels: channels of the latent code (paper: 200).
        n_layers: layers in the encoder and in the decoder (paper: 3).
        kernel_size: odd kernel size of every layer (paper: 7).
    """

    def __init__(self, n_signals: int, hidden_channels: int = 220, latent_channels: int = 200, n_layers: int = 3, kernel_size: int = 7) -> None:
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd, got {kernel_size}")
        if n_layers < 1:
            raise ValueError(f"n_layers must be >= 1, got {n_layers}")
        pad = kernel_size // 2
        enc_ch = [n_signals] + [hidden_channels] * (n_layers - 1) + [latent_channels]
        dec_ch = [latent_channels] + [hidden_channels] * (n_layers - 1) + [n_signals]
        enc: list[nn.Module] = []
        dec: list[nn.Module] = []
        for i in range(n_layers):
            enc.append(nn.Conv1d(enc_ch[i], enc_ch[i + 1], kernel_size, stride=2, padding=pad))
            dec.append(nn.ConvTranspose1d(dec_ch[i], dec_ch[i + 1], kernel_size, stride=2, padding=pad, output_padding=1))
            if i < n_layers - 1:
                enc.append(nn.ReLU())
                dec.append(nn.ReLU())
        self.encoder = nn.Sequential(*enc)
        self.decoder = nn.Sequential(*dec)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S) -> latent (B, latent_channels, ceil(T / 2**n_layers))."""
        return self.encoder(x.transpose(1, 2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S) -> reconstruction (B, T, S)."""
        t = x.shape[1]
        y = self.decoder(self.encode(x))
        return y[:, :, :t].transpose(1, 2)
