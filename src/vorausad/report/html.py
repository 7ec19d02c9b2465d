"""One self-contained HTML file of a benchmark report: figures embedded as base64 PNG, the
results table, the paper comparison, the localisation table where there is one, and the
environment the numbers were measured in. No scripts, no external links: it opens anywhere.
"""

from __future__ import annotations

import base64
import html
import json
import os
from pathlib import Path

from vorausad._io import atomic_write_text
from vorausad.evaluate.results import Results

_STYLE = """
body { font-family: sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; } th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
p.note { color: #555; font-size: 0.9em; }
"""


def markdown_tables_to_html(text: str) -> str:
    """Markdown text made of pipe tables and paragraphs -> HTML (tables, paragraphs; escaped)."""
    out: list[str] = []
    block: list[list[str]] = []

    def flush() -> None:
        if not block:
            return
        head, *body = block
        body = [r for r in body if not all(set(c.strip()) <= set(":-") for c in r)]
        out.append("<table><tr>" + "".join(f"<th>{html.escape(c.strip())}</th>" for c in head) + "</tr>")
        for r in body:
            cells = []
            for c in r:
                c = c.strip()
                num = c[:1] in "+-−0123456789" and c not in ("-",)
                cells.append(f"<td class=\"num\">{html.escape(c)}</td>" if num else f"<td>{html.escape(c)}</td>")
            out.append("<tr>" + "".join(cells) + "</tr>")
        out.append("</table>")
        block.clear()

    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|") and s.endswith("|"):
            block.append(s[1:-1].split("|"))
            continue
        flush()
        if s:
            out.append(f"<p class=\"note\">{html.escape(s.replace('**', '').replace('`', ''))}</p>")
    flush()
    return "\n".join(out)


#: Headings of the figures ``vorausad report`` writes (others: their file name).
FIGURE_TITLES = {
    "time_vs_auroc": "Inference time vs. mean AUROC",
    "roc_per_category": "ROC curves per category",
    "score_histograms": "Score histograms: normal vs anomalous",
}


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'


def write_html_report(
    results: Results,
    path: str | os.PathLike[str],
    *,
    figures: list[Path],
    comparison_md: str | None = None,
    localisation_md: list[tuple[str, str]] | None = None,
    title: str = "vorausad benchmark report",
) -> Path:
    """Write the report to ``path`` (atomically). ``figures``: PNGs to embed, in order;
    ``localisation_md``: (heading, Markdown) pairs of localisation tables."""
    parts = [f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>",
             f"<style>{_STYLE}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    data = results.data
    cfg = results.config
    parts.append(f"<p>Data: {html.escape(str(data.get('path', data.get('source', '?'))))}; preset {html.escape(str(cfg.get('preset')))}; "
                 f"{html.escape(str(data.get('n_train', '?')))} training, {html.escape(str(data.get('n_test', '?')))} test cycles; "
                 f"methods: {html.escape(', '.join(results.methods()))}.</p>")
    parts.append("<h2>AUROC % per category</h2>")
    parts.append(markdown_tables_to_html(results.to_markdown()))
    for fig in figures:
        if fig.is_file():
            parts.append(f"<h2>{html.escape(FIGURE_TITLES.get(fig.stem, fig.stem.replace('_', ' ')))}</h2>")
            parts.append(_img(fig))
    if comparison_md:
        parts.append("<h2>Compared with the paper (real data)</h2>")
        parts.append(markdown_tables_to_html(comparison_md))
    for heading, md in localisation_md or []:
        parts.append(f"<h2>Localisation: {html.escape(heading)}</h2>")
        parts.append(markdown_tables_to_html(md))
    parts.append("<h2>Environment</h2><table>")
    for key, value in results.environment.items():
        parts.append(f"<tr><th>{html.escape(str(key))}</th><td>{html.escape(json.dumps(value) if not isinstance(value, str) else value)}</td></tr>")
    parts.append("</table></body></html>")
    return atomic_write_text(path, "\n".join(parts) + "\n")
