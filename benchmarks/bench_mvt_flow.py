"""MVT-Flow speed on this machine: inference ms per cycle and training time, direct vs FFT path.

One 11 s cycle at 100 Hz with 130 signals (1100 steps). Variants are timed interleaved
(A B A B ...) so that load from other processes hits every variant alike; every ratio is
against the fp32 direct-convolution baseline measured in the same run.

    .venv/bin/python benchmarks/bench_mvt_flow.py                 # paper network, 2 threads
    .venv/bin/python benchmarks/bench_mvt_flow.py --threads 1 --hidden 0 --repeats 5

Training: seconds per optimiser step of a batch of 32 cycles (forward, backward, Adam),
extrapolated to the paper preset (948 training cycles = 30 batches per epoch, 70 epochs).
bf16 autocast is included only where ``_torch.bf16_fast()`` says the CPU has bf16 units.
``chfirst`` is the baseline layout, timed in the same run: the same flow computed channel-first
(``channel_first_nll``: transposes and nn.functional.conv1d), as the network was before it
became time-major; "x.. vs chfirst" is the time-major network's speed-up over it.
``--sub-batches`` times gradient-free scoring of 32 cycles in sub-batches of 1-32 cycles (the
choice of ``MVTFlow.infer_chunk_steps``). ``--profile`` prints where one training step's time goes (kernels against the rest).
``--compile`` adds inference and training through ``torch.compile`` (inductor; the warm-up call
compiles).

Hardware ceilings, timed in the same interleaved rounds as the flow (so that both see the same
moments of a VM whose speed drifts; on unless ``--no-ceilings``): (a) the flow's own
kernels, forward (for inference, at the shapes the network runs: one cycle at batch 1, its
sub-batch of 8 cycles at batch 32) and forward + backward
(for training, at batch 32): its wide
convolution (S/2 -> 2S channels, kernel 13, dilation 2, channels-last as the network runs it)
and its 1x1 convolutions as matmuls (2S -> 2S, 2S -> S), combined by the flow's FLOP mix into
"kernels" = the speed the flow would reach if nothing but these kernels ran, each at its own
measured speed; and (b) the machine's practical peak, a 4096 x 4096 matmul; each in fp32 and
(where fast) bf16. The flow's FLOPs are counted by
``torch.utils.flop_counter.FlopCounterMode`` (forward; a training step counts forward and
backward), and its achieved GFLOP/s is printed as a share of (a) and (b). CPU: ``lscpu``'s model
name is printed with the numbers. Like the detectors' ``fit`` and ``score``, the script first
lets malloc keep freed memory (``models._torch.retain_freed_memory``; what that buys:
``benchmarks/bench_malloc.py``).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable

import torch
from torch.utils.flop_counter import FlopCounterMode

from vorausad.benchmark.runner import cpu_model as cpu_name
from vorausad.models import _torch
from vorausad.models.mvt_flow.detector import FFT_BLOCK
from vorausad.models.mvt_flow.network import MVTFlow, Subnet, count_parameters, soft_clamp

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


def count_flops(fn: Callable[[], None]) -> int:
    """FLOPs torch's counter sees while ``fn`` runs (matmuls and convolutions)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def _kernel_jobs(steps: int, signals: int, hidden_layers: int, batch: int, dtype: torch.dtype,
                 train: bool) -> dict[str, tuple[Callable[[], None], float, float]]:
    """The flow's three kernel shapes at ``batch`` cycles: name -> (run, FLOPs of one run, FLOPs of
    that kernel per cycle in the whole flow). Forward only, or (``train``) forward and backward."""
    hidden = 2 * signals
    half = signals // 2
    n_subnets = 8  # 4 blocks x 2 half-steps
    rows = batch * steps

    def linear(c_in: int, c_out: int) -> Callable[[], None]:
        a = torch.randn(batch, steps, c_in, dtype=dtype, requires_grad=train)
        w = torch.randn(c_out, c_in, dtype=dtype, requires_grad=train)
        g = torch.randn(batch, steps, c_out, dtype=dtype)

        def run() -> None:
            y = torch.nn.functional.linear(a, w)
            if train:
                y.backward(g)

        return run

    def wide() -> Callable[[], None]:  # time-major input as a channels-last (N, C, 1, T) view
        xp = torch.randn(batch, steps + 24, half, dtype=dtype, requires_grad=train)
        w = torch.randn(hidden, half, 1, 13, dtype=dtype, requires_grad=train)
        g = torch.randn(batch, steps, hidden, dtype=dtype).transpose(1, 2).unsqueeze(2)

        def run() -> None:
            y = torch.nn.functional.conv2d(xp.transpose(1, 2).unsqueeze(2), w, dilation=(1, 2))
            if train:
                y.backward(g)

        return run

    mult = 3.0 if train else 1.0
    return {
        # in training, the first half-step's wide convolution needs no input gradient (its input is data)
        "wide conv": (wide(), mult * 2.0 * rows * half * hidden * 13,
                      (mult * n_subnets - (1 if train else 0)) * 2.0 * steps * half * hidden * 13),
        "hidden 1x1": (linear(hidden, hidden), mult * 2.0 * rows * hidden * hidden,
                       mult * 2.0 * steps * hidden * hidden * hidden_layers * n_subnets),
        "output 1x1": (linear(hidden, signals), mult * 2.0 * rows * hidden * signals, mult * 2.0 * steps * hidden * signals * n_subnets),
    }


CeilingJobs = dict[str, tuple[Callable[[], None], float, float]]


def ceiling_jobs(steps: int, signals: int, hidden_layers: int, batch: int, bf16: bool,
                 train: bool) -> dict[str, CeilingJobs]:
    """The ceilings' kernels, to be timed in the same interleaved rounds as the flow: precision ->
    ``_kernel_jobs`` at ``batch`` cycles plus (b) ``"4096^2 matmul"`` (run, FLOPs, 0)."""
    out: dict[str, CeilingJobs] = {}
    for pname, dtype in [("fp32", torch.float32)] + ([("bf16", torch.bfloat16)] if bf16 else []):
        jobs = _kernel_jobs(steps, signals, hidden_layers, batch, dtype, train)
        big = torch.randn(4096, 4096, dtype=dtype)

        def square(big: torch.Tensor = big) -> None:
            big @ big

        jobs["4096^2 matmul"] = (square, 2.0 * 4096**3, 0.0)
        out[pname] = jobs
    return out


def ceilings(jobs: dict[str, CeilingJobs], times: dict[str, float], mode: str) -> dict[str, float]:
    """GFLOP/s of (a) the flow's kernels and (b) a 4096^2 matmul from the median ``times`` of
    ``jobs`` (keys ``"ceiling {mode} {kernel} {precision}"``).

    (a) per precision and mode (inference = forward, training = forward + backward): each of the
    flow's kernel shapes alone (its wide convolution in the channels-last layout the network
    uses, the fastest of those measured for it; its 1x1 convolutions as matmuls), and their
    combination ``kernels``: the flow's FLOPs divided by the time its kernels would take if each
    ran at its own measured speed -- what the flow would reach with no other work at all.
    """
    out: dict[str, float] = {}
    for pname, by_kernel in jobs.items():
        speed = {k: v[1] / times[f"ceiling {mode} {k} {pname}"] / 1e9 for k, v in by_kernel.items()}
        flow_jobs = {k: v for k, v in by_kernel.items() if v[2] > 0}
        total = sum(v[2] for v in flow_jobs.values())
        out[f"{mode} kernels {pname}"] = total / sum(v[2] / speed[k] for k, v in flow_jobs.items())
        for k in flow_jobs:
            out[f"{mode} {k} {pname}"] = speed[k]
        out[f"4096^2 matmul {pname}"] = speed["4096^2 matmul"]
    return out


def ceiling_fns(jobs: dict[str, CeilingJobs], mode: str) -> dict[str, Callable[[], None]]:
    """``jobs`` as named functions for ``interleaved``."""
    return {f"ceiling {mode} {k} {pname}": v[0] for pname, by_kernel in jobs.items() for k, v in by_kernel.items()}


def print_ceilings(ceil: dict[str, float], what: str) -> None:
    for name, value in ceil.items():
        print(f"ceiling {name:<30} {value:8.1f} GFLOP/s   (timed with the {what})")


def share(name: str, gflops: float, ceil: dict[str, float], precision: str, mode: str) -> str:
    """``name``'s achieved GFLOP/s with its share of the kernel ceiling (a) and of the peak (b)."""
    kernel = ceil.get(f"{mode} kernels {precision}", 0.0)
    peak = ceil.get(f"4096^2 matmul {precision}", 0.0)
    if not kernel or not peak:
        return f"{name}: {gflops:7.1f} GFLOP/s"
    return f"{name}: {gflops:7.1f} GFLOP/s = {100 * gflops / kernel:5.1f} % of its kernels' ceiling (a), {100 * gflops / peak:5.1f} % of the peak (b)"


def channel_first_nll(flow: MVTFlow, x: torch.Tensor) -> torch.Tensor:
    """``_channel_first_nll`` in the network's own gradient-free sub-batches (``MVTFlow.in_sub_batches``)."""
    return flow.in_sub_batches(lambda xs, _mask: _channel_first_nll(flow, xs), x)


def _channel_first_nll(flow: MVTFlow, x: torch.Tensor) -> torch.Tensor:
    """The baseline layout: the same flow computed channel-first (``(N, S, T)``, nn.functional.conv1d
    with replicate padding, a transpose in and out), as the network was implemented before its
    time-major form. x: (N, T, S), all steps real -> per-step NLL (N, T)."""
    F = torch.nn.functional

    def subnet(g: Subnet, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        dtype = h.dtype
        convs: list[torch.nn.Conv1d] = list(g.convs)  # type: ignore[arg-type]
        for i, conv in enumerate(convs):
            k, d = int(conv.weight.shape[-1]), int(conv.dilation[0])
            if k > 1:
                span = (k - 1) * d
                h = F.pad(h, (span // 2, span - span // 2), mode="replicate")
            h = F.conv1d(h, conv.weight, conv.bias, dilation=d)
            if i < len(convs) - 1:
                h = torch.relu(h)
        h = h.to(dtype)
        return h[:, : g.c_out], h[:, g.c_out :]

    h = x.transpose(1, 2)
    log_det = x.new_zeros(x.shape[0], x.shape[1])
    for b in flow.blocks:
        h = h[:, b.perm]  # type: ignore[index]
        x1, x2 = h[:, : b.n1], h[:, b.n1 :]
        s1, t1 = subnet(b.g1, x1)  # type: ignore[arg-type]
        s1 = soft_clamp(s1, b.clamp)  # type: ignore[arg-type]
        y2 = x2 * torch.exp(s1) + t1
        s2, t2 = subnet(b.g2, y2)  # type: ignore[arg-type]
        s2 = soft_clamp(s2, b.clamp)  # type: ignore[arg-type]
        y1 = x1 * torch.exp(s2) + t2
        h = torch.cat([y1, y2], dim=1)
        log_det = log_det + s1.sum(dim=1) + s2.sum(dim=1)
    return 0.5 * h.square().sum(dim=1) - log_det


_KERNEL_OPS = ("aten::convolution_backward", "aten::mkldnn_convolution", "aten::mm", "aten::addmm", "aten::bmm")


def profile_training_step(flow: MVTFlow, batch: int, steps: int, bf16: bool) -> None:
    """Print where one training step's CPU time goes: the kernels (convolutions, matmuls) and the rest."""
    from torch.profiler import ProfilerActivity, profile

    x = torch.randn(batch, steps, 130)
    mask = torch.ones(batch, steps, dtype=torch.bool)

    def step() -> None:
        with _torch.autocast(bf16):
            nll = flow.nll_steps(x, mask)
        (nll.float().sum() / (mask.sum() * 130)).backward()

    step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    rows = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in rows)
    kernels = sum(e.self_cpu_time_total for e in rows if e.key in _KERNEL_OPS)
    print(f"profile of one training step ({batch} cycles, {'bf16' if bf16 else 'fp32'}): {total / 1e6:.2f} s of CPU time, "
          f"{100 * kernels / total:.1f} % in convolutions and matmuls, {100 * (total - kernels) / total:.1f} % in the rest")
    for e in rows[:15]:
        print(f"  {e.key:<32} {e.self_cpu_time_total / 1e3:8.1f} ms  {100 * e.self_cpu_time_total / total:5.1f} %  {e.count:4d} calls")


def time_sub_batches(flow: MVTFlow, steps: int, repeats: int, bf16_too: bool) -> None:
    """Inference of 32 cycles in sub-batches of 32 / 16 / 8 / 4 / 2 cycles and one at a time, interleaved."""
    x = torch.randn(32, steps, 130)
    default = flow.infer_chunk_steps

    def run(per: int, bf16: bool) -> Callable[[], None]:
        def go() -> None:
            flow.infer_chunk_steps = per * steps
            with torch.no_grad(), _torch.autocast(bf16):
                flow.nll_steps(x)
            flow.infer_chunk_steps = default

        return go

    precisions = [False, True] if bf16_too else [False]
    fns = {f"{'bf16' if b else 'fp32'} sub-batches of {per:>2}": run(per, b) for b in precisions for per in (32, 16, 8, 4, 2, 1)}
    res = interleaved(fns, repeats)
    for name, sec in res.items():
        print(f"inference of 32 cycles, {name}: {1000 * sec / 32:7.1f} ms/cycle")
    print(f"(the network's default: {default} steps = {max(1, default // steps)} cycles of {steps} steps)")


def _vs_chfirst(name: str, res: dict[str, float]) -> str:
    """Speed-up of a time-major direct variant over the channel-first baseline of its precision."""
    base = res.get(name.replace("direct", "chfirst"))
    return f"   x{base / res[name]:4.2f} vs {name.split()[0]} chfirst" if name.endswith("direct") and base else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2 = this machine's cores)")
    ap.add_argument("--hidden", type=int, default=1, help="hidden layers per subnetwork (1 = paper, 0 = reference code)")
    ap.add_argument("--steps", type=int, default=1100, help="time steps per cycle (11 s at 100 Hz)")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds per measurement (median)")
    ap.add_argument("--no-train", action="store_true", help="skip the training measurement")
    ap.add_argument("--no-ceilings", action="store_true", help="skip the hardware-ceiling measurements")
    ap.add_argument("--sub-batches", action="store_true", help="only time inference of 32 cycles in sub-batches of 1-32 cycles (MVTFlow.infer_chunk_steps)")
    ap.add_argument("--profile", action="store_true", help="only profile one training step (bf16 where fast) and print where its time goes")
    ap.add_argument("--compile", action="store_true", help="also time inference and training through torch.compile (inductor; needs a C++ compiler, compiling takes minutes)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    retained = _torch.retain_freed_memory()  # as the detectors' fit and score do
    print(f"CPU: {cpu_name()}; malloc keeps freed memory: {retained}")
    if args.sub_batches:
        time_sub_batches(build(args.hidden), args.steps, max(3, args.repeats), _torch.bf16_fast())
        return
    if args.profile:
        profile_training_step(build(args.hidden), 32, args.steps, _torch.bf16_fast())
        return
    infer_batch = min(32, max(1, MVTFlow.infer_chunk_steps // args.steps))  # the network's own sub-batches
    # The ceilings' kernels run in the same interleaved rounds as the flow, so that both see the
    # same moments of this VM, whose speed drifts by 10-30 % within minutes.
    achieved: list[str] = []

    flow = build(args.hidden)
    flows: dict[int | None, MVTFlow] = {}  # one copy per convolution path (keeps each FFT weight cache)
    # name -> (FFT block or None, bf16, channel-first baseline layout)
    variants: dict[str, tuple[int | None, bool, bool]] = {
        "fp32 direct": (None, False, False), f"fp32 fft{FFT_BLOCK}": (FFT_BLOCK, False, False), "fp32 chfirst": (None, False, True)}
    if _torch.bf16_fast():
        variants["bf16 direct"] = (None, True, False)
        variants["bf16 chfirst"] = (None, True, True)
    compiled: dict[str, tuple[int | None, bool, bool]] = {}
    if args.compile:
        compiled = {f"{name} compiled": v for name, v in variants.items() if "direct" in name}
    print(f"MVT-Flow, 130 signals x {args.steps} steps, {count_parameters(flow):,} parameters "
          f"(n_hidden_layers={args.hidden}), torch {torch.__version__}, {args.threads} thread(s), bf16_fast={_torch.bf16_fast()}")

    # -- inference ------------------------------------------------------------------------------
    for batch in (1, 32):
        x = torch.randn(batch, args.steps, 130)

        def infer(block: int | None, bf16: bool, chfirst: bool, x: torch.Tensor = x, compile_: bool = False) -> Callable[[], None]:
            net = flows.setdefault(block, copy.deepcopy(flow).set_fft(block))
            fn: Callable[[torch.Tensor], torch.Tensor] = (lambda x: channel_first_nll(net, x)) if chfirst else net.nll_steps
            step = torch.compile(fn) if compile_ else fn

            def run() -> None:
                with torch.no_grad(), _torch.autocast(bf16):
                    step(x)

            return run

        fns = {k: infer(*v) for k, v in variants.items()}
        fns.update({k: infer(*v, compile_=True) for k, v in compiled.items()})
        # the kernels at the shapes the network runs for this batch: all of it, or its sub-batches
        kernel_batch = min(batch, infer_batch)
        infer_ceil_jobs = {} if args.no_ceilings else ceiling_jobs(args.steps, 130, args.hidden, kernel_batch, _torch.bf16_fast(), False)
        fns.update(ceiling_fns(infer_ceil_jobs, "inference"))
        res = interleaved(fns, args.repeats)
        ceil = ceilings(infer_ceil_jobs, res, "inference")
        print_ceilings(ceil, f"inference at batch {batch}, kernels at {kernel_batch} cycle(s)")
        res = {k: v for k, v in res.items() if not k.startswith("ceiling")}
        base = res["fp32 direct"]
        flops = count_flops(fns["fp32 direct"])
        for name, sec in res.items():
            print(f"inference batch {batch:>2}  {name:<12} {1000 * sec / batch:8.1f} ms/cycle   x{base / sec:4.2f} vs fp32 direct"
                  f"{_vs_chfirst(name, res)}")
            if "direct" in name:
                achieved.append(share(f"inference batch {batch:>2} {name}", flops / sec / 1e9, ceil, name.split()[0], "inference"))

    if args.no_train:
        for line in achieved:
            print(line)
        return
    # -- training -------------------------------------------------------------------------------
    x = torch.randn(32, args.steps, 130)
    mask = torch.ones(32, args.steps, dtype=torch.bool)
    opt = torch.optim.Adam(flow.parameters(), lr=1e-6)

    compiled_nll = torch.compile(flow.nll_steps) if args.compile else flow.nll_steps

    def train(block: int | None, bf16: bool, chfirst: bool, compile_: bool = False) -> Callable[[], None]:
        def run() -> None:
            flow.set_fft(block)
            with _torch.autocast(bf16):
                if chfirst:
                    nll = channel_first_nll(flow, x)
                else:
                    nll = (compiled_nll if compile_ else flow.nll_steps)(x, mask)
            loss = nll.float().sum() / (mask.sum() * 130)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return run

    fns = {k: train(*v) for k, v in variants.items()}
    fns.update({k: train(*v, compile_=True) for k, v in compiled.items()})
    train_ceil_jobs = {} if args.no_ceilings else ceiling_jobs(args.steps, 130, args.hidden, 32, _torch.bf16_fast(), True)
    fns.update(ceiling_fns(train_ceil_jobs, "training"))
    res = interleaved(fns, max(1, args.repeats - 1))
    ceil = ceilings(train_ceil_jobs, res, "training")
    print_ceilings(ceil, "training steps")
    res = {k: v for k, v in res.items() if not k.startswith("ceiling")}
    base = res["fp32 direct"]
    flops = count_flops(fns["fp32 direct"])
    for name, sec in res.items():
        if "direct" in name:
            achieved.append(share(f"training step {name}", flops / sec / 1e9, ceil, name.split()[0], "training"))
    batches = -(-PAPER_TRAIN_CYCLES // 32)
    for name, sec in res.items():
        epoch = sec * batches
        print(f"training step (32 cycles) {name:<12} {sec:6.2f} s   epoch of {PAPER_TRAIN_CYCLES} ~ {epoch / 60:5.1f} min"
              f"   {PAPER_EPOCHS} epochs ~ {epoch * PAPER_EPOCHS / 3600:5.2f} h   x{base / sec:4.2f} vs fp32 direct{_vs_chfirst(name, res)}")
    for line in achieved:
        print(line)

if __name__ == "__main__":
    main()
