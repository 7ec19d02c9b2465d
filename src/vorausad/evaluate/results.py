"""``Results``: per method x seed x category AUROC plus timings; renders the paper-style table.

Table layout (text, Markdown, CSV): rows = anomaly categories in the paper's order, then
``Mean`` (the unweighted category mean, averaged over seeds, +- its std over seeds), then the
inference time in ms per cycle and the training time in s (both averaged over seeds); columns =
methods. Cells are ``mean ± std`` AUROC in percent. JSON holds everything, per run.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vorausad._io import atomic_write_text
from vorausad.evaluate.auroc import CategoryAUROC, SeedSummary, aggregate_seeds, category_label, row_order

RESULTS_FORMAT = "vorausad-results"
RESULTS_FORMAT_VERSION = 1


@dataclass(frozen=True)
class RunRecord:
    """One trained and evaluated model.

    Attributes:
        method: registry name.
        seed: seed of the run (None for deterministic methods).
        auroc: per-category AUROC on the test split.
        train_seconds: wall time of ``fit``.
        infer_ms_per_cycle: wall time of ``score`` on the test split per cycle, in ms.
        params: the detector's constructor parameters.
        history: per-epoch training curves of a deep detector (``history_``: ``"loss"``, and
            ``"val_loss"`` etc. where it has them; None where an epoch's value was not finite,
            so that the file stays standard JSON), kept so that two trainings that end in
            different solutions can be told apart afterwards; empty for the others.
    """

    method: str
    seed: int | None
    auroc: CategoryAUROC
    train_seconds: float
    infer_ms_per_cycle: float
    params: dict[str, Any] = field(default_factory=dict)
    history: dict[str, list[float | None]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method,
            "seed": self.seed,
            "auroc": self.auroc.to_json(),
            "train_seconds": self.train_seconds,
            "infer_ms_per_cycle": self.infer_ms_per_cycle,
            "params": self.params,
        }
        if self.history:
            out["history"] = self.history
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> RunRecord:
        return cls(
            method=str(obj["method"]),
            seed=None if obj.get("seed") is None else int(obj["seed"]),
            auroc=CategoryAUROC.from_json(obj["auroc"]),
            train_seconds=float(obj["train_seconds"]),
            infer_ms_per_cycle=float(obj["infer_ms_per_cycle"]),
            params=dict(obj.get("params", {})),
            history={str(k): [None if v is None else float(v) for v in vals] for k, vals in dict(obj.get("history", {})).items()},
        )


@dataclass
class Results:
    """All runs of a benchmark plus what is needed to reproduce and read them."""

    runs: list[RunRecord] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    environment: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)
    category_names: dict[int, str] = field(default_factory=dict)

    # -- queries --------------------------------------------------------------------------------
    def methods(self) -> list[str]:
        """The methods that have runs, in the benchmark's column order (``config["methods"]``),
        then any others in the order of their first run: a method redone by ``--rerun`` keeps
        its column."""
        seen: list[str] = []
        for r in self.runs:
            if r.method not in seen:
                seen.append(r.method)
        planned = self.config.get("methods")
        order = [m for m in planned if isinstance(m, str)] if isinstance(planned, list) else []
        return sorted(seen, key=lambda m: (order.index(m), 0) if m in order else (len(order), seen.index(m)))

    def runs_of(self, method: str) -> list[RunRecord]:
        return [r for r in self.runs if r.method == method]

    def summary(self, method: str) -> SeedSummary:
        return aggregate_seeds([r.auroc for r in self.runs_of(method)])

    def categories(self) -> list[int]:
        return row_order({c for r in self.runs for c in r.auroc.auroc})

    def skipped(self) -> dict[int, str]:
        """Categories skipped in any run, with the reason."""
        out: dict[int, str] = {}
        for r in self.runs:
            out.update(r.auroc.skipped)
        return {c: v for c, v in out.items() if c not in self.categories()}

    def mean_timing(self, method: str) -> tuple[float, float]:
        """(inference ms per cycle, training seconds), averaged over the method's runs."""
        runs = self.runs_of(method)
        return float(np.mean([r.infer_ms_per_cycle for r in runs])), float(np.mean([r.train_seconds for r in runs]))

    # -- the table ------------------------------------------------------------------------------
    def table(self) -> tuple[list[str], list[list[str]]]:
        """(header, rows) of the paper-style table as strings."""
        methods = self.methods()
        summaries = {m: self.summary(m) for m in methods}
        header = ["Category", *methods]
        rows: list[list[str]] = []
        for cat in self.categories():
            row = [category_label(cat, self.category_names)]
            for m in methods:
                s = summaries[m]
                row.append(_pm(s.mean[cat], s.std[cat]) if cat in s.mean else "–")
            rows.append(row)
        rows.append(["Mean", *[_pm(summaries[m].overall_mean, summaries[m].overall_std) for m in methods]])
        rows.append(["Inference ms/cycle", *[f"{self.mean_timing(m)[0]:.2f}" for m in methods]])
        rows.append(["Train s", *[f"{self.mean_timing(m)[1]:.1f}" for m in methods]])
        return header, rows

    def to_text(self) -> str:
        header, rows = self.table()
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in [header, *rows]]
        lines.insert(1, "-" * len(lines[0]))
        return "\n".join(lines + self._notes())

    def to_markdown(self) -> str:
        header, rows = self.table()
        out = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
        out += ["| " + " | ".join(r) + " |" for r in rows]
        notes = self._notes()
        runs = ", ".join(f"{m}: {len(self.runs_of(m))}" for m in self.methods())
        out += ["", f"AUROC in %, mean ± std over runs ({runs}); Mean = unweighted mean over categories per run."]
        if self.data:
            shown = {k: v for k, v in self.data.items() if k != "source"}
            out += ["", "Data: " + ", ".join(f"{k} {v}" for k, v in shown.items())]
        if self.config:
            out += ["", "Config: `" + json.dumps(self.config, sort_keys=True, default=str) + "`"]
        if self.environment:
            out += ["", "Environment: " + ", ".join(f"{k} {v}" for k, v in self.environment.items())]
        return "\n".join(out + ([""] + notes if notes else [])) + "\n"

    def to_csv(self) -> str:
        """The table as CSV with separate mean / std columns (AUROC in %, times in ms and s)."""
        methods = self.methods()
        summaries = {m: self.summary(m) for m in methods}
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["row", "category_id", *[f"{m}_{k}" for m in methods for k in ("mean", "std")]])
        for cat in self.categories():
            cells: list[Any] = []
            for m in methods:
                s = summaries[m]
                cells += [_num(100 * s.mean[cat]), _num(100 * s.std[cat])] if cat in s.mean else ["", ""]
            w.writerow([category_label(cat, self.category_names), cat, *cells])
        w.writerow(["Mean", "", *[v for m in methods for v in (_num(100 * summaries[m].overall_mean), _num(100 * summaries[m].overall_std))]])
        for label, idx in (("inference_ms_per_cycle", 0), ("train_seconds", 1)):
            vals = []
            for m in methods:
                per_run = [r.infer_ms_per_cycle if idx == 0 else r.train_seconds for r in self.runs_of(m)]
                vals += [_num(float(np.mean(per_run))), _num(float(np.std(per_run, ddof=1)) if len(per_run) > 1 else 0.0)]
            w.writerow([label, "", *vals])
        return buf.getvalue()

    def _notes(self) -> list[str]:
        """One line per reason: ``skipped (reason): label, label``."""
        by_reason: dict[str, list[str]] = {}
        for c, why in sorted(self.skipped().items()):
            by_reason.setdefault(why, []).append(category_label(c, self.category_names))
        return [f"skipped ({why}): {', '.join(labels)}" for why, labels in by_reason.items()]

    # -- files ----------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        methods = self.methods()
        summary = {}
        for m in methods:
            s = self.summary(m)
            ms, ts = self.mean_timing(m)
            summary[m] = {
                "auroc_mean": {str(k): v for k, v in s.mean.items()},
                "auroc_std": {str(k): v for k, v in s.std.items()},
                "mean": s.overall_mean,
                "mean_std_over_seeds": s.overall_std,
                "std_over_categories": s.category_std,
                "n_runs": s.n_runs,
                "infer_ms_per_cycle": ms,
                "train_seconds": ts,
            }
        return {
            "format": RESULTS_FORMAT,
            "format_version": RESULTS_FORMAT_VERSION,
            "config": self.config,
            "environment": self.environment,
            "data": self.data,
            "category_names": {str(k): v for k, v in self.category_names.items()},
            "summary": summary,
            "runs": [r.to_json() for r in self.runs],
        }

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> Results:
        if not isinstance(obj, dict):
            raise ValueError(f"a JSON {type(obj).__name__}, not an object")
        if obj.get("format") != RESULTS_FORMAT:
            raise ValueError(f"its format is {obj.get('format')!r}, not {RESULTS_FORMAT!r}")
        return cls(
            runs=[RunRecord.from_json(r) for r in obj["runs"]],
            config=dict(obj.get("config", {})),
            environment=dict(obj.get("environment", {})),
            data=dict(obj.get("data", {})),
            category_names={int(k): str(v) for k, v in obj.get("category_names", {}).items()},
        )

    def save(self, folder: str | os.PathLike[str]) -> dict[str, Path]:
        """Write ``results.json``, ``results.csv``, ``results.md`` and ``results.txt`` into ``folder``."""
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        paths = {
            "json": out / "results.json",
            "csv": out / "results.csv",
            "markdown": out / "results.md",
            "text": out / "results.txt",
        }
        texts = {
            "json": json.dumps(self.to_json(), indent=2, default=_json_default),
            "csv": self.to_csv(),
            "markdown": self.to_markdown(),
            "text": self.to_text() + "\n",
        }
        for key, text in texts.items():  # atomic: a reader never sees a half-written file
            atomic_write_text(paths[key], text)
        return paths


def _pm(mean: float, std: float) -> str:
    return f"{100 * mean:.1f} ± {100 * std:.1f}"


def _num(v: float) -> str:
    return f"{v:.4f}"


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (tuple, set)):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def same_params(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Parameter dicts equal after a JSON round trip (tuples vs lists, int vs float)."""
    return bool(json.loads(json.dumps(a, default=str)) == json.loads(json.dumps(b, default=str)))


#: Entries of a results file's data description (and of its ``source``) that name the file or
#: describe how it was read into steps rather than which data and split it holds.
_FILE_KEYS = ("path", "fingerprint", "source")
_SOURCE_FILE_KEYS = ("path", "bytes", "mtime", "notes", "frequency_divider", "n_steps", "truncated_test_cycles")


def _described(data: dict[str, Any]) -> dict[str, Any]:
    """A data description without the entries that name the file (path, size, time, fingerprint)."""
    out = {k: v for k, v in data.items() if k not in _FILE_KEYS}
    source = data.get("source")
    if isinstance(source, dict):
        out["source"] = {k: v for k, v in source.items() if k not in _SOURCE_FILE_KEYS}
    return out


def merge_results(parts: list[Results], *, same_data: Callable[[dict[str, Any], dict[str, Any]], bool] | None = None) -> tuple[Results, list[str]]:
    """One ``Results`` from benchmark runs of the same data and preset done separately.

    Parts count as run on the same data when their data files have the same path, or when the
    rest of their data description (scale, seed, rate, counts...) is the same and the files
    have the same content fingerprint (a moved or copied file) or ``same_data(part 1's data,
    part i's data)``, when given, says so (e.g. by comparing the two files' tables); a note
    says which.

    For a table whose methods ran in different processes (e.g. a long MVT-Flow run next to the
    baselines). A (method, seed) run found in several parts with *different* parameters is
    taken from the last of them (a method rerun after a change supersedes its earlier run);
    the same run with the same parameters twice is refused as ambiguous. Raises
    ``ValueError`` naming the problem, also when the parts used another preset or another
    data file. Returns the merged results and one note per superseded run. The environment of
    the first part is kept; every part's is listed in ``config["merged_environments"]``.
    """
    if not parts:
        raise ValueError("nothing to merge")
    first = parts[0]
    chosen: dict[tuple[str, int | None], tuple[int, RunRecord]] = {}
    notes: list[str] = []
    for i, part in enumerate(parts):
        if part.config.get("preset") != first.config.get("preset"):
            raise ValueError(f"part {i + 1} used preset {part.config.get('preset')!r}, part 1 {first.config.get('preset')!r}")
        fp, fp_first = part.data.get("fingerprint"), first.data.get("fingerprint")
        if part.data.get("path") == first.data.get("path") and fp is not None and fp_first is not None and fp != fp_first:
            raise ValueError(f"part {i + 1} ran on {part.data.get('path')} with other content than part 1 (the file was rewritten between the runs)")
        if part.data.get("path") != first.data.get("path"):
            moved = fp is not None and fp == fp_first
            if _described(part.data) != _described(first.data) or (not moved and (same_data is None or not same_data(first.data, part.data))):
                raise ValueError(f"part {i + 1} ran on {part.data.get('path')}, part 1 on {first.data.get('path')}")
            how = "a file with the same fingerprint" if moved else "another file holding the same table"
            notes.append(f"part {i + 1} ran on {part.data.get('path')}, {how} as part 1's {first.data.get('path')}")
        for r in part.runs:
            key = (r.method, r.seed)
            label = f"{r.method}{'' if r.seed is None else f' seed {r.seed}'}"
            if key in chosen:
                j, prior = chosen[key]
                if same_params(prior.params, r.params):
                    raise ValueError(f"{label} is in more than one part with the same parameters")
                notes.append(f"{label}: the run of part {i + 1} replaces the one of part {j + 1} (other parameters)")
            chosen[key] = (i, r)
    runs = [r for _, r in chosen.values()]
    config = dict(first.config)
    config["methods"] = list(dict.fromkeys(m for p in parts for m in p.config.get("methods", p.methods())))
    config["frequency_divider"] = {k: v for p in parts for k, v in p.config.get("frequency_divider", {}).items()}
    config["merged_environments"] = [p.environment for p in parts]
    if len({p.data.get("path") for p in parts}) > 1:
        config["merged_data"] = [{"path": p.data.get("path"), "fingerprint": p.data.get("fingerprint")} for p in parts]
    merged = Results(runs=runs, config=config, environment=dict(first.environment), data=dict(first.data),
                     category_names=dict(first.category_names or next((p.category_names for p in parts if p.category_names), {})))
    return merged, notes
