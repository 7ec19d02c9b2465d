"""How the published 108 features of a simulated file's normals follow the joint temperature.

    python benchmarks/features_vs_temperature.py --seed 1 [--scale 1.0] [--data FILE] [--stems motor_iq,...]

The simulator's recording plan (``simulate.dataset.plan_cycles`` of ``--seed`` / ``--scale``)
says at which joint temperature each cycle was recorded (``Conditions.warm_delta_k``: kelvin from
the warm operating temperature). Prints the temperature range of the training and of the test
normals, and per feature (mean, std and RMS of each channel), z-scored against the published 570
fitting cycles: the slope of z against the temperature of the feature's joint over all normals,
and the spread (std) of the per-day means of z. Without ``--data`` the cached file of the seed is
simulated (``simulate.dataset.default_dataset``).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from vorausad.benchmark.audit import cycle_statistics, published_feature_names, published_features, published_split
from vorausad.errors import VorausadError
from vorausad.simulate.dataset import default_dataset, plan_cycles


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--data", default=None, help="the simulated file of --seed / --scale (default: the cached one)")
    ap.add_argument("--stems", default="motor_iq,joint_velocity,torque_sensor_a")
    args = ap.parse_args()
    try:
        path = args.data or default_dataset(scale=args.scale, seed=args.seed)
        stats = cycle_statistics(path)
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    plan = {s.sample: s for s in plan_cycles(args.scale, hz=100, seed=args.seed)}
    if set(int(s) for s in stats.sample_id) - set(plan):
        print(f"error: {path} is not the simulated file of seed {args.seed} at scale {args.scale:g}", file=sys.stderr)
        return 2
    fit, _ = published_split(stats, 0)
    feats, names = published_features(stats), np.array(published_feature_names())
    z = (feats - feats[fit].mean(0)) / feats[fit].std(0)
    cold = np.array([plan[int(s)].conditions.warm_delta_k for s in stats.sample_id])
    day = np.array([plan[int(s)].conditions.day for s in stats.sample_id])
    normal = np.flatnonzero(~stats.anomaly)
    test = np.flatnonzero(~stats.anomaly & ~stats.train)
    for label, idx in (("training normals", np.flatnonzero(stats.train)), ("test normals", test)):
        lo, med, hi = np.percentile(cold[idx], [5, 50, 95], axis=0)
        print(f"{label}: kelvin from warm per joint, median {np.round(med, 1)}, 5 % {np.round(lo, 1)}, 95 % {np.round(hi, 1)}")
    print(f"{'feature':28s} {'dz/dK':>7s} {'day spread':>10s}")
    for stem in args.stems.split(","):
        for k, name in enumerate(names):
            stat, channel = name.split(":")
            if channel.rsplit("_", 1)[0] != stem or stat not in ("mean", "std", "rms"):
                continue
            axis = int(channel.rsplit("_", 1)[1]) - 1
            slope = np.polyfit(cold[normal, axis], z[normal, k], 1)[0]
            day_means = [z[normal[day[normal] == d], k].mean() for d in np.unique(day[normal])]
            print(f"{name:28s} {slope:+7.3f} {np.std(day_means):10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
