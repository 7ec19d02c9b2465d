"""Length bias of every detector's score on a simulated *development* set (label-free check).

For each detector (quick preset unless ``--preset``, with its frequency divider): fit on 80 % of the training normals,
score the 20 % held out, and print the Spearman rank correlation of their scores with their
lengths (real steps) for the default score and every alternative aggregation the detector
offers (``score_reduce``; 1-NN: also ``steps``), next to the same correlation among the test
normals and the development test split's mean AUROC. The criterion (``evaluate.length``) is
|rho| <= 0.2 on the held-out *training* normals; the AUROC is shown, never used to choose.

    .venv/bin/python benchmarks/length_bias.py [--seed 1] [--scale 0.2] [--methods all] [--folds K] [--preset quick]

A detector's per-step scores at rest and in motion can differ more once it is trained longer (a
flow's NLL at rest falls far below its NLL in motion), so a check at the quick preset does not
stand for the paper preset: ``--preset paper`` runs the same check there.

With ``--folds K`` (K >= 2) the training normals are cross-fitted instead: K seeded folds, each
scored by a model fitted on the other K - 1; the row shows the mean over the folds (of the
held-out rho, the test normals' rho and the AUROC) and each fold's held-out rho, so that every
training normal counts once (a correlation over n cycles has a sampling error of about
1 / sqrt(n): 0.16 for 38 cycles, 0.05 for 474).

The benchmark's data uses simulator seed 0; this script uses another seed. With
``--benchmark-data`` it runs on the benchmark's own data instead (simulator seed 0 at
``--scale``, e.g. 0.1 = ``make demo``'s), to *report* the test AUROC of each aggregation before
and after a choice made elsewhere; nothing may be chosen from that output.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch
from _devset import development_set

from vorausad.benchmark.runner import downsample
from vorausad.errors import ConfigError
from vorausad.evaluate import per_category_auroc
from vorausad.evaluate.length import LENGTH_BIAS_LIMIT, length_correlation
from vorausad.models.params import preset_setting
from vorausad.models.registry import available_detectors, get_detector_class

#: Scoring-only alternatives per detector: (label, attributes to set on the fitted detector).
VARIANTS: dict[str, list[tuple[str, dict[str, str]]]] = {
    "1nn": [("union sum (paper, default)", {}), ("common mean", {"steps": "common", "score_reduce": "mean"}), ("test sum", {"steps": "test", "score_reduce": "sum"}), ("window_max 2 s", {"steps": "union", "score_reduce": "window_max"})],
    "hmm": [("default", {})],
    "mvt-flow": [("window_max 2 s (default)", {}), ("mean", {"score_reduce": "mean"}), ("sum", {"score_reduce": "sum"})],
    "ganf": [("window_max 2 s (default)", {}), ("mean (before)", {"score_reduce": "mean"}), ("sum", {"score_reduce": "sum"})],
}
DEFAULT_VARIANTS = [("mean (default)", {}), ("sum", {"score_reduce": "sum"})]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (default 1)")
    ap.add_argument("--scale", type=float, default=0.2, help="scale of the development set (default 0.2)")
    ap.add_argument("--methods", default="all")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--preset", default="quick", help="preset of every detector (default quick; paper: the paper's settings)")
    ap.add_argument("--benchmark-data", action="store_true",
                    help="the benchmark's data (simulator seed 0) instead of a development set: for reporting only")
    ap.add_argument("--folds", type=int, default=0, help="cross-fit the training normals in K folds (default: one 80/20 split)")
    args = ap.parse_args()
    if args.folds == 1 or args.folds < 0:
        ap.error("--folds must be 0 (one 80/20 split) or at least 2")
    methods = available_detectors() if args.methods == "all" else args.methods.split(",")
    try:  # names first: the development set can take minutes to build
        settings = {name: preset_setting(name, get_detector_class(name).presets, args.preset) for name in methods}
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    torch.set_num_threads(args.threads)
    if args.benchmark_data:
        from vorausad.data import load_voraus
        from vorausad.simulate import default_dataset

        ds = load_voraus(default_dataset(scale=args.scale, hz=100, seed=0))
        print(f"the benchmark's data (simulator seed 0, scale {args.scale:g}): AUROC reported, nothing chosen here")
    else:
        ds = development_set(args.seed, args.scale)
    order = np.random.default_rng(0).permutation(len(ds.train))
    if args.folds:
        splits = [(np.sort(np.concatenate([f for j, f in enumerate(np.array_split(order, args.folds)) if j != k])),
                   np.sort(np.array_split(order, args.folds)[k])) for k in range(args.folds)]
    else:
        cut = int(round(0.8 * len(order)))
        splits = [(np.sort(order[:cut]), np.sort(order[cut:]))]
    held_n = sum(len(h) for _, h in splits)
    how = f"{args.folds}-fold cross-fitted" if args.folds else "one 80/20 split"
    print(f"preset: {args.preset}")
    print(f"held-out training normals: {held_n} ({how}), test normals: {int((~ds.test.anomaly).sum())}; limit |rho| <= {LENGTH_BIAS_LIMIT}")
    print(f"{'method':<10} {'score':<28} {'rho held-out':>12} {'rho test normals':>17} {'mean AUROC %':>13}")
    for name in methods:
        cls = get_detector_class(name)
        setting = settings[name]
        params = dict(setting.params)
        divider = setting.frequency_divider
        train = downsample(ds.train, divider)
        test = downsample(ds.test, divider)
        normals = test[~test.anomaly]
        variants = VARIANTS.get(name, DEFAULT_VARIANTS)
        rows: list[list[tuple[float, float, float]]] = [[] for _ in variants]
        fit_s = 0.0
        for fit_idx, held_idx in splits:
            start = time.perf_counter()
            det = cls(**params).fit(train[fit_idx])
            fit_s += time.perf_counter() - start
            held = train[held_idx]
            for row, (_, attrs) in zip(rows, variants):
                for k, v in attrs.items():
                    setattr(det, k, v)
                res = per_category_auroc(det.score(test), test.anomaly, test.category)
                row.append((length_correlation(det.score(held), held.mask.sum(1)),
                            length_correlation(det.score(normals), normals.mask.sum(1)), 100 * res.mean))
        for row, (label, _) in zip(rows, variants):
            rho_h, rho_t, auroc = np.mean(row, axis=0)
            flag = "" if abs(rho_h) <= LENGTH_BIAS_LIMIT else "  <-- above the limit"
            folds = f"  folds {' '.join(f'{r[0]:+.2f}' for r in row)}" if len(row) > 1 else ""
            print(f"{name:<10} {label:<28} {rho_h:>+12.2f} {rho_t:>+17.2f} {auroc:>13.1f}{flag}{folds}")
        print(f"{'':<10} (fit {fit_s:.0f} s)")


if __name__ == "__main__":
    main()
