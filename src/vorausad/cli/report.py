"""``vorausad report RESULTS_DIR``: figure and paper comparison for a benchmark run."""

from __future__ import annotations

from pathlib import Path

import click

from vorausad._io import atomic_write_text
from vorausad.cli._common import console, read_results, user_errors
from vorausad.errors import DataError


@click.command("report")
@click.argument("results_dir", type=click.Path(file_okay=False, path_type=Path))
@user_errors
def report(results_dir: Path) -> None:
    """Write time_vs_auroc.png and paper_comparison.md into RESULTS_DIR (from its results.json)."""
    from vorausad.report.figures import plot_time_vs_auroc
    from vorausad.report.paper_comparison import comparison_markdown

    path = results_dir / "results.json"
    if not path.is_file():
        raise DataError(f"{results_dir} holds no results.json (run vorausad benchmark --out {results_dir})")
    results = read_results(path)
    fig = plot_time_vs_auroc(results, results_dir / "time_vs_auroc.png")
    md = comparison_markdown(results)
    atomic_write_text(results_dir / "paper_comparison.md", md)
    console.print(md)
    console.print(f"wrote {fig} and {results_dir / 'paper_comparison.md'}")
