"""``vorausad data ...``: inspect data files."""

from __future__ import annotations

import json

import click
from rich.table import Table

from vorausad.cli._common import FORMAT_CHOICE, console, user_errors

NAN_CHOICES = click.Choice(["error", "drop-cycle", "interpolate"])


@click.group()
def data() -> None:
    """Inspect data files (official voraus-AD layout or your own long tables)."""


@data.command("info")
@click.argument("file", type=click.Path(dir_okay=False, path_type=str))
@click.option("--format", "fmt", type=FORMAT_CHOICE, default="auto", show_default=True,
              help="File layout; auto detects the official voraus-AD layout.")
@click.option("--signals", default=None, help="Signal group (machine, mechanical, axis2, ...), names or globs, comma-separated.")
@click.option("--frequency-divider", type=click.IntRange(min=1), default=1, show_default=True, help="Keep every k-th row per cycle.")
@click.option("--nan-policy", type=NAN_CHOICES, default="error", show_default=True, help="What to do with NaN / inf in signals.")
@click.option("--min-rows", type=click.IntRange(min=1), default=16, show_default=True, help="Shortest acceptable cycle.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@user_errors
def info(file: str, fmt: str, signals: str | None, frequency_divider: int, nan_policy: str, min_rows: int, as_json: bool) -> None:
    """Cycles per split and category, signals, length statistics and sample rate of FILE."""
    from vorausad.data.summary import load_any, summarize

    options: dict[str, object] = {"frequency_divider": frequency_divider, "nan_policy": nan_policy, "min_rows": min_rows}
    if signals is not None:
        options["signals"] = signals
    with console.status(f"reading {file}", spinner="dots"):
        summary = summarize(load_any(file, fmt=fmt, **options))
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    print_summary(summary)


def print_summary(summary: dict[str, object]) -> None:
    """Rich rendering of ``data.summary.summarize``."""
    tr, te = summary["train"], summary["test"]
    assert isinstance(tr, dict) and isinstance(te, dict)
    console.print(f"[bold]{summary['source']}[/bold]")
    console.print(
        f"sample rate {summary['hz']:g} Hz, {summary['n_signals']} signals, cycles padded to {summary['padded_steps']} steps"
        f" ({summary['truncated_test_cycles']} longer test cycles truncated)"
    )
    splits = Table(title="cycles per split")
    for col in ("split", "cycles", "normal", "anomalous", "steps min", "median", "max"):
        splits.add_column(col, justify="right" if col != "split" else "left")
    for name, part in (("train", tr), ("test", te)):
        st = part["steps"]
        splits.add_row(name, str(part["cycles"]), str(part["normal"]), str(part.get("anomalous", 0)),
                       str(st["min"]), f"{st['median']:g}", str(st["max"]))
    console.print(splits)
    cats = Table(title="cycles per category")
    for col in ("id", "category", "train", "test"):
        cats.add_column(col, justify="right" if col in ("id", "train", "test") else "left")
    categories = summary["categories"]
    assert isinstance(categories, dict)
    for name, row in categories.items():
        cats.add_row(str(row["id"]), name, str(row["train"]), str(row["test"]))
    console.print(cats)
    signals = summary["signals"]
    assert isinstance(signals, list)
    shown = ", ".join(signals[:6]) + (f", ... ({len(signals) - 6} more)" if len(signals) > 6 else "")
    console.print(f"signals: {shown}")
    notes = summary.get("notes") or []
    assert isinstance(notes, list)
    for note in notes:
        console.print(f"note: {note}")
