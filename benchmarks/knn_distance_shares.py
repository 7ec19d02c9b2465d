"""Which signals make up 1-NN's distance, and which of them decide how it varies between normals.

1-NN (paper setting) scores a cycle by its L1 distance to the nearest training cycle, summed over
all 130 standardised signals and all steps. A category is found only when its change of that sum
stands out against how the sum varies between normal cycles. This splits the distance of every
test normal (and of the cycles of ``--category``) into signal kinds (``motor_iq``,
``supply_voltage``, ... each over its six axes) and prints per kind: its mean part of the
distance, the std of that part over the test normals, its share of the variance of the total
(covariance with the total / variance of the total; the shares sum to 1), the category's mean
minus the normals', and the mean part per test-normal setting (the recording sessions' drift).
A kind with a large variance share and no anomaly signal is nuisance that hides the anomalies
(docs/experiments/simulator-v10-dev.md). The parts add up to the detector's score: the distance
runs over every step where either cycle is real (the paper's zero-padded comparison)::

    python benchmarks/knn_distance_shares.py [--data FILE | --seed 1 --scale 0.3] [--category 3] [--top 12]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from _devset import development_set, option_problem

from vorausad import schema
from vorausad.data import load_voraus
from vorausad.errors import VorausadError
from vorausad.models.base import fit_length
from vorausad.models.knn import NearestNeighborDetector

CHUNK = 32


def distance_parts(detector: NearestNeighborDetector, episodes, kinds: list[str]) -> np.ndarray:
    """(N, K) summed |x - x_nn| per signal kind of every cycle of ``episodes``: the detector's
    default (``steps="union"``) distance, split; padding is 0 in both cycles, so the steps past
    the shorter one's end count with the longer one's values, as in the score."""
    column = np.array([kinds.index(schema.signal_stem(n)) for n in episodes.signal_names])
    out = np.zeros((len(episodes), len(kinds)))
    for a in range(0, len(episodes), CHUNK):
        part = episodes[a : a + CHUNK]
        idx, _ = detector.neighbors(part)
        fitted = fit_length(part, detector.n_steps_)
        x = np.where(fitted.mask[..., None], fitted.x, 0.0).astype(np.float64)
        per_signal = np.abs(x - detector.x_train_[idx].astype(np.float64)).sum(axis=1)  # (n, S)
        for k in range(len(kinds)):
            out[a : a + CHUNK, k] = per_signal[:, column == k].sum(axis=1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="official-layout parquet file (default: the development set)")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed of the development set (not 0)")
    parser.add_argument("--scale", type=float, default=0.3)
    parser.add_argument("--category", type=int, default=3, help="anomaly category to set against the normals (default 3, cable collisions)")
    parser.add_argument("--top", type=int, default=12, help="signal kinds listed, by variance share (>= 1)")
    args = parser.parse_args(argv)
    if args.top < 1:
        print(f"error: --top must be at least 1, got {args.top}", file=sys.stderr)
        return 2
    if args.category not in schema.ANOMALY_CATEGORIES:
        print(f"error: --category must be an anomaly category (0-11), got {args.category}", file=sys.stderr)
        return 2
    problem = option_problem(args.seed, args.scale) if args.data is None else None
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    if args.data is not None and not args.data.is_file():
        print(f"error: file not found: {args.data}", file=sys.stderr)
        return 2
    try:
        ds = load_voraus(args.data) if args.data is not None else development_set(args.seed, args.scale)
    except VorausadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    test = ds.test
    normal = test.category == schema.NORMAL_CATEGORY
    other = test.category == args.category
    if not other.any():
        print(f"error: no test cycles of category {args.category}", file=sys.stderr)
        return 2
    if normal.sum() < 2:
        print(f"error: {normal.sum()} test normal(s); the variance shares need at least 2", file=sys.stderr)
        return 2
    detector = NearestNeighborDetector().fit(ds.train)
    kinds = list(dict.fromkeys(schema.signal_stem(n) for n in test.signal_names))
    keep = np.where(normal | other)[0]
    parts = distance_parts(detector, test[keep], kinds)
    is_normal = normal[keep]
    total = parts[is_normal].sum(axis=1)
    share = np.array([np.cov(parts[is_normal, k], total, bias=True)[0, 1] for k in range(len(kinds))]) / total.var()
    settings = sorted(set(test.variant[normal].tolist()))
    setting_of = test.variant[keep]
    print(f"1-NN distance of {is_normal.sum()} test normals: mean {total.mean():.0f}, std {total.std():.0f}; category {args.category} ({test.category_name(args.category)}): {(~is_normal).sum()} cycles")
    head = "".join(f"{schema.setting_name(s)[:9]:>10}" for s in settings)
    print(f"{'signal kind':<22}{'mean':>8}{'std':>8}{'var share':>10}{'cat-nrm':>9}{head}")
    for k in np.argsort(-share)[: args.top]:
        by_setting = "".join(f"{parts[is_normal & (setting_of == s), k].mean():10.0f}" for s in settings)
        delta = parts[~is_normal, k].mean() - parts[is_normal, k].mean()
        print(f"{kinds[k]:<22}{parts[is_normal, k].mean():8.0f}{parts[is_normal, k].std():8.0f}{share[k]:10.2f}{delta:+9.0f}{by_setting}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
