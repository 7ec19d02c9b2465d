"""Run methods x seeds on a dataset and collect ``Results`` (the paper's Table "results").

Conventions the runner relies on (every detector follows them; the full list is in the
docstring of ``vorausad.models.base``):

- ``cls.presets[preset]`` (``"quick"`` / ``"paper"`` / ``"fast"``, which falls back to
  ``"paper"``: ``models.params.preset_setting``) is a ``models.params.Preset``: constructor
  arguments and the data rate (``frequency_divider``; the data is loaded once per divider).
- Detectors with a ``seed`` parameter run ``n_seeds`` times with ``seed = default + i``
  (MVT-Flow: 177, 178, ...); ``deterministic = True`` detectors run once (std 0).
- ``fit(train, progress=...)`` gets the per-epoch callback when its signature has it.

The test split is only ever scored: no choice of any kind is made on it. Inference time is the
wall time of ``score`` on the whole test split (the detector's own batching) per cycle.
"""

from __future__ import annotations

import inspect
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from vorausad import schema
from vorausad.data.episodes import Dataset, Episodes
from vorausad.errors import ConfigError, VorausadError
from vorausad.evaluate.auroc import per_category_auroc
from vorausad.evaluate.results import Results, RunRecord, same_params
from vorausad.models.base import RUNTIME_PARAMS, Detector
from vorausad.models.params import PRESET_NAMES, preset_setting
from vorausad.models.registry import available_detectors, get_detector_class

PRESETS = PRESET_NAMES
#: Seeds per seeded method when --seeds is not given (paper: 9 runs).
DEFAULT_SEEDS = {"quick": 1, "paper": 9, "fast": 3}
#: Simulated dataset scale per preset (fraction of the real dataset's cycle counts).
SIMULATED_SCALE = {"quick": 0.1, "paper": 1.0, "fast": 1.0}

DataLoader = Callable[[int], Dataset]


class BenchmarkProgress:
    """Callbacks of a benchmark run; the default does nothing (the CLI draws rich bars)."""

    def run_started(self, method: str, seed: int | None, index: int, total: int, epochs: int | None) -> None:
        """Run ``index`` (0-based) of ``total`` starts; ``epochs`` if the method has epochs."""

    def epoch(self, done: int, total: int, info: dict[str, float]) -> None:
        """An epoch of the current run finished."""

    def run_finished(self, record: RunRecord) -> None:
        """The current run was trained, scored and evaluated."""

    def run_failed(self, method: str, seed: int | None, error: VorausadError) -> None:
        """The current run stopped with a user-facing error (the benchmark goes on)."""


@dataclass(frozen=True)
class Failure:
    method: str
    seed: int | None
    error: str


@dataclass
class BenchmarkOutcome:
    results: Results
    failures: list[Failure] = field(default_factory=list)


def resolve_methods(spec: str | list[str] | None) -> list[str]:
    """``"all"`` / None -> every available detector; else a comma-separated list of names."""
    if spec is None or spec == "all" or spec == ["all"]:
        return available_detectors()
    names = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    if not names:
        raise ConfigError("no methods given")
    for n in names:
        get_detector_class(n)  # raises ConfigError with close matches
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"method(s) listed twice: {', '.join(dup)}")
    return names


def _what_counts(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` without those that choose only where a model runs (``RUNTIME_PARAMS``)."""
    return {k: v for k, v in params.items() if k not in RUNTIME_PARAMS}


def method_plan(name: str, preset: str) -> tuple[type[Detector], dict[str, Any], int]:
    """(class, constructor kwargs, frequency divider) of method ``name`` under ``preset``."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset '{preset}' (choose {', '.join(PRESETS)})")
    cls = get_detector_class(name)
    setting = preset_setting(name, cls.presets, preset)
    return cls, dict(setting.params), setting.frequency_divider


def seeds_for(cls: type[Detector], kwargs: dict[str, Any], n_seeds: int) -> list[int | None]:
    """Seed values of a method: None once for deterministic methods, else default + i."""
    if getattr(cls, "deterministic", False) or "seed" not in cls.param_names():
        return [None]
    base = kwargs.get("seed")
    if base is None:
        default = inspect.signature(cls).parameters["seed"].default
        base = 0 if default is inspect.Parameter.empty else default
    return [int(base) + i for i in range(n_seeds)]


def downsample(episodes: Episodes, divider: int) -> Episodes:
    """Every ``divider``-th step of each cycle (from its start): hz / divider."""
    if divider == 1:
        return episodes
    x = np.ascontiguousarray(episodes.x[:, ::divider])
    mask = np.ascontiguousarray(episodes.mask[:, ::divider])
    return replace(episodes, x=x, mask=mask, hz=episodes.hz / divider)


def in_memory_loader(dataset: Dataset) -> DataLoader:
    """A loader for an already loaded dataset (dividers by striding its cycles)."""

    def load(divider: int) -> Dataset:
        if divider == 1:
            return dataset
        return replace(dataset, train=downsample(dataset.train, divider), test=downsample(dataset.test, divider))

    return load


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s, as ``lscpu`` prints it), or what ``platform``
    knows elsewhere: printed beside every timing, since the machines' CPUs differ."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment() -> dict[str, Any]:
    """Versions, CPU, threads: what the timings depend on."""
    import sklearn
    import torch

    from vorausad import __version__
    from vorausad.models._torch import bf16_fast

    return {
        "vorausad": __version__,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "scikit-learn": sklearn.__version__,
        "device": "cpu",
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "bf16_fast": bf16_fast(),
        "platform": platform.platform(),
    }


def _expected_categories(test: Episodes) -> list[int]:
    normal_ids = set(int(c) for c in np.unique(test.category[~test.anomaly]))
    if test.category_names:
        return sorted(c for c in test.category_names if c not in normal_ids and c != schema.NORMAL_CATEGORY)
    return sorted(int(c) for c in np.unique(test.category[test.anomaly]))


def evaluate_detector(detector: Any, test: Episodes) -> tuple[np.ndarray, Any, float]:
    """(scores, CategoryAUROC, inference ms per cycle) of a fitted detector on ``test``."""
    start = time.perf_counter()
    scores = detector.score(test)
    ms = (time.perf_counter() - start) * 1000.0 / max(1, len(test))
    auroc = per_category_auroc(scores, test.anomaly, test.category, expected=_expected_categories(test), sample_id=test.sample_id)
    return scores, auroc, ms


def run_benchmark(
    load: DataLoader | Dataset,
    methods: list[str],
    *,
    preset: str = "quick",
    n_seeds: int | None = None,
    progress: BenchmarkProgress | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    data_info: dict[str, Any] | None = None,
    resume: Results | None = None,
    on_record: Callable[[Results], object] | None = None,
    checkpoint_dir: str | os.PathLike[str] | None = None,
    rerun: list[str] | None = None,
    scores_path: str | os.PathLike[str] | None = None,
) -> BenchmarkOutcome:
    """Train and evaluate every method (x seeds) and collect the results.

    Args:
        load: ``divider -> Dataset`` (called once per distinct frequency divider) or a Dataset.
        methods: registry names, in column order.
        preset: "quick" or "paper" (each detector's ``presets`` entry).
        n_seeds: runs per seeded method (default: 1 for quick, 9 for paper).
        progress: callbacks for progress display.
        overrides: per-method constructor kwargs applied on top of the preset.
        data_info: what the data is (path, scale, ...), stored in the results.
        resume: results of an earlier, interrupted run of the same benchmark: its runs are kept
            and every (method, seed) it already holds with the same parameters is skipped.
        on_record: called with the results so far after every finished run (e.g. to save them,
            so that a long benchmark can be interrupted and resumed).
        checkpoint_dir: where detectors with resumable training (``supports_checkpoint``)
            keep ``<method>-seed<k>.pt`` while they train; a run stopped mid-training continues
            from its last finished epoch when the benchmark is started again (``resume``).
            The reported training time then includes the time before the interruption.
        rerun: methods whose runs in ``resume`` are dropped and done again (e.g. after a
            change to the method); each must be one of ``methods``.
        scores_path: where every run's per-cycle test scores are kept (parquet, rewritten
            atomically after every run, before ``on_record``; ``single.CYCLE_SCORE_COLUMNS``); an
            existing file keeps the rows of the runs ``resume`` keeps, the others are dropped.
    """
    loader = in_memory_loader(load) if isinstance(load, Dataset) else load
    n_seeds = DEFAULT_SEEDS.get(preset, 1) if n_seeds is None else int(n_seeds)
    if n_seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {n_seeds}")
    progress = progress or BenchmarkProgress()
    plans = []
    for name in methods:
        cls, kwargs, divider = method_plan(name, preset)
        kwargs.update((overrides or {}).get(name, {}))
        unknown = sorted(set(kwargs) - set(cls.param_names()))
        if unknown:
            raise ConfigError(f"{name}: unknown parameter(s) {', '.join(unknown)}")
        plans.append((name, cls, kwargs, divider, seeds_for(cls, kwargs, n_seeds)))
    total = sum(len(p[4]) for p in plans)
    cache: dict[int, Dataset] = {}
    results = Results(
        config={"preset": preset, "n_seeds": n_seeds, "methods": list(methods),
                "frequency_divider": {p[0]: p[3] for p in plans}},
        environment=environment(),
        data=dict(data_info or {}),
    )
    failures: list[Failure] = []
    done: dict[tuple[str, int | None], dict[str, Any]] = {}
    if resume is not None:
        if resume.config.get("preset") != preset:
            raise ConfigError(f"cannot resume: the earlier run used preset '{resume.config.get('preset')}', not '{preset}'")
        again = set(rerun or [])
        stray = sorted(again - set(methods))
        if stray:
            raise ConfigError(f"--rerun names {', '.join(stray)}, which is not among the methods of this run")
        results.runs.extend(r for r in resume.runs if r.method not in again)
        results.category_names = dict(resume.category_names)
        results.data.update({k: v for k, v in resume.data.items() if k not in results.data})
        done = {(r.method, r.seed): r.params for r in resume.runs if r.method not in again}
        before = resume.config.get("frequency_divider") or {}
        for name, _cls, _kwargs, divider, _seeds in plans:
            kept = any(m == name for m, _ in done)
            if kept and isinstance(before, dict) and before.get(name) not in (None, divider):
                raise ConfigError(f"cannot resume: {name} ran at frequency divider {before.get(name)} before, {divider} now")
    cycle_scores = _start_cycle_scores(scores_path, {(r.method, r.seed) for r in results.runs} if resume is not None else set())
    index = 0
    for name, cls, kwargs, divider, seeds in plans:
        todo = []
        for seed in seeds:
            expect = cls(**({**kwargs, "seed": seed} if seed is not None else kwargs)).get_params()
            prior = done.get((name, seed))
            if prior is None:
                todo.append(seed)
            # a parameter added since the run: the value it ran with (``file_defaults``), else today's default
            elif same_params(_what_counts({**cls().get_params(), **cls.file_defaults, **prior}), _what_counts(expect)):
                index += 1
            else:
                raise ConfigError(f"cannot resume: {name}{'' if seed is None else f' seed {seed}'} ran with other parameters before")
        seeds = todo
        if not seeds:
            continue
        if divider not in cache:
            cache[divider] = loader(divider)
        data = cache[divider]
        file_hz = float(data.train.hz) * divider
        if resume is not None and isinstance(resume.data.get("hz"), (int, float)) and abs(resume.data["hz"] - file_hz) > 1e-6 * file_hz:
            raise ConfigError(f"cannot resume: the data's sample rate is {file_hz:g} Hz, the saved runs' {resume.data['hz']:g} Hz")
        if resume is not None and isinstance(resume.data.get("n_signals"), int) and resume.data["n_signals"] != data.train.n_signals:
            raise ConfigError(f"cannot resume: the data has {data.train.n_signals} signals, the saved runs had {resume.data['n_signals']}")
        results.data.setdefault("hz", file_hz)
        if not results.category_names:
            results.category_names = dict(data.test.category_names)
            results.data.setdefault("source", data.source)
            results.data.setdefault("n_train", len(data.train))
            results.data.setdefault("n_test", len(data.test))
            results.data.setdefault("n_signals", data.train.n_signals)
        fit_has_progress = "progress" in inspect.signature(cls.fit).parameters
        for seed in seeds:
            params = dict(kwargs)
            if seed is not None:
                params["seed"] = seed
            det = cls(**params)
            progress.run_started(name, seed, index, total, params.get("epochs", getattr(det, "epochs", None)))
            index += 1
            try:
                start = time.perf_counter()
                fit_kwargs: dict[str, Any] = {"progress": progress.epoch} if fit_has_progress else {}
                if checkpoint_dir is not None and getattr(cls, "supports_checkpoint", False):
                    fit_kwargs["checkpoint"] = Path(checkpoint_dir) / f"{name}-seed{seed}.pt"
                det.fit(data.train, **fit_kwargs)
                train_s = time.perf_counter() - start + float(getattr(det, "resumed_seconds_", 0.0))
                scores, auroc, ms = evaluate_detector(det, data.test)
            except VorausadError as exc:
                failures.append(Failure(name, seed, str(exc)))
                progress.run_failed(name, seed, exc)
                continue
            history = {k: [float(v) if math.isfinite(v) else None for v in vals] for k, vals in dict(getattr(det, "history_", None) or {}).items() if len(vals)}
            record = RunRecord(name, seed, auroc, train_seconds=train_s, infer_ms_per_cycle=ms, params=det.get_params(), history=history)
            results.runs.append(record)
            if scores_path is not None:
                cycle_scores = _add_cycle_scores(scores_path, cycle_scores, name, seed, data.test, scores)
            progress.run_finished(record)
            if on_record is not None:
                on_record(results)
    if failures:
        results.config["failures"] = [f.__dict__ for f in failures]
    return BenchmarkOutcome(results=results, failures=failures)


def _start_cycle_scores(path: str | os.PathLike[str] | None, keep: set[tuple[str, int | None]]) -> Any:
    """The per-cycle scores table to extend: the kept runs' rows of an existing file, or None."""
    from vorausad.benchmark.single import keep_cycle_scores, read_cycle_scores, write_cycle_scores

    if path is None or not Path(path).is_file():
        return None
    table = keep_cycle_scores(read_cycle_scores(path), keep)
    write_cycle_scores(table, path)  # the dropped runs' rows go at once, not only after the next run
    return table


def _add_cycle_scores(path: str | os.PathLike[str], table: Any, method: str, seed: int | None, test: Episodes,
                      scores: np.ndarray) -> Any:
    """``table`` with one run's test scores appended, written to ``path``."""
    import pyarrow as pa

    from vorausad.benchmark.single import cycle_score_table, write_cycle_scores

    new = cycle_score_table(method, seed, test, scores)
    table = new if table is None else pa.concat_tables([table, new])
    write_cycle_scores(table, path)
    return table
