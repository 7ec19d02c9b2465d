"""The MVT-Flow network in plain torch: a Real-NVP-style chain of affine coupling blocks.

Signals are channels and the internal networks convolve over time (paper, section "MVT-Flow").
Per block: a fixed random permutation of the signals, a split into ``x1`` (the first
``S // 2`` permuted signals) and ``x2`` (the remaining ``S - S // 2``, so odd ``S`` works), and
two affine half-steps with soft-clamped log-scales::

    [s1, t1] = g1(x1);  y2 = x2 * exp(s1) + t1
    [s2, t2] = g2(y2);  y1 = x1 * exp(s2) + t2        output = cat(y1, y2)
    s = clamp * (2 / pi) * atan(s_raw / clamp)

Subnetwork ``g``: Conv1d(c_in -> S*r, k1, dilation d1) -> ReLU -> n_hidden_layers x
[Conv1d(S*r -> S*r, k2, d2) -> ReLU] -> Conv1d(S*r -> 2*c_out, k3, d3), split into s, t.
All convolutions use 'same' length with replicate padding. The paper describes three
convolutions (``n_hidden_layers=1``); the reference code's default has none (two convolutions,
2.03 M parameters for 130 signals).

Masking: a cycle of ``L`` real steps inside a padded array of length ``T`` is computed exactly
as if it stood alone with length ``L``: before every convolution with a kernel wider than 1,
the padded steps are overwritten with the last real step (this is what replicate padding at the
cycle's own end would see). Real steps therefore never depend on the padding, and the per-step
outputs on real steps do not change when padding is added or removed. Padded steps still carry
(meaningless) values; likelihoods must be summed over real steps only.

Layout: time-major ``(N, T, S)`` throughout, in the public methods and inside (the signals are
the last, contiguous axis). The convolutions keep ``nn.Conv1d``'s parameters (weight (O, C, k))
but run as matmuls over the channels (kernel 1) and as channels-last convolutions (wider
kernels), so no step transposes the data: ``direct_conv1d``. The model files are those of the
channel-first implementation before (same parameters, same numbers up to float rounding).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn


def soft_clamp(s: torch.Tensor, clamp: float) -> torch.Tensor:
    """``clamp * 2/pi * atan(s / clamp)``: smooth, odd, bounded to (-clamp, clamp)."""
    return (2.0 * clamp / math.pi) * torch.atan(s / clamp)


class _AffineHalfStep(torch.autograd.Function):
    """``affine_half_step`` with a hand-written backward: fewer passes over memory than autograd's
    chain of a division, atan, a product, exp, a product and a sum (each saving its inputs), and no
    copy of the subnet's output to the input's dtype or split of its gradient."""

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: torch.Tensor, h: torch.Tensor,
                clamp: float) -> tuple[torch.Tensor, torch.Tensor]:
        c = x.shape[-1]
        s_raw, t = h[..., :c], h[..., c:]
        u = s_raw.to(x.dtype)
        u = u.div_(clamp) if u.dtype != h.dtype else u / clamp  # s_raw / clamp in the input's dtype
        s = torch.atan(u).mul_(2.0 * clamp / math.pi)
        e = torch.exp(s)
        y = torch.mul(x, e).add_(t)  # t (bf16 under autocast) is read in place, promoted per element
        ctx.save_for_backward(x, e, u)
        ctx.h_dtype = h.dtype  # type: ignore[attr-defined]
        return y, s

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, gy: torch.Tensor,
                 gs: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor, None]:
        x, e, u = ctx.saved_tensors  # type: ignore[attr-defined]
        gx = gy * e  # dy/dx = exp(s)
        g = gx * x  # dy/ds = x exp(s) ...
        g.add_(gs)  # ... plus the log-det's gradient
        g.mul_(2.0 / math.pi).div_(u.square().add_(1.0))  # ds/ds_raw = 2/pi / (1 + (s_raw/clamp)^2)
        c = x.shape[-1]
        gh = torch.empty((*gy.shape[:-1], 2 * c), dtype=ctx.h_dtype, device=gy.device)  # type: ignore[attr-defined]
        gh[..., :c].copy_(g)
        gh[..., c:].copy_(gy)  # dy/dt = 1
        return (gx if ctx.needs_input_grad[0] else None), gh, None  # type: ignore[attr-defined]


def affine_half_step(x: torch.Tensor, h: torch.Tensor, clamp: float) -> tuple[torch.Tensor, torch.Tensor]:
    """x: (..., C), h: (..., 2C) the subnet's output ``[s_raw, t]`` (any float dtype) ->
    ``y = x * exp(s) + t`` and ``s = soft_clamp(s_raw, clamp)``, both (..., C) in x's dtype.

    Under ``torch.compile`` the plain chain of operations (the compiler fuses it by itself; and
    dynamo cannot trace the Function with dynamic shapes after a graph break)."""
    if torch.compiler.is_compiling():
        c = x.shape[-1]
        s = soft_clamp(h[..., :c].to(x.dtype), clamp)
        return x * torch.exp(s) + h[..., c:].to(x.dtype), s
    return _AffineHalfStep.apply(x, h, clamp)


def _fill_padding(h: torch.Tensor, keep: torch.Tensor | None, last: torch.Tensor | None) -> torch.Tensor:
    """h: (N, T, C); padded steps (keep (N, T, 1) False) replaced by the value at the last real step."""
    if keep is None or last is None:
        return h
    idx = last.view(-1, 1, 1).expand(h.shape[0], 1, h.shape[2])
    return torch.where(keep, h, torch.gather(h, 1, idx))


class _PermuteLast(torch.autograd.Function):
    """``x[..., perm]`` whose backward is the inverse gather (``g[..., inv]``), not a scatter-add."""

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: torch.Tensor, perm: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(inv)
        return x[..., perm]  # advanced indexing: faster than index_select on the last axis

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, g: torch.Tensor) -> tuple[torch.Tensor, None, None]:
        (inv,) = ctx.saved_tensors  # type: ignore[attr-defined]
        return g[..., inv], None, None


def _permute_last(x: torch.Tensor, perm: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
    """x: (..., S) -> x[..., perm]; ``inv`` is ``argsort(perm)``."""
    return _PermuteLast.apply(x, perm, inv)


def _replicate_pad_time(x: torch.Tensor, left: int, right: int) -> torch.Tensor:
    """x: (N, T, C) -> (N, left + T + right, C), the first / last step repeated (one copy)."""
    n, _, c = x.shape
    return torch.cat([x[:, :1].expand(n, left, c), x, x[:, -1:].expand(n, right, c)], dim=1)


def _span(kernel: int, dilation: int) -> tuple[int, int]:
    """(left, right) steps of 'same' padding for a kernel of ``kernel`` taps ``dilation`` apart."""
    span = (kernel - 1) * dilation + 1
    left = (span - 1) // 2
    return left, span - 1 - left


def direct_conv1d(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, dilation: int) -> torch.Tensor:
    """'same' replicate-padded Conv1d on time-major tensors: x (N, T, C), weight (O, C, k) -> (N, T, O).

    The same function as ``nn.Conv1d(C, O, k, dilation=d, padding="same", padding_mode="replicate")``
    on ``x.transpose(1, 2)``. A kernel of width 1 is a matmul over the channels (``F.linear``);
    a wider one a 2-d convolution over a ``(N, C, 1, T)`` view in channels-last memory order,
    i.e. on the time-major array itself, so no transposed copy is made in either direction
    (oneDNN's channels-last kernels are also the faster ones for these shapes:
    ``benchmarks/bench_mvt_flow.py``).
    """
    k = weight.shape[-1]
    if k == 1:
        return torch.nn.functional.linear(x, weight[:, :, 0], bias)
    left, right = _span(k, dilation)
    if torch.is_autocast_enabled(x.device.type):  # pad the (smaller) low-precision copy
        x = x.to(torch.get_autocast_dtype(x.device.type))
    xp = _replicate_pad_time(x, left, right)
    y = torch.nn.functional.conv2d(xp.transpose(1, 2).unsqueeze(2), weight.unsqueeze(2), bias, dilation=(1, dilation))
    return y.squeeze(2).transpose(1, 2)


def fft_conv1d(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, dilation: int, block: int,
               weight_f: torch.Tensor | None = None) -> torch.Tensor:
    """``direct_conv1d`` computed by overlap-save FFTs of length ``block``: x (N, T, C) -> (N, T, O).

    weight: (O, C, k); the same numbers as the direct convolution up to float rounding. The
    channel mixing becomes one batched complex matmul per frequency bin, which needs ~4-6x fewer
    multiply-adds than the direct convolution for k = 13, d = 2. The transforms run along
    contiguous rows, so the input is transposed to channel-first once (it has the fewer channels)
    and the output comes back time-major from the inverse transform's reshape.
    ``weight_f`` may pass ``fft_weight(weight, dilation, block)`` computed beforehand.
    """
    n, t, c = x.shape
    o, _, k = weight.shape
    left, right = _span(k, dilation)
    span = left + right + 1
    step = block - (span - 1)
    if step < 1:
        raise ValueError(f"FFT block {block} is shorter than the kernel span {span}")
    n_frames = -(-t // step)
    xc = x.transpose(1, 2)  # (N, C, T)
    xp = torch.nn.functional.pad(xc, (left, right), mode="replicate")
    xp = torch.nn.functional.pad(xp, (0, n_frames * step + span - 1 - xp.shape[-1]))
    frames = xp.unfold(-1, block, step)  # (N, C, frames, block)
    xf = torch.fft.rfft(frames, n=block)  # (N, C, frames, F)
    if weight_f is None:
        weight_f = fft_weight(weight, dilation, block)
    n_freq = xf.shape[-1]
    # complex channel mixing as one real batched matmul on interleaved (re, im) pairs
    xm = torch.view_as_real(xf.permute(3, 0, 2, 1).contiguous()).reshape(n_freq, n * n_frames, 2 * c)
    ym = torch.matmul(xm, weight_f)  # (F, N * frames, 2 * O)
    yf = torch.view_as_complex(ym.reshape(n_freq, n, n_frames, o, 2)).permute(1, 2, 3, 0)  # (N, frames, O, F)
    y = torch.fft.irfft(yf, n=block)[..., :step]  # (N, frames, O, step)
    y = y.transpose(2, 3).reshape(n, n_frames * step, o)[:, :t]
    return y if bias is None else y + bias


def fft_weight(weight: torch.Tensor, dilation: int, block: int) -> torch.Tensor:
    """(F, 2C, 2O) real matrix of the kernel's conjugated spectrum (correlation, not convolution).

    Rows / columns interleave (re, im): ``[xr, xi] @ [[wr, wi], [-wi, wr]] = [xr wr - xi wi,
    xr wi + xi wr]``, the complex product ``x * w`` on real GEMMs.
    """
    o, c, k = weight.shape
    span = (k - 1) * dilation + 1
    dilated = weight.new_zeros(o, c, span)
    dilated[:, :, ::dilation] = weight
    wf = torch.fft.rfft(dilated, n=block).conj().permute(2, 1, 0)  # (F, C, O) complex
    wr, wi = wf.real, wf.imag
    top = torch.stack([wr, wi], dim=-1)  # input re -> (out re, out im)
    bottom = torch.stack([-wi, wr], dim=-1)  # input im -> (out re, out im)
    return torch.stack([top, bottom], dim=2).reshape(wf.shape[0], 2 * c, 2 * o)


class _Conv(nn.Conv1d):
    """The parameters of a Conv1d (``weight`` (O, C, k), ``bias`` (O,)) applied to time-major input.

    forward: x (N, T, C) -> (N, T, O), 'same' length with replicate padding (``direct_conv1d``).
    ``fft_block`` (set by ``MVTFlow.set_fft``) switches kernels wider than 1 to ``fft_conv1d``
    (fp32 only: not under autocast on the input's device, not for bf16 / fp16 input). In
    inference (no grad) the weight spectrum is cached until the weight changes, and so, under
    autocast, is the weight's low-precision copy (autocast would cast it again at every call:
    2.6 M parameters per scored batch for the paper network).
    """

    def __init__(self, c_in: int, c_out: int, kernel: int, dilation: int) -> None:
        super().__init__(c_in, c_out, kernel, dilation=dilation)
        self.fft_block: int | None = None
        self._cache: tuple[tuple[object, ...], torch.Tensor] | None = None
        self._low_cache: tuple[tuple[object, ...], torch.Tensor, torch.Tensor | None] | None = None

    def _low_precision(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(weight, bias) in ``dtype``, cached until either changes (in place or replaced)."""
        b = self.bias
        key = (self.weight.data_ptr(), self.weight._version, None if b is None else (b.data_ptr(), b._version), dtype)
        if self._low_cache is None or self._low_cache[0] != key:
            self._low_cache = (key, self.weight.detach().to(dtype), None if b is None else b.detach().to(dtype))
        return self._low_cache[1], self._low_cache[2]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = int(self.dilation[0])
        device = x.device.type
        if (torch.is_autocast_enabled(device) and self.weight.dtype == torch.float32 and not torch.is_grad_enabled()
                and not torch.compiler.is_compiling()):  # autocast casts fp32 weights only
            return direct_conv1d(x, *self._low_precision(torch.get_autocast_dtype(device)), d)
        if (self.fft_block is None or self.kernel_size[0] == 1 or x.dtype in (torch.bfloat16, torch.float16)
                or torch.is_autocast_enabled(device)):
            return direct_conv1d(x, self.weight, self.bias, d)
        if torch.is_grad_enabled():
            self._cache = None
            return fft_conv1d(x, self.weight, self.bias, d, self.fft_block)
        key = (self.weight.data_ptr(), self.weight._version, self.fft_block, self.weight.dtype)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, fft_weight(self.weight, d, self.fft_block))
        return fft_conv1d(x, self.weight, self.bias, d, self.fft_block, weight_f=self._cache[1])


class Subnet(nn.Module):
    """The internal network ``g``: (N, T, c_in) -> (N, T, 2 c_out), ``[s_raw, t]`` (s not yet clamped;
    in the convolutions' dtype, i.e. bf16 under bf16 autocast: ``affine_half_step`` reads it as is).

    Args:
        c_in: input channels (the half that conditions).
        c_out: channels of the half to transform.
        hidden: hidden channels (``S * r``).
        kernels: kernel sizes (k1, k2, k3); k2 is used by every hidden layer.
        dilations: dilations (d1, d2, d3).
        n_hidden_layers: number of hidden hidden->hidden convolutions.
    """

    def __init__(
        self,
        c_in: int,
        c_out: int,
        hidden: int,
        kernels: tuple[int, int, int],
        dilations: tuple[int, int, int],
        n_hidden_layers: int,
    ) -> None:
        super().__init__()
        self.c_out = c_out
        layers: list[nn.Conv1d] = [_Conv(c_in, hidden, kernels[0], dilations[0])]
        layers += [_Conv(hidden, hidden, kernels[1], dilations[1]) for _ in range(n_hidden_layers)]
        layers.append(_Conv(hidden, 2 * c_out, kernels[2], dilations[2]))
        self.convs = nn.ModuleList(layers)
        # Start every block at the identity map (s = t = 0): stable first steps of training.
        nn.init.zeros_(layers[-1].weight)
        nn.init.zeros_(layers[-1].bias)  # type: ignore[arg-type]

    def forward(
        self, h: torch.Tensor, keep: torch.Tensor | None = None, last: torch.Tensor | None = None
    ) -> torch.Tensor:
        n_layers = len(self.convs)
        for i, conv in enumerate(self.convs):
            if conv.kernel_size[0] > 1:  # type: ignore[index]
                h = _fill_padding(h, keep, last)
            h = conv(h)
            if i < n_layers - 1:
                h = torch.relu(h)
        return h


class CouplingBlock(nn.Module):
    """One permutation + two affine half-steps on (N, T, S) time-major tensors."""

    perm: torch.Tensor
    inv_perm: torch.Tensor

    def __init__(
        self,
        n_signals: int,
        perm: torch.Tensor,
        *,
        scale: int,
        kernels: tuple[int, int, int],
        dilations: tuple[int, int, int],
        n_hidden_layers: int,
        clamp: float,
    ) -> None:
        super().__init__()
        self.n1 = n_signals // 2
        self.n2 = n_signals - self.n1
        self.clamp = float(clamp)
        self.register_buffer("perm", perm.clone())
        self.register_buffer("inv_perm", torch.argsort(perm))
        hidden = n_signals * scale
        self.g1 = Subnet(self.n1, self.n2, hidden, kernels, dilations, n_hidden_layers)
        self.g2 = Subnet(self.n2, self.n1, hidden, kernels, dilations, n_hidden_layers)

    def forward(
        self, x: torch.Tensor, keep: torch.Tensor | None = None, last: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """x: (N, T, S) -> y (N, T, S), s2 (N, T, n1), s1 (N, T, n2) (log-scales of y1 and y2)."""
        x = _permute_last(x, self.perm, self.inv_perm)
        x1, x2 = x.split([self.n1, self.n2], dim=-1)
        y2, s1 = affine_half_step(x2, self.g1(x1, keep, last), self.clamp)
        y1, s2 = affine_half_step(x1, self.g2(y2, keep, last), self.clamp)
        return torch.cat([y1, y2], dim=-1), s2, s1

    def inverse(self, y: torch.Tensor, keep: torch.Tensor | None = None, last: torch.Tensor | None = None) -> torch.Tensor:
        """Exact inverse of ``forward``: y (N, T, S) -> x (N, T, S)."""
        y1, y2 = y.split([self.n1, self.n2], dim=-1)
        s2, t2 = self.g2(y2, keep, last).to(y.dtype).split([self.n1, self.n1], dim=-1)
        x1 = (y1 - t2) * torch.exp(-soft_clamp(s2, self.clamp))
        s1, t1 = self.g1(x1, keep, last).to(y.dtype).split([self.n2, self.n2], dim=-1)
        x2 = (y2 - t1) * torch.exp(-soft_clamp(s1, self.clamp))
        return _permute_last(torch.cat([x1, x2], dim=-1), self.inv_perm, self.perm)


class MVTFlow(nn.Module):
    """The normalizing flow ``z = f(x)`` for multivariate time series.

    Args:
        n_signals: number of signals S (>= 2; odd is fine).
        n_blocks: coupling blocks (paper: 4).
        scale: hidden channels = ``scale * n_signals`` (paper: r = 2).
        kernels: kernel sizes of the first / hidden / last convolution (paper: 13, 1, 1).
        dilations: dilations of the first / hidden / last convolution (paper: 2, 1, 1).
        n_hidden_layers: hidden convolutions between first and last (paper: 1; reference code: 0).
        clamp: soft-clamp bound alpha of the log-scales (1.2).
        perm_seed: seed of the fixed random permutations (part of the model, saved as buffers).
    """

    def __init__(
        self,
        n_signals: int,
        *,
        n_blocks: int = 4,
        scale: int = 2,
        kernels: tuple[int, int, int] = (13, 1, 1),
        dilations: tuple[int, int, int] = (2, 1, 1),
        n_hidden_layers: int = 1,
        clamp: float = 1.2,
        perm_seed: int = 0,
    ) -> None:
        super().__init__()
        if n_signals < 2:
            raise ValueError(f"MVT-Flow needs at least 2 signals, got {n_signals}")
        gen = torch.Generator().manual_seed(int(perm_seed))
        self.n_signals = int(n_signals)
        self.blocks = nn.ModuleList(
            CouplingBlock(
                n_signals,
                torch.randperm(n_signals, generator=gen),
                scale=scale,
                kernels=tuple(kernels),  # type: ignore[arg-type]
                dilations=tuple(dilations),  # type: ignore[arg-type]
                n_hidden_layers=n_hidden_layers,
                clamp=clamp,
            )
            for _ in range(n_blocks)
        )

    #: Steps (cycles x steps per cycle) per sub-batch of gradient-free ``nll_steps``: 8 cycles of
    #: 1,100 steps. ``python benchmarks/bench_mvt_flow.py --sub-batches`` on the 2-core Zen 4 EPYC,
    #: paper network, 32 cycles: 46.3 ms per cycle in sub-batches of 8 against 58.2 ms at once and
    #: 53.5 ms one at a time in fp32 (4: 44.9, 2: 45.9), 24.7 / 27.5 / 35.5 ms in bf16 (8 the best).
    infer_chunk_steps: int = 8800

    def set_fft(self, block: int | None) -> MVTFlow:
        """Evaluate wide convolutions by FFTs of length ``block`` (None = direct); returns self."""
        for m in self.modules():
            if isinstance(m, _Conv):
                m.fft_block = block
                m._cache = None
        return self

    @staticmethod
    def _padding_info(mask: torch.Tensor | None, n_steps: int) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """(keep (N, T, 1) bool, last (N,) index of the last real step) or (None, None) when unpadded."""
        if mask is None or bool(mask.all()):
            return None, None
        lengths = mask.sum(dim=1).clamp(min=1)
        keep = (torch.arange(n_steps, device=mask.device)[None, :] < lengths[:, None]).unsqueeze(2)
        return keep, lengths - 1

    def forward(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (N, T, S), mask: (N, T) bool or None -> z (N, T, S), log_jac (N, T, S).

        ``log_jac[n, t, j]`` is the sum over blocks of the log-scale applied to the element that
        ends up as ``z[n, t, j]``; ``log_jac.sum()`` over real steps is ``log|det dz/dx|``.
        Cycles are treated as contiguous real steps followed by padding (``mask`` is a prefix).
        """
        keep, last = self._padding_info(mask, x.shape[1])
        h = x
        log_jac = torch.zeros_like(h)
        for block in self.blocks:
            h, s_first, s_second = block(h, keep, last)
            log_jac = _permute_last(log_jac, block.perm, block.inv_perm) + torch.cat([s_first, s_second], dim=-1)  # type: ignore[arg-type]
        return h, log_jac

    def nll_steps(self, x: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Per-step negative log-likelihood (without the constant): (N, T), 0 on padding.

        ``0.5 * sum_j z[t, j]**2 - sum_j log_jac[t, j]``; the same numbers as ``forward`` but
        without tracking which latent element each log-scale belongs to (cheaper). Without
        gradients on a CPU (and not under ``torch.compile``), a batch of more than
        ``infer_chunk_steps`` steps (cycles x steps) is evaluated in sub-batches of at most that
        many (at least one cycle each): the cycles are independent, and smaller working sets are
        faster there (``benchmarks/bench_mvt_flow.py``).
        """
        return self.in_sub_batches(self._nll_steps, x, mask)

    def in_sub_batches(self, fn: Callable[[torch.Tensor, torch.Tensor | None], torch.Tensor], x: torch.Tensor,
                       mask: torch.Tensor | None = None) -> torch.Tensor:
        """``fn(x, mask)`` -> (N, ...), evaluated in ``nll_steps``'s sub-batches where it uses them
        (no gradients, a CPU, not under ``torch.compile``, more than ``infer_chunk_steps`` steps)."""
        n, t = x.shape[0], x.shape[1]
        per = max(1, self.infer_chunk_steps // max(1, t))
        if torch.is_grad_enabled() or x.device.type != "cpu" or n <= per or torch.compiler.is_compiling():
            return fn(x, mask)
        return torch.cat([fn(x[i : i + per], None if mask is None else mask[i : i + per]) for i in range(0, n, per)])

    def _nll_steps(self, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        keep, last = self._padding_info(mask, x.shape[1])
        h = x
        log_det = x.new_zeros(x.shape[0], x.shape[1])
        for block in self.blocks:
            h, s_first, s_second = block(h, keep, last)
            log_det = log_det + s_first.sum(dim=-1) + s_second.sum(dim=-1)
        nll = 0.5 * h.square().sum(dim=-1) - log_det
        if mask is not None:
            nll = nll * mask.to(nll.dtype)
        return nll

    def inverse(self, z: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """z: (N, T, S) -> x: (N, T, S), the exact inverse of ``forward`` on real steps."""
        keep, last = self._padding_info(mask, z.shape[1])
        h = z
        for block in reversed(self.blocks):
            h = block.inverse(h, keep, last)  # type: ignore[operator]
        return h


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def expected_parameters(
    n_signals: int,
    *,
    n_blocks: int = 4,
    scale: int = 2,
    kernels: tuple[int, int, int] = (13, 1, 1),
    n_hidden_layers: int = 1,
) -> int:
    """Closed-form parameter count of ``MVTFlow`` (weights + biases of every convolution)."""
    hidden = n_signals * scale
    n1, n2 = n_signals // 2, n_signals - n_signals // 2
    k1, k2, k3 = kernels

    def subnet(c_in: int, c_out: int) -> int:
        first = c_in * hidden * k1 + hidden
        middle = n_hidden_layers * (hidden * hidden * k2 + hidden)
        last = hidden * 2 * c_out * k3 + 2 * c_out
        return first + middle + last

    return n_blocks * (subnet(n1, n2) + subnet(n2, n1))
