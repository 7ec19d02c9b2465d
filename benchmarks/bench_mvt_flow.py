"""MVT-Flow speed on this machine: inference ms per cycle and training time, direct vs FFT path.

One 11 s cycle at 100 Hz with 130 signals (1100 steps). Variants are timed interleaved
(A B A B ...) so that load from other processes hits every variant alike; every ratio is
against the fp32 direct-convolution baseline measured in the same run.

    .venv/bin/python benchmarks/bench_mvt_flow.py                 # paper network, 2 threads
    .venv/bin/python benchmarks/bench_mvt_flow.py --threads 1 --hidden 0 --repeats 5

Training: seconds per optimiser step of a batch of 32 cycles (forward, backward, Adam),
extrapolated to the paper preset (948 training cycles = 30 batches per epoch, 70 epochs).
bf16 autocast is included only where ``_torch.bf16_fast()`` says the CPU has bf16 units.
``--compile`` adds inference through ``torch.compile`` (the warm-up call compiles).

Hardware ceilings, measured in the same run (``--ceilings``, on by default): (a) the flow's own
kernels, a matmul of its 1x1 convolutions' shape (B*T x 2S x 2S) and its first, wide
convolution (S/2 -> 2S channels, kernel 13, dilation 2), and (b) the machine's practical peak, a
4096 x 4096 matmul, each in fp32 and (where fast) bf16. The flow's FLOPs are counted by
``torch.utils.flop_counter.FlopCounterMode`` (forward; a training step counts forward and
backward), and its achieved GFLOP/s is printed as a share of (a) and (b). CPU: ``lscpu``'s model
name is printed with the numbers.
"""

from __future__ import annotations

import argparse
import copy
import platform
import statistics
import subprocess
import time
from collections.abc import Callable

import torch
from torch.utils.flop_counter import FlopCounterMode

from vorausad.models import _torch
from vorausad.models.mvt_flow.detector import FFT_BLOCK
from vorausad.models.mvt_flow.network import MVTFlow, count_parameters

PAPER_TRAIN_CYCLES = 948
PAPER_EPOCHS = 70


def build(hidden: int, seed: int = 0) -> MVTFlow:
    torch.manual_seed(seed)
    flow = MVTFlow(130, n_hidden_layers=hidden)
    with torch.no_grad():
        for p in flow.parameters():  # away from the identity start so every op does real work
            p.normal_(0.0, 0.01)
    return flow


def interleaved(fns: dict[str, Callable[[], None]], repeats: int) -> dict[str, float]:
    """Median seconds of each function, timed in rounds A B C, A B C, ... after one warm-up each."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in times.items()}


def cpu_name() -> str:
    """The CPU's model name (``lscpu``), or what ``platform`` knows."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    for line in out.splitlines():
        if line.lower().startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def count_flops(fn: Callable[[], None]) -> int:
    """FLOPs torch's counter sees while ``fn`` runs (matmuls and convolutions)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def ceilings(steps: int, signals: int, batch: int, repeats: int, bf16: bool) -> dict[str, float]:
    """GFLOP/s of the flow's kernel shapes and of a large square matmul (fp32, bf16 where fast)."""
    hidden = 2 * signals
    half = signals // 2
    a = torch.randn(batch * steps, hidden)
    w = torch.randn(hidden, hidden)
    xc = torch.randn(batch, half, steps)
    conv = torch.nn.Conv1d(half, hidden, 13, dilation=2, padding=12).requires_grad_(False)
    big = torch.randn(4096, 4096)
    jobs: dict[str, tuple[Callable[[], object], float]] = {
        "flow matmul fp32": (lambda: a @ w, 2.0 * a.shape[0] * hidden * hidden),
        "flow conv fp32": (lambda: conv(xc), 2.0 * batch * steps * half * hidden * 13),
        "4096^2 matmul fp32": (lambda: big @ big, 2.0 * 4096**3),
    }
    if bf16:
        ab, wb, bigb = a.bfloat16(), w.bfloat16(), big.bfloat16()
        convb = copy.deepcopy(conv).bfloat16()
        xcb = xc.bfloat16()
        jobs["flow matmul bf16"] = (lambda: ab @ wb, jobs["flow matmul fp32"][1])
        jobs["flow conv bf16"] = (lambda: convb(xcb), jobs["flow conv fp32"][1])
        jobs["4096^2 matmul bf16"] = (lambda: bigb @ bigb, jobs["4096^2 matmul fp32"][1])
    times = interleaved({k: (lambda f=f: (f(), None)[1]) for k, (f, _) in jobs.items()}, max(3, repeats))
    return {k: jobs[k][1] / times[k] / 1e9 for k in jobs}


def share(name: str, gflops: float, ceil: dict[str, float], precision: str) -> str:
    """``name``'s achieved GFLOP/s with its share of the kernel ceiling (a) and of the peak (b)."""
    kernel = max(ceil.get(f"flow matmul {precision}", 0.0), ceil.get(f"flow conv {precision}", 0.0))
    peak = ceil.get(f"4096^2 matmul {precision}", 0.0)
    if not kernel or not peak:
        return f"{name}: {gflops:7.1f} GFLOP/s"
    return f"{name}: {gflops:7.1f} GFLOP/s = {100 * gflops / kernel:5.1f} % of its kernels' ceiling (a), {100 * gflops / peak:5.1f} % of the peak (b)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2 = this machine's cores)")
    ap.add_argument("--hidden", type=int, default=1, help="hidden layers per subnetwork (1 = paper, 0 = reference code)")
    ap.add_argument("--steps", type=int, default=1100, help="time steps per cycle (11 s at 100 Hz)")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds per measurement (median)")
    ap.add_argument("--no-train", action="store_true", help="skip the training measurement")
    ap.add_argument("--no-ceilings", action="store_true", help="skip the hardware-ceiling measurements")
    ap.add_argument("--compile", action="store_true", help="also time inference through torch.compile (inductor; needs a C++ compiler, compiling takes a minute)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"CPU: {cpu_name()}")
    ceil: dict[str, float] = {}
    if not args.no_ceilings:
        ceil = ceilings(args.steps, 130, 32, args.repeats, _torch.bf16_fast())
        for name, value in ceil.items():
            print(f"ceiling {name:<20} {value:8.1f} GFLOP/s")
    achieved: list[str] = []

    flow = build(args.hidden)
    flows: dict[int | None, MVTFlow] = {}  # one copy per convolution path (keeps each FFT weight cache)
    variants: dict[str, tuple[int | None, bool]] = {"fp32 direct": (None, False), f"fp32 fft{FFT_BLOCK}": (FFT_BLOCK, False)}
    if _torch.bf16_fast():
        variants["bf16 direct"] = (None, True)
    compiled: dict[str, tuple[int | None, bool]] = {}
    if args.compile:
        compiled = {f"{name} compiled": v for name, v in variants.items() if "direct" in name}
    print(f"MVT-Flow, 130 signals x {args.steps} steps, {count_parameters(flow):,} parameters "
          f"(n_hidden_layers={args.hidden}), torch {torch.__version__}, {args.threads} thread(s), bf16_fast={_torch.bf16_fast()}")

    # -- inference ------------------------------------------------------------------------------
    for batch in (1, 32):
        x = torch.randn(batch, args.steps, 130)

        def infer(block: int | None, bf16: bool, x: torch.Tensor = x, compile_: bool = False) -> Callable[[], None]:
            net = flows.setdefault(block, copy.deepcopy(flow).set_fft(block))
            step = torch.compile(net.nll_steps) if compile_ else net.nll_steps

            def run() -> None:
                with torch.no_grad(), _torch.autocast(bf16):
                    step(x)

            return run

        fns = {k: infer(*v) for k, v in variants.items()}
        fns.update({k: infer(*v, compile_=True) for k, v in compiled.items()})
        res = interleaved(fns, args.repeats)
        base = res["fp32 direct"]
        flops = count_flops(fns["fp32 direct"])
        for name, sec in res.items():
            print(f"inference batch {batch:>2}  {name:<12} {1000 * sec / batch:8.1f} ms/cycle   x{base / sec:4.2f} vs fp32 direct")
            if name.endswith("direct"):
                achieved.append(share(f"inference batch {batch:>2} {name}", flops / sec / 1e9, ceil, name.split()[0]))

    if args.no_train:
        for line in achieved:
            print(line)
        return
    # -- training -------------------------------------------------------------------------------
    x = torch.randn(32, args.steps, 130)
    mask = torch.ones(32, args.steps, dtype=torch.bool)
    opt = torch.optim.Adam(flow.parameters(), lr=1e-6)

    def train(block: int | None, bf16: bool) -> Callable[[], None]:
        def run() -> None:
            flow.set_fft(block)
            with _torch.autocast(bf16):
                nll = flow.nll_steps(x, mask)
            loss = nll.float().sum() / (mask.sum() * 130)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return run

    fns = {k: train(*v) for k, v in variants.items()}
    res = interleaved(fns, max(1, args.repeats - 1))
    base = res["fp32 direct"]
    flops = count_flops(fns["fp32 direct"])
    for name, sec in res.items():
        if "direct" in name:
            achieved.append(share(f"training step {name}", flops / sec / 1e9, ceil, name.split()[0]))
    batches = -(-PAPER_TRAIN_CYCLES // 32)
    for name, sec in res.items():
        epoch = sec * batches
        print(f"training step (32 cycles) {name:<12} {sec:6.2f} s   epoch of {PAPER_TRAIN_CYCLES} ~ {epoch / 60:5.1f} min"
              f"   {PAPER_EPOCHS} epochs ~ {epoch * PAPER_EPOCHS / 3600:5.2f} h   x{base / sec:4.2f} vs fp32 direct")
    for line in achieved:
        print(line)


if __name__ == "__main__":
    main()
