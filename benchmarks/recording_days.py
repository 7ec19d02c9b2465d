"""How much of a category's AUROC is the day it was recorded on (simulated files only).

The simulator records the test campaign over ``sessions.TEST_DAYS`` days, each with its own lab
temperature, current calibration, sensor zero and friction factor (``simulate.sessions``). The
test normals cover every day, while a category's few recordings may fall on one or two. A weak
anomaly recorded on a day that happens to resemble the training day then scores *below* the test
normals of the other days: its AUROC measures the day, not the anomaly. This prints, for each
method of a benchmark's ``scores.parquet``:

- the median score of the test normals per test day;
- per category, the AUROC against all test normals (the protocol's) and against the test normals
  of the anomaly's own day only (each day's AUROC weighted by its anomalies; days with fewer than
  two test normals are left out), and the days its cycles were recorded on.

The days come from the simulator's recording plan (``simulate.dataset.plan_cycles``) for the
file's scale and seed (its ``vorausad.simulator`` metadata); the file must come from this
simulator version, because another version plans other days::

    python benchmarks/recording_days.py --data FILE --scores results/DIR/scores.parquet [--methods 1nn,pca]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vorausad import schema
from vorausad.evaluate.auroc import per_category_auroc
from vorausad.simulate import SIMULATOR_VERSION
from vorausad.simulate.dataset import plan_cycles
from vorausad.simulate.writer import SIMULATOR_KEY

SCORE_COLUMNS = ("method", "sample", "category", "anomaly", "score")


def simulator_origin(path: Path) -> dict[str, str]:
    """The ``key=value`` fields of a simulated file's ``vorausad.simulator`` metadata
    (``ValueError`` for a file without them, e.g. the real one)."""
    meta = pq.read_schema(path).metadata or {}
    if SIMULATOR_KEY not in meta:
        raise ValueError(f"{path} has no {SIMULATOR_KEY.decode()} metadata: not a simulated file, so it has no recording plan")
    return dict(item.split("=", 1) for item in meta[SIMULATOR_KEY].decode().split() if "=" in item)


def day_effects(scores: dict[str, np.ndarray], day: np.ndarray) -> tuple[dict[int, float], list[tuple[int, float, float, list[int]]]]:
    """One method's scores: per test day the normals' median score, and per category (AUROC
    against all test normals, against the same day's test normals, the category's days).

    scores: "category", "anomaly", "score" arrays of the test cycles (N,); day: (N,) their days.
    Both AUROCs are the protocol's (``evaluate.per_category_auroc``), once over all test cycles
    and once over each day's.
    """
    score, anomaly, category = scores["score"], scores["anomaly"], scores["category"]
    normal = ~anomaly
    medians = {int(d): float(np.median(score[normal & (day == d)])) for d in np.unique(day[normal])}
    overall = per_category_auroc(score, anomaly, category).auroc
    by_day = {}
    for d in np.unique(day):
        one = day == d
        if (normal & one).sum() >= 2 and (anomaly & one).any():
            by_day[int(d)] = per_category_auroc(score[one], anomaly[one], category[one]).auroc
    rows = []
    for c in sorted(overall):
        this = anomaly & (category == c)
        days = sorted(int(d) for d in np.unique(day[this]))
        same = [(by_day[d][c], int((this & (day == d)).sum())) for d in days if d in by_day]
        same_day = float(np.average([a for a, _ in same], weights=[w for _, w in same])) if same else float("nan")
        rows.append((c, float(overall[c]), same_day, days))
    return medians, rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="the simulated parquet file the benchmark ran on")
    parser.add_argument("--scores", type=Path, required=True, help="the benchmark's scores.parquet")
    parser.add_argument("--methods", default=None, help="comma-separated methods (default: all in the scores)")
    args = parser.parse_args(argv)
    for path in (args.data, args.scores):
        if not path.is_file():
            print(f"error: file not found: {path}", file=sys.stderr)
            return 2
    try:
        origin = simulator_origin(args.data)
        table = pq.read_table(args.scores)
    except (ValueError, OSError, pa.ArrowException) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    missing = [c for c in SCORE_COLUMNS if c not in table.column_names]
    if missing:
        print(f"error: {args.scores} lacks the column(s) {', '.join(missing)}: not a benchmark's scores.parquet", file=sys.stderr)
        return 2
    if origin.get("version") != SIMULATOR_VERSION:
        print(f"error: {args.data} comes from simulator version {origin.get('version')}, this is version {SIMULATOR_VERSION}: its recording plan differs", file=sys.stderr)
        return 2
    specs = plan_cycles(float(origin["scale"]), hz=int(origin["hz"]), seed=int(origin["seed"]))
    day_of = {s.sample: s.conditions.day for s in specs}
    category_of = {s.sample: s.category for s in specs}
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in SCORE_COLUMNS}
    seed = table.column("seed").to_numpy(zero_copy_only=False) if "seed" in table.column_names else None
    unknown = [int(s) for s in cols["sample"] if int(s) not in day_of]
    if unknown or any(category_of[int(s)] != int(c) for s, c in zip(cols["sample"], cols["category"])):
        print(f"error: the scores' cycles are not {args.data}'s (sample {unknown[0] if unknown else 'ids with other categories'})", file=sys.stderr)
        return 2
    present = list(dict.fromkeys(str(m) for m in cols["method"]))
    methods = present if args.methods is None else [m.strip() for m in args.methods.split(",") if m.strip()]
    absent = [m for m in methods if m not in present]
    if absent or not methods:
        print(f"error: no scores of method(s) {', '.join(absent) or '(none given)'}; the file has {', '.join(present)}", file=sys.stderr)
        return 2
    print(f"{args.scores}: simulator version {origin['version']}, scale {origin['scale']}, seed {origin['seed']}")
    for m in methods:
        pick = cols["method"] == m
        if seed is not None and len(np.unique(seed[pick])) > 1:  # the lowest seed: one score per cycle
            pick &= seed == np.unique(seed[pick])[0]
        one = {k: cols[k][pick] for k in ("category", "anomaly", "score")}
        one["anomaly"] = one["anomaly"].astype(bool)
        day = np.array([day_of[int(s)] for s in cols["sample"][pick]])
        medians, rows = day_effects(one, day)
        counts = {d: int(((~one["anomaly"]) & (day == d)).sum()) for d in medians}
        print(f"\n{m}: test normals' median score per day " + ", ".join(f"day {d} {v:.4g} ({counts[d]})" for d, v in medians.items()))
        print(f"{'category':<22}{'all normals':>12}{'same day':>10}  days")
        for c, auroc_all, same_day, days in rows:
            print(f"{schema.category_name(c)[:21]:<22}{100 * auroc_all:12.1f}{100 * same_day:10.1f}  {','.join(map(str, days))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
