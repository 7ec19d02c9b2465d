"""``vorausad report RESULTS_DIR [MORE ...]``: figure and paper comparison for benchmark runs (merged)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from vorausad._io import check_writable
from vorausad.cli._common import console, read_results, user_errors
from vorausad.errors import ConfigError, DataError


@click.command("report")
@click.argument("results_dirs", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for the merged results, figure and comparison (needed with several RESULTS_DIRS).")
@user_errors
def report(results_dirs: tuple[Path, ...], out: Path | None) -> None:
    """Write time_vs_auroc.png, paper_comparison.md, the ROC and histogram figures and report.html.

    ROC curves per category and score histograms come from the folders' scores.parquet (per-cycle
    scores, median run per method); localisation.md files found in the folders join the HTML.

    One RESULTS_DIR: written into it (from its results.json). Several: their runs (same data,
    same preset, e.g. a long MVT-Flow run done apart from the baselines) are merged into --out
    as results.json/.csv/.md/.txt, with the figure and the comparison; a method run again with
    other parameters in a later folder replaces its run from an earlier one (noted).
    """
    from vorausad.evaluate.results import merge_results
    from vorausad.report.build import write_report

    check_writable(out if out is not None else results_dirs[0], kind="folder")  # before reading and plotting
    parts = []
    for folder in results_dirs:
        path = folder / "results.json"
        if not path.is_file():
            raise DataError(f"{folder} holds no results.json (run vorausad benchmark --out {folder})")
        parts.append(read_results(path))
    if len(parts) == 1 and out is None:
        results, target = parts[0], results_dirs[0]
    else:
        if out is None:
            raise ConfigError("several results folders are merged: name the folder for the merged results with --out")
        try:
            results, notes = merge_results(parts, same_data=_same_table_on_disk)
        except ValueError as exc:
            raise DataError(f"cannot merge {', '.join(map(str, results_dirs))}: {exc}") from None
        for note in notes:
            console.print(f"note: {note}")
        target = out
        results.save(target)
    rep = write_report(results, target, list(results_dirs))
    for note in rep.notes:
        console.print(f"note: {note}")
    console.print(rep.comparison_md)
    console.print(f"wrote {', '.join(str(p) for p in rep.figures)}, {rep.comparison} and {rep.html}")


def _same_table_on_disk(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether the data files two results parts ran on are both still as their runs recorded
    them and hold the same table."""
    from vorausad.data.files import same_data_file, same_table

    path_a, path_b = a.get("path"), b.get("path")
    if not path_a or not path_b or not all(same_data_file(d["path"], d.get("fingerprint")) for d in (a, b)):
        return False
    console.print(f"note: the parts ran on different files; comparing {path_b} with {path_a} row by row")
    return same_table(path_a, path_b)
