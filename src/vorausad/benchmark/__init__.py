"""Benchmarks: methods x seeds on a dataset (``run_benchmark``) and single-model train / score / evaluate."""

from vorausad.benchmark.runner import (
    DEFAULT_SEEDS,
    PRESETS,
    SIMULATED_SCALE,
    BenchmarkOutcome,
    BenchmarkProgress,
    Failure,
    downsample,
    environment,
    evaluate_detector,
    in_memory_loader,
    method_plan,
    resolve_methods,
    run_benchmark,
    seeds_for,
)

__all__ = [
    "DEFAULT_SEEDS",
    "PRESETS",
    "SIMULATED_SCALE",
    "BenchmarkOutcome",
    "BenchmarkProgress",
    "Failure",
    "downsample",
    "environment",
    "evaluate_detector",
    "in_memory_loader",
    "method_plan",
    "resolve_methods",
    "run_benchmark",
    "seeds_for",
]
