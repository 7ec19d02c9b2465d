"""Which part of the simulator's normal variation costs the sequence methods most?

Simulates a development set (simulator seed 1, default scale 0.3) with one nuisance source
switched off at a time and prints 1-NN's and PCA's mean AUROC (paper settings) on each:

- ``none``: the simulator as it is;
- ``noise``: no velocity-loop quantisation noise (``dynamics.VELOCITY_QUANT_GAIN = 0``);
- ``drift``: nominal session conditions for every cycle (no thermal drift, no zero errors);
- ``jitter``: no start jitter of the first move, the recorder's first row always at 0;
- ``held``: no torque held at standstill;
- ``play``: no lost motion and no torque-sensor hysteresis;
- ``supply``: no temperature drift of the bus set point and of the drives' supply readings;
- ``cable-fit``: not a nuisance source but version 9's fit of the cable obstacles' force
  (``anomalies.OBSTACLE_FORCE`` of settings 38-41 back to 1, the prior of ``_obstacle``).

With ``--category N`` it also prints each method's AUROC on that category and, per setting of
it, the median 108-feature max |z| of its test cycles beside the real file's
(``benchmark.audit.REAL_SETTING_MEDIAN_MAX_Z``): whether a variant that helps the sequence
methods keeps the published features' shift of the real file.

    .venv/bin/python benchmarks/sim_ablation.py [--scale 0.3] [--off none,noise,drift,...] [--category 3]

The patched constants live only in this process (the simulation runs with worker processes
forked from it); nothing is written into the package.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np
from _devset import option_problem

from vorausad.benchmark.audit import REAL_SETTING_MEDIAN_MAX_Z, cycle_statistics, run_audit
from vorausad.benchmark.runner import run_benchmark
from vorausad.data import load_voraus
from vorausad.simulate import anomalies as an
from vorausad.simulate import cycle as cyc
from vorausad.simulate import dataset as ds_mod
from vorausad.simulate import dynamics as dyn
from vorausad.simulate import sensors as sen
from vorausad.simulate import sessions as ses
from vorausad.simulate import simulate_dataset

OFF = ("none", "noise", "drift", "jitter", "held", "play", "supply", "cable-fit")


def switch_off(what: str) -> None:
    """Patch the simulator's module constants so that source ``what`` is absent."""
    if what == "noise":
        dyn.VELOCITY_QUANT_GAIN = np.zeros(6)
    elif what == "drift":
        original = ses.session_conditions

        def nominal(blocks, rng):  # type: ignore[no-untyped-def]
            return [[ses.NOMINAL for _ in cycles] for cycles in original(blocks, rng)]

        ds_mod.session_conditions = nominal
    elif what == "jitter":
        cyc.START_JITTER_S = 0.0
        cyc.FIRST_STAMP_ZERO_P = 1.0
    elif what == "held":
        dyn.HELD_FRICTION = (0.0, 0.0)
    elif what == "play":
        sen.LOST_MOTION = np.zeros(6)
        constants = dataclasses.replace(sen.robot_constants(), hysteresis_a=np.zeros(6), hysteresis_b=np.zeros(6))
        sen.robot_constants = lambda: constants
    elif what == "supply":
        ses.SUPPLY_PER_K = 0.0
        sen.SUPPLY_READING_PER_K = 0.0
    elif what == "cable-fit":
        for setting in an.CATEGORY_SETTINGS[3]:
            an.OBSTACLE_FORCE[setting] = 1.0
    elif what != "none":
        raise SystemExit(f"error: unknown source '{what}'; choose from {', '.join(OFF)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--off", default=",".join(OFF))
    ap.add_argument("--category", type=int, default=None, help="also print this anomaly category's AUROC and its settings' feature shift")
    args = ap.parse_args()
    unknown = [w for w in args.off.split(",") if w not in OFF]
    problem = option_problem(args.seed, args.scale)
    if problem is None and args.category is not None and args.category not in an.CATEGORY_SETTINGS:
        problem = f"--category must be an anomaly category (0-11), got {args.category}"
    if problem is None and unknown:
        problem = f"unknown source '{unknown[0]}'; choose from {', '.join(OFF)}"
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        raise SystemExit(2)
    import multiprocessing as mp

    for what in args.off.split(","):
        # a fresh process per variant, so that one variant's patches never reach the next
        ctx = mp.get_context("fork")
        proc = ctx.Process(target=_one, args=(what, args.scale, args.seed, args.category))
        proc.start()
        proc.join()
        if proc.exitcode != 0:
            print(f"error: variant '{what}' failed (exit code {proc.exitcode}); see above", file=sys.stderr)
            raise SystemExit(1)


def _one(what: str, scale: float, seed: int, category: int | None = None) -> None:
    switch_off(what)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sim.parquet"
        simulate_dataset(path, scale=scale, seed=seed, workers=2)
        data = load_voraus(path)
        outcome = run_benchmark(data, ["1nn", "pca"], preset="paper", n_seeds=1)
        medians = run_audit(cycle_statistics(path)).row("108-feature max |z|").median_per_setting if category is not None else {}
    res = outcome.results
    means = {m: 100 * res.summary(m).overall_mean for m in res.methods()}
    print(f"off: {what:<9} " + "  ".join(f"{m} {v:.1f}" for m, v in means.items()), flush=True)
    if category is not None:
        print(f"    category {category}: " + "  ".join(f"{m} {100 * res.summary(m).mean.get(category, float('nan')):.1f}" for m in res.methods()), flush=True)
        shifts = [f"{s} {medians.get(s, float('nan')):.2f} (real {REAL_SETTING_MEDIAN_MAX_Z.get(s, float('nan')):.2f})" for s in an.CATEGORY_SETTINGS[category]]
        print("    median 108-feature max |z| per setting: " + ", ".join(shifts), flush=True)


if __name__ == "__main__":
    main()
