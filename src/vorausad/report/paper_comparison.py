"""Markdown: a run's per-category AUROC next to the paper's (real data), with rank correlation."""

from __future__ import annotations

from vorausad.evaluate.auroc import category_label, row_order
from vorausad.evaluate.paper import PAPER_AUROC, compare_with_paper, ranking_spearman
from vorausad.evaluate.results import Results


def comparison_markdown(results: Results) -> str:
    """Two tables: ours vs paper per category and method, then Spearman rho and mean difference."""
    methods = [m for m in results.methods() if m in PAPER_AUROC]
    if not methods:
        return "No method of this run appears in the paper's table.\n"
    summaries = {m: results.summary(m) for m in methods}
    cats = row_order(set().union(*(set(s.mean) for s in summaries.values())))
    head = "| Category | " + " | ".join(f"{m} ours | {m} paper" for m in methods) + " |"
    sep = "|---|" + "---:|" * (2 * len(methods))
    lines = [head, sep]
    for c in cats:
        cells = []
        for m in methods:
            ours = summaries[m].mean.get(c)
            cells.append("–" if ours is None else f"{100 * ours:.1f}")
            cells.append(f"{PAPER_AUROC[m].get(c, float('nan')):.1f}")
        lines.append(f"| {category_label(c, results.category_names)} | " + " | ".join(cells) + " |")
    lines += ["", "| Method | Spearman ρ (per category, ours vs paper) | mean ours | mean paper | difference |", "|---|---:|---:|---:|---:|"]
    means: dict[str, float] = {}
    for m in methods:
        cmp = compare_with_paper(m, {c: 100 * v for c, v in summaries[m].mean.items()})
        assert cmp is not None
        means[m] = cmp.mean_ours
        lines.append(
            f"| {m} | {cmp.spearman:+.2f} | {cmp.mean_ours:.1f} | {cmp.mean_paper:.1f} | {cmp.mean_difference:+.1f} |"
        )
    rho, n = ranking_spearman(means)
    if n >= 3:
        lines += ["", f"Ranking of the methods: Spearman ρ of their mean AUROCs with the paper's means {rho:+.2f} ({n} methods)."]
    return "\n".join(lines) + "\n"
