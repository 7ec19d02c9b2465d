"""Simulator v2: recording sessions, drift, and the measurement chain against the real fixture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from vorausad import schema
from vorausad.simulate import sessions as ses
from vorausad.simulate.arm import load_arm
from vorausad.simulate.cycle import CycleSpec, simulate_cycles
from vorausad.simulate.dataset import REAL_TEST_NORMALS, plan_cycles
from vorausad.simulate.sensors import CURRENT_RIPPLE, IO_STEP, SENSOR_A_STEP, SENSOR_B_STEP, SUPPLY_STEP, TORQUE_OWN_NOISE, ripple_compensation

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


@pytest.fixture(scope="module")
def full_plan() -> list[CycleSpec]:
    return sorted(plan_cycles(1.0, seed=0), key=lambda s: s.order)


@pytest.fixture(scope="module")
def normals() -> list:
    specs = [s for s in plan_cycles(0.1, seed=4) if s.category == schema.NORMAL_CATEGORY][:4]
    return simulate_cycles(specs)


def test_recording_order_follows_the_real_file(full_plan: list[CycleSpec]) -> None:
    settings = np.array([s.setting for s in full_plan])
    assert [s.order for s in full_plan] == list(range(len(full_plan)))
    n_train = schema.PAPER_TRAIN_NORMALS
    assert (settings[:n_train] == schema.TRAIN_SETTING).all() and (settings[n_train:] != schema.TRAIN_SETTING).all()
    for setting, n in REAL_TEST_NORMALS.items():
        assert (settings == setting).sum() == n
    # every anomaly variant is one contiguous recording; BETWEEN_A/B/C lie between anomaly recordings
    test = [s for s in full_plan[n_train:]]
    blocks = [s.conditions.block for s in test]
    for setting in set(settings[n_train:]) - {73}:
        idx = np.flatnonzero(settings[n_train:] == setting)
        assert np.all(np.diff(idx) == 1) and len({blocks[i] for i in idx}) == 1, setting
    anomalous = np.array([s.category != schema.NORMAL_CATEGORY for s in test])
    for setting in (74, 75, 76):
        first = np.flatnonzero(settings[n_train:] == setting)[0]
        assert anomalous[:first].any() and anomalous[first:].any()
    order = [np.flatnonzero(settings[n_train:] == s)[0] for s in (74, 75, 76)]
    assert order == sorted(order)
    # every test day holds PRE_B recordings among its anomaly recordings; training days nothing else
    days = np.array([s.conditions.day for s in full_plan])
    assert set(days[:n_train]) == set(range(ses.TRAIN_DAYS))
    for day in range(ses.TRAIN_DAYS, ses.TRAIN_DAYS + ses.TEST_DAYS):
        assert (settings[days == day] == 73).sum() > 0 and (settings[days == day] < 62).sum() > 0


def test_drift_stays_in_the_documented_ranges(full_plan: list[CycleSpec]) -> None:
    cond = [s.conditions for s in full_plan]
    ambient = np.array([c.ambient_c for c in cond])
    joint = np.array([c.joint_c for c in cond])
    rise = joint - ambient[:, None]
    assert (rise > 0).all() and (rise <= ses.JOINT_RISE_K + 1e-9).all()
    # a 30-minute warm-up with a 40-minute time constant reaches at least 1 - exp(-30/40) of the rise
    assert (rise >= ses.JOINT_RISE_K * (1 - np.exp(-ses.WARM_UP_S / ses.THERMAL_TAU_S)) * 0.5).all()
    visc = np.array([c.viscous_scale for c in cond])
    coul = np.array([c.coulomb_scale for c in cond])
    dt = np.array([c.warm_delta_k for c in cond])
    day_factor = np.array([c.friction_day for c in cond])
    np.testing.assert_allclose(visc, (1 + ses.VISCOUS_PER_K * dt) * day_factor)
    np.testing.assert_allclose(coul, (1 + ses.COULOMB_PER_K * dt) * day_factor)
    assert 1.0 < visc.max() < 1.6 and coul.max() < 1.3  # colder joints, more friction; bounded
    # within a recording the joints only warm up; the next recording of a day starts cooler
    blocks = np.array([c.block for c in cond])
    for b in np.unique(blocks)[:20]:
        t = joint[blocks == b, 0]
        assert np.all(np.diff(t) > 0)
    # the day's friction factor is off since version 6 (its mechanics: the next test)
    assert ses.FRICTION_DAY_STD == 0.0 and (day_factor == 1.0).all()
    # the torque sensors are not re-zeroed at power-on: their zero follows the joint temperature
    # alone, by at most the temperature coefficient per kelvin from the calibration temperature
    zero = np.array([c.zero_a for c in cond])
    bound = ses.SENSOR_ZERO_TC_FS * ses.SENSOR_FULL_SCALE * np.abs(joint - ses.AMBIENT_C)
    assert (np.abs(zero) <= bound + 1e-12).all()
    slope = zero / (joint - ses.AMBIENT_C)
    np.testing.assert_allclose(slope, np.broadcast_to(slope[0], slope.shape), rtol=1e-9)


def test_the_day_friction_factor_is_one_draw_per_joint_and_day(full_plan: list[CycleSpec], monkeypatch: pytest.MonkeyPatch) -> None:
    # off by default (version 6), kept for development grids: when set, one draw per joint at each
    # day's power-on, constant within the day, of the set spread, the same for both friction parts
    monkeypatch.setattr(ses, "FRICTION_DAY_STD", 0.02)
    plan = sorted(plan_cycles(1.0, seed=0), key=lambda s: s.order)
    cond = [s.conditions for s in plan]
    days = np.array([c.day for c in cond])
    factor = np.array([c.friction_day for c in cond])
    per_day = np.array([factor[days == d][0] for d in np.unique(days)])
    for d in np.unique(days):
        assert (factor[days == d] == per_day[d]).all()
    assert len({tuple(f) for f in per_day}) == len(per_day)
    assert 0.0 < np.abs(np.log(per_day)).max() < 5 * 0.02
    c = cond[-1]
    np.testing.assert_allclose(c.viscous_scale / c.coulomb_scale, (1 + ses.VISCOUS_PER_K * c.warm_delta_k) / (1 + ses.COULOMB_PER_K * c.warm_delta_k))
    # the other draws do not move with it: the sessions' temperatures are the default plan's
    joint = np.array([s.conditions.joint_c for s in full_plan])
    np.testing.assert_array_equal(joint, np.array([c.joint_c for c in cond]))


def test_ambient_differs_between_days_but_not_within(full_plan: list[CycleSpec]) -> None:
    by_day: dict[int, set[float]] = {}
    for s in full_plan:
        by_day.setdefault(s.conditions.day, set()).add(s.conditions.ambient_c)
    assert all(len(v) == 1 for v in by_day.values())
    assert len({next(iter(v)) for v in by_day.values()}) == len(by_day)


def test_signals_are_float32_values(normals: list) -> None:
    for name, x in normals[0].signals.items():
        np.testing.assert_array_equal(x, x.astype(np.float32).astype(np.float64), err_msg=name)


def test_derived_signals_are_products_of_the_measured_factors(normals: list) -> None:
    for r in normals[:2]:
        sig = r.signals
        k_t = load_arm().drive.k_torque
        for i in range(1, 7):
            f = lambda n, sig=sig, i=i: sig[f"{n}_{i}"].astype(np.float32)  # noqa: E731
            # the velocity filter's state is double precision: the product is exact to float32
            # rounding of that state (and can still be a subnormal where the logged velocity is 0)
            np.testing.assert_allclose(sig[f"power_motor_mech_{i}"], (f("motor_torque") * f("motor_velocity")).astype(np.float64), rtol=2e-6, atol=1e-36)
            load = (0.5 * (f("torque_sensor_a").astype(np.float64) + f("torque_sensor_b")) * f("joint_velocity")).astype(np.float32)
            np.testing.assert_array_equal(sig[f"power_load_mech_{i}"], load.astype(np.float64))
            # the torque estimate is k x (the logged current less the ripple compensation's, a
            # function of the logged motor angle), from one current reading while the motor
            # stands (before the first move); while it turns it has a reading of its own
            # (version 13, ``sensors.RIPPLE_COMPENSATION``, ``sensors.CURRENT_RIPPLE``)
            rest = int(np.flatnonzero(sig[f"target_velocity_{i}"] != 0)[0])
            comp = ripple_compensation(np.column_stack([sig[f"motor_position_{j}"] for j in range(1, 7)]))[:, i - 1]
            estimate = sig[f"motor_iq_{i}"] * k_t[i - 1] + comp
            np.testing.assert_allclose(sig[f"motor_torque_{i}"][:rest], estimate[:rest], rtol=1e-6, atol=2e-5)
            turning = sig[f"motor_velocity_{i}"] != 0
            if TORQUE_OWN_NOISE[i - 1] > 0 or CURRENT_RIPPLE[i - 1] > 0:
                assert np.abs(sig[f"motor_torque_{i}"] - estimate)[turning].max() > 0.02, i
            # the noise of the factors is in the products: not a smooth function of the states
            assert np.std(np.diff(sig[f"power_load_mech_{i}"][:40])) > 0


def test_quantisation_steps_and_grids_match_the_real_file(normals: list) -> None:
    sig = normals[0].signals

    def steps(x: np.ndarray) -> np.ndarray:
        d = np.diff(np.unique(x))
        return d[d > 1e-5]

    for i in range(6):
        for name, step in ((f"torque_sensor_a_{i + 1}", SENSOR_A_STEP[i]), (f"torque_sensor_b_{i + 1}", SENSOR_B_STEP[i])):
            s = steps(sig[name])
            np.testing.assert_allclose(s.min(), step, rtol=1e-3, err_msg=name)
            assert not (sig[name] == 0.0).any(), name  # the grid is offset: no exact zero
        np.testing.assert_allclose(steps(sig[f"supply_voltage_{i + 1}"]).min(), SUPPLY_STEP, rtol=1e-3)
    for name in ("io_current", "robot_current", "system_current"):
        np.testing.assert_allclose(steps(sig[name]).min(), IO_STEP, rtol=1e-3, err_msg=name)


def test_motor_velocity_is_exactly_zero_at_rest_and_decays_through_subnormals(normals: list) -> None:
    for r in normals:
        v = r.signals["motor_velocity_1"][:99]
        still = r.signals["target_velocity_1"][:99] == 0.0
        zeros = (v == 0.0).mean()
        assert 0.2 < zeros < still.mean() + 0.05  # creep counts at rest keep it below the standstill share
        tiny = v[(v != 0) & still]
        if len(tiny):
            assert np.abs(tiny).min() < 1e-30  # float32 decay towards zero, as in the real file
        wrist = r.signals["motor_velocity_4"][:99]
        assert (wrist[still] == 0.0).mean() > 0.95  # no creep on the wrist axes


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_zero_fractions_and_steps_within_tolerance_of_the_fixture(normals: list) -> None:
    real = pq.read_table(FIXTURE).to_pandas()
    real = real[real["category"] == schema.NORMAL_CATEGORY]
    for name, tol in (("motor_velocity_1", 0.2), ("motor_velocity_4", 0.1), ("power_motor_mech_2", 0.2), ("torque_sensor_a_5", 0.02), ("motor_iq_3", 0.02)):
        r = np.mean([(g[name].values[:99] == 0.0).mean() for _, g in real.groupby("sample")])
        s = np.mean([(c.signals[name][:99] == 0.0).mean() for c in normals])
        assert abs(r - s) <= tol, (name, r, s)
    for name in ("torque_sensor_a_1", "torque_sensor_b_4", "supply_voltage_2", "io_current", "robot_voltage"):
        x = real[name].values
        d = np.diff(np.unique(x))
        real_step = np.median(d[(d > 1e-5) & (d < 2.5 * d[d > 1e-5].min())])
        y = normals[0].signals[name]
        e = np.diff(np.unique(y))
        sim_step = np.median(e[(e > 1e-5) & (e < 2.5 * e[e > 1e-5].min())])
        np.testing.assert_allclose(sim_step, real_step, rtol=0.01, err_msg=name)


def test_recorder_phase_moves_the_first_row() -> None:
    specs = [s for s in plan_cycles(0.1, seed=4) if s.category == schema.NORMAL_CATEGORY][:12]
    firsts = [r.time[0] for r in simulate_cycles(specs)]
    assert min(firsts) == 0.0 and 0.0 < max(firsts) < 0.0101


def test_test_weeks_share_one_lab_temperature_offset(monkeypatch) -> None:
    """The test campaign's days move by one common offset against the training day; the training
    day and the day-to-day walk stay as they are."""
    blocks = ses.recording_blocks(60, {73: 20, 74: 5, 75: 5, 76: 5}, [(1, 14, 5), (8, 58, 5), (11, 69, 5)], np.random.default_rng(3))

    def ambient(std: float) -> np.ndarray:
        monkeypatch.setattr(ses, "CAMPAIGN_AMBIENT_STD_K", std)
        cond = ses.session_conditions(blocks, np.random.default_rng(11))
        by_day: dict[int, float] = {}
        for recording in cond:
            for c in recording:
                by_day[c.day] = c.ambient_c
        return np.array([by_day[d] for d in sorted(by_day)])

    none, some = ambient(0.0), ambient(4.0)
    train = slice(0, ses.TRAIN_DAYS)
    np.testing.assert_array_equal(none[train], some[train])
    shift = some[ses.TRAIN_DAYS:] - none[ses.TRAIN_DAYS:]
    assert len(shift) == ses.TEST_DAYS and np.ptp(shift) < 1e-9 and abs(shift[0]) > 1e-6


def test_supply_readings_follow_the_drive_temperature_and_the_bus_the_lab() -> None:
    """The drives' supply readings drift with their (the joints') temperature at a constant bus,
    as the fixture's first and last training cycles do; the bus set point follows the lab."""
    from dataclasses import replace

    from vorausad.simulate.sensors import BUS_VOLTAGE, SUPPLY_READING_PER_K

    spec = next(s for s in plan_cycles(0.1, seed=4) if s.category == schema.NORMAL_CATEGORY)
    warm = replace(spec.conditions, ambient_c=ses.AMBIENT_C, joint_c=ses.AMBIENT_C + ses.JOINT_RISE_K)
    cool = replace(warm, joint_c=warm.joint_c - 10.0)
    lab = replace(warm, ambient_c=ses.AMBIENT_C + 5.0)
    runs = simulate_cycles([replace(spec, conditions=c) for c in (warm, cool, lab)])
    mean = lambda r, name: float(np.mean(r.signals[name]))  # noqa: E731
    for i in range(1, 7):
        name = f"supply_voltage_{i}"
        # 10 K cooler drives read their supply higher by |kappa| * V * 10 K (~23 mV), a step or so
        expect = -SUPPLY_READING_PER_K * mean(runs[0], name) * 10.0
        assert abs(mean(runs[1], name) - mean(runs[0], name) - expect) < 0.004
    assert abs(mean(runs[1], "robot_voltage") - mean(runs[0], "robot_voltage")) < 0.003  # the bus reading does not move
    # the brake voltages are read by the same converter: 10 K cooler, ~11 V * 48 ppm/K * 10 K = 5 mV higher
    brake = np.mean([mean(runs[1], f"brake_voltage_{i}") - mean(runs[0], f"brake_voltage_{i}") for i in range(1, 7)])
    assert 0.002 < brake < 0.009
    # 5 K warmer lab: the bus moves by the set point's temperature coefficient (~12 mV)
    expect = ses.SUPPLY_PER_K * BUS_VOLTAGE * 5.0
    assert abs(mean(runs[2], "robot_voltage") - mean(runs[0], "robot_voltage") - expect) < 0.003
    # the documented values: the fixture's fit and a TL431-class reference with its divider
    assert 40e-6 < -SUPPLY_READING_PER_K < 60e-6 and 40e-6 < ses.SUPPLY_PER_K < 60e-6
