"""Calibration of the simulator: the figures and tables of docs/simulator.md.

    python benchmarks/sim_calibration.py [--normals 24] [--per-type 6] [--figures docs/figures]
                                         [--auroc FILE] [--divider 4]

1. ``sim_normal_cycle.png``: joint velocity, torque sensor A and motor current iq of every axis
   over ``--normals`` normal cycles (grey), their mean (blue), one cycle (black), and the 4.5 s
   mark up to which all cycles are identical.
2. ``sim_anomalies.png``: an anomalous cycle against its normal twin (same can position, same
   sensor noise, anomaly removed) for a foam collision and for losing the can.
3. The noise-to-effect table: for ``--per-type`` cycles of each anomaly type (spread over its
   settings), the effect is the twin difference, the noise the difference between a normal cycle
   and its nearest other normal cycle; both standardised per signal with the normal cycles' std.
   ``mean ratio`` = RMS(noise) / RMS(effect) over the whole cycle; ``peak ratio`` = the same for
   the largest 0.2 s window (what a detector of short events sees); the three signals carrying
   most of the effect are listed.
4. With ``--auroc FILE`` (a file written by ``vorausad simulate``): per-category AUROC of 1-NN and
   PCA (81 % variance, as the paper's 90 components) next to the paper's, with the Spearman rank
   correlation and the mean.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vorausad.schema import CATEGORY_LABELS, MACHINE_SIGNALS
from vorausad.simulate.anomalies import CATEGORY_SETTINGS
from vorausad.simulate.cycle import CycleResult, CycleSpec, simulate_cycles

#: The paper's Table "results": (1-NN, PCA, MVT-Flow) AUROC per category.
PAPER = {
    0: (74.8, 76.4, 96.6),
    10: (80.8, 87.0, 99.8),
    5: (100.0, 100.0, 95.3),
    6: (68.7, 70.1, 96.2),
    1: (75.0, 79.2, 94.1),
    2: (69.6, 73.9, 87.5),
    3: (74.5, 75.7, 84.7),
    4: (82.8, 83.6, 88.3),
    7: (63.7, 64.2, 85.1),
    8: (63.0, 71.6, 100.0),
    9: (93.4, 92.1, 100.0),
    11: (83.6, 85.9, 96.1),
}


def _matrix(r: CycleResult, n: int) -> np.ndarray:
    return np.stack([r.signals[k][:n] for k in MACHINE_SIGNALS], 1)


def normal_figure(normals: list[CycleResult], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stems = (("joint_velocity", "joint velocity (rad/s)"), ("torque_sensor_a", "torque sensor A (Nm)"), ("motor_iq", "motor iq (A)"))
    fig, axes = plt.subplots(len(stems), 6, figsize=(22, 8.5), sharex=True)
    n = min(r.n_rows for r in normals)
    t = normals[0].time[:n]
    for row, (stem, label) in enumerate(stems):
        for axis in range(6):
            ax = axes[row, axis]
            data = np.stack([r.signals[f"{stem}_{axis + 1}"][:n] for r in normals])
            for cycle in data:
                ax.plot(t, cycle, color="0.75", lw=0.5)
            ax.plot(t, data.mean(0), color="tab:blue", lw=1.0)
            ax.plot(normals[0].time, normals[0].signals[f"{stem}_{axis + 1}"], color="k", lw=0.7)
            ax.axvline(4.5, color="tab:red", lw=0.8, ls="--")
            if row == 0:
                ax.set_title(f"axis {axis + 1}")
            if axis == 0:
                ax.set_ylabel(label)
            if row == len(stems) - 1:
                ax.set_xlabel("time (s)")
    fig.suptitle(f"{len(normals)} simulated normal cycles (grey), mean (blue), one cycle (black); identical up to 4.5 s (red)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def anomaly_figure(pairs: list[tuple[str, str, CycleResult, CycleResult]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(pairs), 2, figsize=(14, 3.2 * len(pairs)))
    for row, (title, signal, anomalous, twin) in enumerate(pairs):
        onset = anomalous.onset if anomalous.onset is not None else 0.0
        for col, (lo, hi) in enumerate(((0.0, anomalous.time[-1]), (onset - 0.4, onset + 1.2))):
            ax = axes[row, col]
            ax.plot(twin.time, twin.signals[signal], color="tab:blue", lw=0.8, label="normal twin")
            ax.plot(anomalous.time, anomalous.signals[signal], color="tab:orange", lw=0.8, label="anomalous")
            ax.axvline(onset, color="tab:red", lw=0.8, ls="--", label="recorded onset")
            ax.set_xlim(lo, hi)
            ax.set_title(f"{title}: {signal}" + (" (zoom)" if col else ""))
            ax.set_xlabel("time (s)")
        axes[row, 0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def noise_to_effect(normals: list[CycleResult], per_type: int, seed: int) -> list[tuple[int, float, float, str]]:
    n = min(r.n_rows for r in normals)
    base = np.stack([_matrix(r, n) for r in normals])
    sd = base.reshape(-1, base.shape[-1]).std(0) + 1e-9
    win = 20  # 0.2 s at 100 Hz

    def stats(diff: np.ndarray) -> tuple[float, float]:
        per_step = np.sqrt((diff**2).sum(1))
        windows = np.convolve(per_step**2, np.ones(win) / win, mode="valid")
        return float(np.sqrt((per_step**2).mean())), float(np.sqrt(windows.max()))

    noise = []
    for i in range(len(base)):
        dist = [np.abs(base[i] - base[j]).sum() for j in range(len(base)) if j != i]
        j = [j for j in range(len(base)) if j != i][int(np.argmin(dist))]
        noise.append(stats((base[i] - base[j]) / sd))
    noise_mean = float(np.median([x[0] for x in noise]))
    noise_peak = float(np.median([x[1] for x in noise]))
    rows = []
    for c in sorted(PAPER, key=lambda c: list(CATEGORY_LABELS).index(c)):
        settings = CATEGORY_SETTINGS[c]
        specs = [CycleSpec(10_000 + 100 * c + j, c, settings[(j * max(1, len(settings) // per_type)) % len(settings)], np.random.SeedSequence(seed, spawn_key=(c, j))) for j in range(per_type)]
        anomalous = simulate_cycles(specs)
        twins = simulate_cycles(specs, anomaly=False)
        means, peaks, share = [], [], np.zeros(len(MACHINE_SIGNALS))
        for a, b in zip(anomalous, twins):
            m = min(a.n_rows, b.n_rows)
            d = (_matrix(a, m) - _matrix(b, m)) / sd
            mean, peak = stats(d)
            means.append(mean)
            peaks.append(peak)
            share += (d**2).sum(0)
        top = ", ".join(MACHINE_SIGNALS[i] for i in np.argsort(share)[::-1][:3])
        rows.append((c, noise_mean / max(np.median(means), 1e-12), noise_peak / max(np.median(peaks), 1e-12), top))
    return rows


def auroc_table(path: Path, divider: int) -> tuple[list[tuple[int, float, float]], list[str]]:
    import torch
    from scipy.stats import spearmanr

    from vorausad.data import load_voraus
    from vorausad.evaluate.auroc import roc_auc
    from vorausad.models.registry import make_detector

    torch.set_num_threads(1)
    data = load_voraus(path, frequency_divider=divider)
    test = data.test
    normal = ~test.anomaly
    out: dict[str, dict[int, float]] = {}
    for name, params in (("1nn", {}), ("pca", {"n_components": 0.81})):
        scores = make_detector(name, **params).fit(data.train).score(test)
        out[name] = {}
        for c in PAPER:
            sel = test.category == c
            labels = np.r_[np.zeros(normal.sum()), np.ones(sel.sum())]
            out[name][c] = 100 * roc_auc(labels, np.r_[scores[normal], scores[sel]])
    rows = [(c, out["1nn"][c], out["pca"][c]) for c in PAPER]
    summary = []
    for k, name in enumerate(("1-NN", "PCA")):
        ours = np.array([r[1 + k] for r in rows])
        paper = np.array([PAPER[r[0]][k] for r in rows])
        rho = spearmanr(ours, paper).statistic
        summary.append(f"{name}: mean {ours.mean():.1f} (paper {paper.mean():.1f}), Spearman rank correlation with the paper {rho:.2f}")
    return rows, summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--normals", type=int, default=24)
    parser.add_argument("--per-type", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--auroc", type=Path, default=None)
    parser.add_argument("--divider", type=int, default=4)
    args = parser.parse_args()
    args.figures.mkdir(parents=True, exist_ok=True)
    normals = simulate_cycles([CycleSpec(i, 12, 72, np.random.SeedSequence(args.seed, spawn_key=(i,))) for i in range(args.normals)])
    normal_figure(normals, args.figures / "sim_normal_cycle.png")
    lengths = [r.n_rows for r in normals]
    print(f"normal cycles: {min(lengths)}-{max(lengths)} rows (median {int(np.median(lengths))}) at 100 Hz")
    pairs = []
    for title, c, setting, signal in (("collision with foam", 2, 32, "torque_sensor_a_2"), ("losing the can", 6, 50, "torque_sensor_a_4")):
        spec = [CycleSpec(90_000 + c, c, setting, np.random.SeedSequence(args.seed, spawn_key=(90_000 + c,)))]
        pairs.append((title, signal, simulate_cycles(spec)[0], simulate_cycles(spec, anomaly=False)[0]))
    anomaly_figure(pairs, args.figures / "sim_anomalies.png")
    print("\n| anomaly type | mean noise/effect | peak noise/effect | most affected signals |")
    print("|---|---:|---:|---|")
    for c, mean_ratio, peak_ratio, top in noise_to_effect(normals, args.per_type, args.seed):
        print(f"| {CATEGORY_LABELS[c]} | {mean_ratio:.2f} | {peak_ratio:.2f} | {top} |")
    if args.auroc is not None:
        print("\n| anomaly type | 1-NN sim | 1-NN paper | PCA sim | PCA paper |")
        print("|---|---:|---:|---:|---:|")
        rows, summary = auroc_table(args.auroc, args.divider)
        for c, knn, pca in rows:
            print(f"| {CATEGORY_LABELS[c]} | {knn:.1f} | {PAPER[c][0]:.1f} | {pca:.1f} | {PAPER[c][1]:.1f} |")
        print("\n" + "\n".join(summary))


if __name__ == "__main__":
    main()
