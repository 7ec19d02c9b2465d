"""What ``models._torch.retain_freed_memory`` buys: MVT-Flow steps with glibc's default malloc
against malloc keeping freed memory, with the page faults each step costs.

The switch is process-wide, so the two variants run in child processes, alternately (A B A B
...): load from other processes hits both alike. Each child builds the paper network (130
signals, 1,100 steps) and times, after one warm-up call each, a training step of 32 cycles
(forward, backward) in fp32 with the direct and with the FFT convolution, in bf16 where the CPU
has bf16 units (``_torch.bf16_fast``), and gradient-free scoring of 32 cycles in fp32. Printed:
the median seconds over all rounds, the minor page faults per call, the ratio default /
retained (above 1 = keeping freed memory is faster), and each variant's peak resident memory.

    .venv/bin/python benchmarks/bench_malloc.py                 # 2 threads, 3 rounds
    .venv/bin/python benchmarks/bench_malloc.py --rounds 5 --threads 1
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {"default malloc": "0", "retained": "1"}  # name -> VORAUSAD_RETAIN_MEMORY


def child(steps: int, threads: int, calls: int) -> None:
    """Time the workloads in this process; print one JSON object {workload: [seconds, faults]}."""
    import torch

    from vorausad.models import _torch
    from vorausad.models.mvt_flow.network import MVTFlow

    retained = _torch.retain_freed_memory()
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    x = torch.randn(32, steps, 130)
    out: dict[str, object] = {"retained": retained}
    workloads = [("training fp32 direct", None, False, True), ("training fp32 fft128", 128, False, True)]
    if _torch.bf16_fast():
        workloads.append(("training bf16 direct", None, True, True))
    workloads.append(("scoring fp32 direct", None, False, False))
    for name, fft, bf16, train in workloads:
        flow = MVTFlow(130).set_fft(fft)
        with torch.no_grad():
            for p in flow.parameters():
                p.normal_(0.0, 0.01)

        def run(flow: MVTFlow = flow, bf16: bool = bf16, train: bool = train) -> None:
            with torch.set_grad_enabled(train), _torch.autocast(bf16):
                nll = flow.nll_steps(x)
            if train:
                flow.zero_grad(set_to_none=True)
                nll.float().mean().backward()

        run()
        times, faults = [], []
        for _ in range(calls):
            f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
            faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
        out[name] = [times, faults]
    out["peak RSS MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2 = this machine's cores)")
    ap.add_argument("--steps", type=int, default=1100, help="time steps per cycle (11 s at 100 Hz)")
    ap.add_argument("--rounds", type=int, default=3, help="child processes per variant, alternating")
    ap.add_argument("--calls", type=int, default=2, help="timed calls per workload in each child")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.steps, args.threads, args.calls)
        return
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_mvt_flow import cpu_name

    print(f"CPU: {cpu_name()}, {args.threads} thread(s), MVT-Flow paper network, 32 cycles x {args.steps} steps")
    results: dict[str, dict[str, list[list[float]]]] = {v: {} for v in VARIANTS}
    peaks: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        for variant, flag in VARIANTS.items():
            env = {**os.environ, "VORAUSAD_RETAIN_MEMORY": flag, "PYTHONPATH": str(ROOT / "src")}
            cmd = [sys.executable, __file__, "--child", "--steps", str(args.steps), "--threads", str(args.threads),
                   "--calls", str(args.calls)]
            res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
            if res.returncode != 0:
                sys.exit(f"error: the {variant} child failed: {res.stderr.strip().splitlines()[-1:]}")
            data = json.loads(res.stdout.strip().splitlines()[-1])
            if bool(data.pop("retained")) != (flag == "1"):
                sys.exit("error: malloc's switches could not be set here (not Linux with glibc?)")
            peaks.setdefault(variant, []).append(float(data.pop("peak RSS MB")))
            for name, (times, faults) in data.items():
                slot = results[variant].setdefault(name, [[], []])
                slot[0] += times
                slot[1] += faults
    base, kept = results["default malloc"], results["retained"]
    for name in base:
        t0, t1 = statistics.median(base[name][0]), statistics.median(kept[name][0])
        f0, f1 = statistics.median(base[name][1]), statistics.median(kept[name][1])
        print(f"{name:<22} default {t0:6.2f} s ({f0:>9,.0f} faults)   retained {t1:6.2f} s ({f1:>9,.0f} faults)"
              f"   x{t0 / t1:4.2f}")
    print(f"peak RSS of a child (all workloads): default {max(peaks['default malloc']):,.0f} MB, "
          f"retained {max(peaks['retained']):,.0f} MB")


if __name__ == "__main__":
    main()
