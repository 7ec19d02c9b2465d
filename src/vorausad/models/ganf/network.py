"""GANF networks in plain PyTorch: conditional MADE / MAF, graph convolution, the full model.

Shapes: B cycles, T time steps, S signals, P steps per token (``patch_len``), K = ceil(T / P)
tokens per signal, H hidden size.

* ``ConditionalMADE`` maps a token ``x: (M, P)`` and a condition ``c: (M, C)`` to a shift and a
  log-scale per dimension, with output ``d`` depending only on inputs that come before ``d``
  in the block's order (and on all of ``c``).
* ``ConditionalMAF`` stacks MADE blocks (orders alternate natural / reversed) and returns the
  per-dimension log-density terms ``(M, P)``, which sum to the exact log-density of the token.
* ``GANFNet`` is the whole density model: a shared LSTM over each signal's tokens, the learned
  adjacency ``A`` (edge ``j -> i`` has weight ``A[i, j]``), the graph convolution and the MAF.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

_LOG_2PI = math.log(2.0 * math.pi)


class MaskedLinear(nn.Linear):
    """``nn.Linear`` whose weight is multiplied by a fixed 0/1 ``mask: (out, in)``."""

    mask: torch.Tensor  # a buffer

    def __init__(self, in_features: int, out_features: int, mask: torch.Tensor) -> None:
        super().__init__(in_features, out_features)
        self.register_buffer("mask", mask.to(torch.float32), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.linear(x, self.weight * self.mask, self.bias)


class ConditionalMADE(nn.Module):
    """One autoregressive affine transform ``u_d = (x_d - mu_d) * exp(-a_d)``.

    Args:
        n_dims: P, the token size.
        cond_dims: size of the condition vector.
        hidden_size: units per hidden layer.
        n_hidden: number of hidden layers (>= 1).
        reverse: order the dimensions P..1 instead of 1..P.
        clamp: soft bound on the log-scale, ``a = clamp * tanh(a_raw / clamp)``.

    Hidden unit ``k`` of every layer has degree ``k mod P`` (0..P-1); degree-0 units see no
    input, so the first dimension depends on the condition only (for P = 1 the block is a
    conditional Gaussian whose mean and scale come from the condition).
    """

    def __init__(self, n_dims: int, cond_dims: int, hidden_size: int, n_hidden: int, *, reverse: bool, clamp: float) -> None:
        super().__init__()
        if n_hidden < 1:
            raise ValueError("n_hidden must be >= 1")
        self.n_dims = n_dims
        self.clamp = float(clamp)
        order = torch.arange(1, n_dims + 1)
        if reverse:
            order = order.flip(0)
        self.register_buffer("order", order, persistent=False)  # degree of each input position
        hidden_deg = torch.arange(hidden_size) % n_dims  # 0..P-1
        in_mask = (hidden_deg[:, None] >= order[None, :]).float()  # (H, P)
        hid_mask = (hidden_deg[:, None] >= hidden_deg[None, :]).float()  # (H, H)
        out_mask = (order[:, None] > hidden_deg[None, :]).float()  # (P, H)
        self.inp = MaskedLinear(n_dims, hidden_size, in_mask)
        self.cond = nn.Linear(cond_dims, hidden_size, bias=False)
        self.hidden = nn.ModuleList(MaskedLinear(hidden_size, hidden_size, hid_mask) for _ in range(n_hidden - 1))
        self.out = MaskedLinear(hidden_size, 2 * n_dims, torch.cat([out_mask, out_mask], dim=0))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (M, P), c: (M, C) -> u: (M, P), log_det: (M, P) (per-dimension ``-a_d``)."""
        h = F.relu(self.inp(x) + self.cond(c))
        for layer in self.hidden:
            h = F.relu(layer(h))
        mu, a = self.out(h).chunk(2, dim=-1)
        a = self.clamp * torch.tanh(a / self.clamp)
        return (x - mu) * torch.exp(-a), -a


class ConditionalMAF(nn.Module):
    """A stack of ``n_blocks`` conditional MADE blocks with a standard normal base.

    ``log_density`` returns per-dimension terms ``(M, P)``: ``log N(z_d) + sum_b log|du_d/dx_d|``
    at each position ``d``. Their sum over ``d`` is the exact log-density of the token (the
    Jacobian of every block is triangular in its order). With one block, term ``d`` is exactly
    ``log p(x_d | x_<d, c)``; with more blocks it is that position's share of the total.
    """

    def __init__(self, n_dims: int, cond_dims: int, hidden_size: int, n_blocks: int, n_hidden: int, clamp: float) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            ConditionalMADE(n_dims, cond_dims, hidden_size, n_hidden, reverse=bool(b % 2), clamp=clamp) for b in range(n_blocks)
        )

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (M, P), c: (M, C) -> z: (M, P), per-dimension log|det|: (M, P)."""
        log_det = torch.zeros_like(x)
        for block in self.blocks:
            x, ld = block(x, c)
            log_det = log_det + ld
        return x, log_det

    def log_density(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """x: (M, P), c: (M, C) -> (M, P) per-dimension log-density terms."""
        z, log_det = self(x, c)
        return -0.5 * (z * z + _LOG_2PI) + log_det


def acyclicity(adjacency: torch.Tensor) -> torch.Tensor:
    """NOTEARS constraint ``h(A) = tr(exp(A * A)) - S`` (0 iff the weighted graph is a DAG)."""
    a = adjacency.double()  # float64: in float32 the trace of S ones is only good to ~1e-5
    return (torch.linalg.matrix_exp(a * a).diagonal().sum() - adjacency.shape[0]).to(adjacency.dtype)


class GANFNet(nn.Module):
    """Graph-augmented normalizing flow over S signals.

    For signal ``i`` and token ``k`` (P consecutive steps of that signal):

    * ``h[i, k] = LSTM(token[i, 1..k])`` with one LSTM shared by all signals;
    * condition ``d[i, k] = W3 ReLU(W1 sum_j A[i, j] h[j, k] + W2 h[i, k-1])`` (``h[i, 0] = 0``):
      the signal's own history plus its parents' states up to the present token;
    * ``log p(token[i, k] | d[i, k])`` from the conditional MAF.

    Where ``A`` is a DAG this is a proper joint density ``prod_i p(X_i | X_parents(i))``.

    Args:
        n_signals: S.
        patch_len: P, steps per token.
        hidden_size: H (LSTM, graph convolution and MADE width).
        n_blocks: MADE blocks in the MAF.
        n_hidden: hidden layers per MADE.
        clamp: soft bound of the MADE log-scales.
        adjacency_init: (S, S) initial adjacency (diagonal is ignored).
    """

    def __init__(
        self,
        n_signals: int,
        patch_len: int,
        hidden_size: int,
        n_blocks: int,
        n_hidden: int,
        clamp: float,
        adjacency_init: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.n_signals = n_signals
        self.patch_len = patch_len
        self.hidden_size = hidden_size
        self.lstm = nn.LSTM(patch_len, hidden_size, batch_first=True)
        init = torch.zeros(n_signals, n_signals) if adjacency_init is None else adjacency_init.clone().float()
        self.adjacency = nn.Parameter(init)
        self.off_diagonal: torch.Tensor
        self.register_buffer("off_diagonal", 1.0 - torch.eye(n_signals), persistent=False)
        self.w_parent = nn.Linear(hidden_size, hidden_size, bias=False)
        self.w_self = nn.Linear(hidden_size, hidden_size)
        self.w_out = nn.Linear(hidden_size, hidden_size)
        self.flow = ConditionalMAF(patch_len, hidden_size, hidden_size, n_blocks, n_hidden, clamp)

    def adjacency_matrix(self) -> torch.Tensor:
        """(S, S) adjacency with a zero diagonal (no self-loops)."""
        return self.adjacency * self.off_diagonal

    def acyclicity(self) -> torch.Tensor:
        return acyclicity(self.adjacency_matrix())

    @torch.no_grad()
    def project(self) -> None:
        """Keep ``A`` in [0, 1] with a zero diagonal (a projection after every optimiser step)."""
        self.adjacency.clamp_(0.0, 1.0).mul_(self.off_diagonal)

    def transform(self, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, T, S), mask: (B, T) bool -> z: (B, T, S), per-element log|det|: (B, T, S).

        Padded steps are set to 0 before the model sees them, so their values never matter.
        """
        b, t, s = x.shape
        p = self.patch_len
        k = -(-t // p)
        x = x * mask[..., None].to(x.dtype)
        if k * p != t:
            x = F.pad(x, (0, 0, 0, k * p - t))
        tokens = x.permute(0, 2, 1).reshape(b, s, k, p)  # (B, S, K, P)
        h, _ = self.lstm(tokens.reshape(b * s, k, p))
        h = h.reshape(b, s, k, self.hidden_size)
        own = F.pad(h[:, :, :-1], (0, 0, 1, 0))  # h[i, k-1], zeros before the first token
        parents = torch.einsum("ij,bjkh->bikh", self.adjacency_matrix(), h)
        cond = self.w_out(F.relu(self.w_parent(parents) + self.w_self(own)))
        z, log_det = self.flow(tokens.reshape(-1, p), cond.reshape(-1, self.hidden_size))

        def back(v: torch.Tensor) -> torch.Tensor:
            return v.reshape(b, s, k * p)[:, :, :t].permute(0, 2, 1)

        return back(z), back(log_det)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """x: (B, T, S), mask: (B, T) bool -> (B, T, S) log-density per step and signal (0 on padding)."""
        z, log_det = self.transform(x, mask)
        logp = -0.5 * (z * z + _LOG_2PI) + log_det
        return logp * mask[..., None].to(logp.dtype)
