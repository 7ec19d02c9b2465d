"""Closed-loop rigid-body simulation of one cycle at the 500 Hz bus rate.

Plant: pinocchio's articulated-body algorithm (``aba``) on the UR10 model with reflected rotor
inertia (armature), tanh-smoothed Coulomb plus viscous joint friction on moving joints and
static friction on standing ones (a standing joint stays until the torque that would move it
exceeds ``STATIC_FRICTION_RATIO`` x Coulomb; the free joints then follow the constrained dynamics),
the actual payload (which may differ from what the controller believes), contact forces at the suction cup, and the
disturbances of an anomaly. Controller: model-based feed-forward (inverse dynamics of the target
with the believed payload, plus a friction model) and a joint PID loop acting on the target
delayed by the bus latency. Integration: semi-implicit Euler with dt = DT.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from vorausad.simulate.arm import CAN_HEIGHT, CAN_MASS, GRAVITY, Arm
from vorausad.simulate.trajectory import DT, PRESS_DEPTH, Plan

#: Bus latency between the planner's target and the drive loop, in simulation steps.
LATENCY_STEPS = 2
#: Suction cup / can contact: stiffness N/m and damping N s/m.
CUP_STIFFNESS = 3000.0
CUP_DAMPING = 40.0

#: A hook adding a joint torque (6,) at step k for state q, v; it may use arm.data after FK.
TorqueHook = Callable[[int, np.ndarray, np.ndarray], "np.ndarray | None"]


#: Motor encoder count referred to the joint (rad): 15-bit motor encoder behind a 101:1 gear.
MOTOR_COUNT = 2 * np.pi / (2**15 * 101)
#: High-frequency gain of the drives' velocity loop on the encoder-difference velocity (joint
#: side, Nm s/rad): while a joint moves, the count difference per bus period carries a
#: quantisation error (up to one count per period, ~1e-3 rad/s) that the loop turns into torque
#: noise; at rest the count does not change and the noise vanishes. Set so that the plant's
#: torque noise in motion matches the part that the fixture's motor_torque and motor_iq (less
#: its ripple compensation) share while the first move cruises (their covariance,
#: ``sensors.CURRENT_RIPPLE``: 1.70, 0.81, 1.06, 0.37, 0.37, 0.37 Nm against 0.1-0.3 Nm at rest).
#: Version 12 matched the whole motor_torque noise (4900, 2350, 3250, 1120, 1100, 1100, which gave
#: 1.93, 1.00, 1.24, 0.44, 0.42, 0.41 Nm on the development set, simulator seed 1); version 13
#: scaled each axis by the ratio of the shared part to that (0.81-0.90).
VELOCITY_QUANT_GAIN = np.array([4330.0, 1900.0, 2780.0, 950.0, 970.0, 990.0])


#: Breakaway (static) friction of a standing joint as a multiple of its Coulomb friction (E:
#: friction studies of strain-wave and industrial gears find the breakaway torque 10-50 % above
#: the Coulomb level). A standing joint stays put until the torque that would move it exceeds
#: this; the fixture's motors start 1-5 rows (10-50 ms) after their targets (here 2-8 rows:
#: the time the loop needs to build the torque, not this ratio, sets the delay: 1.0 and 1.3
#: gave the same delays within a row on 8 cycles).
STATIC_FRICTION_RATIO = 1.2
#: A joint whose target stands sticks once its speed falls below this (rad/s; the encoder lock
#: of ``sensors.V_LOCK``) while slowing down (version 14, ``simulate_batch``). Not checked: the
#: torque on it (a joint that crosses zero speed within one step while speeding up is not caught
#: there, only in a later step that slows it).
V_STICK = 2e-3

#: Torque the position loop keeps on a standing joint, as a fraction of its Coulomb friction
#: (uniform): the loop stops with the friction of the last move still loaded, its integrator
#: holds it and static friction carries it. The fixture: motor_torque_1 at rest 6.0-7.4 Nm while
#: both torque sensors read about 0; between its cycles the held torques vary by +-9-20 %.
HELD_FRICTION = (0.6, 0.8)


@dataclass
class Hold:
    """Static friction on standing joints.

    level: (n, 6) torque the position loop holds against static friction on each standing joint
    (0 while the joint's target moves). When the target starts again the integrator's wound-up
    torque is released into the plant (``simulate_batch``). sign: (n, 6) its sign.
    """

    level: np.ndarray

    @property
    def releases(self) -> list[tuple[int, int, float]]:
        """(step, axis, level) where a standstill ends: the target moves again at ``step``."""
        out = []
        for j in range(self.level.shape[1]):
            held = self.level[:, j] != 0.0
            for k in np.flatnonzero(held[:-1] & ~held[1:]) + 1:
                out.append((int(k), j, float(self.level[k - 1, j])))
        return out


#: Sign of the torque held at the start of a cycle relative to the direction of the axis' first
#: move. The fixture's three normal cycles hold (motor_torque - computed_torque at rest) in the
#: direction of the scan move on axes 1, 2, 4, 5, 6 and against it on axis 3, in all three: the
#: unrecorded moves before the cycle (the random placement and the return to the start pose)
#: leave the loops loaded that way.
FIRST_HOLD_VS_FIRST_MOVE = np.array([1.0, 1.0, -1.0, 1.0, 1.0, 1.0])


def standstill_hold(plan: Plan, coulomb: np.ndarray, rng: np.random.Generator) -> Hold:
    """Each standstill of an axis (target velocity exactly 0) gets its own held torque, uniform
    in ``HELD_FRICTION`` times the axis' Coulomb friction ``coulomb`` (6,), with the sign of the
    move that ended before it (for the first: ``FIRST_HOLD_VS_FIRST_MOVE`` times the direction of
    the axis' first move)."""
    level = np.zeros((plan.n, 6))
    for j in range(6):
        qd = plan.qd[:, j]
        still = qd == 0.0
        moving = np.flatnonzero(~still)
        first_sign = FIRST_HOLD_VS_FIRST_MOVE[j] * np.sign(qd[moving[0]]) if len(moving) else (1.0 if rng.random() < 0.5 else -1.0)
        edges = np.flatnonzero(np.diff(np.r_[0, still.astype(np.int8), 0]))
        for lo, hi in zip(edges[::2], edges[1::2]):
            before = moving[moving < lo]
            sgn = np.sign(qd[before[-1]]) if len(before) else first_sign
            level[lo:hi, j] = sgn * rng.uniform(*HELD_FRICTION) * coulomb[j]
    return Hold(level)


@dataclass
class Scenario:
    """Everything that makes a cycle physically different from the nominal one.

    Attributes:
        can_mass: mass of the can on the conveyor (kg).
        grip: whether the vacuum grips the can at the grip instant.
        vacuum_on: whether the gripper is powered and its valve switched on at the grip instant
            (a switched-off gripper also draws no IO current for its electronics).
        drop_time: time (s) at which the can comes off the gripper, or None.
        vacuum_off_time: time (s) at which the valve is switched off early, or None.
        extra_coulomb / extra_viscous: (6,) additional output-side friction (Nm, Nm s/rad).
        extra_masses: (joint 1..6, kg, point (3,) in the joint frame) attached to links.
        hooks: (first step, last step, hook) joint-torque disturbances active in that window.
        base_accel: (n, 3) acceleration of the robot base in its own frame (m/s^2), or None.
        base_tilt: (n, 2) small tilt angles about x and y (rad), or None.
        commutation_error: (6,) electrical commutation offset (rad) per axis.
        coulomb_scale / viscous_scale: (6,) scale of the nominal Coulomb / viscous friction (joint
            temperature, ``sessions.Conditions``).
        hold: the torques held against static friction on standing joints, or None.
        events: ground-truth onset / end (s) filled by the simulation or the anomaly.
    """

    can_mass: float = CAN_MASS
    grip: bool = True
    vacuum_on: bool = True
    drop_time: float | None = None
    vacuum_off_time: float | None = None
    extra_coulomb: np.ndarray = field(default_factory=lambda: np.zeros(6))
    extra_viscous: np.ndarray = field(default_factory=lambda: np.zeros(6))
    extra_masses: list[tuple[int, float, np.ndarray]] = field(default_factory=list)
    hooks: list[tuple[int, int, TorqueHook]] = field(default_factory=list)
    base_accel: np.ndarray | None = None
    base_tilt: np.ndarray | None = None
    commutation_error: np.ndarray = field(default_factory=lambda: np.zeros(6))
    coulomb_scale: np.ndarray = field(default_factory=lambda: np.ones(6))
    viscous_scale: np.ndarray = field(default_factory=lambda: np.ones(6))
    hold: Hold | None = None
    onset: float | None = None
    end: float | None = None


@dataclass
class Motion:
    """Simulated states at the simulation rate, each (n, 6) unless noted.

    q, v, a: motor-side joint angle, velocity, acceleration. tau_motor: motor torque (joint
    side). friction: gear friction (before the torque sensor). ff: feed-forward torque.
    tau_ff_nominal, ...: see ``feedforward``. cup_force: (n,) suction-cup contact force (N).
    ext_force: (n,) magnitude of anomaly disturbance torques (Nm, for ground truth).
    tau_quant: (n, 6) the part of the motor torque that the velocity loop makes of the encoder's
    quantisation error (``VELOCITY_QUANT_GAIN``).
    vacuum: (n,) bool valve state. holding: (n,) bool can attached.
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau_motor: np.ndarray
    friction: np.ndarray
    cup_force: np.ndarray
    ext_torque: np.ndarray
    vacuum: np.ndarray
    holding: np.ndarray
    tau_quant: np.ndarray | None = None


@dataclass
class Feedforward:
    """Controller-side model quantities along the target, each (n, 6).

    tau: feed-forward torque (rigid body + rotor inertia + friction model, believed payload).
    rigid: rigid-body inverse dynamics incl. gravity (the file's computed_torque).
    inertia: diagonal of the joint-space mass matrix.
    """

    tau: np.ndarray
    rigid: np.ndarray
    inertia: np.ndarray


def friction_torque(arm: Arm, v: np.ndarray, coulomb_scale: np.ndarray | float = 1.0, viscous_scale: np.ndarray | float = 1.0) -> np.ndarray:
    """Gear friction for velocities ``v`` (..., 6), the nominal Coulomb / viscous parts scaled."""
    d = arm.drive
    return coulomb_scale * d.coulomb * np.tanh(v / d.friction_eps) + viscous_scale * d.viscous * v


_LOWER = np.tril_indices(6, -1)


def _mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    full = pin.crba(model, data, q).copy()
    full[_LOWER] = full.T[_LOWER]
    return full


def feedforward(arm: Arm, plan: Plan, grip_step: int, release_step: int, every: int) -> Feedforward:
    """Inverse dynamics of the target with the payload the controller believes it carries.

    The controller assumes a nominal can between the grip and the release instants. The mass
    matrix M(q) and the bias h(q, qd) are evaluated every 20 ms (``every``
    steps if larger) and interpolated by cubic splines in between (the grip and release change
    the payload between two knots; the spline smooths that step over 40 ms); tau = M qdd + h
    then uses the exact target acceleration of every step. ``rigid`` excludes the rotor inertia.
    """
    model, data = arm.model, arm.data
    n = plan.n
    spacing = max(every, 20)
    knots = np.unique(np.r_[np.arange(0, n, spacing), n - 1])
    mass = np.empty((len(knots), 6, 6))
    bias = np.empty((len(knots), 6))
    arm.reset_payloads()
    held = False
    for j, k in enumerate(knots):
        if held != (grip_step <= k < release_step):
            held = not held
            arm.set_can(CAN_MASS if held else 0.0)
        mass[j] = _mass_matrix(model, data, plan.q[k])
        bias[j] = pin.nonLinearEffects(model, data, plan.q[k], plan.qd[k])
    arm.reset_payloads()
    steps = np.arange(n)
    if len(knots) > 3:  # smooth (C2) interpolation between the knots, as the controller's model is
        m_all, b_all = (CubicSpline(knots, x, axis=0)(steps) for x in (mass, bias))
    else:
        m_all, b_all = (np.stack([np.interp(steps, knots, x.reshape(len(knots), -1)[:, c]) for c in range(x[0].size)], 1).reshape((n,) + x.shape[1:]) for x in (mass, bias))
    tau_rigid = np.einsum("nij,nj->ni", m_all, plan.qdd) + b_all
    tau = tau_rigid + friction_torque(arm, plan.qd)
    rigid = tau_rigid - model.armature * plan.qdd
    inertia = np.diagonal(m_all, axis1=1, axis2=2) - model.armature
    out = Feedforward(tau, rigid, inertia)
    # while the whole arm stands the controller's model values stay exactly constant
    still = np.all(plan.qd == 0.0, axis=1) & np.all(plan.qdd == 0.0, axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, still.astype(np.int8), 0]))
    for lo, hi in zip(edges[::2], edges[1::2]):
        for arr in (out.tau, out.rigid, out.inertia):
            arr[lo:hi] = arr[lo]
        # axis 1 turns about the vertical: the controller's model gives exactly 0 there while the
        # arm stands (the fixture's computed_torque_1), where the spline leaves 1e-15 Nm of residue
        out.rigid[lo:hi, 0] = 0.0
    return out


def _cup_contact(arm: Arm, plan: Plan, state: dict) -> TorqueHook:
    """Contact of the suction cup with the can top (pick) and of the can with the table (place)."""
    model, data, frame = arm.model, arm.data, arm.tcp_frame
    can_xy = plan.can_xy

    def hook(k: int, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        # one call gives the TCP placement (data.oMf) and its world-aligned Jacobian
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        pos = data.oMf[frame].translation
        z = pos[2]
        # pick: cup on the can top while the can stands on the conveyor
        if state["on_table"]:
            if abs(pos[0] - can_xy[0]) > 0.04 or abs(pos[1] - can_xy[1]) > 0.04:
                return None
            pen = CAN_HEIGHT - z
        elif state["holding"]:
            pen = CAN_HEIGHT - z  # can bottom (z - CAN_HEIGHT) below the table surface
        else:
            return None
        if pen <= 0.0:
            state["force"] = 0.0
            return None
        vz = float(jac[2] @ v)
        force = max(0.0, CUP_STIFFNESS * pen - CUP_DAMPING * vz)
        state["force"] = force
        return jac[2] * force

    return hook


class _Slot:
    """Per-cycle state of a batched simulation: its own model, payload events and hooks."""

    def __init__(self, arm: Arm, plan: Plan, scenario: Scenario) -> None:
        self.arm, self.plan, self.scenario = arm, plan, scenario
        model = arm.model
        arm.reset_payloads()
        for joint, mass, point in scenario.extra_masses:
            arm.add_point_mass(joint, mass, point)
        self.base6 = model.inertias[6].copy()
        self.state = {"on_table": True, "holding": False, "force": 0.0, "vacuum": False}
        ev = plan.events
        step = lambda name: int(round(ev[name] / DT))  # noqa: E731
        self.grip_step, self.release_step = step("grip"), step("release")
        self.drop_step = -1 if scenario.drop_time is None else int(round(scenario.drop_time / DT))
        n = plan.n
        margin = int(0.15 / DT)
        cup = _cup_contact(arm, plan, self.state)
        self.windows: list[tuple[int, int, TorqueHook, bool]] = [
            (step("VOID_4") - margin, step("UP_PICK_LIN") + margin, cup, True),
            (step("VOID_7") - margin, step("UP_PLACE_LIN") + margin, cup, True),
        ] + [(lo, min(hi, n), hook, False) for lo, hi, hook in scenario.hooks]
        self.events: dict[int, list[str]] = {}
        vac_off = -1 if scenario.vacuum_off_time is None else int(round(scenario.vacuum_off_time / DT))
        for k, name in ((self.grip_step, "grip"), (self.drop_step, "drop"), (vac_off, "vacuum_off"), (self.release_step, "release")):
            if k >= 0:
                self.events.setdefault(k, []).append(name)
        self.cup = np.zeros(n)
        self.ext = np.zeros(n)
        self.holding = np.zeros(n, bool)
        self.vacuum = np.zeros(n, bool)

    def set_payload(self, mass: float) -> None:
        model = self.arm.model
        model.inertias[6] = self.base6 + self.arm.can_inertia(mass) if mass > 0 else self.base6.copy()

    def event(self, k: int) -> None:
        st = self.state
        self._apply(k)
        if k < len(self.holding):
            self.holding[k:] = st["holding"]
            self.vacuum[k:] = st["vacuum"]

    def _apply(self, k: int) -> None:
        st, sc = self.state, self.scenario
        for name in self.events.get(k, ()):
            if name == "grip":
                st["vacuum"] = sc.vacuum_on
                if sc.grip and not (0 <= self.drop_step <= k):
                    st["on_table"], st["holding"] = False, True
                    self.set_payload(sc.can_mass)
            elif name == "drop" and st["holding"]:
                st["holding"] = st["on_table"] = False
                self.set_payload(0.0)
            elif name == "vacuum_off":
                st["vacuum"] = False
            elif name == "release":
                st["vacuum"] = False
                if st["holding"]:
                    st["holding"] = False
                    self.set_payload(0.0)


#: Index arrays of a pattern of stuck joints, keyed by the mask's bytes: (free, held, flat
#: indices of M_FF and of M_HF into the upper triangle of the mass matrix, any free). The CRBA
#: fills the upper triangle; taking the symmetric entries from there gives the values of the
#: full matrix without writing its lower half at every step.
_PATTERNS: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]] = {}

try:  # the gufunc behind np.linalg.solve for one right-hand side: the same LAPACK call
    from numpy.linalg import _umath_linalg

    _solve1: Any = _umath_linalg.solve1
except (ImportError, AttributeError):  # pragma: no cover - a numpy without it
    _solve1 = None


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (..., n) with a x = b for symmetric positive definite a (..., n, n), bit for bit what
    ``np.linalg.solve`` returns for each matrix alone. The public function's checks and floating-point-error context
    cost three times the solve itself for the 1x1-6x6 mass matrices of the stuck-joint dynamics,
    which run at every step of every arm with a standing joint (~1e5 times per batch); a mass
    matrix is never singular, so those checks have nothing to catch."""
    if _solve1 is None:  # pragma: no cover
        return np.linalg.solve(a, b)
    return _solve1(a, b, signature="dd->d")


def _upper_flat(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(len(rows), len(cols)) flat indices of a 6x6 matrix's entries (rows x cols), each taken
    from the upper triangle."""
    r, c = np.broadcast_arrays(rows[:, None], cols[None, :])
    return np.minimum(r, c) * 6 + np.maximum(r, c)


def _pattern(held: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    key = held.tobytes()
    found = _PATTERNS.get(key)
    if found is None:
        free, hold = np.flatnonzero(~held), np.flatnonzero(held)
        found = _PATTERNS[key] = (free, hold, _upper_flat(free, free), _upper_flat(hold, free), len(free) > 0)
    return found


def stuck_accelerations(
    arms: list[tuple[pin.Model, pin.Data]], q: np.ndarray, v: np.ndarray, net: np.ndarray, stuck: np.ndarray, static: np.ndarray, coulomb: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Accelerations of arms some of whose joints are held by static friction.

    arms: (model, data) of each of g arms. q, v, net: (g, 6) joint angles, velocities and
    torques less the smooth friction (0 on a standing joint). stuck, static, coulomb: (g, 6),
    the standing joints and their static and kinetic friction. The stuck joints' accelerations are 0; the others
    follow the constrained dynamics M_FF a_F = (tau - h)_F; the friction that holds a stuck
    joint is (tau - h)_S - M_SF a_F. A joint whose holding torque exceeds its static friction
    breaks away (kinetic friction against it) and the rest is solved again. Returns
    (acceleration, still stuck, holding friction torque, the kinetic friction torque of the joints
    that broke away: sign x Coulomb, 0 elsewhere), each (g, 6).

    Runs at every step for every arm with a standing joint, so the arms that share a pattern
    of stuck joints are solved in one stacked call; each arm's arithmetic is the same as solving
    it alone (the same LAPACK solve per matrix, the same matrix-vector product per arm), so the
    result does not depend on which other arms are in the batch."""
    g = len(arms)
    bias = np.empty((g, 6))
    for p, (model, data) in enumerate(arms):
        bias[p] = pin.nonLinearEffects(model, data, q[p], v[p])
    r = net - bias
    held = stuck.copy()
    acc = np.zeros((g, 6))
    hold = np.zeros((g, 6))
    kinetic = np.zeros((g, 6))
    upper = np.empty((g, 36))  # each arm's mass matrix, flat, once it is needed
    have = [False] * g
    todo = list(range(g))
    for _ in range(7):
        groups: dict[bytes, list[int]] = {}
        for p in todo:
            groups.setdefault(held[p].tobytes(), []).append(p)
        for ps in groups.values():
            fi, hi, m_ff, m_hf, any_free = _pattern(held[ps[0]])
            pa = np.array(ps)
            rp = r[pa]
            if any_free:
                for p in ps:
                    if not have[p]:
                        model, data = arms[p]
                        upper[p] = pin.crba(model, data, q[p]).reshape(36)
                        have[p] = True
                flat = upper[pa]
                a_free = _solve(flat[:, m_ff], rp[:, fi])
                coupling = flat[:, m_hf]
                acc[pa] = 0.0
                acc[pa[:, None], fi] = a_free
                # each product on fresh (aligned) copies, as for an arm alone: BLAS's matrix-vector
                # kernel sums in an order that depends on where a view starts
                product = np.empty((len(ps), len(hi)))
                for j in range(len(ps)):
                    product[j] = coupling[j].copy() @ a_free[j].copy()
                hold[pa[:, None], hi] = rp[:, hi] - product
            else:
                hold[pa[:, None], hi] = rp[:, hi]
        ta = np.array(todo)
        over = held[ta] & (np.abs(hold[ta]) > static[ta])
        again = over.any(axis=1)
        if not again.any():
            break
        ta, over = ta[again], over[again]
        r_t, hold_t, kinetic_t = r[ta], hold[ta], kinetic[ta]
        kinetic_t[over] = np.sign(hold_t[over]) * coulomb[ta][over]
        r_t[over] -= kinetic_t[over]
        r[ta] = r_t
        kinetic[ta] = kinetic_t
        held[ta] &= ~over
        todo = ta.tolist()
    hold[~held] = 0.0
    return acc, held, hold, kinetic


def simulate_batch(arms: list[Arm], plans: list[Plan], scenarios: list[Scenario], ffs: list[Feedforward]) -> list[Motion]:
    """Integrate several independent cycles in lock-step (vectorised PID and friction).

    Each cycle has its own arm (model, payload, hooks); all steps of all cycles use the same
    element-wise arithmetic, so the result of a cycle depends only on its own inputs and on
    its position in the batch. Shorter cycles are padded by holding their last target.
    """
    b = len(plans)
    n_max = max(p.n for p in plans)
    slots = [_Slot(arms[i], plans[i], scenarios[i]) for i in range(b)]
    lag = LATENCY_STEPS
    bias = np.empty((n_max, b, 6))
    qref = np.empty((n_max, b, 6))
    kp = np.empty((b, 6))
    ki = np.empty((b, 6))
    moving = np.zeros((n_max, b, 6), dtype=bool)
    kd = np.empty((b, 6))
    viscous = np.empty((b, 6))
    coulomb = np.empty((b, 6))
    gear_coulomb = np.empty((b, 6))
    gear_viscous = np.empty((b, 6))
    for i, (arm, plan, sc, ff) in enumerate(zip(arms, plans, scenarios, ffs)):
        d = arm.drive
        pad = n_max - plan.n
        q_ref = np.concatenate([np.repeat(plan.q[:1], lag, 0), plan.q[:-lag], np.repeat(plan.q[-1:], pad, 0)])
        v_ref = np.concatenate([np.zeros((lag, 6)), plan.qd[:-lag], np.zeros((pad, 6))])
        t_ff = np.concatenate([np.repeat(ff.tau[:1], lag, 0), ff.tau[:-lag], np.repeat(ff.tau[-1:], pad, 0)])
        bias[:, i] = t_ff + d.kp * q_ref + d.kd * v_ref
        qref[:, i] = q_ref
        moving[: plan.n, i] = np.concatenate([np.zeros((lag, 6), bool), plan.qd[:-lag] != 0.0])
        kp[i] = d.kp
        ki[i] = d.ki
        kd[i] = d.kd
        viscous[i] = sc.viscous_scale * d.viscous + sc.extra_viscous
        coulomb[i] = sc.coulomb_scale * d.coulomb + sc.extra_coulomb
        gear_coulomb[i] = sc.coulomb_scale * d.coulomb
        gear_viscous[i] = sc.viscous_scale * d.viscous
    # the gear's share of the static and kinetic friction (an extra output-side friction of the
    # friction anomalies acts after the torque sensors: the link's, not the gear's)
    gear_share = gear_coulomb / coulomb
    inv_eps = 1.0 / arms[0].drive.friction_eps
    dt = DT

    qs = np.stack([p.q[0] for p in plans])
    vs = np.zeros((b, 6))
    # every joint starts standing, held by static friction
    stuck = np.ones((b, 6), dtype=bool)
    static = STATIC_FRICTION_RATIO * coulomb
    out_hold = np.zeros((n_max, b, 6))
    out_fric = np.empty((n_max, b, 6))
    integral = np.zeros((b, 6))
    counts = np.floor(qs / MOTOR_COUNT)
    inv_count_dt = MOTOR_COUNT / DT
    tau = np.empty((b, 6))
    net = np.empty((b, 6))
    acc = np.zeros((b, 6))
    speed_before = np.empty((b, 6))
    out_q = np.empty((n_max, b, 6))
    out_v = np.empty((n_max, b, 6))
    out_a = np.empty((n_max, b, 6))
    out_tau = np.empty((n_max, b, 6))
    out_quant = np.empty((n_max, b, 6))
    rows = [(arms[i].model, arms[i].data, qs[i], vs[i], net[i]) for i in range(b)]
    pairs = [(arms[i].model, arms[i].data) for i in range(b)]
    g0 = np.array([0.0, 0.0, -GRAVITY])
    zero3 = np.zeros(3)
    releases: dict[int, list[tuple[int, int, float]]] = {}
    for i, sc in enumerate(scenarios):
        if sc.hold is not None:
            for k, j, level in sc.hold.releases:
                releases.setdefault(k, []).append((i, j, level / ki[i, j]))
    event_steps = sorted({k for sl in slots for k in sl.events})
    next_events = {k: [i for i, sl in enumerate(slots) if k in sl.events] for k in event_steps}
    windows = [(lo, hi, i, hook, is_cup) for i, sl in enumerate(slots) for lo, hi, hook, is_cup in sl.windows if hi > lo]
    opens: dict[int, list[int]] = {}
    for w, (lo, *_rest) in enumerate(windows):
        opens.setdefault(max(lo, 0), []).append(w)
    closes: dict[int, list[int]] = {}
    for w, (_lo, hi, *_rest) in enumerate(windows):
        closes.setdefault(hi, []).append(w)
    changes = set(opens) | set(closes)
    active: list[int] = []
    gravity_slots = [(i, sc.base_accel, sc.base_tilt) for i, sc in enumerate(scenarios) if sc.base_accel is not None]
    aba = pin.aba
    for k in range(n_max):
        for i in next_events.get(k, ()):
            slots[i].event(k)
        for i, base_accel, base_tilt in gravity_slots:
            kk = min(k, len(base_accel) - 1)
            g = g0 - base_accel[kk]
            if base_tilt is not None:
                g = g + GRAVITY * np.array([-base_tilt[kk, 1], base_tilt[kk, 0], 0.0])
            arms[i].model.gravity = pin.Motion(g, zero3)
        np.subtract(bias[k], kp * qs, out=tau)
        tau -= kd * vs
        for i, j, wound in releases.get(k, ()):  # static friction lets go of the held torque
            integral[i, j] += wound
        integral += dt * (qref[k] - qs)
        tau += ki * integral
        new_counts = np.floor(qs / MOTOR_COUNT)
        quant = -VELOCITY_QUANT_GAIN * ((new_counts - counts) * inv_count_dt - vs) * moving[k]
        tau += quant
        out_quant[k] = quant
        counts = new_counts
        # net joint torque: the motor torque (the controller's output) less the gear friction
        np.multiply(vs, inv_eps, out=net)
        np.tanh(net, out=net)
        unit = net.copy()
        net *= coulomb
        net += viscous * vs
        np.subtract(tau, net, out=net)
        if k in changes:
            active = sorted((set(active) | set(opens.get(k, ()))) - set(closes.get(k, ())))
        for w in active:
            _lo, _hi, i, hook, is_cup = windows[w]
            extra = hook(k, qs[i], vs[i])
            if extra is not None:
                net[i] += extra
                if is_cup:
                    slots[i].cup[k] = slots[i].state["force"]
                else:
                    slots[i].ext[k] += float(np.abs(extra).sum())
        acc = np.empty((b, 6))
        any_stuck: list[bool] = np.any(stuck, axis=1).tolist()
        for i, (model, data, q, v, tn) in enumerate(rows):
            if not any_stuck[i]:
                acc[i] = aba(model, data, q, v, tn)
        if True in any_stuck:
            held = np.flatnonzero(any_stuck)
            acc[held], stuck[held], hold, kinetic = stuck_accelerations([pairs[i] for i in held], qs[held], vs[held], net[held], stuck[held], static[held], coulomb[held])
            # what static friction holds, and the kinetic friction of a joint breaking away in this step
            out_hold[k, held] = hold + kinetic
        # the friction that acted in this step, the gear's part (what the torque sensors do not see)
        out_fric[k] = unit * gear_coulomb + gear_viscous * vs + out_hold[k] * gear_share
        np.abs(vs, out=speed_before)
        vs += dt * acc
        # a joint whose target stands sticks once it has (nearly) stopped: slowing down, not
        # speeding up (version 14: a joint that static friction had just let go of was caught again
        # in the same step while its first step's speed, (torque - Coulomb) / inertia x DT, stayed
        # below V_STICK, so with the wrists' rotor inertia a held torque above the breakaway level
        # kept it standing, its friction logged as 0 and the link torque as the whole motor torque)
        stick = ~moving[k] & ~stuck & (np.abs(vs) < V_STICK) & (np.abs(vs) <= speed_before)
        if stick.any():
            stuck |= stick
            vs[stick] = 0.0
        qs += dt * vs
        out_q[k] = qs
        out_v[k] = vs
        out_a[k] = acc
        out_tau[k] = tau
    motions = []
    for i, sl in enumerate(slots):
        n = sl.plan.n
        arms[i].reset_payloads()
        v_i = out_v[:n, i].copy()
        # the friction that acted in each step (``out_fric``). Versions 1-20 logged
        # ``friction_torque`` of the speed the step ended with, without a breakaway's kinetic
        # friction and with an extra friction's holding share: a one-step jump of the link torque
        # by the Coulomb level into every breakaway step, which rang the sensors' modes. (The
        # smoothed law ``tanh(v / friction_eps)`` that acts from the next step on is 2-10 % of the
        # Coulomb level at a released joint's first speeds, so the joint still lurches with most
        # of the held torque: the model's, not the log's; a slide at the full Coulomb level was
        # tried and made the sensors stick-slip, the v21 dev log, part 7)
        fric = out_fric[:n, i].copy()
        motions.append(Motion(out_q[:n, i].copy(), v_i, out_a[:n, i].copy(), out_tau[:n, i].copy(), fric, sl.cup, sl.ext, sl.vacuum, sl.holding, out_quant[:n, i].copy()))
    return motions


def simulate_motion(arm: Arm, plan: Plan, scenario: Scenario, ff: Feedforward) -> Motion:
    """Integrate one cycle; returns the plant states at every simulation step."""
    return simulate_batch([arm], [plan], [scenario], [ff])[0]


__all__ = ["Hold", "standstill_hold", "Scenario", "Motion", "Feedforward", "feedforward", "simulate_batch", "simulate_motion", "friction_torque", "PRESS_DEPTH"]
