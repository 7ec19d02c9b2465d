"""Calibrated alarms on the simulated set: false alarms per normal setting, recall per category,
and (for detectors that stream) online alarms with their time to detect.

    python benchmarks/deploy_calibration.py --method pca [--preset paper] [--scale 1.0] [--sim-seed 0]
        [--alphas 0.01,0.05] [--holdout 0.2] [--seed 0] [--train-fraction 1.0] [--threads 1] [--out DIR]

The cached simulated file of ``--scale`` / ``--sim-seed`` (generated when missing). A seeded
``--holdout`` share of the training normals (after ``--train-fraction``, a seeded subset) is
held out, the detector is fitted on the rest, and its thresholds at each alpha come from the
held-out scores by split conformal prediction (``vorausad.deploy.conformal``). Reported on the
test split, which nothing was chosen on: the false-alarm rate on the test normals per normal
setting (PRE_B, BETWEEN_A/B/C: later recording sessions, so the guarantee does not cover them;
see ``deploy.drift``) and the recall per anomaly category. For 1-NN and MVT-Flow also the online
alarms (``deploy.online``: threshold per elapsed time, 30 % of the held-out cycles for its shape):
their false-alarm rate, recall, and the time from the ground-truth onset (the file's events) to
the first online alarm, median and interquartile range over the detected anomalies (a
negative time = an alarm before the onset; anomalies of the whole cycle, whose onset is null in
the file, count from the cycle's first row). ``--out`` gets ``calibration.md`` and
``calibration.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from bench_online_latency import cpu_name

from vorausad import schema
from vorausad._io import atomic_write_text
from vorausad.benchmark.runner import downsample
from vorausad.benchmark.single import build_detector
from vorausad.data import load_voraus
from vorausad.deploy.calibrate import has_online, online_threshold
from vorausad.deploy.conformal import Calibration, holdout_calibrate, holdout_split
from vorausad.deploy.drift import recalibrate, remove_offset
from vorausad.deploy.online import DetectionTimes, detection_times
from vorausad.deploy.streaming import trajectories
from vorausad.evaluate import category_label, row_order
from vorausad.models.base import Detector
from vorausad.models.params import PRESET_NAMES
from vorausad.simulate import default_dataset, plan_cycles


def pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", default="pca")
    ap.add_argument("--preset", default="paper", choices=list(PRESET_NAMES))
    ap.add_argument("--data", default=None, help="official-layout file (default: the cached simulated one)")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--sim-seed", type=int, default=0)
    ap.add_argument("--alphas", default="0.01,0.05")
    ap.add_argument("--holdout", type=float, default=0.2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--train-fraction", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-online", action="store_true")
    ap.add_argument("--recalibrate-day", type=int, default=0, metavar="K",
                    help="recalibrate each test day from the first K cycles of its first normal session "
                         "(deploy.drift, offsets + shift) and evaluate the day's later cycles")
    ap.add_argument("--recal-offsets", action="store_true", help="with --recalibrate-day: also remove the signal offsets")
    ap.add_argument("--model-dir", default=None, help="save the fitted model here, or reuse the one saved there")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    alphas = [float(a) for a in args.alphas.split(",")]
    path = Path(args.data) if args.data else default_dataset(scale=args.scale, hz=100, seed=args.sim_seed)
    t0 = time.perf_counter()
    ds = load_voraus(path, with_events=True, train_fraction=args.train_fraction, seed=args.seed)
    det, divider = build_detector(args.method, preset=args.preset)
    if divider != 1:  # the preset's data rate (e.g. MVT-Flow "fast": 50 Hz); onsets stay in seconds
        ds = replace(ds, train=downsample(ds.train, divider), test=downsample(ds.test, divider))
    if args.model_dir and (Path(args.model_dir) / "model.json").is_file():  # the same split, the saved fit
        fresh = Detector.load(args.model_dir)
        _, cal_idx = holdout_split(len(ds.train), args.holdout, args.seed)
        held = ds.train[cal_idx]
        cal = Calibration.from_scores(fresh.score(held), min(alphas))
    else:
        fresh, cal, held = holdout_calibrate(det, ds.train, min(alphas), fraction=args.holdout, seed=args.seed)
        if args.model_dir:
            fresh.save(args.model_dir)
    fit_s = time.perf_counter() - t0
    test = ds.test
    scores = fresh.score(test)
    names = dict(test.category_names)
    normal_settings = [s for s in schema.NORMAL_TEST_SETTINGS if (test.variant[test.normal] == s).any()]
    cats = row_order(int(c) for c in np.unique(test.category[test.anomaly]))
    online_on = has_online(fresh) and not args.no_online
    result: dict = {"data": str(path), "method": args.method, "preset": args.preset, "holdout": args.holdout,
                    "seed": args.seed, "train_fraction": args.train_fraction, "n_fit": int(len(ds.train) - len(held)),
                    "n_calibration": len(held), "n_test_normal": int(test.normal.sum()),
                    "n_test_anomalous": int(test.anomaly.sum()), "cpu": cpu_name(), "threads": args.threads, "alphas": {}}
    traj_test = traj_held = None
    if online_on:
        traj_held = trajectories(fresh, held)
        traj_test = trajectories(fresh, test)
        result["auroc_online"] = auroc_over_time(traj_test, test, fresh.hz_)
    days = day_plan(test, args) if args.recalibrate_day else None
    if days is not None:
        result["recalibrate_day"] = args.recalibrate_day
        result["recal_offsets"] = bool(args.recal_offsets)
        result["n_test_normal"] = int(sum(test.normal[ev].sum() for _, ev in days))
        result["n_test_anomalous"] = int(sum(test.anomaly[ev].sum() for _, ev in days))
    per_day: dict[int, dict] = {}  # day -> its offset-corrected cycles, their scores and online trajectories
    for a in alphas:
        cal_a = Calibration.from_scores(cal.scores, a)
        on = None
        if online_on:
            try:
                on = online_threshold(fresh, held, a, seed=args.seed)
            except Exception as exc:  # too few held-out cycles for this alpha
                result["alphas"][str(a)] = {"online": {"skipped": str(exc)}}
        # onset null = an anomaly of the whole cycle (friction, weight, ...): present from row 1
        onset = np.where(test.anomaly & ~np.isfinite(test.onset), 0.0, test.onset)
        if days is None:
            idx = np.arange(len(test))
            alarm = scores > cal_a.threshold
            times = None if on is None else detection_times(on, traj_test, onset, scores, cal_a.threshold)
        else:
            parts = []
            for d, (first, ev) in enumerate(days):
                cal_a.online = None if on is None else on.to_json()
                rec = recalibrate(fresh, cal_a, test[first], offsets=args.recal_offsets)
                day = per_day.setdefault(d, {"fixed": remove_offset(test[ev], rec.offset)})
                if "scores" not in day:  # the day's corrected cycles do not depend on alpha: score them once
                    day["scores"] = fresh.score(day["fixed"])
                sc = day["scores"]
                t = None
                if on is not None:
                    if "traj" not in day:
                        day["traj"] = trajectories(fresh, day["fixed"])
                    shift = rec.online_shift if rec.online_shift is not None else rec.shift
                    on_d = replace(on, mu=on.mu + shift)
                    t = detection_times(on_d, day["traj"], onset[ev], sc, rec.threshold)
                parts.append((ev, sc > rec.threshold, t))
            idx = np.concatenate([p[0] for p in parts])
            alarm = np.concatenate([p[1] for p in parts])
            times = None if on is None else DetectionTimes(*(np.concatenate([getattr(p[2], f) for p in parts])
                                                             for f in ("alarm_s", "delay_s", "online_alarm", "whole_alarm")))
        result["alphas"][str(a)] = summarise(test[idx], alarm, cal_a.threshold, times, on, traj_held, normal_settings, cats, names)
    result["seconds"] = time.perf_counter() - t0
    result["fit_seconds"] = fit_s
    md = report(result, normal_settings, cats, names)
    print(md)
    if args.out:
        out = Path(args.out)
        atomic_write_text(out / "calibration.json", json.dumps(result, indent=1))
        atomic_write_text(out / "calibration.md", md)


def rate(flags: np.ndarray) -> float:
    """Fraction of True in ``flags``; NaN (shown as "-") where there are none, e.g. no cycle of a
    category after a day's first normal session."""
    return float(flags.mean()) if flags.size else float("nan")


def summarise(test, alarm, thr, times, on, traj_held, settings, cats, names) -> dict:
    """False alarms per normal setting and recall per category (whole cycle and online) of ``test``."""
    entry: dict = {"threshold": thr,
                   "fpr": {schema.SETTINGS[s]: rate(alarm[test.normal & (test.variant == s)]) for s in settings},
                   "fpr_all": rate(alarm[test.normal]),
                   "recall": {category_label(c, names): rate(alarm[test.category == c]) for c in cats},
                   "recall_all": rate(alarm[test.anomaly])}
    if times is None or on is None:
        return entry
    oa = times.online_alarm
    ttd = {}
    for c in cats:
        sel = (test.category == c) & oa & np.isfinite(times.delay_s)
        d = times.delay_s[sel]
        ttd[category_label(c, names)] = {
            "n": int(sel.sum()), "online_recall": rate(oa[test.category == c]),
            "median_s": float(np.median(d)) if d.size else float("nan"),
            "q25_s": float(np.percentile(d, 25)) if d.size else float("nan"),
            "q75_s": float(np.percentile(d, 75)) if d.size else float("nan"),
            "before_onset": float((d < 0).mean()) if d.size else float("nan")}
    entry["online"] = {
        "delay_rows": on.delay, "n_shape": on.n_shape, "n_conformal": on.n_conformal,
        "fpr": {schema.SETTINGS[s]: rate(oa[test.normal & (test.variant == s)]) for s in settings},
        "fpr_all": rate(oa[test.normal]), "recall_all": rate(oa[test.anomaly]),
        "held_out_fpr": float((on.alarm_step(traj_held) >= 0).mean()), "time_to_detect": ttd}
    return entry


def day_plan(test, args) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per test day: (the first ``--recalibrate-day`` cycles of its first normal session, the
    day's cycles recorded after them), from the file's recording plan (``simulate.plan_cycles``)."""
    plan = {sp.sample: sp for sp in plan_cycles(args.scale, hz=100, seed=args.sim_seed)}
    order = np.array([plan[int(s)].order for s in test.sample_id])
    block = np.array([plan[int(s)].conditions.block for s in test.sample_id])
    day = np.array([plan[int(s)].conditions.day for s in test.sample_id])
    out = []
    for d in np.unique(day):
        normal = np.flatnonzero((day == d) & test.normal)
        if normal.size == 0:
            continue
        first_block = block[normal[np.argmin(order[normal])]]
        sess = normal[block[normal] == first_block]
        sess = sess[np.argsort(order[sess])][: args.recalibrate_day]
        ev = np.flatnonzero((day == d) & (order > order[sess[-1]]))
        out.append((sess, ev))
    return out


def auroc_over_time(tr, test, hz: float) -> dict[str, float]:
    """Mean per-category AUROC of the online score after 2.5, 5 and 7.5 s (a cycle that has
    ended by then counts with its final score) and at the cycles' ends."""
    from vorausad.evaluate.auroc import per_category_auroc

    out = {}
    for sec in (2.5, 5.0, 7.5):
        col = int(round(sec * hz)) - 1
        live = tr.live[:, min(col, tr.live.shape[1] - 1)]
        s = np.where(tr.lengths - 1 <= col, tr.final, live)
        ok = np.isfinite(s)
        out[f"{sec:g} s"] = float(per_category_auroc(s[ok], test.anomaly[ok], test.category[ok]).mean)
    out["end"] = float(per_category_auroc(tr.final, test.anomaly, test.category).mean)
    return out


def report(r: dict, settings: list[int], cats: list[int], names: dict) -> str:
    alphas = list(r["alphas"])
    how = "offsets + shift" if r.get("recal_offsets") else "threshold shift"
    recal = (f"; each test day recalibrated from the first {r['recalibrate_day']} cycles of its first normal session "
             f"({how}), evaluated on the day's later cycles") if r.get("recalibrate_day") else ""
    lines = [f"# Calibrated alarms: {r['method']} ({r['preset']} preset) on {Path(r['data']).name}{recal}", "",
             f"fitted on {r['n_fit']} training normals, calibrated on {r['n_calibration']} held-out ones "
             f"(seed {r['seed']}, train fraction {r['train_fraction']:g}); test: {r['n_test_normal']} normals, "
             f"{r['n_test_anomalous']} anomalies; {r['cpu']}, {r['threads']} thread(s), {r['seconds']:.0f} s", "",
             "| | " + " | ".join(f"alpha {100 * float(a):g} %" for a in alphas) + " |",
             "|---|" + "---:|" * len(alphas)]
    for s in settings:
        n = schema.SETTINGS[s]
        lines.append(f"| false alarms {n} % | " + " | ".join(pct(r["alphas"][a]["fpr"][n]) for a in alphas) + " |")
    lines.append("| **false alarms, all test normals %** | " + " | ".join(pct(r["alphas"][a]["fpr_all"]) for a in alphas) + " |")
    for c in cats:
        lab = category_label(c, names)
        lines.append(f"| recall {lab} % | " + " | ".join(pct(r["alphas"][a]["recall"][lab]) for a in alphas) + " |")
    lines.append("| **recall, all anomalies %** | " + " | ".join(pct(r["alphas"][a]["recall_all"]) for a in alphas) + " |")
    if "auroc_online" in r:
        lines += ["", "Mean AUROC % of the online score after " + ", ".join(
            f"{k}: {100 * v:.1f}" for k, v in r["auroc_online"].items()) + " (end = the whole-cycle score)"]
    for a in alphas:
        on = r["alphas"][a].get("online")
        if not on:
            continue
        lines += ["", f"## Online alarms at alpha {100 * float(a):g} %", ""]
        if "skipped" in on:
            lines.append(f"skipped: {on['skipped']}")
            continue
        lines += [f"look-ahead {on['delay_rows']} rows; threshold shape from {on['n_shape']}, quantile from "
                  f"{on['n_conformal']} held-out cycles; online false alarms: held-out training normals "
                  f"{pct(on['held_out_fpr'])} %, test normals {pct(on['fpr_all'])} % ("
                  + ", ".join(f"{k} {pct(v)} %" for k, v in on["fpr"].items()) + ")", "",
                  "| category | whole-cycle recall % | online recall % | time to detect, median s | IQR s | alarms before onset % |",
                  "|---|---:|---:|---:|---:|---:|"]
        for c in cats:
            lab = category_label(c, names)
            t = on["time_to_detect"][lab]
            iqr = "-" if not np.isfinite(t["q25_s"]) else f"{t['q25_s']:.2f} - {t['q75_s']:.2f}"
            med = "-" if not np.isfinite(t["median_s"]) else f"{t['median_s']:.2f}"
            lines.append(f"| {lab} | {pct(r['alphas'][a]['recall'][lab])} | {pct(t['online_recall'])} | {med} | {iqr} | {pct(t['before_onset'])} |")
        lines.append(f"| **all** | {pct(r['alphas'][a]['recall_all'])} | {pct(on['recall_all'])} | | | |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
