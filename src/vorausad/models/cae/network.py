"""The convolutional autoencoder network (pure torch): 1-D convolutions over time.

x: (B, T, S) -> reconstruction (B, T, S). Signals are channels. Encoder: ``n_layers``
Conv1d layers (kernel ``kernel_size``, stride 2, 'same'-style zero padding ``kernel_size // 2``),
ReLU between them (and after the last one for the ``"vector"`` code, which a linear layer reads);
decoder: the mirror image with ConvTranspose1d (stride 2, output_padding 1, so
each layer doubles the length), ReLU between layers and a linear output, cropped to T.

Two bottlenecks:

* ``"vector"`` (the paper's "latent space of 200 dimensions"): the encoder's convolutions keep
  ``hidden_channels``; their output, (hidden, ceil(T / 2**n_layers)), is flattened and mapped by
  a linear layer to a code of ``latent_channels`` numbers for the whole cycle, and a linear layer
  maps the code back. The network is built for one length ``n_steps`` (the training length;
  the detector pads or cuts every cycle to it), so a cycle's reconstruction comes from 200
  numbers: the code cannot copy a slow change of the cycle through to the output.
* ``"conv"``: fully convolutional; the encoder's last convolution has ``latent_channels``
  channels and is the code, ``latent_channels`` values at each of T / 2**n_layers positions
  (any length; the code grows with the cycle).
"""

from __future__ import annotations

import torch
from torch import nn

BOTTLENECKS = ("vector", "conv")


def coded_length(n_steps: int, n_layers: int) -> int:
    """Positions left after ``n_layers`` stride-2 convolutions of ``n_steps`` steps: ceil(T / 2**L)."""
    length = n_steps
    for _ in range(n_layers):
        length = (length + 1) // 2
    return length


def vector_code_parameters(hidden_channels: int, latent_channels: int, n_layers: int, n_steps: int) -> int:
    """Weights and biases of the ``"vector"`` code's two linear layers for cycles of ``n_steps``
    steps, without building them (they grow with the cycle length)."""
    flat = hidden_channels * coded_length(n_steps, n_layers)
    return 2 * flat * latent_channels + flat + latent_channels


class ConvAutoencoder(nn.Module):
    """1-D convolutional autoencoder.

    Args:
        n_signals: input channels S.
        hidden_channels: channels of the hidden layers (paper: 220).
        latent_channels: size of the code (paper: 200): numbers per cycle for the ``"vector"``
            bottleneck, channels per position for ``"conv"``.
        n_layers: layers in the encoder and in the decoder (paper: 3).
        kernel_size: odd kernel size of every layer (paper: 7).
        bottleneck: ``"vector"`` (default) or ``"conv"`` (module docstring).
        n_steps: the cycle length T the ``"vector"`` bottleneck is built for (ignored by ``"conv"``).
    """

    def __init__(
        self, n_signals: int, hidden_channels: int = 220, latent_channels: int = 200, n_layers: int = 3,
        kernel_size: int = 7, bottleneck: str = "vector", n_steps: int | None = None,
    ) -> None:
        super().__init__()
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd, got {kernel_size}")
        if n_layers < 1:
            raise ValueError(f"n_layers must be >= 1, got {n_layers}")
        if bottleneck not in BOTTLENECKS:
            raise ValueError(f"bottleneck must be one of {BOTTLENECKS}, got {bottleneck!r}")
        if bottleneck == "vector" and (n_steps is None or n_steps < 1):
            raise ValueError(f"the vector bottleneck needs the cycle length n_steps >= 1, got {n_steps}")
        self.bottleneck = bottleneck
        self.n_steps = n_steps
        pad = kernel_size // 2
        coded = latent_channels if bottleneck == "conv" else hidden_channels
        enc_ch = [n_signals] + [hidden_channels] * (n_layers - 1) + [coded]
        dec_ch = [coded] + [hidden_channels] * (n_layers - 1) + [n_signals]
        enc: list[nn.Module] = []
        dec: list[nn.Module] = []
        for i in range(n_layers):
            enc.append(nn.Conv1d(enc_ch[i], enc_ch[i + 1], kernel_size, stride=2, padding=pad))
            dec.append(nn.ConvTranspose1d(dec_ch[i], dec_ch[i + 1], kernel_size, stride=2, padding=pad, output_padding=1))
            if i < n_layers - 1 or bottleneck == "vector":
                enc.append(nn.ReLU())
            if i < n_layers - 1:
                dec.append(nn.ReLU())
        self.encoder = nn.Sequential(*enc)
        self.decoder = nn.Sequential(*dec)
        if bottleneck == "vector":
            assert n_steps is not None
            self._coded_shape = (hidden_channels, coded_length(n_steps, n_layers))
            flat = hidden_channels * self._coded_shape[1]
            self.to_code = nn.Linear(flat, latent_channels)
            self.from_code = nn.Sequential(nn.Linear(latent_channels, flat), nn.ReLU())

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S) -> code: (B, latent_channels) for ``"vector"`` (T must be ``n_steps``),
        (B, latent_channels, ceil(T / 2**n_layers)) for ``"conv"``."""
        h = self.encoder(x.transpose(1, 2))
        if self.bottleneck == "conv":
            return h
        if x.shape[1] != self.n_steps:
            raise ValueError(f"this network codes cycles of {self.n_steps} steps, got {x.shape[1]}")
        return self.to_code(h.flatten(1))

    def decode(self, code: torch.Tensor, n_steps: int) -> torch.Tensor:
        """code (as ``encode`` gives it) -> reconstruction (B, n_steps, S)."""
        h = code if self.bottleneck == "conv" else self.from_code(code).view(code.shape[0], *self._coded_shape)
        return self.decoder(h)[:, :, :n_steps].transpose(1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S) -> reconstruction (B, T, S)."""
        return self.decode(self.encode(x), x.shape[1])
