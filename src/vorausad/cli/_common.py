"""What every command shares: the console, progress bars, and user-error handling."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from vorausad._io import describe_os_error
from vorausad.errors import DataError, VorausadError

F = TypeVar("F", bound=Callable[..., Any])

console = Console()
err_console = Console(stderr=True)

class FiniteFloatRange(click.FloatRange):
    """``click.FloatRange`` that also refuses NaN and infinity (a range check alone lets NaN through)."""

    name = "finite float range"

    def convert(self, value: Any, param: Any, ctx: Any) -> Any:
        import math

        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return number


#: ``--format``: the layout of a data file (``vorausad.data.summary.load_any``).
FORMAT_CHOICE = click.Choice(["auto", "voraus", "generic"])


def one_line(text: object) -> str:
    """``text`` on one line (newlines and runs of spaces become one space)."""
    return " ".join(str(text).split())


def user_errors(func: F) -> F:
    """Turn ``VorausadError`` and ``OSError`` into one line ``error: ...`` on stderr and exit code 2.

    ``OSError`` covers what the system refuses (permission, a full disk, a missing folder, a
    path under a file); its line names the path. Any other exception is a bug and keeps its
    traceback.
    """

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (VorausadError, OSError) as exc:
            exit_with(exc)
        except KeyboardInterrupt:
            click.echo("error: interrupted", err=True)
            sys.exit(130)

    return wrapper  # type: ignore[return-value]


def exit_with(exc: VorausadError | OSError) -> NoReturn:
    """Print a user or OS error as one ``error:`` line (OS errors name their path) and exit with 2."""
    message = describe_os_error(exc) if isinstance(exc, OSError) else exc
    click.echo(f"error: {one_line(message)}", err=True)
    sys.exit(2)


class OneLineErrorGroup(click.Group):
    """A click group whose usage errors (bad option values, missing options) are one ``error:`` line.

    Click's own report is three lines (usage, a hint, ``Error: ...``); every failure of a
    ``vorausad`` command reads the same way instead: one line ``error: ...`` on stderr, exit
    code 2, with the command's ``--help`` named.
    """

    def main(self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # a bare group: its help, as click shows it
            click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
            sys.exit(0)
        except click.UsageError as exc:
            hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
            click.echo(f"error: {one_line(exc.format_message())}{hint}", err=True)
            sys.exit(2)
        except click.ClickException as exc:
            click.echo(f"error: {one_line(exc.format_message())}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("error: interrupted", err=True)
            sys.exit(130)
        except (VorausadError, OSError) as exc:
            exit_with(exc)
        sys.exit(rv if isinstance(rv, int) else 0)


def read_results(path: Path) -> Any:
    """The ``Results`` of a ``results.json``; ``DataError`` naming the field when it is not one.

    The file goes through ``formats.ResultsFile`` (types, finite timings, AUROC in [0, 1],
    category ids, no run twice) before it is used.
    """
    from vorausad.evaluate.results import Results
    from vorausad.formats import ResultsFile, parse

    try:
        obj = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise DataError(f"{path} is not a vorausad results file ({' '.join(str(exc).split())})") from None
    if not isinstance(obj, dict) or obj.get("format") != "vorausad-results":
        got = type(obj).__name__ if not isinstance(obj, dict) else repr(obj.get("format"))
        raise DataError(f"{path} is not a vorausad results file (its format is {got}, not 'vorausad-results')")
    parse(ResultsFile, obj, source=f"{path} is not a vorausad results file", error=DataError)
    try:
        return Results.from_json(obj)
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
