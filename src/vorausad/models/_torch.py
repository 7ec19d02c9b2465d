"""Small torch helpers shared by the neural detectors: seeding, threads, tensors, bf16."""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import platform
import random
from collections.abc import Callable, Iterator

import numpy as np
import torch

from vorausad.data.episodes import Episodes


def seed_everything(seed: int) -> torch.Generator:
    """Seed python, numpy and torch; returns a torch Generator seeded with ``seed``."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    gen = torch.Generator()
    gen.manual_seed(seed)
    return gen


def deterministic_cpu() -> None:
    """Ask torch for deterministic kernels (CPU runs are then repeatable for a seed)."""
    torch.use_deterministic_algorithms(True, warn_only=True)


def as_tensors(episodes: Episodes) -> tuple[torch.Tensor, torch.Tensor]:
    """x: (N, T, S) float32 tensor, mask: (N, T) bool tensor (shared memory with numpy)."""
    return torch.from_numpy(np.ascontiguousarray(episodes.x)), torch.from_numpy(np.ascontiguousarray(episodes.mask))


def batches(n: int, batch_size: int, *, shuffle: bool, generator: torch.Generator | None = None) -> Iterator[torch.Tensor]:
    """Index tensors of ``batch_size`` (last one smaller) over ``range(n)``."""
    order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
    for start in range(0, n, batch_size):
        yield order[start : start + batch_size]


def masked_step_scores(
    episodes: Episodes, batch_size: int, step_score: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
) -> np.ndarray:
    """(N, T) float64 per-step scores, batch by batch, without gradients.

    ``step_score(x, m)`` gets x: (B, T, S) with padded steps zeroed and m: (B, T) bool, and
    returns (B, T) scores (it must zero the padded steps itself).
    """
    x_all, m_all = as_tensors(episodes)
    out = np.zeros(m_all.shape, dtype=np.float64)
    with torch.no_grad():
        for idx in batches(len(episodes), batch_size, shuffle=False):
            m = m_all[idx]
            x = x_all[idx] * m.unsqueeze(-1)
            out[idx.numpy()] = step_score(x, m).numpy()
    return out


_M_TRIM_THRESHOLD = -1  # glibc mallopt parameters (malloc.h)
_M_MMAP_MAX = -4


@functools.cache
def retain_freed_memory() -> bool:
    """Let glibc's malloc serve large blocks from its heap and keep freed memory for reuse.

    By default glibc maps every block above 32 MB (and, until its threshold adapts, above
    128 KiB) fresh from the kernel and returns it on ``free``. A training step allocates and frees
    hundreds of such arrays (MVT-Flow's fp32 activations at batch 32 are 37 MB each), so every
    step pays hundreds of thousands of page faults again: on the 2-core Zen 4 EPYC VM,
    ``benchmarks/bench_malloc.py`` counts 384,000-395,000 faults per fp32 training step of the
    paper network (635,000-708,000 with the FFT path) and 9,000-26,000 once freed memory is kept. This is the remedy
    PyTorch's CPU tuning guides reach with jemalloc or tcmalloc, done with glibc's own switches:
    ``mallopt(M_MMAP_MAX, 0)`` (no per-block mappings) and ``mallopt(M_TRIM_THRESHOLD, -1)``
    (never give the heap's top back). The process keeps its peak memory until it exits, and the
    peak grows by the heap's fragmentation (``bench_malloc.py``, same VM: fp32 training steps
    ×1.6-1.8 faster, bf16 and scoring unchanged, peak memory 2.5 against 2.0 GB).

    Process-wide and once per process; called by the torch detectors' ``fit`` and ``score``.
    ``VORAUSAD_RETAIN_MEMORY=0`` leaves malloc alone. Returns True where the switches were set
    (Linux with glibc), False elsewhere.
    """
    if os.environ.get("VORAUSAD_RETAIN_MEMORY", "1").strip() in ("0", "false", "no", ""):
        return False
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, -1))


@functools.cache
def bf16_fast() -> bool:
    """True where the CPU has native bf16 matrix units (AMX or AVX512-BF16).

    ``VORAUSAD_BF16=0`` forces False, ``=1`` forces True.
    """
    forced = os.environ.get("VORAUSAD_BF16")
    if forced is not None:
        return forced.strip() not in ("0", "false", "no", "")
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return ("amx_bf16" in flags) or ("avx512_bf16" in flags)


def autocast(enabled: bool | torch.dtype | None, device: torch.device | str = "cpu") -> contextlib.AbstractContextManager[object]:
    """Autocast on ``device`` to ``enabled`` (a dtype; ``True`` = bf16); a no-op context for None / False."""
    if enabled is None or enabled is False:
        return contextlib.nullcontext()
    dtype = torch.bfloat16 if enabled is True else enabled
    return torch.autocast(torch.device(device).type, dtype=dtype)


def resolve_device(spec: str) -> torch.device:
    """The torch device of a detector's ``device`` parameter; ``ConfigError`` if it is not here.

    ``"auto"`` = the first CUDA GPU if there is one, else Apple's MPS if available, else the CPU.
    """
    from vorausad.errors import ConfigError

    spec = spec.strip().lower()
    if spec == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        mps = getattr(torch.backends, "mps", None)
        if mps is not None and mps.is_available():
            return torch.device("mps")
        return torch.device("cpu")
    if spec == "cpu":
        return torch.device("cpu")
    if spec.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ConfigError(f"device '{spec}' is not available: this torch build or machine has no CUDA GPU (use --device cpu or auto)")
        index = int(spec.split(":", 1)[1]) if ":" in spec else 0
        if index >= torch.cuda.device_count():
            raise ConfigError(f"device '{spec}' is not available: this machine has {torch.cuda.device_count()} CUDA GPU(s)")
        return torch.device("cuda", index)
    if spec == "mps":
        mps = getattr(torch.backends, "mps", None)
        if mps is None or not mps.is_available():
            raise ConfigError("device 'mps' is not available on this machine (use --device cpu or auto)")
        return torch.device("mps")
    raise ConfigError(f"unknown device '{spec}' (choose auto, cpu, cuda, cuda:N or mps)")


def amp_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype of ``precision`` ("fp32" / "bf16" / "auto") on ``device`` (None = fp32).

    On the CPU bf16 is used only where it is fast (``bf16_fast``): elsewhere it is emulated and
    slower than fp32. On CUDA, "auto" and "bf16" take bf16 where the GPU supports it (Ampere and
    later), fp32 otherwise; on MPS fp32.
    """
    if precision == "fp32":
        return None
    if device.type == "cpu":
        return torch.bfloat16 if bf16_fast() else None
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else None
    return None


def numpy_state(module: torch.nn.Module) -> dict[str, np.ndarray]:
    """A module's state_dict as float32/int numpy arrays (for safetensors)."""
    return {k: v.detach().cpu().contiguous().numpy() for k, v in module.state_dict().items()}


def load_numpy_state(module: torch.nn.Module, arrays: dict[str, np.ndarray], prefix: str = "") -> None:
    """Load arrays written by ``numpy_state`` (keys may carry ``prefix``); strict about keys.

    A mismatch raises ``ValueError`` with a one-line message (torch's own lists every tensor on
    its own line).
    """
    state = {k[len(prefix):]: torch.from_numpy(np.array(v)) for k, v in arrays.items() if k.startswith(prefix)}
    expected = module.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [k for k in expected if k in state and tuple(state[k].shape) != tuple(expected[k].shape)]
    problems = []
    if missing:
        problems.append(f"{len(missing)} missing (first: {missing[0]})")
    if unexpected:
        problems.append(f"{len(unexpected)} unexpected (first: {unexpected[0]})")
    if wrong:
        k = wrong[0]
        problems.append(
            f"{len(wrong)} of another shape (first: {k} is {tuple(state[k].shape)} in the file, {tuple(expected[k].shape)} in the model)"
        )
    if problems:
        raise ValueError("arrays " + "; ".join(problems))
    module.load_state_dict(state, strict=True)
