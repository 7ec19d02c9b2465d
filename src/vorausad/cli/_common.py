"""What every command shares: the console, progress bars, and user-error handling."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Any, TypeVar

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from vorausad.errors import DataError, VorausadError

F = TypeVar("F", bound=Callable[..., Any])

console = Console()
err_console = Console(stderr=True)

#: ``--format``: the layout of a data file (``vorausad.data.summary.load_any``).
FORMAT_CHOICE = click.Choice(["auto", "voraus", "generic"])


def user_errors(func: F) -> F:
    """Turn ``VorausadError`` (and a few OS errors) into one line on stderr and exit code 2."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except VorausadError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.echo("error: interrupted", err=True)
            sys.exit(130)

    return wrapper  # type: ignore[return-value]


def read_results(path: Path) -> Any:
    """The ``Results`` of a ``results.json``; ``DataError`` when it is not one."""
    from vorausad.evaluate.results import Results

    try:
        return Results.from_json(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{path} is not a vorausad results file ({exc})") from None


def one_line_warnings() -> None:
    """Show Python warnings as ``warning: <message>`` (one line, no source line) on stderr."""
    import warnings

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        click.echo(f"warning: {' '.join(str(message).split())}", err=True)

    warnings.showwarning = show


def progress() -> Progress:
    """A rich progress bar (description, bar, n/total, elapsed, remaining) on stderr."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    )
