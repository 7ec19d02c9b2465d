"""From simulated states to the 130 recorded machine signals (official names and units).

Per axis: the elastic mode of the gear seen by the torque sensors, the gear compliance between
motor and joint position, two torque sensors with their own offset, gain and noise, the motor's
electrical model (torque-forming current iq under a commutation error, the small d-axis current,
the q-axis voltage R i + L di/dt + back-EMF) and the three powers. Robot level: DC-bus voltage and
current (sum of the axes' electrical power), IO current (vacuum valve) and system current, with
the quantisation steps seen in the real files.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi

from vorausad.schema import AXIS_SIGNAL_STEMS, MACHINE_SIGNALS
from vorausad.simulate.arm import Arm
from vorausad.simulate.dynamics import Feedforward, Motion, Scenario
from vorausad.simulate.trajectory import DT, Plan

BUS_VOLTAGE = 48.58
IO_STEP = 0.0146484375  # A, quantisation of io_current in the real files
SUPPLY_STEP = 0.0201035  # V, quantisation of supply_voltage in the real files


@dataclass(frozen=True)
class SensorConstants:
    """Fixed properties of this particular robot's sensors (the same in every cycle)."""

    sensor_a_offset: np.ndarray
    sensor_b_offset: np.ndarray
    sensor_b_gain: np.ndarray
    joint_offset: np.ndarray
    supply_drop: np.ndarray
    supply_res: np.ndarray
    brake_offset: np.ndarray


@lru_cache(maxsize=1)
def robot_constants() -> SensorConstants:
    rng = np.random.default_rng(20230511)
    return SensorConstants(
        sensor_a_offset=rng.normal(0, 0.15, 6) * np.array([1, 1, 1, 0.3, 0.2, 0.1]),
        sensor_b_offset=rng.normal(0, 0.25, 6) * np.array([1, 1, 1, 0.3, 0.2, 0.1]),
        sensor_b_gain=1 + rng.normal(0, 0.006, 6),
        joint_offset=rng.normal(0, 3e-5, 6),
        supply_drop=np.array([0.88, 1.09, 0.71, 0.76, 0.94, 0.78]),
        supply_res=np.array([0.030, 0.034, 0.026, 0.028, 0.032, 0.027]),
        brake_offset=rng.normal(0, 0.08, 6),
    )


#: Noise standard deviations per axis of the measured signals.
SENSOR_NOISE = np.array([0.055, 0.06, 0.045, 0.018, 0.012, 0.008])
JOINT_VEL_NOISE = 0.0025
JOINT_POS_NOISE = 1.5e-5
MOTOR_VEL_NOISE = 1.5e-4
MOTOR_VEL_DEADBAND = 4e-4
IQ_NOISE = np.array([0.012, 0.012, 0.012, 0.006, 0.005, 0.004])
ID_NOISE = np.array([0.010, 0.008, 0.009, 0.006, 0.005, 0.005])
VOLT_NOISE = 0.03


@lru_cache(maxsize=16)
def _mode_filter(hz: float, zeta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = 2 * np.pi * hz
    b, a = bilinear([w * w], [1.0, 2 * zeta * w, w * w], fs=1.0 / DT)
    return b, a, lfilter_zi(b, a)


def _elastic_mode(tau: np.ndarray, hz: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Pass each column of ``tau`` (n, 6) through a lightly damped 2nd-order mode (unit DC gain)."""
    out = np.empty_like(tau)
    for i in range(tau.shape[1]):
        b, a, zi = _mode_filter(float(hz[i]), float(zeta[i]))
        out[:, i], _ = lfilter(b, a, tau[:, i], zi=zi * tau[0, i])
    return out


VALVE_CURRENT = 0.05  # A drawn from the IO supply by the energised vacuum valve
GRIPPER_ELECTRONICS = 0.03  # A drawn by the vacuum generator's controller and sensor while powered
EVACUATE_S, PULSE_EVERY_S, PULSE_S, BLOW_OFF_S = 0.15, 1.1, 0.05, 0.1


def vacuum_valve(command: np.ndarray, holding: np.ndarray) -> np.ndarray:
    """Valve state (n,) bool of a vacuum generator with air-saving control.

    Commanded on: the valve evacuates for EVACUATE_S; once the can seals the cup it only pulses
    briefly every PULSE_EVERY_S to make up for leakage; with no can sealing the cup (misgrip, can
    lost) it stays open. Commanded off: one blow-off pulse of BLOW_OFF_S.
    """
    n = len(command)
    valve = command & ~holding
    edges = np.flatnonzero(np.diff(command.astype(np.int8)))
    evac, every, pulse, blow = (int(round(x / DT)) for x in (EVACUATE_S, PULSE_EVERY_S, PULSE_S, BLOW_OFF_S))
    for e in edges:
        k = e + 1
        if command[k]:
            valve[k : k + evac] = True
            for j in range(k + evac + every, n, every):
                if command[j] and holding[j]:
                    valve[j : j + pulse] = True
        else:
            valve[k : k + blow] = True
    return valve


def machine_signals(
    arm: Arm, plan: Plan, motion: Motion, ff: Feedforward, scenario: Scenario, rng: np.random.Generator, substeps: int
) -> dict[str, np.ndarray]:
    """All 130 machine signals at the output rate (every ``substeps``-th simulation step)."""
    d = arm.drive
    c = robot_constants()
    idx = np.arange(0, plan.n, substeps)
    m = len(idx)

    def noise(scale: np.ndarray | float, shape: tuple[int, ...] = (m, 6)) -> np.ndarray:
        return rng.standard_normal(shape) * scale

    # transmitted torque at the gear output (what the sensors see), with the elastic mode
    tau_link = motion.tau_motor - d.armature * motion.a - motion.friction
    tau_s = _elastic_mode(tau_link, d.mode_hz, d.mode_zeta)
    deflection = tau_s / d.stiffness
    joint_pos = motion.q - deflection
    joint_vel = motion.v - np.gradient(deflection, DT, axis=0)
    diq = np.gradient(motion.tau_motor, DT, axis=0)

    q, v = motion.q[idx], motion.v[idx]
    tau_m = motion.tau_motor[idx]
    ts = tau_s[idx]
    jv = joint_vel[idx]
    cos_d = np.cos(scenario.commutation_error)
    sin_d = np.sin(scenario.commutation_error)

    iq_true = tau_m / (d.k_torque * cos_d)
    iq = iq_true + noise(IQ_NOISE)
    i_d = 0.05 * v * iq_true + 0.2 * sin_d * v * np.sign(iq_true) + noise(ID_NOISE)
    u = d.resistance * iq_true + d.inductance * diq[idx] / (d.k_torque * cos_d) + d.k_emf * cos_d * v
    u = u + noise(VOLT_NOISE)
    p_el = u * iq + d.resistance * i_d**2
    motor_vel = v + noise(MOTOR_VEL_NOISE)
    motor_vel[np.abs(motor_vel) < MOTOR_VEL_DEADBAND] = 0.0
    sens_a = ts + c.sensor_a_offset + noise(SENSOR_NOISE)
    sens_b = ts * c.sensor_b_gain + c.sensor_b_offset + noise(SENSOR_NOISE * 1.2)

    # robot level
    p_total = p_el.sum(1)
    robot_current = 0.24 + np.maximum(p_total, -0.25 * np.abs(p_total)) / 46.0 + 0.006 * (iq**2).sum(1)
    robot_current = np.maximum(robot_current + noise(0.02, (m,)), 0.12)
    robot_voltage = BUS_VOLTAGE - 0.02 * robot_current + noise(0.003, (m,))
    supply = robot_voltage[:, None] - c.supply_drop - c.supply_res * robot_current[:, None] + noise(0.006)
    supply = np.round(supply / SUPPLY_STEP) * SUPPLY_STEP
    # brake holding voltage: a PWM stage on the axis supply that sags with the bus load
    nominal_supply = BUS_VOLTAGE - c.supply_drop
    brake = 11.0 + c.brake_offset + 0.25 * (supply - nominal_supply) - 0.08 * robot_current[:, None] + noise(0.06)
    valve = vacuum_valve(motion.vacuum, motion.holding)[idx].astype(float)
    electronics = GRIPPER_ELECTRONICS if scenario.vacuum_on else 0.0  # a switched-off gripper draws nothing
    io_current = np.round((0.058 + electronics + VALVE_CURRENT * valve + noise(0.0075, (m,))) / IO_STEP) * IO_STEP
    system_current = np.maximum(0.25 + 0.012 * np.abs(iq).sum(1) + noise(0.03, (m,)), 0.1)

    per_axis = {
        "target_position": plan.q[idx],
        "target_velocity": plan.qd[idx],
        "target_acceleration": plan.qdd[idx],
        "target_torque": ff.tau[idx] - ff.gravity[idx],
        "computed_inertia": ff.inertia[idx],
        "computed_torque": ff.rigid[idx],
        "motor_position": q + noise(2e-6),
        "motor_velocity": motor_vel,
        "joint_position": joint_pos[idx] + c.joint_offset + noise(JOINT_POS_NOISE),
        "joint_velocity": jv + noise(JOINT_VEL_NOISE),
        "motor_torque": tau_m + noise(IQ_NOISE * d.k_torque * 0.3),
        "torque_sensor_a": sens_a,
        "torque_sensor_b": sens_b,
        "motor_iq": iq,
        "motor_id": i_d,
        "power_motor_el": p_el,
        "power_motor_mech": tau_m * v,
        "power_load_mech": ts * jv,
        "motor_voltage": u,
        "supply_voltage": supply,
        "brake_voltage": brake,
    }
    out: dict[str, np.ndarray] = {
        "robot_voltage": robot_voltage,
        "robot_current": robot_current,
        "io_current": io_current,
        "system_current": system_current,
    }
    for axis in range(6):
        for stem in AXIS_SIGNAL_STEMS:
            out[f"{stem}_{axis + 1}"] = per_axis[stem][:, axis]
    assert tuple(out) == MACHINE_SIGNALS
    return out
