"""Development scripts under benchmarks/: bad input is one ``error`` line and exit code 2."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


#: The real fixture (``../shared`` beside the repository).
FIXTURE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"

def _run(*args: str, script: str = "drift_grid.py") -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("FOO=1",), "not a numeric constant of simulate.sessions: 'FOO'"),
        (("JOINT_RISE_K=3",), "not a numeric constant of simulate.sessions: 'JOINT_RISE_K'"),
        (("TRAIN_DAYS=x",), "not a number for TRAIN_DAYS: 'x'"),
        (("1:2:3",), "expected ZERO:COULOMB:VISCOUS:TAU or NAME=VALUE"),
        (("TRAIN_DAYS=1", "--seed", "0"), "seed 0 is the benchmark's data"),
    ],
)
def test_drift_grid_refuses_bad_settings_before_simulating(args: tuple[str, ...], message: str) -> None:
    res = _run(*args)
    assert res.returncode == 2, res.stderr
    errors = [line for line in res.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0], res.stderr
    assert "Traceback" not in res.stderr


def _script_module(name: str) -> ModuleType:
    """Import ``benchmarks/<name>.py`` (its own imports of ``_devset`` etc. resolve there)."""
    import importlib

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))


def _bench_mvt_flow() -> object:
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_mvt_flow", ROOT / "benchmarks" / "bench_mvt_flow.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_mvt_flow_ceiling_covers_exactly_the_flows_flops() -> None:
    """The kernels' ceiling weighs each kernel shape by its FLOPs in the flow: together they must be
    every FLOP torch's counter sees in one forward pass (paper network, 1 and 0 hidden layers)."""
    import torch

    bench = _bench_mvt_flow()
    steps = 40
    for hidden in (1, 0):
        flow = bench.build(hidden)  # type: ignore[attr-defined]
        x = torch.randn(1, steps, 130)
        counted = bench.count_flops(lambda flow=flow, x=x: flow.nll_steps(x))  # type: ignore[attr-defined]
        jobs = bench._kernel_jobs(steps, 130, hidden, 1, torch.float32, False)  # type: ignore[attr-defined]
        assert sum(v[2] for v in jobs.values()) == pytest.approx(counted, rel=1e-9)
        xt = torch.randn(1, steps, 130)

        def train_step(flow: torch.nn.Module = flow, xt: torch.Tensor = xt) -> None:
            flow.nll_steps(xt).sum().backward()  # type: ignore[operator]

        counted_train = bench.count_flops(train_step)  # type: ignore[attr-defined]
        train = bench._kernel_jobs(steps, 130, hidden, 1, torch.float32, True)  # type: ignore[attr-defined]
        assert sum(v[2] for v in train.values()) == pytest.approx(counted_train, rel=1e-9)
        assert counted_train < 3 * counted  # the data needs no gradient


def test_bench_mvt_flow_times_the_channel_first_baseline() -> None:
    """The baseline layout computes the network's own function, and the script prints its ratio."""
    import torch

    bench = _bench_mvt_flow()
    flow = bench.build(1).double()  # type: ignore[attr-defined]
    x = torch.randn(2, 30, 130, dtype=torch.float64)
    assert torch.allclose(bench.channel_first_nll(flow, x), flow.nll_steps(x), atol=1e-8)  # type: ignore[attr-defined]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_mvt_flow.py"), "--steps", "20", "--repeats", "1",
                          "--threads", "1", "--no-ceilings"], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "vs fp32 chfirst" in res.stdout and "training step (32 cycles) fp32 chfirst" in res.stdout


def test_bench_mvt_flow_ceilings_from_interleaved_times() -> None:
    """The kernels' ceiling is the FLOP-weighted harmonic combination of each kernel's own speed,
    from the times of the same interleaved rounds as the flow (keys named by mode and precision)."""
    bench = _bench_mvt_flow()
    jobs = bench.ceiling_jobs(20, 130, 1, 1, False, False)  # type: ignore[attr-defined]
    fns = bench.ceiling_fns(jobs, "inference")  # type: ignore[attr-defined]
    assert set(fns) == {f"ceiling inference {k} fp32" for k in ("wide conv", "hidden 1x1", "output 1x1", "4096^2 matmul")}
    speeds = {"wide conv": 100e9, "hidden 1x1": 50e9, "output 1x1": 25e9, "4096^2 matmul": 200e9}
    times = {f"ceiling inference {k} fp32": jobs["fp32"][k][1] / v for k, v in speeds.items()}
    ceil = bench.ceilings(jobs, times, "inference")  # type: ignore[attr-defined]
    assert ceil["inference wide conv fp32"] == pytest.approx(100.0)
    assert ceil["4096^2 matmul fp32"] == pytest.approx(200.0)
    flop = {k: jobs["fp32"][k][2] for k in ("wide conv", "hidden 1x1", "output 1x1")}
    expected = sum(flop.values()) / sum(flop[k] / speeds[k] for k in flop) / 1e9
    assert ceil["inference kernels fp32"] == pytest.approx(expected)
    assert 25.0 < ceil["inference kernels fp32"] < 100.0


@pytest.mark.skipif(sys.platform != "linux", reason="glibc's mallopt")
def test_bench_malloc_compares_both_variants() -> None:
    """A tiny run: every workload with both variants, its page faults, the ratio and the peak memory."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_malloc.py"), "--steps", "20", "--rounds", "1",
                          "--calls", "1", "--threads", "1"], capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    rows = [line for line in res.stdout.splitlines() if " faults)" in line]
    assert {r.split()[0] + " " + r.split()[1] for r in rows} >= {"training fp32", "scoring fp32"}
    assert all(r.count(" faults)") == 2 and " retained " in r and r.split()[-1].startswith("x") for r in rows)
    assert "peak RSS of a child" in res.stdout


def test_bench_compile_scoring_compares_compiled_scores_with_eager_ones() -> None:
    """A tiny run (traced by the eager backend): both modes timed, the compiled scores equal to the eager ones."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_compile_scoring.py"), "--steps", "30", "--cycles", "5",
                          "--repeats", "1", "--threads", "1", "--precision", "fp32", "--backend", "eager"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    diffs = [float(line.rsplit(" ", 1)[1]) for line in res.stdout.splitlines() if "max relative difference" in line]
    assert len(diffs) == 2 and diffs[0] == 0.0 and diffs[1] < 1e-5
    assert sum(" ms/cycle (median of 1)" in line for line in res.stdout.splitlines()) == 2
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_compile_scoring.py"), "--cycles", "0"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2 and res.stderr.strip().splitlines()[-1].startswith("bench_compile_scoring.py: error:")


@pytest.mark.parametrize(
    ("args", "message"),
    [(("nofile.parquet", "--features", "mean:nosuch"), "not a published feature: mean:nosuch"), (("nofile.parquet",), "nofile.parquet")],
)
def test_pca_feature_drift_refuses_bad_input_with_one_error_line(args: tuple[str, ...], message: str, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "pca_feature_drift.py"), *(str(tmp_path / a) if a.endswith(".parquet") else a for a in args)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2
    last = res.stderr.strip().splitlines()[-1]
    assert "error:" in last and message in last and "Traceback" not in res.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [(("--axes", "9"), "axes must be 1-6"), (("--rows", "x"), "--rows START:STOP"), (("--f-min", "0"), "--f-min"),
     (("--zeta-max", "1.5"), "--zeta-max"), (("nofile.parquet",), "file not found")],
)
def test_torque_ringing_refuses_bad_input_with_one_error_line(args: tuple[str, ...], message: str, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "torque_ringing.py"), *(str(tmp_path / a) if a.endswith(".parquet") else a for a in args)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 2
    last = res.stderr.strip().splitlines()[-1]
    assert "error:" in last and message in last and "Traceback" not in res.stderr


def test_torque_ringing_finds_a_known_damped_sine() -> None:
    """The fit recovers frequency, damping and amplitude of a damped sine on a quadratic trend."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import numpy as np
    from torque_ringing import PERIOD_S, fit_ringing

    t = np.arange(41) * PERIOD_S
    x = 3.0 + 2.0 * t - 4.0 * t**2 + 0.8 * np.exp(-0.02 * 2 * np.pi * 9.0 * t) * np.sin(2 * np.pi * 9.0 * t + 0.3)
    f, zeta, amp, r2 = fit_ringing(x, np.arange(5.0, 15.0, 0.05), np.arange(0.0, 0.2, 0.005))
    assert abs(f - 9.0) < 0.03 and abs(zeta - 0.02) < 0.003 and abs(amp - 0.8) < 0.01 and r2 > 0.999


def test_torque_ringing_needs_the_wider_damping_grid_for_a_heavily_damped_response() -> None:
    """A response damped at 0.6 fits at the default grid's last damping (its frequency then is
    not the response's), and at its own damping and frequency on ``damping_grid(0.95)``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import numpy as np
    from torque_ringing import PERIOD_S, damping_grid, fit_ringing

    t = np.arange(41) * PERIOD_S
    x = 1.0 - 3.0 * t + 2.5 * np.exp(-0.6 * 2 * np.pi * 15.0 * t) * np.sin(2 * np.pi * 15.0 * t + 0.4)
    freqs = np.arange(5.0, 49.0, 0.05)
    _, zeta_default, _, _ = fit_ringing(x, freqs, damping_grid())
    f, zeta, _, r2 = fit_ringing(x, freqs, damping_grid(0.95))
    assert zeta_default == damping_grid()[-1]
    assert abs(zeta - 0.6) < 0.021 and abs(f - 15.0) < 0.3 and r2 > 0.999


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--signs", "+,-"), "--signs needs six of + or -"),
        (("--signs", "+,-,-,-,+,x"), "--signs needs six of + or -"),
        (("--fixture", "/nonexistent/fixture.parquet"), "fixture not found"),
    ],
)
def test_arm_model_fit_refuses_bad_input_before_fitting(args: tuple[str, ...], message: str) -> None:
    res = _run(*args, script="arm_model_fit.py")
    assert res.returncode == 2, res.stderr
    errors = [line for line in res.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0], res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""


def test_arm_model_fit_wrist_gives_the_simulators_masses() -> None:
    """The simulator's arm masses are the wrist fit's result (rounded to 3 decimals), so the
    constant cannot drift from the script that justifies it. The masses were fitted with versions
    7-17's round gripper; with version 18's (``arm.GRIPPER_INERTIA``) the same fit moves the
    forearm's lever factor by 0.002 (0.515 against 0.513) and the rest by at most 0.0015, and the
    constants were kept (a refit changes every signal of the arm): hence 2.5e-3."""
    from vorausad.simulate.arm import LINK_INERTIA, YU_COBOT_MASSES

    res = _run("--wrist", script="arm_model_fit.py")
    assert res.returncode == 0, res.stderr
    fit = next(line for line in res.stdout.splitlines() if line.startswith("fit: cost"))
    params = [float(v) for v in fit.split("parameters [")[1].rstrip("]").split()]
    m = YU_COBOT_MASSES
    expected = [m.wrist_mass, *m.wrist_point, *m.upper_arm, *m.forearm]
    assert params == pytest.approx(expected, abs=2.5e-3)
    medians = next(line for line in res.stdout.splitlines() if "median over six normal cycles" in line)
    values = [float(v) for v in medians.split("[")[1].split("]")[0].split()]
    assert values == pytest.approx(LINK_INERTIA, abs=6e-3)
    fitted = next(line for line in res.stdout.splitlines() if line.strip().startswith("fitted: gravity torque"))
    torques = [float(v) for v in fitted.split("[")[1].split("]")[0].split()]
    assert torques[1:4] == pytest.approx([36.36, -37.90, -4.12], abs=0.01)  # fixture: 36.95 / -37.71 / -6.11


def test_drive_fit_reads_the_fixtures_torque_constants_and_held_torques(tmp_path: Path) -> None:
    res = _run(script="drive_fit.py")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("voraus-ad-fixture-4samples.parquet: 3 normal cycles")
    axis2 = next(line for line in lines if line.startswith("  axis 2:"))
    assert "[13.46 16.   16.08] Nm/A" in axis2  # the controller's torque constant of axis 2
    axis1 = next(line for line in lines if line.startswith("  axis 1:"))
    assert "held at rest [5.99 7.46 6.76] Nm" in axis1 and "moving: extra torque 20.15 Nm + 8.74 Nm s/rad" in axis1
    foreign = tmp_path / "notes.parquet"
    foreign.write_text("not a parquet file")
    for path, message in ((tmp_path / "none.parquet", "file not found"), (foreign, "cannot read")):
        bad = _run(str(path), script="drive_fit.py")
        last = bad.stderr.strip().splitlines()[-1]
        assert bad.returncode == 2 and "error:" in last and message in last and "Traceback" not in bad.stderr


def test_target_torque_fit_gives_the_simulators_law(tmp_path: Path) -> None:
    """The simulator's target_torque coefficients are the script's fit of the fixture (rounded
    to 2 decimals), so the constants cannot drift from the script that justifies them."""
    from vorausad.simulate.sensors import TARGET_TORQUE_PER_ACCELERATION, TARGET_TORQUE_PER_VELOCITY

    res = _run(script="target_torque_fit.py")
    assert res.returncode == 0, res.stderr
    laws = [line for line in res.stdout.splitlines() if "no lag, no constant" in line]
    assert len(laws) == 6
    k = [float(line.split(" k ")[1].split()[0]) for line in laws]
    a = [float(line.split(" a ")[1].split()[0]) for line in laws]
    assert k == pytest.approx(list(TARGET_TORQUE_PER_VELOCITY), abs=0.006)
    assert a == pytest.approx(list(TARGET_TORQUE_PER_ACCELERATION), abs=0.006)
    bad = _run(str(tmp_path / "none.parquet"), script="target_torque_fit.py")
    assert bad.returncode == 2 and bad.stderr.strip().startswith("error: file not found")


def test_gripper_inertia_fit_gives_the_simulators_gripper() -> None:
    """``arm.GRIPPER_INERTIA`` is the script's fit of the fixture's computed_inertia_5 / _6 (the
    simulator's arm then has the fixture's harmonic and M66), and the fitted body is physical."""
    from vorausad.simulate.arm import GRIPPER_INERTIA

    res = _run(script="gripper_inertia_fit.py")
    assert res.returncode == 0, res.stderr
    fit = next(line for line in res.stdout.splitlines() if line.startswith("fitted gripper inertia"))
    values = {name: float(fit.split(f" {name} ")[1].split()[0]) for name in ("Ixx", "Iyy", "Ixy", "Izz")}
    expected = {"Ixx": GRIPPER_INERTIA[0, 0], "Iyy": GRIPPER_INERTIA[1, 1], "Ixy": GRIPPER_INERTIA[0, 1], "Izz": GRIPPER_INERTIA[2, 2]}
    assert values == pytest.approx(expected, rel=1e-3)
    fixture, simulator = (line for line in res.stdout.splitlines() if "cos 2q6" in line and "with it" not in line)
    assert "M66 0.002211" in simulator and "-4.306e-04 cos 2q6" in simulator, simulator


@pytest.mark.parametrize(
    ("script", "args", "message"),
    [
        ("single_statistic_signals.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("single_statistic_signals.py", ("--data", "x.parquet", "--top", "0"), "--top must be at least 1"),
        ("following_error.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("following_error.py", ("--data", "x.parquet", "--cycles", "0"), "--cycles must be at least 1"),
        ("motion_noise.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("sensor_angle_scan.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("sensor_angle_profile.py", ("--fixture", "nofile.parquet"), "file not found: nofile.parquet"),
        ("length_bias.py", ("--preset", "nope", "--methods", "ganf"), "ganf has no preset 'nope'"),
        ("length_bias.py", ("--methods", "nope"), "unknown detector 'nope'"),
        ("sensor_angle_scan.py", ("--data", "x.parquet", "--cycles", "0"), "--cycles must be at least 1"),
        ("sensor_angle_scan.py", ("--data", "x.parquet", "--cycles", "1"), "--cycles must be at least 2"),
        ("realism.py", ("--data", "x.parquet", "--trio-ends", "0"), "--trio-ends must be at least 1"),
        ("motion_noise.py", ("--data", "x.parquet", "--cycles", "0"), "--cycles must be at least 1"),
        ("anomaly_magnitudes.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("knn_distance_shares.py", ("--data", "nofile.parquet"), "file not found: nofile.parquet"),
        ("knn_distance_shares.py", ("--top", "0"), "--top must be at least 1"),
        ("knn_distance_shares.py", ("--seed", "0"), "seed 0 is the benchmark's data"),
        ("knn_distance_shares.py", ("--category", "12"), "--category must be an anomaly category"),
        ("knn_distance_shares.py", ("--scale", "0"), "--scale must be > 0"),
        ("knn_distance_shares.py", ("--seed", "-1"), "--seed must be >= 0"),
        ("cae_bottleneck.py", ("--seed", "0"), "seed 0 is the benchmark's data"),
        ("sim_ablation.py", ("--off", "none,foo"), "unknown source 'foo'"),
        ("sim_ablation.py", ("--category", "12"), "--category must be an anomaly category"),
        ("sim_ablation.py", ("--seed", "0"), "seed 0 is the benchmark's data"),
        ("sim_ablation.py", ("--seed", "-3"), "--seed must be >= 0"),
        ("sim_ablation.py", ("--scale", "0"), "--scale must be > 0"),
        ("cae_bottleneck.py", ("--bottlenecks", "vector,dense"), "--bottlenecks takes vector, conv"),
        ("cae_bottleneck.py", ("--scale", "-1"), "--scale must be > 0"),
        ("cae_bottleneck.py", ("--scale", "nan"), "--scale must be > 0"),
        ("cae_bottleneck.py", ("--seed", "-3"), "--seed must be >= 0"),
        ("recording_days.py", ("--data", "nofile.parquet", "--scores", "s.parquet"), "file not found: nofile.parquet"),
        ("dev_hyperparameter.py", ("--method", "cae", "--param", "nope", "--values", "1"), "cae has no parameter 'nope'"),
        ("dev_hyperparameter.py", ("--method", "cae", "--param", "batch_size", "--values", "8,0"), "batch_size must be an integer >= 1"),
        ("dev_hyperparameter.py", ("--method", "nope", "--param", "seed", "--values", "1"), "unknown detector 'nope'"),
        ("dev_hyperparameter.py", ("--method", "cae", "--param", "seed", "--values", "1", "--seed", "0"), "seed 0 is the benchmark's data"),
        ("dev_hyperparameter.py", ("--method", "cae", "--param", "seed", "--values", ",", "--seed", "2"), "--values names no value"),
    ],
)
def test_signal_scripts_refuse_bad_input_with_one_error_line(script: str, args: tuple[str, ...], message: str) -> None:
    res = _run(*args, script=script)
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and "error:" in last and message in last and "Traceback" not in res.stderr


def test_single_statistic_signals_prints_a_line_per_test_group(tmp_path: Path) -> None:
    from conftest import write_official_parquet

    data = write_official_parquet(tmp_path / "tiny.parquet", n_train=8, n_test_normal=4, categories=(0, 7))
    res = _run("--data", str(data), "--stat", "mean", "--top", "2", script="single_statistic_signals.py")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("signal means, max |z| detector")
    groups = [line.split()[0] for line in lines[1:4]]
    assert groups == ["normal", "AXIS_FRICTION", "CAN_WEIGHT"]
    assert "their mean over the training normals, std / |mean|:" in res.stdout



def test_knn_distance_shares_splits_the_whole_distance(tmp_path: Path) -> None:
    from dataclasses import replace

    from conftest import write_official_parquet

    from vorausad import schema
    from vorausad.data import load_voraus
    from vorausad.models.knn import NearestNeighborDetector

    data = write_official_parquet(tmp_path / "tiny.parquet", n_train=8, n_test_normal=6, categories=(0, 3))
    # in-process: the parts add up to 1-NN's score, also where a test cycle is shorter than its
    # neighbour (the neighbour's steps past its end count, as in the paper's zero-padded distance)
    kds = _script_module("knn_distance_shares")
    ds = load_voraus(data)
    test = ds.test
    mask = test.mask.copy()
    mask[::2, 25:] = False
    test = replace(test, x=np.where(mask[..., None], test.x, 0.0).astype(np.float32), mask=mask)
    detector = NearestNeighborDetector().fit(ds.train)
    kinds = list(dict.fromkeys(schema.signal_stem(n) for n in test.signal_names))
    parts = kds.distance_parts(detector, test, kinds)
    np.testing.assert_allclose(parts.sum(axis=1), detector.score(test), rtol=1e-5)
    assert schema.signal_stem("supply_voltage_3") == "supply_voltage" and schema.signal_stem("robot_voltage") == "robot_voltage"
    # the printed table: one row per kind, sorted by variance share, the shares sum to 1
    bad = _run("--data", str(data), "--category", "5", script="knn_distance_shares.py")
    assert bad.returncode == 2 and "no test cycles of category 5" in bad.stderr
    res = _run("--data", str(data), "--category", "3", "--top", "200", script="knn_distance_shares.py")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("1-NN distance of 6 test normals") and "category 3" in lines[0]
    rows = [line.split() for line in lines[2:]]
    assert len(rows) == len(kinds) == len({r[0] for r in rows})
    shares = np.array([float(r[3]) for r in rows])
    assert abs(shares.sum() - 1.0) <= 0.005 * len(rows)
    assert (np.diff(shares) <= 1e-9).all()


def test_anomaly_magnitudes_refuses_the_benchmark_seed_and_inverts_its_laws(tmp_path: Path) -> None:
    import math

    import pyarrow as pa
    import pyarrow.parquet as pq

    am = _script_module("anomaly_magnitudes")
    seed0 = tmp_path / "seed0.parquet"
    pq.write_table(pa.table({"x": [1]}).replace_schema_metadata({"vorausad.simulator": "version=9 code=abc scale=1 hz=100 seed=0"}), seed0)
    res = _run("--data", str(seed0), script="anomaly_magnitudes.py")
    last = res.stderr.strip().splitlines()[-1]
    assert res.returncode == 2 and "seed 0, the benchmark's data" in last and "Traceback" not in res.stderr
    # the shift above the noise floor, at least one spread
    assert am.effect(5.0, 3.0) == 4.0 and am.effect(3.0, 3.0) == 1.0
    # the commutation offset whose 1 / cos - 1 current rise is twice that of 30 degrees
    delta = am.commutation_for(math.radians(30.0), 2.0)
    assert 1 / math.cos(delta) - 1 == pytest.approx(2 * (1 / math.cos(math.radians(30.0)) - 1))
    assert am.commutation_for(math.radians(30.0), 100.0) == am.MAX_COMMUTATION


def test_recording_days_separates_the_day_from_the_anomaly(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from vorausad import schema
    from vorausad.simulate import SIMULATOR_VERSION
    from vorausad.simulate.dataset import plan_cycles
    from vorausad.simulate.writer import SIMULATOR_KEY

    rd = _script_module("recording_days")
    # in-process: normals of day 1 score 0-1, of day 2 score 10-11; anomalies of day 1 score
    # 0.5-1.5: against all normals they look normal, against their own day they stand out
    rng = np.random.default_rng(0)
    day = np.r_[np.ones(20), np.full(20, 2), np.ones(10)].astype(int)
    score = np.r_[rng.uniform(0, 1, 20), rng.uniform(10, 11, 20), rng.uniform(1.01, 1.5, 10)]
    arrays = {"category": np.r_[np.full(40, schema.NORMAL_CATEGORY), np.full(10, 3)], "anomaly": np.r_[np.zeros(40, bool), np.ones(10, bool)], "score": score}
    medians, rows = rd.day_effects(arrays, day)
    assert set(medians) == {1, 2} and medians[1] < 1 < 10 < medians[2]
    assert rows == [(3, 0.5, 1.0, [1])]

    # the script on a simulated file's recording plan (scale 0.05, seed 3: planned, not simulated)
    specs = [s for s in plan_cycles(0.05, hz=100, seed=3) if s.setting != schema.TRAIN_SETTING]
    anomaly = np.array([s.category != schema.NORMAL_CATEGORY for s in specs])
    days = np.array([s.conditions.day for s in specs])
    scores = pa.table({
        "method": ["m"] * len(specs), "seed": np.zeros(len(specs), dtype=np.int64),
        "sample": np.array([s.sample for s in specs], dtype=np.int64),
        "category": np.array([s.category for s in specs], dtype=np.int64),
        "anomaly": anomaly, "score": 10.0 * days + anomaly + rng.uniform(0, 0.5, len(specs)),
    })
    pq.write_table(scores, tmp_path / "scores.parquet")
    meta = {SIMULATOR_KEY: f"version={SIMULATOR_VERSION} code=x scale=0.05 hz=100 seed=3".encode()}
    pq.write_table(pa.table({"time": [0.0]}).replace_schema_metadata(meta), tmp_path / "sim.parquet")
    res = _run("--data", str(tmp_path / "sim.parquet"), "--scores", str(tmp_path / "scores.parquet"), script="recording_days.py")
    assert res.returncode == 0, res.stderr
    rows_out = [line.split() for line in res.stdout.splitlines() if line.split() and line.split()[0] in {schema.category_name(c) for c in range(12)}]
    assert len(rows_out) == len(set(scores.column("category").to_numpy()[anomaly]))
    assert all(float(r[2]) == 100.0 for r in rows_out)  # same day: every anomaly above its day's normals

    # bad input: one error line, exit 2
    pq.write_table(pa.table({"time": [0.0]}), tmp_path / "real.parquet")
    bad = _run("--data", str(tmp_path / "real.parquet"), "--scores", str(tmp_path / "scores.parquet"), script="recording_days.py")
    assert bad.returncode == 2 and "not a simulated file" in bad.stderr and "Traceback" not in bad.stderr
    old = {SIMULATOR_KEY: b"version=1 code=x scale=0.05 hz=100 seed=3"}
    pq.write_table(pa.table({"time": [0.0]}).replace_schema_metadata(old), tmp_path / "old.parquet")
    bad = _run("--data", str(tmp_path / "old.parquet"), "--scores", str(tmp_path / "scores.parquet"), script="recording_days.py")
    assert bad.returncode == 2 and "version 1" in bad.stderr
    bad = _run("--data", str(tmp_path / "sim.parquet"), "--scores", str(tmp_path / "sim.parquet"), script="recording_days.py")
    assert bad.returncode == 2 and "not a benchmark's scores.parquet" in bad.stderr
    bad = _run("--data", str(tmp_path / "sim.parquet"), "--scores", str(tmp_path / "scores.parquet"), "--methods", "pca", script="recording_days.py")
    assert bad.returncode == 2 and "no scores of method(s) pca" in bad.stderr


def test_sim_ablation_cable_fit_restores_the_prior_force_of_the_cable_obstacles() -> None:
    """In a separate process (the switch patches the simulator's module constants)."""
    code = (
        "import sim_ablation as sa\n"
        "from vorausad.simulate import anomalies as an\n"
        "before = dict(an.OBSTACLE_FORCE)\n"
        "sa.switch_off('cable-fit')\n"
        "print(sorted(s for s in an.OBSTACLE_FORCE if an.OBSTACLE_FORCE[s] != before[s]), [an.OBSTACLE_FORCE[s] for s in an.CATEGORY_SETTINGS[3]])\n"
    )
    env = {**os.environ, "PYTHONPATH": f"{ROOT / 'src'}{os.pathsep}{ROOT / 'benchmarks'}"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    changed, forces = res.stdout.strip().split("] [")
    assert changed == "[39, 40, 41" and forces == "1.0, 1.0, 1.0, 1.0]"


def test_dev_hyperparameter_parses_values_as_the_constructor_expects(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    module = importlib.import_module("dev_hyperparameter")
    values = [module.parse_value(v) for v in ("8", "0.5", "1e-3", "none", "True", "vector")]
    assert values == [8, 0.5, 1e-3, None, True, "vector"] and isinstance(values[0], int)


def test_dev_hyperparameter_runs_every_value_and_prints_its_auroc_and_losses(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import importlib

    from conftest import dataset_factory

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    module = importlib.import_module("dev_hyperparameter")
    monkeypatch.setattr(module, "development_set", lambda seed, scale: dataset_factory(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32))
    assert module.main(["--method", "cae", "--preset", "quick", "--param", "epochs", "--values", "1,2", "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert "10 training / 12 test cycles" in out
    assert out.count("epochs=1: mean ") == 1 and out.count("epochs=2: mean ") == 1
    losses = [line for line in out.splitlines() if line.startswith("  loss by epoch: ")]
    assert len(losses) == 2 and "2: " in losses[1] and "median score: training normals" in losses[1]
    # a method without a loss history prints its AUROC line only
    assert module.main(["--method", "1nn", "--preset", "quick", "--param", "chunk_size", "--values", "4,64"]) == 0
    out = capsys.readouterr().out
    assert out.count(": mean ") == 2 and "loss by epoch" not in out


def test_sensor_angle_scan_tells_an_angle_locked_from_a_time_locked_sinusoid() -> None:
    """A move at constant acceleration: sensor a_3 carries order 5 of the motor angle, sensor a_5 a
    fixed 20 Hz sinusoid of the time since the move's start, each cycle starting at another
    moment: the scan finds each at its own kind with nearly all of the variance, and the other
    kind explains far less."""
    from vorausad import schema

    mod = _script_module("sensor_angle_scan")
    t = np.arange(99) * mod.ROW_PERIOD_S
    w = np.zeros((3, 99, len(schema.MACHINE_SIGNALS)))
    for k, t0 in enumerate((0.52, 0.5253, 0.5311)):
        moving = np.clip(t - t0, 0.0, None)
        w[k, :, schema.MACHINE_SIGNALS.index("target_velocity_1")] = 3.6 * moving
        for axis, accel in ((3, -0.9), (5, -0.7)):
            w[k, :, schema.MACHINE_SIGNALS.index(f"motor_position_{axis}")] = 2.0 + 0.5 * accel * moving**2
        angle = mod.GEAR_RATIO * w[k, :, schema.MACHINE_SIGNALS.index("motor_position_3")]
        w[k, :, schema.MACHINE_SIGNALS.index("torque_sensor_a_3")] = 0.2 * np.sin(5 * angle + 0.3) * (moving > 0)
        w[k, :, schema.MACHINE_SIGNALS.index("torque_sensor_a_5")] = 0.1 * np.sin(2 * np.pi * 20 * moving + 1.0) * (moving > 0)
    out = mod.scan(w, np.broadcast_to(t, (3, 99)))
    order, share_angle, freq, share_time = out["torque_sensor_a_3"]
    assert order == 5.0 and share_angle > 0.95 and share_time < 0.6
    order, share_angle, freq, share_time = out["torque_sensor_a_5"]
    assert abs(freq - 20.0) <= 0.125 and share_time > 0.95 and share_angle < 0.6


def test_motion_noise_finds_the_torques_slope_at_rest_and_the_noise_the_current_lacks() -> None:
    """A torque that is 9.2 x the current plus an offset at rest, and carries a noise of 0.3 in
    the cruise that the current does not: the slope is 9.2 and the difference's noise is there."""
    from vorausad import schema

    mod = _script_module("motion_noise")
    rng = np.random.default_rng(0)
    w = np.zeros((4, 99, len(schema.MACHINE_SIGNALS)))
    iq = 0.5 + 0.02 * rng.standard_normal((4, 99))
    tau = 9.2 * iq - 0.3
    tau[:, 62:97] += 0.3 * rng.standard_normal((4, 35))
    w[:, :, schema.MACHINE_SIGNALS.index("motor_iq_4")] = iq
    w[:, :, schema.MACHINE_SIGNALS.index("motor_torque_4")] = tau
    assert abs(mod.rest_slope(w, 4) - 9.2) < 1e-9
    table = mod.noise_table(w)
    assert table.shape == (6, len(mod.SIGNALS) + 1)
    assert 0.2 < table[3, -1] < 0.35 and table[3, -1] > table[3, 3] * 9.2
    assert np.isnan(mod.rest_slope(w, 1))  # no current at rest on axis 1


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture is absent")
def test_sensor_angle_profile_prints_the_simulators_constant(capsys: pytest.CaptureFixture[str]) -> None:
    """``sensor_angle_profile.py`` fits the profile to the fixture; the simulator's constant
    ``sensors.SENSOR_ANGLE_PROFILE`` is its printed table (to the printed 1e-4 Nm, a last digit of
    rounding either way), and the fit
    predicts a held-out cycle's residual on axes 2-6 by more than a third."""
    from vorausad.simulate.sensors import SENSOR_ANGLE_PROFILE

    mod = _script_module("sensor_angle_profile")
    assert mod.main([]) == 0
    out = capsys.readouterr().out
    table = out[out.index("SENSOR_ANGLE_PROFILE = np.array([") :]
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d{4}", table)]
    np.testing.assert_allclose(np.array(numbers).reshape(SENSOR_ANGLE_PROFILE.shape), SENSOR_ANGLE_PROFILE, atol=1.5e-4)
    assert "chosen: orders 1-12, ridge 3" in out
    shares = {line.split()[0]: float(line.split()[2]) for line in out.splitlines() if line.startswith("torque_sensor_")}
    assert len(shares) == 12 and all(v > 0.33 for k, v in shares.items() if not k.endswith("_1")), shares


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture is absent")
def test_sensor_angle_profile_refuses_a_cycle_without_the_first_move(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A fixture whose axis 1 never moves has no first move to fit: one ``error:`` line and 2."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(FIXTURE)
    column = table.schema.get_field_index("target_velocity_1")
    still = table.set_column(column, "target_velocity_1", pa.array(np.zeros(table.num_rows), type=table.schema.field(column).type))
    path = tmp_path / "still.parquet"
    pq.write_table(still, path)
    assert _script_module("sensor_angle_profile").main(["--fixture", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "first move" in err[0]
