"""Recalibration from the first cycles of a new session, on the simulator's recording sessions.

    python benchmarks/drift_recalibration.py [--method pca] [--preset paper] [--scale 1.0]
        [--sim-seed 0] [--alpha 0.05] [--ks 0,1,2,3,5,10] [--eval-from 10] [--threads 1] [--out DIR]

The simulated file's recording plan (``simulate.plan_cycles`` of the same scale and seed, the
file's own; sessions = recordings, each a block of one setting on one day) says which session
and day every test cycle belongs to and where it lies in the recording order. The detector is
fitted on 80 % of the training normals and calibrated at ``--alpha`` on the other 20 %
(``deploy.conformal``). Two uses of ``deploy.drift.recalibrate`` with the first ``k`` cycles:

* per session: every normal test session with more than ``--eval-from`` + 4 cycles is
  recalibrated from its own first ``k`` cycles; false alarms are counted on its cycles from
  ``--eval-from`` on (the same cycles for every ``k``);
* per day: the first normal session of each test day recalibrates, from its first ``k`` cycles,
  everything recorded later that day (``--eval-from`` on in that session, then every later
  recording: normal sessions and the anomaly recordings); false alarms on those normals and
  recall on those anomalies.

Corrections: none (k = 0), the threshold shift alone, the signal offsets alone, both.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from bench_online_latency import cpu_name

from vorausad._io import atomic_write_text
from vorausad.benchmark.single import build_detector
from vorausad.data import load_voraus
from vorausad.deploy.conformal import holdout_calibrate
from vorausad.deploy.drift import recalibrate, remove_offset
from vorausad.models.params import PRESET_NAMES
from vorausad.simulate import default_dataset, plan_cycles

MODES = {"shift": (False, True), "offsets": (True, False), "offsets + shift": (True, True)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", default="pca")
    ap.add_argument("--preset", default="paper", choices=list(PRESET_NAMES))
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--sim-seed", type=int, default=0)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--ks", default="0,1,2,3,5,10")
    ap.add_argument("--eval-from", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    ks = [int(k) for k in args.ks.split(",")]
    path = default_dataset(scale=args.scale, hz=100, seed=args.sim_seed)
    ds = load_voraus(path)
    plan = {s.sample: s for s in plan_cycles(args.scale, hz=100, seed=args.sim_seed)}
    det, _ = build_detector(args.method, preset=args.preset)
    det, cal, _ = holdout_calibrate(det, ds.train, args.alpha, seed=0)
    test = ds.test
    order = np.array([plan[int(s)].order for s in test.sample_id])
    block = np.array([plan[int(s)].conditions.block for s in test.sample_id])
    day = np.array([plan[int(s)].conditions.day for s in test.sample_id])
    base = det.score(test)
    # sessions (blocks) of normal test cycles, each in recording order
    sessions = {}
    for b in np.unique(block[test.normal]):
        idx = np.flatnonzero(test.normal & (block == b))
        idx = idx[np.argsort(order[idx])]
        if len(idx) > args.eval_from + 4:
            sessions[int(b)] = idx
    result: dict = {"data": str(path), "method": args.method, "alpha": args.alpha, "threshold": cal.threshold,
                    "cpu": cpu_name(), "sessions": {}, "days": {}, "n_sessions": len(sessions)}

    def scored(idx: np.ndarray, offset: np.ndarray | None) -> np.ndarray:
        return base[idx] if offset is None else det.score(remove_offset(test[idx], offset))

    per_session = {m: {k: [] for k in ks} for m in ["none", *MODES]}
    for idx in sessions.values():
        ev = idx[args.eval_from :]
        per_session["none"][0].append(float((base[ev] > cal.threshold).mean()))
        for k in ks:
            for mode, (off, sh) in MODES.items():
                if k == 0:
                    per_session[mode][0].append(per_session["none"][0][-1])
                    continue
                rec = recalibrate(det, cal, test[idx[:k]], offsets=off, shift=sh)
                per_session[mode][k].append(float((scored(ev, rec.offset if off else None) > rec.threshold).mean()))
    result["sessions"] = {m: {str(k): float(np.mean(v)) for k, v in d.items() if v} for m, d in per_session.items()}

    # per day: the first normal session of the day recalibrates what follows it that day
    days = {}
    for d in np.unique(day):
        normal_sessions = [b for b, idx in sessions.items() if day[idx[0]] == d]
        if not normal_sessions:
            continue
        first_b = min(normal_sessions, key=lambda b: order[sessions[b][0]])
        idx = sessions[first_b]
        start = order[idx[args.eval_from - 1]]
        later = np.flatnonzero((day == d) & (order > start))
        days[int(d)] = (idx, later)
    per_day: dict = {m: {k: {"fpr": [], "recall": []} for k in ks} for m in MODES}
    n_norm = n_anom = 0
    for idx, later in days.values():
        nor, ano = later[test.normal[later]], later[test.anomaly[later]]
        n_norm += len(nor)
        n_anom += len(ano)
        for mode, (off, sh) in MODES.items():
            for k in ks:
                if k == 0:
                    s, thr = base[later], cal.threshold
                else:
                    rec = recalibrate(det, cal, test[idx[:k]], offsets=off, shift=sh)
                    s, thr = scored(later, rec.offset if off else None), rec.threshold
                alarm = s > thr
                per_day[mode][k]["fpr"].append((int(alarm[test.normal[later]].sum()), len(nor)))
                per_day[mode][k]["recall"].append((int(alarm[test.anomaly[later]].sum()), len(ano)))
    result["days"] = {m: {str(k): {q: sum(a for a, _ in v[q]) / max(1, sum(n for _, n in v[q])) for q in v}
                          for k, v in d.items()} for m, d in per_day.items()}
    result["n_day_normals"], result["n_day_anomalies"] = n_norm, n_anom
    result["seconds"] = time.perf_counter() - t0
    md = report(result, ks, args)
    print(md)
    if args.out:
        atomic_write_text(Path(args.out) / "drift.json", json.dumps(result, indent=1))
        atomic_write_text(Path(args.out) / "drift.md", md)


def report(r: dict, ks: list[int], args: argparse.Namespace) -> str:
    head = "| correction | " + " | ".join(f"k = {k}" for k in ks) + " |"
    rule = "|---|" + "---:|" * len(ks)
    lines = [f"# Recalibration from a session's first k cycles: {r['method']}, alpha {100 * r['alpha']:g} %", "",
             f"{Path(r['data']).name}; {r['cpu']}; {r['seconds']:.0f} s", "",
             f"Per session ({r['n_sessions']} normal test sessions; false alarms % on each session's cycles "
             f"from the {args.eval_from + 1}th on, mean over sessions):", "", head, rule]
    for m, d in r["sessions"].items():
        if m == "none":
            continue
        lines.append(f"| {m} | " + " | ".join(f"{100 * d[str(k)]:.1f}" for k in ks) + " |")
    lines += ["", f"Per day (the day's first normal session recalibrates what is recorded after it that day: "
              f"{r['n_day_normals']} normals, {r['n_day_anomalies']} anomalies), false alarms % / recall %:", "", head, rule]
    for m, d in r["days"].items():
        lines.append(f"| {m} | " + " | ".join(f"{100 * d[str(k)]['fpr']:.1f} / {100 * d[str(k)]['recall']:.1f}" for k in ks) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
