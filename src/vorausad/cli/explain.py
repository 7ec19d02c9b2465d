"""``vorausad explain``: when and where cycles are anomalous (the logic is in ``vorausad.explain``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from vorausad.cli._common import FORMAT_CHOICE, console, err_console, user_errors
from vorausad.errors import ConfigError


def _parse_samples(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        ids = [int(p) for p in text.replace(" ", "").split(",") if p]
    except ValueError:
        raise ConfigError(f"--samples takes comma-separated cycle ids, got '{text}'") from None
    if not ids:
        raise ConfigError("--samples names no cycle")
    return ids


def _load(path: str | Path, fmt: str, signals: tuple[str, ...], divider: int, events: bool) -> Any:
    """The dataset of ``path`` with the model's signals and rate (ground-truth events where the layout has them)."""
    from vorausad.data.summary import detect_format, load_any

    kind = detect_format(path) if fmt == "auto" else fmt
    options: dict[str, Any] = {"signals": ",".join(signals), "frequency_divider": divider}
    if kind == "voraus":
        options["with_events"] = events
    with console.status(f"loading {path}", spinner="dots"):
        return load_any(path, fmt=kind, **options)


@click.command("explain")
@click.option("--model", required=True, type=click.Path(file_okay=False), help="Model folder from `vorausad train`.")
@click.option("--data", required=True, type=click.Path(dir_okay=False), help="File whose test cycles are explained.")
@click.option("--samples", default=None, help="Comma-separated cycle ids (sample column) of its test split.")
@click.option("--category", default=None, help="All test cycles of one category (name, table label or id).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder for curves.parquet, attribution.csv, figures/.")
@click.option("--events", is_flag=True, help="Also measure localisation against the file's ground-truth events (simulated files).")
@click.option("--train-data", type=click.Path(dir_okay=False), default=None,
              help="File whose training split holds the nearest normal cycles drawn (default: the model's training file).")
@click.option("--normals", type=click.Path(dir_okay=False), default=None,
              help="With --events: normal cycles the model was not fitted on, for the crossing thresholds (else peaks only).")
@click.option("--signals", "draw", default=None, help="Signals drawn in the figures (default: the 3 top-attributed).")
@click.option("--max-figures", type=click.IntRange(min=0), default=20, show_default=True, help="Figures for at most this many cycles.")
@click.option("--window", "window_s", type=click.FloatRange(min=0.0, min_open=True), default=1.0, show_default=True,
              help="Attribution window around the curve's peak, seconds.")
@click.option("--edge", "edge_s", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="Search peaks and crossings this many seconds away from each cycle's ends (MVT-Flow's gradient piles up there).")
@click.option("--smooth", "smooth_s", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="With --events: smooth the curves over this many seconds before finding peaks and crossings.")
@click.option("--format", "fmt", type=FORMAT_CHOICE, default="auto", show_default=True, help="Layout of the data files.")
@click.option("--threads", type=click.IntRange(min=1), default=None, help="torch CPU threads.")
@user_errors
def explain(model: str, data: str, samples: str | None, category: str | None, out: str, events: bool, train_data: str | None,
            normals: str | None, draw: str | None, max_figures: int, window_s: float, edge_s: float, smooth_s: float,
            fmt: str, threads: int | None) -> None:
    """Input gradient / per-step curves, attribution per signal and axis, and the paper's figure per cycle.

    Writes OUT/curves.parquet (sample, category, step, time, kind, value), OUT/attribution.csv and
    OUT/figures/<sample>.png; with --events also OUT/localisation.md / .json.
    """
    from vorausad._io import check_writable
    from vorausad.benchmark.single import load_model, prepare_for_model, set_device
    from vorausad.data.files import file_fingerprint
    from vorausad.evaluate.results import same_params
    from vorausad.explain.run import explain_to_folder, select_cycles

    check_writable(out, kind="folder")  # before loading anything
    ids = _parse_samples(samples)
    if samples is not None and category is not None:
        raise ConfigError("give --samples or --category, not both")
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    det, scaler, trained_on = load_model(model)
    set_device(det, "cpu")
    divider = int(trained_on.get("frequency_divider", 1))
    ds = prepare_for_model(det, _load(data, fmt, det.signal_names_, divider, True), scaler)  # events: the figures shade them
    cycles = select_cycles(ds.test, samples=ids, category=category)
    train = None
    source = train_data or trained_on.get("path")
    if source is not None and Path(source).is_file():
        train = ds.train if Path(source).resolve() == Path(data).resolve() else \
            prepare_for_model(det, _load(source, fmt, det.signal_names_, divider, False), scaler).train
    else:
        err_console.print(f"note: the model's training file {source} is not here; nearest neighbours from {data}'s training split")
        train = ds.train
    threshold_normals = None
    if normals is not None:
        nds = prepare_for_model(det, _load(normals, fmt, det.signal_names_, divider, False), scaler)
        same = trained_on.get("fingerprint") is not None and same_params(file_fingerprint(normals), trained_on["fingerprint"])
        threshold_normals = nds.test[~nds.test.anomaly] if same else nds.train
        if same:
            err_console.print(f"note: {normals} is the model's training file: thresholds from its test normals")
    with console.status(f"explaining {len(cycles)} cycles with {det.name}", spinner="dots"):
        summary = explain_to_folder(det, cycles, out, train=train, threshold_normals=threshold_normals, events=events,
                                    signals=None if draw is None else [s.strip() for s in draw.split(",") if s.strip()],
                                    window_s=window_s, max_figures=max_figures, edge_s=edge_s,
                                    smooth_s=smooth_s)
    if "localisation" in summary:
        click.echo(summary["localisation"])
    console.print(f"explained {len(cycles)} cycles ({', '.join(summary['kinds'])}); wrote {len(summary['files'])} files into {out}")
