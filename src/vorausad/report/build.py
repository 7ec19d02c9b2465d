"""Everything ``vorausad report`` writes next to the results: figures, the comparison, the HTML file.

``write_report(results, target, sources)``: ``time_vs_auroc.png`` and ``paper_comparison.md``
always; ``roc_per_category.png`` and ``score_histograms.png`` where the folders hold per-cycle
scores (``scores.parquet``, written by ``vorausad benchmark``); the localisation tables found as
``localisation.md`` in the folders (e.g. from ``benchmarks/localisation.py`` or
``vorausad explain --events``); and ``report.html``, all of it in one self-contained file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vorausad.evaluate.results import Results

SCORES_FILE = "scores.parquet"
HTML_FILE = "report.html"


@dataclass
class Report:
    figures: list[Path] = field(default_factory=list)
    comparison: Path | None = None
    comparison_md: str = ""
    html: Path | None = None
    notes: list[str] = field(default_factory=list)


def _scores(sources: list[Path]) -> tuple[object | None, list[str]]:
    """The per-cycle scores of every folder; a (method, seed) held by several comes from the last
    of them (as ``merge_results`` takes the run)."""
    import pyarrow as pa

    from vorausad.benchmark.single import keep_cycle_scores, read_cycle_scores

    tables, notes = [], []
    taken: set[tuple[str, int | None]] = set()
    for folder in reversed(sources):
        path = folder / SCORES_FILE
        if not path.is_file():
            notes.append(f"{folder} holds no {SCORES_FILE} (a benchmark from before per-cycle scores were kept): no ROC / histogram of its runs")
            continue
        table = read_cycle_scores(path)
        runs = set(zip(table.column("method").to_pylist(), table.column("seed").to_pylist(), strict=True))
        tables.append(keep_cycle_scores(table, runs - taken))
        taken |= runs
    return (pa.concat_tables(tables) if tables else None), notes[::-1]


def write_report(results: Results, target: Path, sources: list[Path]) -> Report:
    """Write the figures, ``paper_comparison.md`` and ``report.html`` into ``target`` (see the module docstring)."""
    from vorausad._io import atomic_write_text
    from vorausad.report.figures import plot_time_vs_auroc
    from vorausad.report.html import write_html_report
    from vorausad.report.paper_comparison import comparison_markdown
    from vorausad.report.scores import plot_roc_per_category, plot_score_histograms

    rep = Report()
    rep.figures.append(plot_time_vs_auroc(results, target / "time_vs_auroc.png"))
    rep.comparison_md = comparison_markdown(results)
    rep.comparison = atomic_write_text(target / "paper_comparison.md", rep.comparison_md)
    table, rep.notes = _scores(sources)
    if table is not None:
        for fig in (plot_roc_per_category(results, table, target / "roc_per_category.png"),
                    plot_score_histograms(results, table, target / "score_histograms.png")):
            if fig is not None:
                rep.figures.append(fig)
    localisation = []
    seen: set[Path] = set()
    for folder in [target, *sources]:
        for md in sorted(folder.rglob("localisation.md")):
            if md.resolve() not in seen:
                seen.add(md.resolve())
                localisation.append((str(md.parent.relative_to(folder)) if md.parent != folder else folder.name, md.read_text()))
    rep.html = write_html_report(results, target / HTML_FILE, figures=rep.figures, comparison_md=rep.comparison_md,
                                 localisation_md=localisation)
    return rep
