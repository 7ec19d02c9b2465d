"""Small torch helpers shared by the neural detectors: seeding, threads, tensors, bf16."""

from __future__ import annotations

import contextlib
import functools
import os
import random
from collections.abc import Iterator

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


def autocast(enabled: bool) -> contextlib.AbstractContextManager[object]:
    """bf16 autocast on CPU when ``enabled``; a no-op context otherwise."""
    if enabled:
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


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
