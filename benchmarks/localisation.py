"""Localisation measured against the simulator's ground truth: when (onset error, hit rate) and
where (top-attributed axis) for several detectors' per-step curves.

    python benchmarks/localisation.py [--data FILE | --scale 1.0 --sim-seed 0] [--methods mvt-flow,1nn,pca]
        [--preset quick] [--holdout 0.2] [--seed 0] [--train-fraction 1.0] [--max-per-category N]
        [--threads 1] [--out docs/results/explain/NAME]

The official-layout file (default: the cached simulated file of ``--scale`` / ``--sim-seed``,
generated when missing) is read with its ground-truth events. A seeded ``--holdout`` share of
the training normals (after ``--train-fraction``, a seeded subset) is held out; every method
(``--preset``) is fitted on the rest. The held-out normals set each curve's threshold (the 99th
percentile of the per-step curve over their real steps); nothing is chosen on the test split.
Evaluated: the test anomalies of every category with a ground-truth onset or an axis in its
setting id (``--max-per-category``: a seeded subset per category). Curves: MVT-Flow's input
gradient and per-step NLL, 1-NN's per-step distance to the nearest training cycle, PCA's per-step
reconstruction error (and the input gradient and per-step score of CAE / LSTM-VAE / GANF when
named). ``--edge-s`` keeps the search for peaks and crossings (and the thresholds' steps) that far
from each cycle's first and last step (``explain.attribution.search_mask``); ``--smooth-s`` smooths
every curve (centred moving average over real steps, ``explain.localise.smooth``) before its peak,
crossing and threshold, as the paper suggests (attribution windows stay at the raw peak).
``--out`` gets ``localisation.md``, ``localisation.json`` (the rows, the command, the file's name,
fingerprint and simulator version, the CPU, timings) and ``summary.md`` (the compact table).
LSTM-VAE runs at 10 Hz (its preset's divider) and is skipped: the script compares at the file's
rate.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from bench_online_latency import cpu_name

from vorausad._io import atomic_write_text
from vorausad.benchmark.single import build_detector
from vorausad.data import load_voraus
from vorausad.data.files import file_fingerprint
from vorausad.explain.attribution import edge_steps, search_mask, setting_axis
from vorausad.explain.localise import CurveSet, localisation_markdown, localisation_rows, smooth, step_threshold, summary_markdown
from vorausad.explain.run import analyse
from vorausad.models.params import PRESET_NAMES


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--sim-seed", type=int, default=0)
    ap.add_argument("--methods", default="mvt-flow,1nn,pca")
    ap.add_argument("--preset", default="quick", choices=list(PRESET_NAMES))
    ap.add_argument("--holdout", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-fraction", type=float, default=1.0)
    ap.add_argument("--max-per-category", type=int, default=0, help="0 = all test anomalies of each category")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--edge-s", type=float, default=0.0,
                    help="search peaks / crossings (and the attribution window's peak) this far from the cycles' ends")
    ap.add_argument("--out", default=None)
    ap.add_argument("--smooth-s", type=float, default=0.0,
                    help="centred moving average of this many seconds over every curve before peaks, crossings and thresholds")
    ap.add_argument("--summarise", default=None, metavar="JSON",
                    help="only print the compact table of a localisation.json written before (and write summary.md next to it)")
    args = ap.parse_args()
    if args.summarise:
        src = Path(args.summarise)
        text = summary_markdown(json.loads(src.read_text())["rows"])
        atomic_write_text(src.with_name("summary.md"), text)
        print(text)
        return
    torch.set_num_threads(args.threads)
    if args.data is None:
        from vorausad.simulate import default_dataset

        path = Path(default_dataset(scale=args.scale, hz=100, seed=args.sim_seed))
    else:
        path = Path(args.data)
    t0 = time.perf_counter()
    ds = load_voraus(path, with_events=True, train_fraction=args.train_fraction, seed=args.seed)
    load_s = time.perf_counter() - t0
    train, test = ds.train, ds.test
    rng = np.random.default_rng(args.seed)
    perm = rng.permutation(len(train))
    n_hold = int(round(len(train) * args.holdout))
    fit_idx, hold_idx = np.sort(perm[n_hold:]), np.sort(perm[:n_hold])
    fit, held = train[fit_idx], train[hold_idx]
    onset = test.onset if test.onset is not None else np.full(len(test), np.nan)
    axis = np.array([setting_axis(int(v)) or 0 for v in test.variant])
    wanted = test.anomaly & (np.isfinite(onset) | (axis > 0))
    chosen = []
    for cat in np.unique(test.category[wanted]):
        idx = np.flatnonzero(wanted & (test.category == cat))
        if args.max_per_category and len(idx) > args.max_per_category:
            idx = np.sort(rng.choice(idx, size=args.max_per_category, replace=False))
        chosen.append(idx)
    evaluated = test[np.sort(np.concatenate(chosen))]
    print(f"{path.name}: fitted on {len(fit)} training normals, thresholds on {len(held)} held out, "
          f"{len(evaluated)} test anomalies evaluated (load {load_s:.0f} s)", flush=True)
    sets: list[CurveSet] = []
    timings: dict[str, dict[str, float]] = {}
    for method in [m.strip() for m in args.methods.split(",") if m.strip()]:
        det, divider = build_detector(method, preset=args.preset, params={"device": "cpu"} if method in ("mvt-flow", "cae", "lstm-vae", "ganf") else None)
        if divider != 1:
            print(f"{method}: skipped (runs at frequency divider {divider}; this script compares at the file's rate)", flush=True)
            continue
        t1 = time.perf_counter()
        det.fit(fit)
        t2 = time.perf_counter()
        a_held = analyse(det, held, edge_s=args.edge_s)
        t3 = time.perf_counter()
        a_eval = analyse(det, evaluated, edge_s=args.edge_s)
        t4 = time.perf_counter()
        timings[method] = {"fit_s": t2 - t1, "held_out_s": t3 - t2, "evaluated_s": t4 - t3}
        print(f"{method}: fit {t2 - t1:.0f} s, curves of held-out normals {t3 - t2:.0f} s, of anomalies {t4 - t3:.0f} s", flush=True)
        width = edge_steps(args.smooth_s, held.hz)
        for kind, curve in a_eval.curves.items():
            label = f"{method} {'input gradient' if kind == 'gradient' else 'per-step score'}"
            thr = step_threshold(smooth(a_held.curves[kind], held.mask, width), search_mask(held.mask, edge_steps(args.edge_s, held.hz)))
            sets.append(CurveSet(label, smooth(curve, evaluated.mask, width), thr, a_eval.groups.get(kind)))
    rows = localisation_rows(sets, evaluated, edge_s=args.edge_s)
    md = localisation_markdown(rows)
    meta = pq.ParquetFile(path).schema_arrow.metadata or {}
    record = {
        "command": "python " + " ".join(sys.argv),
        "data": {"file": path.name, "fingerprint": file_fingerprint(path),
                 "simulator": (meta.get(b"vorausad.simulator") or b"").decode() or None,
                 "train_fraction": args.train_fraction, "n_fit": len(fit), "n_held_out": len(held),
                 "n_evaluated": len(evaluated), "max_per_category": args.max_per_category},
        "preset": args.preset, "seed": args.seed, "holdout": args.holdout, "threads": args.threads,
        "edge_s": args.edge_s, "smooth_s": args.smooth_s,
        "cpu": cpu_name(), "torch": torch.__version__, "timings": timings,
        "thresholds": {cs.label: cs.threshold for cs in sets}, "rows": rows,
    }
    head = (f"Data: `{path.name}` (simulator `{record['data']['simulator']}`), fitted on {len(fit)} training normals, "
            f"thresholds on {len(held)} held out, {len(evaluated)} test anomalies; preset {args.preset}; "
            f"peaks searched {args.edge_s:g} s away from the cycles' ends, curves smoothed over {args.smooth_s:g} s; "
            f"{args.threads} thread(s) on {record['cpu']}.\n\nCommand: `{record['command']}`\n\n")
    print(head + md)
    if args.out:
        out = Path(args.out)
        atomic_write_text(out / "localisation.md", head + md)
        atomic_write_text(out / "localisation.json", json.dumps(record, indent=2, default=str))
        atomic_write_text(out / "summary.md", summary_markdown(rows))
        print(f"wrote {out / 'localisation.md'} and {out / 'localisation.json'}")


if __name__ == "__main__":
    main()
