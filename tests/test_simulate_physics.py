"""Physics checks of the simulator: payload gravity, miscommutation, collision onset, the cycle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from vorausad import schema
from vorausad.simulate.anomalies import CATEGORY_SETTINGS, COMMUTATION
from vorausad.simulate.arm import CAN_HEIGHT, GRAVITY, LINK_INERTIA, TCP_OFFSET, load_arm
from vorausad.simulate.cycle import (
    STOP_GRID,
    STOP_MIN_IDLE_S,
    STOP_PERIOD_S,
    STOP_PHASE_S,
    CycleResult,
    CycleSpec,
    _prepare,
    _workspace,
    draw_normal,
    simulate_cycles,
)
from vorausad.simulate.dynamics import _mass_matrix
from vorausad.simulate.sensors import PHASE_CURRENT_ZERO
from vorausad.simulate.trajectory import ACTION_IDS, DT, JOINT_SIGNS, PLACE_HEIGHT, SUBSTEPS, wrap_near


def _point_jacobian(arm, q: np.ndarray, joint: int, point: np.ndarray) -> np.ndarray:
    """(3, 6) world-aligned linear Jacobian of ``point`` (given in the frame of ``joint``)."""
    model, data = arm.model, arm.data
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q)
    jac = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)
    r = data.oMi[joint].rotation @ point
    return jac[:3] - pin.skew(r) @ jac[3:]


@pytest.mark.parametrize("mass", [0.115, 0.5])
def test_point_mass_at_tool_changes_gravity_torque_by_jacobian_transpose(mass: float) -> None:
    arm = load_arm()
    rng = np.random.default_rng(3)
    point = arm.flange_point(TCP_OFFSET + CAN_HEIGHT / 2)
    for _ in range(5):
        q = rng.uniform(-2.5, 2.5, 6)
        g0 = pin.computeGeneralizedGravity(arm.model, arm.data, q).copy()
        arm.add_point_mass(6, mass, point)
        g1 = pin.computeGeneralizedGravity(arm.model, arm.data, q).copy()
        arm.reset_payloads()
        expected = _point_jacobian(arm, q, 6, point).T @ np.array([0.0, 0.0, mass * GRAVITY])
        np.testing.assert_allclose(g1 - g0, expected, atol=1e-9)
        assert np.abs(expected).max() > 0.05 * mass  # the check is not vacuous


def test_can_payload_gravity_is_its_weight_at_its_centre() -> None:
    arm = load_arm()
    q = np.array([0.3, -1.4, 1.6, -1.8, -1.57, 0.4])
    g0 = pin.computeGeneralizedGravity(arm.model, arm.data, q).copy()
    arm.set_can(0.241)
    g1 = pin.computeGeneralizedGravity(arm.model, arm.data, q).copy()
    arm.reset_payloads()
    com = arm.can_inertia(0.241).lever
    expected = _point_jacobian(arm, q, 6, com).T @ np.array([0.0, 0.0, 0.241 * GRAVITY])
    np.testing.assert_allclose(g1 - g0, expected, atol=1e-9)


def test_wrap_near_keeps_angles_within_pi_of_reference() -> None:
    ref = np.array([0.0, 3.0, -3.0, 6.0, -6.0, 0.5])
    q = ref + np.array([2 * np.pi, -4 * np.pi, 0.1, 2 * np.pi + 0.2, -2 * np.pi - 0.3, 0.0])
    out = wrap_near(q, ref)
    assert np.all(np.abs(out - ref) <= np.pi)
    np.testing.assert_allclose(np.cos(out), np.cos(q), atol=1e-12)


def test_normal_cycles_identical_until_detection_then_vary_and_have_real_lengths() -> None:
    planner = _workspace().planner
    grid = STOP_GRID
    plans = [planner.plan(d.can_xy, d.yaw, detect_extra=d.detect_extra, end_extra=d.end_extra, stop_grid=grid) for d in (draw_normal(planner, np.random.default_rng(s)) for s in range(8))]
    upto = int(4.5 / DT)
    for p in plans[1:]:
        np.testing.assert_array_equal(p.q[:upto], plans[0].q[:upto])
        assert p.events["detected"] >= 4.5
    later = [p.q[upto + 400] for p in plans]
    assert np.std(later, axis=0).max() > 0.02  # the can position shows after detection
    rows = [int(np.ceil(p.n / SUBSTEPS)) for p in plans]
    assert min(rows) >= 980 and max(rows) <= 1170, rows
    assert max(rows) - min(rows) > 40
    for p in plans:  # action ids follow the official table in order
        assert list(dict.fromkeys(p.action.tolist())) == list(range(15))
        assert np.abs(np.diff(p.q, axis=0)).max() < 0.01  # no IK jumps


def test_first_second_follows_the_fixture_scan_move_and_standstill() -> None:
    """The fixture's first second: axis 1 accelerates at exactly 3.6652 rad/s^2 to the end of
    the window (no cruise yet), and computed_torque_1 is exactly 0 while the arm stands."""
    out = simulate_cycles([CycleSpec(0, schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, np.random.SeedSequence(3, spawn_key=(0,)))])[0]
    acc, vel = out.signals["target_acceleration_1"][:99], out.signals["target_velocity_1"][:99]
    start = int(np.flatnonzero(acc != 0.0)[0])
    assert 45 <= start <= 56
    plateau = acc[start + 10 :]
    np.testing.assert_allclose(np.abs(plateau), 3.6652, rtol=1e-6)
    assert 1.4 < abs(vel[98]) < 1.8
    rest = out.signals["computed_torque_1"][: start - 2]
    assert np.all(rest == 0.0) and np.any(out.signals["computed_torque_2"][: start - 2] != 0.0)


def test_static_friction_delays_each_motor_behind_its_target() -> None:
    """Version 4: a standing joint breaks away only when the loop has built up more than its
    static friction, so each motor's encoder count first changes a few rows (10 ms each) after
    its target starts to move (the fixture: 1-5 rows; version 3: the same row). A standing
    motor creeps by slips of 0.2-4 counts at random instants (``sensors.CREEP_RATE``,
    ``CREEP_STEP_MEDIAN``; versions up to 16: one count), so the motion is the first change of
    more than 6 counts (the fixture's first moving steps: 2.8-20 counts, most above 6). The
    logged position is 6 ms late
    (``sensors.FEEDBACK_DELAY_STEPS``), which alone would put the change at most one row later, so
    the median delay over the axes must be two rows or more."""
    from vorausad.simulate.dynamics import MOTOR_COUNT

    specs = [CycleSpec(i, schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, np.random.SeedSequence(4, spawn_key=(i,))) for i in range(3)]
    delays = []
    for out in simulate_cycles(specs):
        for axis in range(1, 7):
            target = out.signals[f"target_position_{axis}"]
            motor = out.signals[f"motor_position_{axis}"]
            start = int(np.flatnonzero(np.diff(target) != 0.0)[0]) + 1
            moved = int(np.flatnonzero(np.abs(motor[start:].astype(float) - motor[start - 1]) > 6 * MOTOR_COUNT)[0])
            assert 1 <= moved <= 10, (axis, moved)
            delays.append(moved)
    assert np.median(delays) >= 2, delays


def _spec(category: int, setting: int, sample: int = 0) -> CycleSpec:
    return CycleSpec(sample, category, setting, np.random.SeedSequence(11, spawn_key=(sample,)))


def test_miscommutation_changes_currents_but_not_positions() -> None:
    setting = 62  # A1_HIGH
    spec = _spec(10, setting)
    anomalous, = simulate_cycles([spec])
    twin, = simulate_cycles([spec], anomaly=False)
    sig_a, sig_n = anomalous.signals, twin.signals
    for axis in range(1, 7):
        for stem in ("joint_position", "motor_position", "motor_velocity", "torque_sensor_a"):
            np.testing.assert_array_equal(sig_a[f"{stem}_{axis}"], sig_n[f"{stem}_{axis}"])
        if axis > 1:
            np.testing.assert_array_equal(sig_a[f"motor_torque_{axis}"], sig_n[f"motor_torque_{axis}"])
    iq_a, iq_n = sig_a["motor_iq_1"], sig_n["motor_iq_1"]
    big = np.abs(iq_n) > 0.5
    assert big.sum() > 50
    ratio = np.median(iq_a[big] / iq_n[big])
    expected = 1 / np.cos(COMMUTATION[62])
    assert abs(ratio - expected) < 0.15 * (expected - 1), (ratio, expected)
    # the controller's torque estimate (k_t times its current reading) does not know of the error
    ratio = np.median(sig_a["motor_torque_1"][big] / sig_n["motor_torque_1"][big])
    assert abs(ratio - expected) < 0.15 * (expected - 1), (ratio, expected)
    assert np.abs(sig_a["motor_id_1"] - sig_n["motor_id_1"]).max() > 0.05
    np.testing.assert_array_equal(sig_a["motor_iq_2"], sig_n["motor_iq_2"])  # other axes untouched


@pytest.mark.parametrize("setting", [33, 42])
def test_collision_torque_deviation_starts_at_recorded_onset(setting: int) -> None:
    category = next(c for c, s in CATEGORY_SETTINGS.items() if setting in s)
    spec = _spec(category, setting, sample=setting)
    anomalous, = simulate_cycles([spec])
    twin, = simulate_cycles([spec], anomaly=False)
    assert anomalous.onset is not None and anomalous.end is not None
    assert anomalous.end >= anomalous.onset
    assert anomalous.n_rows == twin.n_rows
    dev = np.zeros(anomalous.n_rows)
    for axis in range(1, 7):
        dev = np.maximum(dev, np.abs(anomalous.signals[f"torque_sensor_a_{axis}"] - twin.signals[f"torque_sensor_a_{axis}"]))
    t = anomalous.time
    first = t[np.flatnonzero(dev > 1e-9)[0]]
    period = t[1] - t[0]
    jitter = 1e-4  # the time column carries the bus clock's jitter (about 6 us)
    assert anomalous.onset - jitter <= first <= anomalous.onset + period + jitter
    near = (t >= anomalous.onset) & (t <= anomalous.onset + 0.3)
    assert dev[near].max() > 0.05  # a real deviation, not round-off


def test_misgrip_removes_payload_keeps_path_and_skips_the_gripper_waits() -> None:
    """The switched-off gripper: the same path until the grip, no payload, no waits for the
    gripper at the pick and the place (the real misgrips are 0.4-0.8 s shorter)."""
    spec = _spec(5, 45)
    anomalous, = simulate_cycles([spec])
    twin, = simulate_cycles([spec], anomaly=False)
    assert anomalous.onset is not None and anomalous.end is not None
    before = int(np.searchsorted(anomalous.time, anomalous.onset))
    assert before > 400
    np.testing.assert_array_equal(anomalous.signals["target_position_2"][:before], twin.signals["target_position_2"][:before])
    # both stop on the recording host's grid: the misgrip 0.48 s of waits earlier, i.e. three or
    # four of its periods
    shorter = (twin.n_rows - anomalous.n_rows) * 0.010066
    assert min(abs(shorter - k * STOP_PERIOD_S) for k in (3, 4)) < 0.015, shorter
    # the carry to the place, aligned on its start: the same path without the can's weight
    move = ACTION_IDS["TO_PLACE_PTP"]
    a0, t0 = np.flatnonzero(anomalous.action == move), np.flatnonzero(twin.action == move)
    n = min(len(a0), len(t0))
    assert abs(len(a0) - len(t0)) <= 1 and n > 50
    np.testing.assert_allclose(anomalous.signals["target_position_2"][a0[:n]], twin.signals["target_position_2"][t0[:n]], atol=0.02)
    diff = anomalous.signals["torque_sensor_a_2"][a0[:n]] - twin.signals["torque_sensor_a_2"][t0[:n]]
    assert np.abs(diff).mean() > 0.3  # about the can's weight times the lever arm
    assert anomalous.signals["io_current"].mean() != twin.signals["io_current"].mean()


#: The grid's phase fitted to the real file's last rows (``cycle.STOP_PHASE_S`` is half a row later).
REAL_LAST_ROW_PHASE_S = 0.017


def test_recordings_stop_on_the_real_files_grid_of_cycle_durations() -> None:
    """The real file's cycle durations (time of the last row) take the levels 10.60, 10.74, ...,
    11.58 s (period 0.1393 s); the plan ends half a row after a level, at least one row after the
    last move; a recording the host stops late lies between them."""
    planner = _workspace().planner
    on_grid, late = [], []
    for seed in range(60):
        d = draw_normal(planner, np.random.default_rng(seed))
        plan = planner.plan(d.can_xy, d.yaw, detect_extra=d.detect_extra, end_extra=d.end_extra, start_delay=d.start_delay, stop_grid=STOP_GRID)
        k = (plan.duration - STOP_PHASE_S) / STOP_PERIOD_S
        assert 10.3 < plan.duration < 11.8
        idle = plan.duration - plan.events["VOID_8"]  # from the last move to the stop
        if d.end_extra == 0.0:
            assert abs(k - round(k)) * STOP_PERIOD_S < 0.0021, (seed, plan.duration)  # one 2 ms step
            assert STOP_MIN_IDLE_S <= idle + 1e-9 <= STOP_MIN_IDLE_S + STOP_PERIOD_S + DT  # the first grid instant, not a later one
            on_grid.append(round(k))
        else:
            assert idle <= 2 * STOP_PERIOD_S + DT
        late.append(d.end_extra > 0.0)
    real_levels = np.round(REAL_LAST_ROW_PHASE_S + STOP_PERIOD_S * np.array(sorted(set(on_grid))), 2)  # the last row, half a row before the plan's end
    assert set(real_levels) <= {10.46, 10.6, 10.74, 10.88, 11.02, 11.16, 11.3, 11.44, 11.58, 11.72}, real_levels
    assert len(on_grid) >= 50 and len(set(on_grid)) >= 4 and sum(late) <= 6  # STOP_LATE_P = 0.02
    # a late stop leaves the grid: the same draw a period's fraction later
    d = next(d for d in (draw_normal(planner, np.random.default_rng(s)) for s in range(2000)) if d.end_extra > 0.01)
    grid = STOP_GRID
    on = planner.plan(d.can_xy, d.yaw, detect_extra=d.detect_extra, start_delay=d.start_delay, stop_grid=grid)
    off = planner.plan(d.can_xy, d.yaw, detect_extra=d.detect_extra, end_extra=d.end_extra, start_delay=d.start_delay, stop_grid=grid)
    assert abs(off.duration - on.duration - d.end_extra) < 0.0021
    # and the simulated recordings go through the grid: the last row within a row of a level
    result, = simulate_cycles([_spec(12, 72)])
    k = (result.time[-1] - REAL_LAST_ROW_PHASE_S) / STOP_PERIOD_S
    assert abs(k - round(k)) * STOP_PERIOD_S < 0.0105, result.time[-1]
    assert result.action[-1] == ACTION_IDS["VOID_8"]


def test_setting_41_is_a_cable_and_44_a_cardboard_box() -> None:
    """The real file's categories: STRIPE (41) hangs like the other cables, CONVEYOR (44) is a
    stiff box like FULL_A / FULL_B."""
    from vorausad.simulate.anomalies import _obstacle

    rng = np.random.default_rng(0)
    for setting in (38, 41):
        cable = _obstacle(setting, rng)
        assert cable.pendulum is not None and cable.stiffness <= 300
    for setting in (42, 44):
        box = _obstacle(setting, rng)
        assert box.pendulum is None and box.stiffness >= 1500


def test_recorded_action_and_active_columns() -> None:
    result, = simulate_cycles([_spec(12, 72)])
    assert result.action[0] == 0 and result.action[-1] == 14
    assert set(np.unique(result.action)) == set(range(15))
    assert 0.0 <= result.time[0] < 0.0101 and np.all(np.diff(result.time) > 0.0095)
    assert 980 <= result.n_rows <= 1170
    assert set(result.signals) == set(schema.MACHINE_SIGNALS)
    for name, values in result.signals.items():
        assert values.shape == (result.n_rows,) and np.isfinite(values).all(), name


def test_500hz_output_is_the_bus_rate_of_the_same_cycle() -> None:
    fast, = simulate_cycles([CycleSpec(3, 12, 72, np.random.SeedSequence(5, spawn_key=(3,)), hz=500)])
    slow, = simulate_cycles([CycleSpec(3, 12, 72, np.random.SeedSequence(5, spawn_key=(3,)), hz=100)])
    start = int(round(slow.time[0] / DT))  # the 100 Hz recorder's first row falls at a random phase
    assert abs(fast.n_rows - SUBSTEPS * slow.n_rows) < 2 * SUBSTEPS
    np.testing.assert_array_equal(fast.signals["target_position_1"][start::SUBSTEPS][: slow.n_rows], slow.signals["target_position_1"])
    np.testing.assert_allclose(np.diff(fast.time).mean(), np.diff(slow.time).mean() / SUBSTEPS, rtol=1e-3)
    np.testing.assert_array_equal(fast.action[start::SUBSTEPS][: slow.n_rows], slow.action)


def test_jerk_limited_ramp_takes_the_fixtures_values_on_the_planner_ticks() -> None:
    """The fixture's target accelerations (axis 1, scan move; cycle 755 at phase 0) ramp as
    0.025 k^2, +0.2 per row, 1 - 0.025 (9 - k)^2 of the plateau, k rows from the ramp's start; the
    profile has those values at every 5th tick, and exact zeros / ones once the move is done."""
    from vorausad.simulate.trajectory import DT, SUBSTEPS, smooth_profile

    total, ta = 1.2, 0.4
    s, sd, sdd = smooth_profile(total, ta)
    plateau = 1.0 / ((total - ta) * ta)
    rows = sdd[SUBSTEPS - 1 : 10 * SUBSTEPS : SUBSTEPS] / plateau
    np.testing.assert_allclose(rows, [0.025, 0.1, 0.225, 0.4, 0.6, 0.775, 0.9, 0.975, 1.0, 1.0], atol=1e-12)
    # one tick after a row (phase 0.2 rows) the last value below the plateau is 0.1 % under it, as in cycle 1702
    assert 1.0 - sdd[9 * SUBSTEPS - 1 - 1] / plateau == pytest.approx(0.001, abs=1e-12)
    done = np.arange(1, len(s) + 1) * DT >= total + 9 * DT * SUBSTEPS
    assert done.sum() >= 1 and np.all(s[done] == 1.0) and np.all(sd[done] == 0.0) and np.all(sdd[done] == 0.0)
    coast = (np.arange(1, len(s) + 1) * DT > ta + 9 * DT * SUBSTEPS) & (np.arange(1, len(s) + 1) * DT < total - ta)
    assert coast.sum() > 10 and np.all(sdd[coast] == 0.0)
    # s, s' and s'' are one function's derivatives (trapezoid rule on the 2 ms ticks)
    np.testing.assert_allclose(np.diff(s) / DT, (sd[1:] + sd[:-1]) / 2, atol=1e-4)
    np.testing.assert_allclose(np.diff(sd) / DT, (sdd[1:] + sdd[:-1]) / 2, atol=2e-3 * plateau)


def test_brake_glitches_recur_at_the_fixtures_beat_and_rate() -> None:
    """Version 7: the fixture's brake voltages glitch in single rows every 37 rows (each beat's
    glitch sometimes followed by a second 4 or 6 rows later), 2-5 times in a first second."""
    from vorausad.simulate.sensors import BRAKE_GLITCH_BEAT_S, brake_glitches

    row = DT * SUBSTEPS
    assert round(BRAKE_GLITCH_BEAT_S / row) == 37
    counts, gaps = [], set()
    for seed in range(200):
        g = brake_glitches(99, row, np.random.default_rng(seed))
        for axis in range(6):
            rows = np.flatnonzero(g[:, axis])
            counts.append(len(rows))
            sizes = np.abs(g[rows, axis])
            assert np.all((sizes > 0.3) & (sizes < 1.7))
            if len(rows) > 1:
                assert sizes.max() / sizes.min() < 1.6  # one size per axis and cycle, jittered
            gaps.update(np.abs(rows[:, None] - rows[None, :])[np.triu_indices(len(rows), 1)].tolist())
    assert 2.8 < np.mean(counts) < 4.4
    assert 0 < np.mean(np.array(counts) == 0) < 0.05
    # every gap between two glitches of an axis is a multiple of the beat plus 0, 4 or 6 rows
    allowed = {k * 37 + d for k in range(3) for d in (0, 4, 6, -4, -6)}
    assert gaps and gaps <= allowed, sorted(gaps - allowed)
    # at 500 Hz the same beat holds in time, still one row per glitch
    g5 = brake_glitches(495, DT, np.random.default_rng(1))
    assert np.all(np.diff(np.flatnonzero(g5[:, 0])) > 1)


def test_brake_voltage_of_a_cycle_has_its_glitches_and_the_fixtures_noise() -> None:
    """Version 7: between its glitches a brake voltage scatters by the fixture's 0.1 V (version 6: 0.24 V)."""
    outs = simulate_cycles([CycleSpec(i, schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, np.random.SeedSequence(5, spawn_key=(i,))) for i in range(2)])
    counts = []
    for out in outs:
        for axis in range(1, 7):
            x = out.signals[f"brake_voltage_{axis}"][:99].astype(float)
            off = np.abs(x - np.median(x)) > 0.4
            counts.append(int(off.sum()))
            core = np.where(off, np.median(x), x)
            core = core - core.mean()
            assert 0.07 < core.std() < 0.15  # fixture: 0.098-0.120 V without the glitches
    # the fixture: 2-5 glitches in a first second (mean 3.6), every axis-cycle has one; a glitch
    # may be smaller than 0.4 V or its beat may show none, so a few axis-cycles here have none
    assert max(counts) <= 8 and 2.0 <= np.mean(counts) <= 5.0 and sum(c == 0 for c in counts) <= 2, counts


def test_start_pose_carries_the_fixtures_model_torques_and_points_the_tool_down() -> None:
    """Version 7's arm (UR10 kinematics, masses fitted to the fixture): at the start pose the
    rigid-body model gives the gravity torques and inertias the real controller logs at rest
    (computed_torque 36.95 / -37.71 / -6.11 Nm on axes 2-4, computed_inertia 2.25 / 4.00 / 2.57 /
    0.165 / 0.068 kg m^2 on axes 1-5; the UR5 of versions 1-6 gave 18.4 / 17.0 Nm on axes 2-3, the
    UR10's own wrist 0.6 Nm and 0.025 kg m^2 on axis 4), and the suction cup points straight down,
    0.12 m above a placed can's top."""
    ws = _workspace()
    arm, planner = ws.arm.copy(), ws.planner
    arm.reset_payloads()
    q = planner.q_init
    gravity = pin.computeGeneralizedGravity(arm.model, arm.data, q)
    np.testing.assert_allclose(np.abs(gravity[1:3]), [36.95, 37.71], atol=1.5)
    assert 3.5 < abs(gravity[3]) < 6.5  # the wrist fit stops short of the fixture's 6.11 at this pose
    assert np.sign(gravity[1:4]).tolist() == (JOINT_SIGNS[1:4] * np.sign([36.95, -37.71, -6.11])).tolist()
    links = np.diag(pin.crba(arm.model, arm.data, q)) - arm.model.armature  # computed_inertia has no rotor inertia
    np.testing.assert_allclose(links[1:5], [4.00, 2.57, 0.165, 0.068], rtol=0.1)
    np.testing.assert_allclose(links[0], 2.25, rtol=0.2)
    up = arm.tcp(q)
    np.testing.assert_allclose(up.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(up.translation[2], CAN_HEIGHT + PLACE_HEIGHT, atol=2e-3)
    np.testing.assert_allclose(planner.place_pose.translation[:2], up.translation[:2])
    # the scan move turns axis 1 the fixture's way and the pick strip lies within reach, below the scan pose
    assert planner.q_scan[0] - q[0] == pytest.approx(1.63)
    assert 0.4 < np.linalg.norm(planner.pick_center) < 0.8


def test_link_inertias_of_the_loop_gains_are_the_arms_own_without_rotor_inertia() -> None:
    """``LINK_INERTIA`` (which sets the position loops' gains) is the fitted arm's mass-matrix
    diagonal over normal cycles, without the rotor inertia that the gains add themselves. Axis
    6's value predates version 18's gripper (0.001 against the arm's 0.0022 now): kept, since
    with its rotor the effective inertia differs by 0.2 %."""
    ws = _workspace()
    arm, planner = ws.arm.copy(), ws.planner
    arm.reset_payloads()
    rng = np.random.default_rng(5)
    diag = [np.diag(pin.crba(arm.model, arm.data, q)) - arm.model.armature for _ in range(3) for q in planner.plan(*planner.random_can(rng)).q[::10]]
    median = np.median(diag, 0)
    np.testing.assert_allclose(median[:5], LINK_INERTIA[:5], rtol=0.05, atol=2e-3)
    effective = LINK_INERTIA[5] + arm.model.armature[5]
    assert abs(median[5] - LINK_INERTIA[5]) / effective < 0.005, (median[5], LINK_INERTIA[5])


def test_a_simulated_cycles_drives_show_the_fixtures_constants_and_held_torques() -> None:
    """What ``benchmarks/drive_fit.py`` reads from the fixture, on a simulated normal cycle:
    motor_torque / iq is the controller's torque constant (16.0 / 11.7 / 9.6 Nm/A on axes 2-4),
    and axis 1 holds 0.6-0.8 x its Coulomb friction at rest (fixture: 6.0-7.5 Nm). Within 3 %: the
    ratio is k x (1 - the ripple compensation's current / iq) (``sensors.RIPPLE_COMPENSATION``, up
    to 0.20 Nm on axis 4, whose current is 0.1-1 A), so its median depends on where along that
    sinusoid the cycle's currents fall; read at the logged angle (version 16) this cycle's axis 4
    gives 9.79 against 9.60 (2.0 %)."""
    out = simulate_cycles([CycleSpec(0, schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, np.random.SeedSequence(6, spawn_key=(0,)))])[0]
    sig = out.signals
    for axis, k_t in ((2, 16.0), (3, 11.7), (4, 9.6)):
        iq, torque = sig[f"motor_iq_{axis}"].astype(float), sig[f"motor_torque_{axis}"].astype(float)
        big = np.abs(iq) > 0.1
        assert big.sum() > 100
        np.testing.assert_allclose(np.median(torque[big] / iq[big]), k_t, rtol=0.03)
    held = float(np.mean(sig["motor_torque_1"][:40].astype(float) - sig["computed_torque_1"][:40]))
    assert 0.55 * 9.6 < abs(held) < 0.85 * 9.6


def _stuck_reference(model, data, q, v, net, stuck, static, coulomb):
    """One arm's stuck-joint dynamics written plainly: the specification of the batched solver."""
    r = net - pin.nonLinearEffects(model, data, q, v)
    full = _mass_matrix(model, data, q)
    held, acc, hold = stuck.copy(), np.zeros(6), np.zeros(6)
    for _ in range(7):
        free = ~held
        acc[:] = 0.0
        if free.any():
            acc[free] = np.linalg.solve(full[np.ix_(free, free)], r[free])
            hold[held] = r[held] - full[np.ix_(held, free)] @ acc[free]
        else:
            hold[held] = r[held]
        over = held & (np.abs(hold) > static)
        if not over.any():
            break
        r[over] -= np.sign(hold[over]) * coulomb[over]
        held &= ~over
    hold[~held] = 0.0
    return acc, held, hold


def test_batched_stuck_joint_dynamics_equal_each_arm_solved_alone_bit_for_bit() -> None:
    from vorausad.simulate.dynamics import stuck_accelerations

    rng = np.random.default_rng(11)
    g = 40
    arms = [load_arm() for _ in range(g)]
    q = rng.uniform(-2.5, 2.5, (g, 6))
    stuck = rng.random((g, 6)) < 0.6
    stuck[:5] = True  # whole arms at rest
    stuck[5:10] = [True, False, False, False, True, True]  # a shared pattern
    v = np.where(stuck, 0.0, rng.normal(0.0, 0.5, (g, 6)))
    coulomb = rng.uniform(2.0, 12.0, (g, 6))
    static = 1.2 * coulomb
    gravity = np.stack([pin.computeGeneralizedGravity(a.model, a.data, q[i]).copy() for i, a in enumerate(arms)])
    # torques near what holds each arm, so that some joints stay and some break away
    net = gravity + rng.normal(0.0, 1.0, (g, 6)) * static
    acc, held, hold, kinetic = stuck_accelerations([(a.model, a.data) for a in arms], q, v, net, stuck, static, coulomb)
    for i, a in enumerate(arms):
        ref = _stuck_reference(a.model, a.data, q[i], v[i], net[i].copy(), stuck[i], static[i], coulomb[i])
        for got, want in zip((acc[i], held[i], hold[i]), ref):
            assert np.array_equal(got, want), i
    assert (held != stuck).any() and (held == stuck).all(axis=1).any()  # break-aways and arms that hold
    assert len({s.tobytes() for s in stuck}) > 10
    assert np.all(acc[held] == 0.0) and np.all(hold[~held] == 0.0)
    assert np.all(np.abs(hold[held]) <= static[held])
    broke = stuck & ~held  # each slides against its Coulomb friction, opposing what was held
    assert np.all(np.abs(kinetic[broke]) == coulomb[broke]) and np.all(kinetic[~broke] == 0.0)


def test_joint_positions_step_in_float32_ulps_of_the_encoder_reading_as_in_the_fixture() -> None:
    from vorausad.simulate.sensors import JOINT_STEP, absolute_encoder

    cycle, = simulate_cycles([_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=3)])
    for axis, binade in zip(range(1, 7), (2.0, 2.0, 2.0, 4.0, 4.0, 4.0)):
        ulp = float(np.spacing(np.float32(binade)))
        # the fixture's first second (the reading stays in its binade near the start pose)
        steps = np.abs(np.diff(cycle.signals[f"joint_position_{axis}"][:100]))
        steps = steps[(steps > 0) & (steps < 1.5 * JOINT_STEP)]  # one count
        assert len(steps) > 5
        units = steps / ulp
        np.testing.assert_allclose(units, np.round(units), atol=1e-3)  # whole ulps of the reading's binade
        # one count is 25.13 ulps of [2, 4) and 12.57 of [4, 8): 25 / 26 and 12 / 13 of them
        expected = {25, 26} if binade == 2.0 else {12, 13}
        assert set(np.round(units).astype(int)) <= expected
    from vorausad.simulate.sensors import LOGGED_START_POSE

    q = np.linspace(-0.5, 0.5, 1000)[:, None] + LOGGED_START_POSE  # around the logged start pose
    out = absolute_encoder(q, np.full(6, 0.5)).astype(np.float64)
    assert np.abs(out - q).max() <= 0.6 * JOINT_STEP  # still the nearest count, up to float32


@pytest.fixture(scope="module")
def normal_windows() -> np.ndarray:
    """(6, WINDOW_ROWS, 130) the first second of six simulated PRE_A normal cycles."""
    return _first_seconds(simulate_cycles([_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=s) for s in range(6)]))


def _first_seconds(cycles: list[CycleResult]) -> np.ndarray:
    """(len(cycles), WINDOW_ROWS, 130) the first rows of simulated cycles, the realism report's windows."""
    from vorausad.benchmark.realism import WINDOW_ROWS

    return np.stack([np.column_stack([c.signals[name][:WINDOW_ROWS] for name in schema.MACHINE_SIGNALS]) for c in cycles])


def test_the_logged_positions_trail_their_targets_by_the_fixtures_ten_ms(normal_windows: np.ndarray) -> None:
    """The fixture's measured positions trail their targets by 8.5-11.2 ms in the first move
    (``test_the_fixtures_measured_positions_trail_their_targets_by_about_ten_ms``); without the
    controller's feedback delay the simulated ones trailed by 1.6-3.4 ms."""
    from vorausad.benchmark.realism import following_lag

    windows = normal_windows
    for measured in ("motor_position", "joint_position"):
        lag = np.nanmedian(following_lag(windows, measured), axis=0)
        assert ((lag > 0.007) & (lag < 0.0112)).all(), (measured, lag)


def test_joint_velocity_and_position_share_the_encoders_reading_noise_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """At rest the fixture's joint position steps by 1.2-2.3 counts (std) and its joint velocity
    correlates with the step into its row by +0.39...+0.68 and out of it by -0.43...-0.68
    (``test_the_fixtures_joint_velocity_shares_the_joint_encoders_reading``). Version 11 drew
    them independently: correlations -0.01 / -0.09, steps of 1.0 count."""
    from vorausad.benchmark.realism import joint_reading_coupling

    c = joint_reading_coupling(normal_windows)
    step, into, out = np.median(c, axis=(0, 1))
    assert 1.3 < step < 2.2, step
    assert 0.35 < into < 0.7, into
    assert -0.7 < out < -0.35, out


def test_each_drive_slips_a_bus_tick_at_its_own_row_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """In the fixture each axis's measured positions slip by a bus tick at its own row (755:
    rows 97, 92, 94, 81, 89, 79), its joint position with its motor position; version 11 slipped
    all six axes on the same row. Version 19's phases (each drive about its own row, 66-81, with
    a per-drive wander of 2.3 rows) put two axes' slips on one row in about one pair of 15."""
    from itertools import combinations

    from vorausad.benchmark.realism import bus_slip_rows

    motor = bus_slip_rows(normal_windows)
    joint = bus_slip_rows(normal_windows, "joint_position")
    same = pairs = 0
    for row in motor:
        found = row[row >= 0]
        for a, b in combinations(found, 2):
            pairs += 1
            same += int(a == b)
    assert pairs >= 15, motor
    assert same / pairs < 0.25, motor
    both = (motor >= 0) & (joint >= 0)
    assert np.abs(motor[both] - joint[both]).max() <= 1, (motor, joint)


def _first_seconds(cycles: list[CycleResult]) -> np.ndarray:
    return np.stack([np.column_stack([c.signals[name][:99] for name in schema.MACHINE_SIGNALS]) for c in cycles])


@pytest.mark.parametrize("first_sample", [0, 3])
def test_the_drives_slip_in_step_with_the_recording_as_in_the_fixture(first_sample: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """The fixture's first slips fall at rows 63-73 for 13 of axes 1-5's 15 (``sensors.BUS_SLIP_ROW``):
    the drives' ticks keep their place against the recording's start. Without the wander and the
    new phases every cycle's first slip is on its axis's row rounded, whatever simulation step
    the recording's first row samples (``first_sample``); versions 12-18 drew every cycle's
    phases uniformly, a slip anywhere in its period."""
    from vorausad.benchmark.realism import first_slip_rows
    from vorausad.simulate import cycle, sensors
    from vorausad.simulate.trajectory import DT

    monkeypatch.setattr(sensors, "BUS_SLIP_WANDER_ROWS", (0.0, 0.0))
    monkeypatch.setattr(sensors, "BUS_RESYNC_SHARE", 0.0)
    monkeypatch.setattr(cycle, "first_stamp", lambda substeps, rng: first_sample * DT)
    windows = _first_seconds(simulate_cycles([_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=s) for s in range(3)]))
    expected = np.round(sensors.BUS_SLIP_ROW).astype(int)
    np.testing.assert_array_equal(first_slip_rows(windows, first=65), np.broadcast_to(expected, (3, 6)))


def test_the_simulated_slips_cluster_at_the_fixtures_rows() -> None:
    """With the wander and the drives set anew, the simulated first slips of axes 1-5 lie within
    rows 63-73 about as often as the fixture's (13 of 15; expected here about 0.8; independent
    uniform phases give 0.36), and per axis their median is within 3 rows of its row."""
    from vorausad.benchmark.realism import first_slip_rows
    from vorausad.simulate.sensors import BUS_SLIP_ROW

    windows = _first_seconds(simulate_cycles([_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=s) for s in range(24)]))
    found = first_slip_rows(windows)
    axes15 = found[:, :5]
    assert ((axes15 >= 63) & (axes15 <= 73)).mean() >= 0.65, found
    medians = np.array([np.median(found[found[:, a] >= 0, a]) for a in range(6)])
    assert (np.abs(medians - BUS_SLIP_ROW) <= 3.0).all(), (medians, found)


def test_the_wrists_start_without_passing_their_targets_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """The fixture's motors all trail their targets through the first move's start
    (``test_the_fixtures_motors_trail_their_targets_at_the_start_and_their_velocity_is_noisy_in_motion``).
    Version 13's wrists, with a tenth of their rotor inertia, broke away with the loop's wound-up
    torque and ran 12-19 % of the start's travel ahead of their targets (median over cycles)."""
    from vorausad.benchmark.realism import start_overshoot

    lead = np.nanmedian(start_overshoot(normal_windows), axis=0)
    assert (lead < 0.08).all(), lead


def test_the_logged_motor_velocity_has_the_fixtures_noise_in_motion_and_none_at_rest(normal_windows: np.ndarray) -> None:
    """Fixture: 0.0017-0.0033 rad/s on every axis while the first move cruises; version 13 had
    0.0004-0.0014 on axes 1-3 and 0.003-0.010 on the wrist. A standing wrist motor (no creep,
    ``sensors.CREEP_RATE``) logs exactly 0."""
    from vorausad.benchmark.realism import REST_ROWS, motor_velocity_noise

    noise = motor_velocity_noise(normal_windows)
    assert ((noise > 0.0012) & (noise < 0.0045)).all(), noise
    for a in (4, 5, 6):
        assert (normal_windows[:, REST_ROWS, schema.MACHINE_SIGNALS.index(f"motor_velocity_{a}")] == 0.0).all()


def test_the_d_current_carries_the_fixtures_sinusoid_of_the_motor_angle(normal_windows: np.ndarray) -> None:
    """``test_the_fixtures_d_current_is_a_sinusoid_of_the_motor_angle_at_six_times_the_electrical_frequency``:
    the same coefficients within 20 mA (axis 1: 98 mA); version 13 logged none (share near 0)."""
    from vorausad.benchmark.realism import angle_sinusoid_fit
    from vorausad.simulate.sensors import D_RIPPLE, D_RIPPLE_ORDER

    for axis in (1, 3):
        c_sin, c_cos, share = angle_sinusoid_fit(normal_windows, "motor_id", axis, float(D_RIPPLE_ORDER[axis - 1]))
        assert abs(c_sin - D_RIPPLE[axis - 1, 0]) < 0.02 and abs(c_cos - D_RIPPLE[axis - 1, 1]) < 0.02, (axis, c_sin, c_cos)
        assert share > 0.15, (axis, share)  # the fixture: 0.36-0.42; its other noise in motion is partly slower


def test_the_joint_encoder_reads_the_gears_transmission_error(normal_windows: np.ndarray) -> None:
    """``test_the_fixtures_gears_have_a_transmission_error_at_twice_the_motor_revolution``: the
    same sinusoid in the simulated joint-minus-motor position (version 13: none, share near 0)."""
    from vorausad.benchmark.realism import transmission_error_fit
    from vorausad.simulate.sensors import TRANSMISSION_ERROR

    c_sin, c_cos, share = transmission_error_fit(normal_windows, 4, 2)
    assert share > 0.8, share
    assert abs(c_sin - TRANSMISSION_ERROR[3, 0]) < 3e-5 and abs(c_cos - TRANSMISSION_ERROR[3, 1]) < 3e-5, (c_sin, c_cos)
    assert transmission_error_fit(normal_windows, 3, 2)[2] > 0.5


def test_the_transmission_errors_rate_is_its_time_derivative() -> None:
    from vorausad.simulate.sensors import transmission_error
    from vorausad.simulate.trajectory import DT

    t = np.arange(4000) * DT
    q = np.column_stack([0.3 * np.sin(0.7 * t + a) + 0.1 * a for a in range(6)])
    v = np.gradient(q, DT, axis=0)
    error, rate = transmission_error(q, v)
    assert np.abs(error[:, 3]).max() > 1.5e-4 and (error[:, [0, 4]] == 0.0).all()
    numeric = np.gradient(error, DT, axis=0)
    np.testing.assert_allclose(rate[5:-5], numeric[5:-5], atol=2e-3 * np.abs(rate).max())


def test_a_joint_let_go_by_static_friction_slides_and_is_not_caught_again() -> None:
    """Development seed 1, cycle 153 (warm training session): at rest the wrist's held torque grows
    past its breakaway level. Before version 14 the joint was caught again in the step it broke
    away (its first step's speed stayed below ``dynamics.V_STICK``), so it stood with its friction
    logged as 0, and torque sensor 6 read the whole motor torque, -1.4 Nm, for 0.2 s; the fixture's
    wrist sensors at rest stay within 0.05 Nm of their level. (Version 13's light wrist escaped in
    its first step; with version 14's rotor inertia and version 13's rule this test fails.) The
    joint must slide at rest here, or the case is gone and the test says nothing."""
    from vorausad.simulate.dataset import plan_cycles

    spec = next(s for s in plan_cycles(0.2, seed=1) if s.sample == 153)
    out = simulate_cycles([spec])[0]
    sensor = out.signals["torque_sensor_a_6"]
    standing = out.signals["target_velocity_6"] == 0.0
    assert standing.sum() > 300
    assert np.any(out.signals["motor_velocity_6"][standing] != 0.0)  # it breaks away at rest
    assert np.abs(sensor[standing] - np.median(sensor[standing])).max() < 0.6


def test_torque_and_current_are_one_reading_at_rest_and_two_in_motion_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """At rest the fixture's motor_torque is k x motor_iq + b to float32 (axes 4 and 5), in the
    first move's cruise their residuals correlate by 0.43-0.85 and the current's is the larger
    (``test_the_fixtures_torque_and_current_are_one_reading_at_rest_and_two_in_motion``).
    Version 12 logged k x iq: correlation 1, equal residuals."""
    from vorausad.benchmark.realism import current_torque_split

    split = current_torque_split(normal_windows)
    # axes 4-6 hold their angle at rest, so the compensation is a constant (the fixture: on axes 4
    # and 5; on axis 6 in two of its three cycles); axes 1-3 creep, and a count changes it by up
    # to 0.005 Nm (the fixture's deviation there: 0.02-0.04 Nm, its jumps per count 0.008-0.014)
    assert (split[3:, 0] < 1e-5).all() and (split[:3, 0] < 0.1).all(), split[:, 0]
    assert ((split[:, 3] > 0.3) & (split[:, 3] < 0.95)).all(), split[:, 3]
    assert (split[:, 1] > split[:, 2]).all(), split


def test_torque_less_current_is_the_fixtures_sinusoid_of_the_motor_angle(normal_windows: np.ndarray) -> None:
    """``motor_torque - k x motor_iq`` while the first move runs is one sinusoid of the motor
    angle in the fixture (``test_the_fixtures_torque_less_current_is_a_sinusoid_of_the_motor_angle``).
    A check of the plumbing, not of realism: the simulated cycles, at the simulator's own k,
    give back the coefficients they were made with (taken from the fixture), and not at another
    order."""
    from vorausad.benchmark.realism import ripple_compensation_fit
    from vorausad.simulate.arm import load_arm
    from vorausad.simulate.sensors import RIPPLE_COMPENSATION, RIPPLE_ORDER

    k = load_arm().drive.k_torque
    for a in range(6):
        c_sin, c_cos, share = ripple_compensation_fit(normal_windows, a + 1, RIPPLE_ORDER[a], k[a])
        assert share > 0.25, (a, share)
        assert np.hypot(c_sin - RIPPLE_COMPENSATION[a, 0], c_cos - RIPPLE_COMPENSATION[a, 1]) < 0.25 * np.hypot(*RIPPLE_COMPENSATION[a]) + 0.03, (
            a,
            c_sin,
            c_cos,
        )
        assert ripple_compensation_fit(normal_windows, a + 1, RIPPLE_ORDER[a] + 3.5, k[a])[2] < share / 2, a


def test_the_wrists_currents_at_rest_repeat_their_values_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """At rest (rows 0-44) the fixture's motor_iq_4..6 take only 14 / 14 / 19 distinct values in
    45 rows (medians of its three normal cycles; ``PHASE_CURRENT_STEP``); with version 12's 3.5 mA
    phase-current step the simulated ones took 32-36."""
    from vorausad.benchmark.realism import REST_ROWS

    for a in (4, 5, 6):
        iq = normal_windows[:, REST_ROWS, schema.MACHINE_SIGNALS.index(f"motor_iq_{a}")]
        distinct = np.median([len(np.unique(x)) for x in iq])
        assert 9 <= distinct <= 24, (a, distinct)


def test_the_converters_zero_code_reads_a_residue_and_not_zero_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """Axis 5's current at rest lies near 0 A (fixture and simulator), so both phases often read
    the converters' zero code: the fixture's motor_iq_5 / motor_id_5 then read 8.8-8.9e-18 /
    1.16e-17 A in 19 of 21 rows (``PHASE_CURRENT_ZERO``); with exact zeros there the simulated
    currents had 7 % exact zeros in the first second against the fixture's 0.7 %."""
    iq = normal_windows[:, :, schema.MACHINE_SIGNALS.index("motor_iq_5")]
    i_d = normal_windows[:, :, schema.MACHINE_SIGNALS.index("motor_id_5")]
    residue = (np.abs(iq) < 1e-15) & (iq != 0)
    assert residue.sum() >= 3, residue.sum()
    np.testing.assert_allclose(np.hypot(iq, i_d)[residue], 2 * PHASE_CURRENT_ZERO, rtol=1e-3)
    assert (iq == 0).sum() == 0 and (i_d == 0).sum() == 0


def test_at_500_hz_the_joint_velocity_differences_the_reading_three_rows_back() -> None:
    """At 500 Hz every simulation step is a row, so the velocity's earlier reading is the logged
    reading three rows back: at rest the velocity follows that 3-row step of the position
    (correlation about 0.97 = sigma / sqrt(sigma^2 + 1/12) for sigma = 1.17 counts), and not the
    1-row step (about 0.5)."""
    from vorausad.benchmark.realism import JOINT_COUNT

    spec = CycleSpec(0, schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, np.random.SeedSequence(11, spawn_key=(0,)), hz=500)
    (cycle,) = simulate_cycles([spec])
    for a in range(1, 7):
        target = cycle.signals[f"target_velocity_{a}"]
        rest = int(np.flatnonzero(target != 0)[0]) - 1  # rows before the first move
        assert rest > 100
        pos = cycle.signals[f"joint_position_{a}"][:rest] / JOINT_COUNT
        vel = cycle.signals[f"joint_velocity_{a}"][:rest]
        three = np.corrcoef(vel[3:], pos[3:] - pos[:-3])[0, 1]
        one = np.corrcoef(vel[3:], pos[3:] - pos[2:-1])[0, 1]
        assert three > 0.85 and one < 0.7, (a, three, one)


def test_coloured_noise_keeps_its_variance_and_has_the_poles_row_to_row_correlation() -> None:
    from vorausad.simulate.sensors import coloured

    white = np.random.default_rng(5).standard_normal((100_000, 3))
    pole = np.array([0.0, 0.3, 0.6])
    out = coloured(white, pole, SUBSTEPS)
    assert np.array_equal(out[:, 0], white[:, 0]) and np.allclose(out[0], white[0], rtol=1e-12)
    assert np.allclose(out.std(0), 1.0, atol=0.02)
    lag1 = [np.corrcoef(out[:-1, j], out[1:, j])[0, 1] for j in range(3)]
    assert np.allclose(lag1, pole, atol=0.015), lag1
    # at 500 Hz (a row per simulation step) the same filter correlates neighbouring rows more
    fast = coloured(white, pole, 1)
    assert np.corrcoef(fast[:-1, 2], fast[1:, 2])[0, 1] == pytest.approx(0.6 ** (1 / SUBSTEPS), abs=0.01)
    assert coloured(white, np.zeros(3), SUBSTEPS) is white


def test_the_channels_with_the_fixtures_coloured_noise_have_its_residual_autocorrelation(normal_windows: np.ndarray) -> None:
    """The fixture's residual lag-1 autocorrelation (realism report, first second) is -0.16...-0.23
    on the robot and system currents, the wrist drives' supply voltages and motor_iq_2 / _4, and
    -0.30 / -0.30 / -0.33 on the base drives' supply voltages; version 14's white noise gave
    -0.27...-0.31 on all of them (``sensors.NOISE_POLE``; the base drives' now read about -0.27,
    coloured a little by the robot current through the cable drop)."""
    from vorausad.benchmark.realism import window_stats

    ac1 = window_stats(normal_windows).ac1
    col = schema.MACHINE_SIGNALS.index
    coloured_names = ["robot_current", "system_current", "supply_voltage_4", "supply_voltage_5", "supply_voltage_6", "motor_iq_2", "motor_iq_4"]
    white_names = ["supply_voltage_1", "supply_voltage_2", "supply_voltage_3"]
    coloured_ac = ac1[:, [col(n) for n in coloured_names]].mean()
    white_ac = ac1[:, [col(n) for n in white_names]].mean()
    assert -0.26 < coloured_ac < -0.15, coloured_ac
    assert -0.36 < white_ac < -0.24, white_ac


def test_the_joint_encoders_graduation_error_is_rough_at_the_documented_scale() -> None:
    from vorausad.simulate.sensors import JOINT_SCALE_DIFFUSION, JOINT_SCALE_GRID_STEP, JOINT_SCALE_LENGTH, joint_scale_error, joint_scale_profile

    grid, rows = joint_scale_profile()
    error = rows.T  # (G, 6)
    step_var = np.diff(error, axis=0).var(0)
    assert np.allclose(step_var, JOINT_SCALE_DIFFUSION * JOINT_SCALE_GRID_STEP, rtol=0.02)
    # bounded beyond the correlation length: the std of an Ornstein-Uhlenbeck function
    assert np.allclose(error.std(0), np.sqrt(JOINT_SCALE_DIFFUSION * JOINT_SCALE_LENGTH / 2), rtol=0.1)
    # two angles 10 correlation lengths apart are nearly independent
    far = int(10 * JOINT_SCALE_LENGTH / JOINT_SCALE_GRID_STEP)
    moving = JOINT_SCALE_DIFFUSION > 0
    assert np.all(np.abs([np.corrcoef(error[:-far, a], error[far:, a])[0, 1] for a in np.flatnonzero(moving)]) < 0.1)
    theta = grid[1000:1003, None] * np.ones(6)
    assert np.allclose(joint_scale_error(theta)[:, moving], error[1000:1003][:, moving])
    assert (joint_scale_error(theta)[:, ~moving] == 0.0).all()


def test_the_joint_velocitys_noise_grows_with_speed_and_repeats_at_equal_angles_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """Fixture: joint_velocity_5's high-pass residual is 1.9e-3 rad/s at rest and 9.2e-3 at
    0.15-0.3 rad/s, and two cycles' residuals correlate by +0.2...+0.8 at equal joint angles of the
    scan move; version 14's stayed at 1.6-2.0e-3 above 0.05 rad/s and its correlations had a
    median of 0.06 (``sensors.JOINT_SCALE_DIFFUSION``)."""
    from vorausad.benchmark.realism import highpass_residual

    col = schema.MACHINE_SIGNALS.index
    v = np.abs(normal_windows[:, 2:-2, col("target_velocity_5")])
    r = highpass_residual(normal_windows[:, :, col("joint_velocity_5")])
    inner = r[:, 2:-2]
    rest, fast = inner[:, 3:][v[:, 3:] == 0.0], inner[:, 3:][v[:, 3:] > 0.15]
    assert fast.std() > 2.5 * rest.std(), (fast.std(), rest.std())
    move = slice(60, 97)
    jp = normal_windows[:, move, col("joint_position_5")]
    grid = np.linspace(jp.min(1).max(), jp.max(1).min(), 200)  # the angles every cycle passes
    curves = []
    for k in range(len(jp)):
        order = np.argsort(jp[k])
        curves.append(np.interp(grid, jp[k][order], r[k, move][order]))
    corr = np.corrcoef(curves)[np.triu_indices(len(curves), 1)]
    assert np.median(corr) > 0.25, corr


FIXTURE_FILE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


@pytest.mark.skipif(not FIXTURE_FILE.exists(), reason=f"real-data fixture not present at {FIXTURE_FILE}")
def test_the_angles_and_signs_are_logged_in_the_real_robots_convention(normal_windows: np.ndarray) -> None:
    """Version 16: the fixture's cycles start at its own logged pose (target_position 1.581 on
    axis 2, where the UR10 model stands at -0.643), and on axes 2-4 its first move and its gravity
    torques have the other sign than the model's. The simulated cycles start at the same float32
    values, move every axis the fixture's way, carry the fixture's gravity-torque signs at rest, and
    log joint and motor positions in the same float32 binades as the fixture's."""
    from vorausad.benchmark.realism import read_windows

    real = np.concatenate(list(read_windows(FIXTURE_FILE).values()))  # the fixture's three normal cycles
    col = {name: i for i, name in enumerate(schema.MACHINE_SIGNALS)}
    for axis in range(1, 7):
        tp, jp, mp = col[f"target_position_{axis}"], col[f"joint_position_{axis}"], col[f"motor_position_{axis}"]
        np.testing.assert_array_equal(normal_windows[:, 0, tp], real[0, 0, tp])  # the same float32 start
        # the same direction of the first move (the window's last row against its first)
        assert set(np.sign(normal_windows[:, -1, tp] - normal_windows[:, 0, tp])) == set(np.sign(real[:, -1, tp] - real[:, 0, tp])), axis
        if axis == 1:
            continue  # axis 1 runs through 0 in the first second
        for measured in (tp, jp, mp):  # the fixture's float32 binades over the whole window
            assert set(np.unique(np.floor(np.log2(np.abs(normal_windows[:, :, measured]))))) <= set(np.unique(np.floor(np.log2(np.abs(real[:, :, measured])))))
    for axis in (2, 3, 4):  # gravity at rest: the model's torque and what the drive and sensors measure
        for stem in ("computed_torque", "motor_torque", "torque_sensor_a", "torque_sensor_b", "motor_iq"):
            c = col[f"{stem}_{axis}"]
            assert set(np.sign(normal_windows[:, :40, c]).ravel()) == set(np.sign(real[:, :40, c]).ravel()), (stem, axis)
    for axis in range(1, 7):  # the other signed signals turn with the positions
        tp, tv, ta = (col[f"{stem}_{axis}"] for stem in ("target_position", "target_velocity", "target_acceleration"))
        moving = np.abs(normal_windows[:, 1:, tv]) > 1e-3  # (the first steps off rest are below a float32 ulp)
        step = np.diff(normal_windows[:, :, tp], axis=1)
        assert moving.sum() > 50 and np.all(np.sign(normal_windows[:, 1:, tv][moving]) == np.sign(step[moving]))
        starting = (normal_windows[:, :, ta] != 0.0) & (np.abs(normal_windows[:, :, tv]) < 0.01)
        assert np.all(np.sign(normal_windows[:, :, ta][starting]) == np.broadcast_to(np.sign(step[:, -1:]), starting.shape)[starting])
        for stem in ("motor_velocity", "joint_velocity"):
            fast = np.abs(normal_windows[:, :, tv]) > 0.05
            assert np.mean(np.sign(normal_windows[:, :, col[f"{stem}_{axis}"]][fast]) == np.sign(normal_windows[:, :, tv][fast])) > 0.99
        if axis != 5:  # at rest the q-axis voltage is R x iq (axis 5's current sits near 0; the fixture's too)
            iq, u = normal_windows[:, :40, col[f"motor_iq_{axis}"]], normal_windows[:, :40, col[f"motor_voltage_{axis}"]]
            assert np.mean(np.sign(u) == np.sign(iq)) > 0.95


def _rest_motor_steps(windows: np.ndarray) -> np.ndarray:
    """windows: (N, T, 130) -> the nonzero steps (in motor counts) of the logged motor position
    on axes 1-3 in the rows before any target moves."""
    from vorausad.simulate.dynamics import MOTOR_COUNT

    col = {name: i for i, name in enumerate(schema.MACHINE_SIGNALS)}
    target_v = windows[:, :, [col[f"target_velocity_{a}"] for a in range(1, 7)]]
    steps = []
    for w, tv in zip(windows, target_v):
        first = int(np.flatnonzero(np.abs(tv).max(1) != 0.0)[0])
        for axis in (1, 2, 3):
            s = np.abs(np.diff(w[: first + 1, col[f"motor_position_{axis}"]].astype(np.float64))) / MOTOR_COUNT
            steps.append(s[s != 0.0])
    return np.concatenate(steps)


@pytest.mark.skipif(not FIXTURE_FILE.exists(), reason=f"real-data fixture not present at {FIXTURE_FILE}")
def test_a_standing_motor_creeps_by_the_fixtures_fractional_slips(normal_windows: np.ndarray) -> None:
    """Version 17: at rest the fixture's logged motor positions of axes 1-3 move by 35 slips of
    0.19-3.8 motor counts (median 1.68, std of the log 0.48), 29 of them more than 0.05 counts off
    a whole count, each in a row of its own: the logged position is the encoder's fine angle, and
    a slip is a step (sampled at a bus tick, not spread over two rows). Version 16 logged the
    count, whose steps at rest were one count each."""
    from vorausad.benchmark.realism import read_windows

    real = _rest_motor_steps(np.concatenate(list(read_windows(FIXTURE_FILE).values())))
    sim = _rest_motor_steps(normal_windows)
    assert len(real) == 35 and len(sim) >= 20
    lo, hi = np.quantile(real, [0.1, 0.9])
    assert lo < np.median(sim) < hi, (np.median(sim), lo, hi)
    # fractional: few steps within 0.05 of a whole count (the fixture: 6 of 35; version 16: 96 %)
    whole = lambda s: np.mean(np.abs(s - np.round(s)) < 0.05)  # noqa: E731
    assert whole(real) < 0.25 and whole(sim) < 0.25, (whole(real), whole(sim))
    # one step per slip: their spread is the fixture's (std of the log 0.48), not that of slips
    # split over two rows (0.80 when the tick interpolated them), and few are below half a count
    # (the fixture: 1 of 35)
    assert np.log(real).std() < 0.65 and np.log(sim).std() < 0.65, (np.log(real).std(), np.log(sim).std())
    assert np.mean(sim < 0.5) < 0.1, np.sort(sim)[:5]


def _column(windows: np.ndarray, stem: str, axis: int) -> np.ndarray:
    return windows[:, :, schema.MACHINE_SIGNALS.index(f"{stem}_{axis}")]


def test_the_models_wrist_inertias_are_the_fixtures_gripper(normal_windows: np.ndarray) -> None:
    """The fixture's computed_inertia_6 is 0.002211 throughout, and its computed_inertia_5 is
    0.068196 - 0.000431 cos(2 q6) to float32 resolution (``benchmarks/gripper_inertia_fit.py``).
    Versions 1-17's round 4 cm gripper gave 0.0008 and a harmonic of 2e-5."""
    q6 = _column(normal_windows, "target_position", 6).ravel()
    m55 = _column(normal_windows, "computed_inertia", 5).ravel()
    m66 = _column(normal_windows, "computed_inertia", 6)
    assert np.allclose(m66, 0.002211, atol=2e-5), (m66.min(), m66.max())
    design = np.stack([np.ones_like(q6), np.cos(2 * q6), np.sin(2 * q6)], 1)
    (_, c, s), *_ = np.linalg.lstsq(design, m55, rcond=None)
    assert -4.5e-4 < c < -4.1e-4, c
    assert abs(s) < 1e-5, s
    assert np.ptp(q6) > 0.2  # the scan move turns axis 6, so the harmonic shows


def test_target_torque_follows_the_target_velocity_without_the_feed_forwards_step(normal_windows: np.ndarray) -> None:
    """The fixture's target_torque rises smoothly through the first move, in proportion to the
    target velocity (correlation 0.90-0.99 on axes 1-5 over rows 20-96, the lowest axis 4 of
    cycle 755, whose one-row event (``sensors.TARGET_EVENT_ROWS``) is its largest; 0.97-0.995
    once a 3-row median takes the one-row events out) and 1.0-1.1 Nm on axis 1 seven rows after
    the acceleration starts; versions 1-17 logged the inertial feed-forward, 27-31 Nm there
    (lowest correlation 0.82-0.87)."""
    from scipy.ndimage import median_filter

    for axis in range(1, 6):
        tt, v = _column(normal_windows, "target_torque", axis), _column(normal_windows, "target_velocity", axis)
        tt = median_filter(tt, size=(1, 3), mode="nearest")
        corr = [np.corrcoef(tt[i, 20:97], v[i, 20:97])[0, 1] for i in range(len(tt))]
        assert np.min(np.abs(corr)) > 0.9, (axis, corr)
    tt, acc = _column(normal_windows, "target_torque", 1), _column(normal_windows, "target_acceleration", 1)
    for i in range(len(tt)):
        start = int(np.argmax(np.abs(acc[i]) > 0))
        assert 0 < start < 90
        assert abs(tt[i, start + 7]) < 4.0, (i, tt[i, start : start + 10])


@pytest.mark.skipif(not FIXTURE_FILE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_slips_give_the_simulators_slip_rows() -> None:
    """``sensors.BUS_SLIP_ROW``, ``BUS_SLIP_WANDER_ROWS`` and ``BUS_RESYNC_SHARE`` are
    ``realism.slip_row_fit`` of the fixture's first slips."""
    from vorausad.benchmark.realism import first_slip_rows, read_windows, slip_row_fit
    from vorausad.simulate.sensors import BUS_RESYNC_SHARE, BUS_SLIP_ROW, BUS_SLIP_WANDER_ROWS

    rows = first_slip_rows(np.concatenate(list(read_windows(FIXTURE_FILE).values())))
    assert (rows >= 0).all(), rows
    per_axis, common, own, anew = slip_row_fit(rows)
    np.testing.assert_allclose(per_axis, BUS_SLIP_ROW, atol=0.01)
    np.testing.assert_allclose((common, own), BUS_SLIP_WANDER_ROWS, atol=0.01)
    assert anew == pytest.approx(BUS_RESYNC_SHARE)


def test_target_torque_events_add_the_dropped_or_doubled_velocity_term_at_their_rate() -> None:
    from vorausad.simulate.sensors import (
        TARGET_EVENT_DOUBLE_SHARE,
        TARGET_EVENT_GROUPS,
        TARGET_EVENT_RATE,
        TARGET_EVENT_RATIO,
        TARGET_TORQUE_PER_VELOCITY,
        target_torque_events,
    )

    m = 200_000
    qd = np.full((m, 6), 0.5)
    qd[: m // 2, 0] = 0.0  # axis 1 stands: its group still moves (axes 5, 6)
    qd[m // 2 :, [1, 2, 3]] = 0.0  # the second half: axes 2-4 stand, no events there
    delta = target_torque_events(qd, np.random.default_rng(0))
    for g, axes in enumerate(TARGET_EVENT_GROUPS):
        event = (delta[:, list(axes)] != 0.0).any(1)
        moving = (qd[:, list(axes)] != 0.0).any(1)
        assert not event[~moving].any()
        assert event[moving].mean() == pytest.approx(TARGET_EVENT_RATE[g], rel=0.08)
        a = axes[-1]  # axis 6 never stands; axis 4 stands only where its group does
        ratio = delta[event, a] / (TARGET_TORQUE_PER_VELOCITY[a] * qd[event, a])
        kinds = np.isclose(ratio[:, None], TARGET_EVENT_RATIO[:, a]).argmax(1)
        assert kinds.mean() == pytest.approx(TARGET_EVENT_DOUBLE_SHARE, abs=0.03)
        # every axis of the group jumps in the same rows by its own multiple of its velocity
        # term, of the row's kind (a standing axis by 0)
        cols = list(axes)
        expected = TARGET_EVENT_RATIO[kinds][:, cols] * TARGET_TORQUE_PER_VELOCITY[cols] * qd[event][:, cols]
        np.testing.assert_allclose(delta[event][:, cols], expected, rtol=1e-12, atol=0.0)
        assert ((delta[event][:, cols] != 0.0) | (qd[event][:, cols] == 0.0)).all()
    assert np.array_equal(target_torque_events(qd, np.random.default_rng(0)), delta)


@pytest.mark.skipif(not FIXTURE_FILE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_target_torque_events_give_the_simulators_constants() -> None:
    """``sensors.TARGET_EVENT_RATIO`` / ``_RATE`` / ``_DOUBLE_SHARE`` are the fixture's seven events
    (``TARGET_EVENT_ROWS``, all four cycles), and the detector ``realism.target_torque_events``
    finds six of them (sample 12's row 83, where axis 5 moves by 0.8 Nm only, stays below it)."""
    import pyarrow.parquet as pq

    from vorausad.benchmark.realism import WINDOW_ROWS, target_torque_events
    from vorausad.simulate.sensors import (
        TARGET_EVENT_DOUBLE_SHARE,
        TARGET_EVENT_GROUPS,
        TARGET_EVENT_RATE,
        TARGET_EVENT_RATIO,
        TARGET_EVENT_ROWS,
        TARGET_TORQUE_PER_VELOCITY,
    )

    table = pq.read_table(FIXTURE_FILE).to_pandas()
    samples = list(TARGET_EVENT_ROWS)
    windows = np.stack([table[table["sample"] == s][list(schema.MACHINE_SIGNALS)].to_numpy()[:WINDOW_ROWS] for s in samples])
    col = schema.MACHINE_SIGNALS.index
    ratios: dict[int, list[np.ndarray]] = {0: [], 1: []}
    counts = [0, 0]
    listed = set()
    for w, s in enumerate(samples):
        for g, axes in enumerate(TARGET_EVENT_GROUPS):
            for r in TARGET_EVENT_ROWS[s].get(axes, ()):
                x = windows[w, :, [col(f"target_torque_{a + 1}") for a in axes]]
                qd = windows[w, r, [col(f"target_velocity_{a + 1}") for a in axes]]
                ratio = (x[:, r] - 0.5 * (x[:, r - 1] + x[:, r + 1])) / (TARGET_TORQUE_PER_VELOCITY[list(axes)] * qd)
                ratios[int(ratio[0] > 0)].append(np.zeros(6))
                ratios[int(ratio[0] > 0)][-1][list(axes)] = ratio
                counts[g] += 1
                listed.add((w, g, r))
    for kind in (0, 1):
        per = np.array(ratios[kind])
        mean = np.where((per != 0).sum(0) > 0, per.sum(0) / np.maximum((per != 0).sum(0), 1), np.nan)
        np.testing.assert_allclose(mean, TARGET_EVENT_RATIO[kind], atol=0.01)
    assert len(ratios[1]) / 7 == pytest.approx(TARGET_EVENT_DOUBLE_SHARE)
    found, moving_rows = target_torque_events(windows)
    np.testing.assert_allclose(np.array(counts) / np.array(moving_rows), TARGET_EVENT_RATE)
    assert len(listed & {(w, g, r) for w, g, r, _ in found}) == 6


def test_the_simulated_target_torque_events_are_found_as_in_the_fixture(normal_windows: np.ndarray, monkeypatch: pytest.MonkeyPatch) -> None:
    """The detector finds the simulated events with the drop / double multiples of the model and,
    with the events off, nothing in the simulated target torques (their noise in motion alone)."""
    from vorausad.benchmark.realism import target_torque_events
    from vorausad.simulate import sensors

    found, moving_rows = target_torque_events(normal_windows)
    assert min(moving_rows) > 200
    assert found, "six simulated first moves should show some events"
    for _w, g, _r, ratio in found:
        axes = sensors.TARGET_EVENT_GROUPS[g]
        kind = int(ratio[0] > 0)
        np.testing.assert_allclose(ratio, sensors.TARGET_EVENT_RATIO[kind][list(axes)], rtol=0.5, atol=0.3)
    monkeypatch.setattr(sensors, "TARGET_EVENT_RATE", (0.0, 0.0))
    quiet = simulate_cycles([_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=s) for s in range(3)])
    events, moving = target_torque_events(_first_seconds(quiet))
    assert min(moving) > 100 and events == []


def test_the_torque_sensors_angle_profile_is_zero_at_the_scan_pose_and_repeats_each_motor_revolution() -> None:
    """``sensors.sensor_angle_profile``: the sensors' offsets were read at the scan pose, so the
    profile is zero there; a whole motor revolution later (``2 pi / GEAR_RATIO`` of the logged
    motor position) it reads the same; between, it varies by tenths of a Nm on axes 1-3."""
    from vorausad.simulate.sensors import GEAR_RATIO, LOGGED_START_POSE, sensor_angle_profile

    assert np.abs(sensor_angle_profile(LOGGED_START_POSE[None])).max() < 1e-12
    q = LOGGED_START_POSE + np.linspace(-0.3, 0.3, 401)[:, None]
    here, turned = sensor_angle_profile(q), sensor_angle_profile(q + 2 * np.pi / GEAR_RATIO)
    assert here.shape == (2, 401, 6)
    np.testing.assert_allclose(here, turned, atol=1e-9)
    spread = here.std(1)
    assert np.all(spread[:, :3] > 0.2) and np.all(spread[:, 3:] > 0.03), spread


def test_the_torque_sensors_fine_structure_repeats_from_cycle_to_cycle_as_in_the_fixture(normal_windows: np.ndarray) -> None:
    """The fixture's torque sensors repeat their high-pass residual in the first move: +0.85...
    +0.95 between its cycles 1702 and 1703 at the best shift (the realism report's "residual
    repeat"). The simulated sensors read a fixed function of the motor angle and see the velocity
    loop's quantisation noise only through the joint's mode, so the most alike of six cycles'
    pairs repeat by more than 0.85 too (axis 4, whose sensors carry more of that noise: 0.6);
    version 20, which drew the structure anew in every cycle, reached 0.38-0.61."""
    import itertools

    from vorausad.benchmark.realism import REPEAT_ROWS, best_lag_correlation, highpass_residual

    names = [f"torque_sensor_{s}_{axis}" for s in "ab" for axis in range(1, 7)]
    y = highpass_residual(normal_windows[:, :, [schema.MACHINE_SIGNALS.index(n) for n in names]])[:, REPEAT_ROWS]
    pairs = list(itertools.combinations(range(len(y)), 2))
    best = best_lag_correlation(np.stack([y[i] for i, _ in pairs]), np.stack([y[j] for _, j in pairs])).max(0)
    for name, value in zip(names, best):
        assert value > (0.6 if name.endswith("_4") else 0.85), (name, value)


def test_the_logged_friction_is_the_one_that_acted_also_when_a_joint_breaks_away() -> None:
    """``Motion.friction`` is the friction that acted in each step (``simulate_batch``): around
    each axis's first breakaway the rigid-body balance ``M(q) a + h(q, v) = tau_motor -
    friction`` (q, v at the step's start) holds on every joint within 1e-6 Nm, and in the
    breakaway step the released joint's friction is its kinetic level (sign x Coulomb). Versions
    1-20 logged ``friction_torque`` of the step's end speed: off by about the Coulomb level in
    the breakaway step, so the link torque the sensors see jumped by it."""
    from vorausad.simulate.dynamics import _mass_matrix, simulate_batch

    prepared = [_prepare(_spec(schema.NORMAL_CATEGORY, schema.TRAIN_SETTING, sample=s), True) for s in range(2)]
    arms = _workspace().arms(len(prepared))
    motions = simulate_batch(arms, [p.plan for p in prepared], [p.scenario for p in prepared], [p.ff for p in prepared])
    for arm, motion, p in zip(arms, motions, prepared):
        model, data, drive = arm.model, arm.data, arm.drive
        kinetic = p.scenario.coulomb_scale * drive.coulomb  # the session's friction level
        for axis in range(6):
            k = int(np.flatnonzero((motion.v[:-1, axis] == 0.0) & (motion.v[1:, axis] != 0.0))[0]) + 1
            for step in range(k - 1, k + 4):
                q, v = motion.q[step - 1], motion.v[step - 1]
                balance = _mass_matrix(model, data, q) @ motion.a[step] + pin.nonLinearEffects(model, data, q, v)
                np.testing.assert_allclose(balance, motion.tau_motor[step] - motion.friction[step], atol=1e-6)
            np.testing.assert_allclose(abs(motion.friction[k, axis]), np.broadcast_to(kinetic, 6)[axis], rtol=1e-12)
