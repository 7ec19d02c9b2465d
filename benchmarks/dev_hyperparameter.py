"""One hyperparameter of one method at several values, on a development set.

    python benchmarks/dev_hyperparameter.py --method cae --param batch_size --values 32,8 [--preset paper] [--seed 1] [--scale 0.3] [--threads 2]

For every value: the method under ``--preset`` with that value set, fitted on the simulated
development set of ``--seed`` (never 0, the benchmark's data) and scored on its test split;
printed: the mean AUROC and the AUROC per category (the paper's protocol), the wall time, and for
the torch detectors the mean training loss of the first and last epoch and of every tenth, with
the median score of the training normals and of the test normals (whether the model fits the
normals it trained on better than the unseen ones). Values are parsed as int, then float, then
``none`` / ``true`` / ``false``, else kept as text. Choices made from its output are choices on
the development set, and say so (docs/experiments/). Parameters that take a tuple cannot be set
here. A value that only the data refuses (found in ``fit``) gets its ``error:`` line and the
other values still run; the exit code is then 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np
import torch
from _devset import development_set, option_problem

from vorausad.benchmark.runner import downsample, evaluate_detector, method_plan
from vorausad.errors import VorausadError
from vorausad.models._torch import resolve_device


def parse_value(text: str) -> Any:
    """'8' -> 8, '0.5' -> 0.5, 'none' -> None, 'true' / 'false' -> bool, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"none": None, "true": True, "false": False}.get(text.lower(), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", required=True)
    parser.add_argument("--param", required=True)
    parser.add_argument("--values", required=True, help="comma-separated values of --param")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (not 0)")
    parser.add_argument("--scale", type=float, default=0.3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    problem = option_problem(args.seed, args.scale)
    values = [parse_value(v.strip()) for v in args.values.split(",") if v.strip()]
    if problem is None and not values:
        problem = "--values names no value"
    if problem is None and args.threads < 1:
        problem = f"--threads must be >= 1, got {args.threads}"
    try:
        if problem is None:
            cls, kwargs, divider = method_plan(args.method, args.preset)
            if args.param not in cls.param_names():
                problem = f"{args.method} has no parameter {args.param!r} (it has {', '.join(sorted(cls.param_names()))})"
            else:
                detectors = [cls(**{**kwargs, args.param: v}) for v in values]  # every value checked before any training
                if "device" in cls.param_names():  # and every device, before anything is simulated
                    for detector in detectors:
                        resolve_device(str(detector.get_params()["device"]))
    except VorausadError as exc:
        problem = str(exc)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        data = development_set(args.seed, args.scale)
    except (VorausadError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    train, test = downsample(data.train, divider), downsample(data.test, divider)
    print(f"{args.method}, preset {args.preset}, frequency divider {divider}, {len(train)} training / {len(test)} test cycles")
    failed = False
    for value, detector in zip(values, detectors):
        start = time.perf_counter()
        try:
            detector.fit(train)
            scores, result, _ = evaluate_detector(detector, test)  # the benchmark's scoring and protocol
        except VorausadError as exc:  # a limit that only the data shows: say so, go on with the next value
            print(f"error: {args.param}={value!r}: {exc}", file=sys.stderr, flush=True)
            failed = True
            continue
        seconds = time.perf_counter() - start
        per = "  ".join(f"{c}: {100 * v:.1f}" for c, v in sorted(result.auroc.items()))
        print(f"{args.param}={value!r}: mean {100 * result.mean:.1f}  ({seconds:.0f} s)  {per}", flush=True)
        losses = getattr(detector, "history_", {}).get("loss", [])
        if losses:
            marks = sorted({0, len(losses) - 1, *range(9, len(losses), 10)})
            train_median = float(np.median(detector.score(train)))
            normal_median = float(np.median(scores[~test.anomaly]))
            print("  loss by epoch: " + ", ".join(f"{i + 1}: {losses[i]:.4g}" for i in marks)
                  + f"; median score: training normals {train_median:.4g}, test normals {normal_median:.4g}", flush=True)
    return 2 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
