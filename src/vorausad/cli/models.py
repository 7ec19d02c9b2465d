"""``vorausad benchmark | demo | train | score | evaluate``: models on data files."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import click
from rich.table import Table

from vorausad.cli._common import FORMAT_CHOICE, FiniteFloatRange, console, err_console, progress, read_results, user_errors
from vorausad.errors import ConfigError, DataError
from vorausad.models.params import COMPILE_MODES, PRESET_NAMES

PRESET_CHOICE = click.Choice(list(PRESET_NAMES))
FORMAT_OPTION = click.option("--format", "fmt", type=FORMAT_CHOICE, default="auto", show_default=True, help="Layout of --data.")
THREADS_OPTION = click.option("--threads", type=click.IntRange(min=1), default=None, help="torch CPU threads.")
DEVICE_OPTION = click.option(
    "--device", default=None,
    help="auto, cpu, cuda, cuda:N or mps for the torch detectors (default: each model's own, auto = a GPU if there is one).",
)
SIGNALS_OPTION = click.option("--signals", default=None, help="Signal group or names (default: all machine signals).")
COMPILE_OPTION = click.option(
    "--compile", "compile_mode", type=click.Choice(COMPILE_MODES), default=None,
    help="Run the torch detectors' loss and scores through torch.compile in this mode (default: each model's own, off).",
)


def _set_threads(threads: int | None) -> None:
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


def _parse_params(pairs: tuple[str, ...]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; values are JSON where they parse (numbers, lists, null), else strings."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--param expects KEY=VALUE, got '{pair}'")
        key, value = pair.split("=", 1)
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def _loader(data: str | None, fmt: str, signals: str | None, scale: float, seed: int) -> tuple[Any, dict[str, Any]]:
    """(divider -> Dataset, data info) for a file or the simulated default dataset."""
    from vorausad.data.summary import load_any

    info: dict[str, Any] = {}
    if data is None:
        try:
            from vorausad.simulate import default_dataset
        except ImportError:
            raise ConfigError("the simulator is not available in this installation; pass --data FILE") from None
        try:
            from vorausad.simulate import default_path

            cached = default_path(scale=scale, hz=100, seed=seed).is_file()
        except ImportError:
            cached = False
        if cached:
            path = default_dataset(scale=scale, hz=100, seed=seed)
        else:
            path = _simulate(default_dataset, scale, seed)
        info.update({"simulated": True, "scale": scale, "sim_seed": seed})
    else:
        path = Path(data)
        info["simulated"] = False
    info["path"] = str(path)
    # what the data is, for --resume: its content (not its name) and how it is read
    from vorausad.data.files import file_fingerprint
    from vorausad.data.summary import detect_format

    info["fingerprint"] = file_fingerprint(path)
    info["format"] = detect_format(path) if fmt == "auto" else fmt
    info["signals"] = signals
    options: dict[str, Any] = {}
    if signals is not None:
        options["signals"] = signals

    def load(divider: int) -> Any:
        with console.status(f"loading {path} (frequency divider {divider})", spinner="dots"):
            return load_any(path, fmt=fmt, frequency_divider=divider, **options)

    return load, info


def _simulate(default_dataset: Any, scale: float, seed: int) -> Path:
    """Generate the simulated default dataset with a progress bar over cycles.

    One process at a time generates a cache file (``output_lock``); the temp file of a
    generation that was killed is removed first.
    """
    from vorausad._io import FolderLock, output_lock, remove_stale_temps

    lock: FolderLock | None = None
    try:
        from vorausad.simulate import default_path

        target = default_path(scale=scale, hz=100, seed=seed)
    except ImportError:  # a simulator without a cache layout (tests replace it): nothing to lock
        target = None
    if target is not None:
        lock = output_lock(target, what="vorausad generation of the simulated dataset")
        remove_stale_temps(target)
    try:
        with progress() as bar:
            task = bar.add_task(f"simulated dataset (scale {scale:g}): cycles", total=None)

            def on_cycle(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            return Path(default_dataset(scale=scale, hz=100, seed=seed, progress=on_cycle))
    finally:
        if lock is not None:
            lock.release()


class _RichProgress:
    """Benchmark callbacks drawing two rich bars: runs (methods x seeds) and epochs."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar
        self.runs = bar.add_task("runs", total=None)
        self.epochs: Any = None
        self.current = ""

    def run_started(self, method: str, seed: int | None, index: int, total: int, epochs: int | None) -> None:
        self.current = method if seed is None else f"{method} seed {seed}"
        self.bar.update(self.runs, total=total, completed=index, description=f"runs ({self.current})")
        if self.epochs is not None:
            self.bar.remove_task(self.epochs)
            self.epochs = None
        if epochs:
            self.epochs = self.bar.add_task(f"  {method} epochs", total=epochs)

    def epoch(self, done: int, total: int, info: dict[str, float]) -> None:
        if self.epochs is not None:
            loss = f" loss {info['loss']:.4g}" if "loss" in info else ""
            self.bar.update(self.epochs, completed=done, total=total, description=f"  epochs{loss}")

    def run_finished(self, record: Any) -> None:
        self.bar.advance(self.runs)
        self.bar.console.print(
            f"{self.current}: mean AUROC {100 * record.auroc.mean:.1f} %, train {record.train_seconds:.1f} s, "
            f"{record.infer_ms_per_cycle:.2f} ms/cycle"
        )

    def run_failed(self, method: str, seed: int | None, error: Exception) -> None:
        self.bar.advance(self.runs)
        self.bar.console.print(f"{self.current} failed: {error}")


def _print_results(results: Any, title: str) -> None:
    if not console.is_terminal:  # logs / CI: the fixed-width plain table never wraps
        click.echo(f"{title}\n{results.to_text()}")
        return
    header, rows = results.table()
    table = Table(title=title)
    for i, col in enumerate(header):
        table.add_column(col, justify="left" if i == 0 else "right")
    for r in rows:
        table.add_row(*r, end_section=r[0] == rows[-4][0] if len(rows) >= 4 else False)
    console.print(table)
    for line in results._notes():
        console.print(line)


#: How the data is read, which a resumed run must share with the saved one (results.json ``data``
#: key -> what it is called in the refusal).
_DATA_READING = {"format": "data format", "signals": "--signals"}


def check_same_data(previous: dict[str, Any], current: dict[str, Any], folder: Path) -> None:
    """``ConfigError`` naming the first thing about the data that differs from the run saved in ``folder``.

    The data is identified by its content (``data.files.file_fingerprint``), not by its name:
    the same bytes under another path (a copy, the simulated file passed with ``--data``) are
    the same data, another file at the same path is not. How it is read (format, ``--signals``)
    must be the same too. A folder written before fingerprints were recorded is checked by its
    path, as before, with a warning that its content cannot be checked.
    """
    was, now = previous.get("fingerprint"), current.get("fingerprint")
    if isinstance(was, dict) and isinstance(now, dict):
        if (was.get("bytes"), was.get("blake2b")) != (now.get("bytes"), now.get("blake2b")):
            raise ConfigError(
                f"cannot resume {folder}: the content of the data file differs from the saved run's "
                f"({was.get('bytes')} bytes, digest {str(was.get('blake2b'))[:12]} then; {now.get('bytes')} bytes, "
                f"digest {str(now.get('blake2b'))[:12]} now): the file was changed or replaced; start a new --out"
            )
    else:
        click.echo(f"warning: {folder}/results.json records no fingerprint of its data (an older vorausad wrote it); "
                   "only its path is checked", err=True)
        if previous.get("path") not in (None, current.get("path")):
            raise ConfigError(f"cannot resume: {folder} was run on {previous.get('path')}, not {current.get('path')}")
    for key, label in _DATA_READING.items():
        if key in previous and previous.get(key) != current.get(key):
            raise ConfigError(f"cannot resume {folder}: {label} was {previous.get(key)!r}, now {current.get(key)!r}")


def _run_benchmark(data: str | None, fmt: str, methods: str, seeds: int | None, preset: str, out: str | None,
                   threads: int | None, scale: float | None, signals: str | None, sim_seed: int,
                   resume: bool = False, rerun: str | None = None, device: str | None = None,
                   compile_mode: str | None = None) -> None:
    """``vorausad benchmark``: checks, the folder lock, then the runs (saved after each)."""
    from vorausad._io import FolderLock, check_writable
    from vorausad.benchmark.single import compile_params, device_params
    from vorausad.models.registry import get_detector_class

    names = resolve_methods_checked(methods)
    classes = {n: get_detector_class(n) for n in names}
    overrides = {n: {**device_params(cls, device, strict=False), **compile_params(cls, compile_mode)} for n, cls in classes.items()}
    started = time.strftime("%Y%m%d-%H%M%S")
    folder = Path(out) if out else Path("results") / f"{preset}-{started}"
    if rerun is not None and not resume:
        raise ConfigError("--rerun works with --resume: it redoes methods of a saved run")
    if resume and out is None:
        raise ConfigError("--resume needs --out, the folder of the run to continue")
    check_writable(folder, kind="folder")  # before any loading or training
    existed = folder.exists()
    lock = FolderLock(folder, what="vorausad benchmark").acquire()
    try:
        _benchmark_locked(data, fmt, names, seeds, preset, folder, threads, scale, signals, sim_seed, resume, rerun, overrides)
    finally:
        lock.release()
        if not existed:
            try:
                folder.rmdir()  # only when empty: a failed fresh run leaves no folder behind
            except OSError:
                pass


def resolve_methods_checked(methods: str) -> list[str]:
    """``resolve_methods``, refusing an empty result."""
    from vorausad.benchmark import resolve_methods

    names = resolve_methods(methods)
    if not names:
        raise ConfigError("no detector is available")
    return names


def _benchmark_locked(data: str | None, fmt: str, names: list[str], seeds: int | None, preset: str, folder: Path,
                      threads: int | None, scale: float | None, signals: str | None, sim_seed: int,
                      resume: bool, rerun: str | None, overrides: dict[str, dict[str, Any]]) -> None:
    from vorausad.benchmark import SIMULATED_SCALE, resolve_methods, run_benchmark

    _set_threads(threads)
    previous = None
    checkpoints = folder / "checkpoints"
    if not resume and any(checkpoints.glob("*.pt")):
        raise ConfigError(f"{checkpoints} holds the training state of an unfinished run: continue it with --resume, or delete the folder")
    again = resolve_methods(rerun) if rerun is not None else None
    stray = sorted(set(again or []) - set(names))
    if stray:
        raise ConfigError(f"--rerun names {', '.join(stray)}, which is not among the methods of this run (--methods)")
    saved = folder / "results.json"
    if resume:
        previous = read_results(saved) if saved.is_file() else None
    elif saved.is_file():
        raise ConfigError(f"{folder} holds the results of an earlier benchmark: continue it with --resume "
                          "(--rerun METHODS redoes some), or choose another --out; nothing was overwritten")
    load, info = _loader(data, fmt, signals, SIMULATED_SCALE[preset] if scale is None else scale, sim_seed)
    if previous is not None:
        check_same_data(previous.data, info, folder)
    with progress() as bar:
        outcome = run_benchmark(load, names, preset=preset, n_seeds=seeds, progress=_RichProgress(bar), data_info=info,  # type: ignore[arg-type]
                                resume=previous, on_record=lambda res: res.save(folder), checkpoint_dir=checkpoints,
                                rerun=again, overrides=overrides, scores_path=folder / "scores.parquet")
    if checkpoints.is_dir() and not any(checkpoints.iterdir()):
        checkpoints.rmdir()
    results = outcome.results
    if results.runs:
        _print_results(results, f"AUROC % per category ({preset} preset)")
        paths = results.save(folder)
        console.print(f"wrote {', '.join(str(p) for p in paths.values())}")
    if outcome.failures:  # each was shown as it happened; one error line sums them up
        parts = [f"{f.method}{'' if f.seed is None else f' seed {f.seed}'}: {f.error}" for f in outcome.failures]
        click.echo(f"error: {len(parts)} run(s) failed: {'; '.join(' '.join(p.split()) for p in parts)}", err=True)
        raise SystemExit(2)


_benchmark_options = [
    click.option("--data", type=click.Path(dir_okay=False), default=None, help="Data file; default: the simulated dataset."),
    FORMAT_OPTION,
    click.option("--methods", default="all", show_default=True, help="Comma-separated detector names, or 'all'."),
    click.option("--seeds", type=click.IntRange(min=1), default=None, help="Runs per seeded method (default: quick 1, paper 9, fast 3)."),
    click.option("--out", type=click.Path(file_okay=False), default=None, help="Results folder (default results/<preset>-<time>)."),
    THREADS_OPTION,
    click.option("--scale", type=FiniteFloatRange(min=0.0, min_open=True, max=100.0), default=None,
                 help="Scale of the simulated dataset (default: quick 0.1, paper and fast 1.0; at most 100)."),
    SIGNALS_OPTION,
    click.option("--sim-seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the simulated dataset."),
]


def _with_options(options: list[Any]) -> Any:
    def deco(func: Any) -> Any:
        for opt in reversed(options):
            func = opt(func)
        return func

    return deco


@click.command("benchmark")
@_with_options(_benchmark_options)
@click.option("--preset", type=PRESET_CHOICE, default="quick", show_default=True,
              help="paper = the paper's settings; fast = the paper's with a cheaper MVT-Flow; quick = small settings for laptops / CI.")
@click.option("--resume", is_flag=True,
              help="Continue the run saved in --out: keep its finished runs, do only the missing ones.")
@click.option("--rerun", default=None, metavar="METHODS",
              help="With --resume: drop the saved runs of these methods (comma-separated) and do them again.")
@DEVICE_OPTION
@COMPILE_OPTION
@user_errors
def benchmark(data: str | None, fmt: str, methods: str, seeds: int | None, out: str | None, threads: int | None,
              scale: float | None, signals: str | None, sim_seed: int, preset: str, resume: bool,
              rerun: str | None, device: str | None, compile_mode: str | None) -> None:
    """Train and evaluate methods x seeds; print the paper-style AUROC table and write CSV/JSON/Markdown.

    Results are saved after every finished run, and MVT-Flow / CAE / LSTM-VAE / GANF save their training
    state after every epoch (OUT/checkpoints), so a long benchmark can be stopped at any time and
    continued with --resume, mid-training included.
    """
    _run_benchmark(data, fmt, methods, seeds, preset, out, threads, scale, signals, sim_seed, resume, rerun, device, compile_mode)


@click.command("demo")
@click.option("--methods", default="all", show_default=True, help="Comma-separated detector names, or 'all'.")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="Results folder.")
@user_errors
def demo(methods: str, out: str | None) -> None:
    """``vorausad benchmark --preset quick`` on the simulated default dataset."""
    _run_benchmark(None, "auto", methods, None, "quick", out, None, None, None, 0)


@click.command("train")
@click.option("--data", required=True, type=click.Path(dir_okay=False), help="Training file (its train split is used).")
@click.option("--method", required=True, help="Detector name (mvt-flow, 1nn, pca, cae, lstm-vae, ganf, hmm).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Model folder to write.")
@click.option("--preset", type=PRESET_CHOICE, default="paper", show_default=True, help="Hyperparameter preset.")
@click.option("--param", "params", multiple=True, help="Override a hyperparameter: KEY=VALUE (JSON value); repeatable.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=None, help="Seed (seeded methods), 0 to 2**32 - 1.")
@FORMAT_OPTION
@SIGNALS_OPTION
@THREADS_OPTION
@DEVICE_OPTION
@click.option("--checkpoint", type=click.Path(dir_okay=False), default=None,
              help="Save the training state here after every epoch; run the same command again to continue "
                   "an interrupted training (mvt-flow, cae, lstm-vae, ganf).")
@user_errors
def train(data: str, method: str, out: str, preset: str, params: tuple[str, ...], seed: int | None, fmt: str,
          signals: str | None, threads: int | None, device: str | None, checkpoint: str | None) -> None:
    """Train METHOD on the normal training cycles of a file and save the model folder."""
    from vorausad.benchmark.single import build_detector, device_params, save_model
    from vorausad.models.base import check_save_target
    from vorausad.models.registry import get_detector_class

    check_save_target(out)  # before the training, not after it
    if checkpoint is not None:
        from vorausad._io import check_writable

        check_writable(checkpoint)
    _set_threads(threads)
    overrides = _parse_params(params)
    if seed is not None:
        overrides["seed"] = seed
    overrides.update(device_params(get_detector_class(method), device))
    det, divider = build_detector(method, preset=preset, params=overrides)
    fit_kwargs: dict[str, Any] = {}
    if checkpoint is not None:
        if not getattr(det, "supports_checkpoint", False):
            raise ConfigError(f"{method} has no resumable training; --checkpoint works with mvt-flow, cae, lstm-vae and ganf")
        fit_kwargs["checkpoint"] = checkpoint
    load, info = _loader(data, fmt, signals, 1.0, 0)
    ds = load(divider)
    start = time.perf_counter()
    import inspect

    with progress() as bar:
        if "progress" in inspect.signature(det.fit).parameters:
            task = bar.add_task(f"training {method}", total=getattr(det, "epochs", None))

            def cb(done: int, total: int, info_: dict[str, float]) -> None:
                bar.update(task, completed=done, total=total)

            det.fit(ds.train, progress=cb, **fit_kwargs)  # type: ignore[call-arg]
        else:
            bar.add_task(f"training {method}", total=None)
            det.fit(ds.train, **fit_kwargs)
    seconds = time.perf_counter() - start + float(getattr(det, "resumed_seconds_", 0.0))
    path = save_model(det, out, ds.scaler, {**info, "frequency_divider": divider, "train_seconds": seconds,
                                             "n_train": len(ds.train), "preset": preset})
    console.print(f"trained {method} on {len(ds.train)} cycles in {seconds:.1f} s -> {path}")


def _load_for_model(model: str, data: str, fmt: str, signals: str | None) -> tuple[Any, Any]:
    from vorausad.benchmark.single import load_model, prepare_for_model

    det, scaler, trained_on = load_model(model)
    divider = int(trained_on.get("frequency_divider", 1))
    if signals is None:
        signals = ",".join(det.signal_names_)
    load, _ = _loader(data, fmt, signals, 1.0, 0)
    ds = load(divider)
    if scaler is None:
        err_console.print("note: the model folder has no scaler.json; using the data file's own standardisation")
    return det, prepare_for_model(det, ds, scaler)


@click.command("score")
@click.option("--model", required=True, type=click.Path(file_okay=False), help="Model folder from `vorausad train`.")
@click.option("--data", required=True, type=click.Path(dir_okay=False), help="File to score (both splits).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="CSV of per-cycle scores.")
@FORMAT_OPTION
@THREADS_OPTION
@DEVICE_OPTION
@COMPILE_OPTION
@user_errors
def score(model: str, data: str, out: str, fmt: str, threads: int | None, device: str | None, compile_mode: str | None) -> None:
    """Score every cycle of a file with a saved model; write sample, split, labels and score as CSV."""
    import numpy as np

    from vorausad._io import check_writable
    from vorausad.benchmark.single import score_rows, set_compile, set_device, write_scores

    check_writable(out)  # before loading and scoring
    _set_threads(threads)
    det, ds = _load_for_model(model, data, fmt, None)
    set_device(det, device)
    set_compile(det, compile_mode)
    with console.status(f"scoring {len(ds.train) + len(ds.test)} cycles", spinner="dots"):
        rows = score_rows(det, ds)
    bad = [r for r in rows if not np.isfinite(r["score"])]
    path = write_scores(rows, out)
    if bad:
        raise DataError(f"{len(bad)} of {len(rows)} scores are NaN or infinite (first: cycle {bad[0]['sample']}); wrote {path}")
    console.print(f"wrote {len(rows)} scores -> {path}")


@click.command("evaluate")
@click.option("--scores", "scores_file", type=click.Path(dir_okay=False), default=None, help="Scores CSV from `vorausad score`.")
@click.option("--model", type=click.Path(file_okay=False), default=None, help="Model folder (with --data).")
@click.option("--data", type=click.Path(dir_okay=False), default=None, help="File whose test split is evaluated (with --model).")
@FORMAT_OPTION
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@user_errors
def evaluate(scores_file: str | None, model: str | None, data: str | None, fmt: str, as_json: bool) -> None:
    """Per-category AUROC (each category vs all test normals) and their unweighted mean."""
    from vorausad.benchmark.single import evaluate_scores, read_scores
    from vorausad.evaluate import category_label, row_order

    if (scores_file is None) == (model is None):
        raise ConfigError("give either --scores FILE or --model DIR with --data FILE")
    if scores_file is not None:
        sc, anomaly, category, sample, names = read_scores(scores_file)
    else:
        if data is None:
            raise ConfigError("--model needs --data FILE")
        det, ds = _load_for_model(model, data, fmt, None)  # type: ignore[arg-type]
        t = ds.test
        sc, anomaly, category, sample, names = det.score(t), t.anomaly, t.category, t.sample_id, dict(t.category_names)
    res = evaluate_scores(sc, anomaly, category, sample, names)
    if as_json:
        click.echo(json.dumps(res.to_json(), indent=2))
        return
    table = Table(title=f"AUROC per category ({res.n_normal} test normals)")
    for col in ("Category", "anomalies", "AUROC %"):
        table.add_column(col, justify="left" if col == "Category" else "right")
    for cat in row_order(res.auroc):
        table.add_row(category_label(cat, names), str(res.n_anomalous[cat]), f"{100 * res.auroc[cat]:.1f}")
    table.add_row("Mean", str(sum(res.n_anomalous.values())), f"{100 * res.mean:.1f}", end_section=True)
    console.print(table)
    for cat, why in sorted(res.skipped.items()):
        console.print(f"skipped {category_label(cat, names)}: {why}")


COMMANDS = (benchmark, demo, train, score, evaluate)
