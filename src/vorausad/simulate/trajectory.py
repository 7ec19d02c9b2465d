"""The cycle's motion plan: PTP and LIN moves with trapezoidal profiles and the official action ids.

A cycle (paper, Table "steps"): wait at the init pose, PTP to the fixed scan pose, detect the can,
PTP over the can, LIN down, grip, LIN up, PTP to the place pose (= init pose), LIN down, release,
LIN up. Joint targets come from a damped least-squares IK with limited steps and wrapped angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from vorausad.simulate.arm import CAN_HEIGHT, Arm

#: Bus period of the recordings (s): the real files step by about 0.010066 s at 100 Hz.
OUTPUT_PERIOD_100HZ = 0.0100659
SUBSTEPS = 5
DT = OUTPUT_PERIOD_100HZ / SUBSTEPS

# Joint limits of the planner (rad/s, rad/s^2) and of linear moves (m/s, m/s^2). Axis 1 leads
# the scan move, the only move the fixture shows: its target acceleration plateau is exactly
# 3.6652 rad/s^2 in all four fixture cycles, and at the end of their first second (0.45 s into
# the move) its target velocity is 1.52-1.59 rad/s and still rising at that plateau, so the
# program's axis-1 speed limit is above ~1.75 rad/s (and below the cobot's joint limit of pi
# rad/s): 1.8 rad/s, the smallest round value the fixture allows (E; 2.2 was also tried on
# the development set, docs/experiments/simulator-v3-dev.md). The other axes' limits are estimates (E).
V_MAX = np.array([1.8, 1.6, 1.8, 2.4, 2.4, 2.6])
A_MAX = np.array([3.6652, 3.7, 4.2, 6.0, 6.0, 6.5])
V_LIN = 0.38
A_LIN = 1.8

# Cell geometry (m, world frame: the robot's axis 1 at x = y = 0, the conveyor and the place table
# surfaces at z = 0, the base ``arm.BASE_BELOW_SURFACE`` below them). The belt runs along x.
#: The start pose (init = place-up pose), UR10 convention (model q = sign * real q + offset).
#: Shoulder and elbow (axes 1-3) come from the fit of that convention to the fixture's own model
#: values along its first move (``benchmarks/arm_model_fit.py --motion``: q_UR10 = -0.341,
#: -0.643, -2.238 rad at the fixture's first row). The fit does not identify the wrist; it is set
#: so that the tool points straight down (``Planner``: axis 5 at +pi/2, axis 4 levelling the
#: flange, 0.06 rad from the fit's value), as the place pose below it needs.
START_SHOULDER_ELBOW = np.array([-0.341, -0.643, -2.238])
#: Signs of the joint convention, real to UR10 (the same fit): the scan move's real directions map
#: onto the model through them.
JOINT_SIGNS = np.array([1.0, -1.0, -1.0, -1.0, 1.0, 1.0])
#: The cans are picked in a strip of the belt, centred PICK_RADIUS from the base axis in the
#: direction the arm faces at the scan pose (E), over +-PICK_HALF_RANGE in x and y.
PICK_RADIUS = 0.60
PICK_HALF_RANGE = np.array([0.12, 0.04])
APPROACH_HEIGHT = 0.11
#: Height of the suction cup over a placed can's top at the start pose (E; versions 1-6 too).
PLACE_HEIGHT = 0.12
#: The scan move's joint travel: the fixture's first move runs the joints in the ratios
#: 1 : -0.17 : -0.24 : -0.27 : -0.19 : 0.91 (velocities of axes 1-6 during its acceleration, real
#: convention); axis 1 turns by SCAN_TURN towards the conveyor, in the fixture's direction.
SCAN_RATIOS = np.array([1.0, -0.17, -0.24, -0.27, -0.19, 0.91])
SCAN_TURN = 1.63
PRESS_DEPTH = 0.003

#: Jerk limit of every move: the acceleration of the real file's moves ramps up and down over 9
#: rows (0.09 s), quadratic for 4 rows, linear for 1, quadratic for 4 (the fixture, axis 1's scan
#: move; ``smooth_profile``), i.e. the trapezoid filtered by two boxes of 5 and 4 rows.
JERK_BOXES_S = (5 * OUTPUT_PERIOD_100HZ, 4 * OUTPUT_PERIOD_100HZ)
T_JERK = sum(JERK_BOXES_S)

# Timing (s). The fixture's first moves start 0.52 s into the recording (the target velocity
# of axis 1 leaves zero at 0.52-0.53 s; its linear ramp extrapolates to zero at 0.558-0.568 s).
T_START_WAIT = 0.518
T_DETECTED = 4.5
T_GRIP = 0.30
T_RELEASE = 0.28
T_SETTLE = 0.05
T_END_WAIT = 0.0

ACTION_IDS = {
    "VOID_1": 0, "TO_SCAN_PTP": 1, "VOID_2": 2, "OVER_OBJECT_PTP": 3, "VOID_3": 4, "DOWN_PICK_LIN": 5,
    "VOID_4": 6, "UP_PICK_LIN": 7, "VOID_5": 8, "TO_PLACE_PTP": 9, "VOID_6": 10, "DOWN_PLACE_LIN": 11,
    "VOID_7": 12, "UP_PLACE_LIN": 13, "VOID_8": 14,
}  # fmt: skip


def wrap_near(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q`` with every angle moved by multiples of 2 pi to lie within pi of ``ref``."""
    return ref + (q - ref + np.pi) % (2 * np.pi) - np.pi


def ik(arm: Arm, target: pin.SE3, seed: np.ndarray, *, iters: int = 200, tol: float = 1e-9, max_step: float = 0.15) -> np.ndarray:
    """Joint angles putting the TCP at ``target``, found from ``seed`` by damped least squares.

    Each step is limited to ``max_step`` rad (norm) and the result is wrapped to stay within pi
    of the seed. Raises RuntimeError when it does not converge (a planning bug, not user input).
    """
    model, data = arm.model, arm.data
    q = seed.copy()
    for _ in range(iters):
        pin.framesForwardKinematics(model, data, q)
        err = pin.log6(data.oMf[arm.tcp_frame].actInv(target)).vector
        if err @ err < tol:
            return wrap_near(q, seed)
        jac = pin.computeFrameJacobian(model, data, q, arm.tcp_frame, pin.LOCAL)
        dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), err)
        norm = np.linalg.norm(dq)
        if norm > max_step:
            dq *= max_step / norm
        q = q + dq
    raise RuntimeError(f"IK did not converge for target {target.translation}")


def trapezoid(duration_min_axes: np.ndarray, distance: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> tuple[float, float]:
    """(total time, acceleration time) of a synchronised trapezoidal move over ``distance`` (per axis)."""
    d = np.abs(distance)
    full = d > v_max**2 / a_max
    t = np.where(full, d / np.maximum(v_max, 1e-12) + v_max / a_max, 2 * np.sqrt(d / a_max))
    i = int(np.argmax(t))
    total = max(float(t[i]), float(duration_min_axes))
    ta = float(v_max[i] / a_max[i]) if full[i] else total / 2
    ta = min(ta, total / 2)
    return total, ta


def _window_step(tau: np.ndarray, order: int) -> np.ndarray:
    """Step response of the jerk window (``order`` 0) and its first two integrals (1, 2), tau: (n,) s.

    The window is the convolution of two boxes of ``JERK_BOXES_S`` (L1, L2): a trapezoid over
    [0, L1 + L2]. Inside it the response is a sum of truncated powers; beyond it, its exact
    asymptote (1; tau - mean; (tau - mean)^2 / 2 + variance / 2), so that a profile whose corners
    are all passed has exact zeros and ones, not their rounding.
    """
    l1, l2 = JERK_BOXES_S
    span, mean, var = l1 + l2, (l1 + l2) / 2, (l1**2 + l2**2) / 12
    p = order + 2
    powers = sum((sign * np.clip(tau - at, 0.0, None) ** p for at, sign in ((0.0, 1), (l1, -1), (l2, -1), (span, 1))), np.zeros_like(tau))
    inside = powers / (math.factorial(p) * l1 * l2)
    after = (np.ones_like(tau), tau - mean, (tau - mean) ** 2 / 2 + var / 2)[order]
    return np.where(tau >= span, after, np.where(tau > 0, inside, 0.0))


def smooth_profile(total: float, ta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jerk-limited path s(t), s', s'' on the planner's ticks t = DT, 2 DT, ...: the trapezoid of
    ``total`` s (acceleration time ``ta``) filtered by the jerk window (``JERK_BOXES_S``), so the
    move lasts ``total + T_JERK``.

    Evaluated in closed form at each tick, as a planner computes its profile. The fixture's target
    accelerations take exactly these values on the 2 ms ticks: a / A = 0.025 k^2 for the first 4
    rows of a ramp (k in rows from its start, phases 0, 0.2 and 0.4 rows in the four cycles), then
    +0.2 per row for one row, then 1 - 0.025 (9 - k)^2, i.e. a step filtered by boxes of 5 and 4
    rows (0.025 = 1 / (2 * 5 * 4)), and the last value below the plateau is 0.1 % of it at a
    phase of one tick. Simulator versions 1-5 convolved the sampled trapezoid with a discrete
    triangular window instead, whose ramp put that value at 0.2 %.
    """
    k = int(np.ceil((total + T_JERK) / DT))
    t = np.arange(1, k + 1) * DT
    acc = 1.0 / ((total - ta) * ta)
    corners = ((0.0, 1.0), (ta, -1.0), (total - ta, -1.0), (total, 1.0))
    s, sd, sdd = (acc * sum(sign * _window_step(t - at, order) for at, sign in corners) for order in (2, 1, 0))
    done = t >= total + T_JERK  # every corner passed: at the target, exactly
    return np.where(done, 1.0, np.clip(s, 0.0, 1.0)), np.where(done, 0.0, sd), np.where(done, 0.0, sdd)


@dataclass
class Plan:
    """Target trajectory of one cycle at the simulation rate (dt = DT).

    Attributes:
        q, qd, qdd: (n, 6) joint targets. action: (n,) uint8 official action id per step.
        events: named instants in seconds (grip, release, detect, and move starts/ends).
        can_xy: (2,) can position on the conveyor. yaw: grasp yaw (rad).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    action: np.ndarray
    events: dict[str, float] = field(default_factory=dict)
    can_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    yaw: float = 0.0

    @property
    def n(self) -> int:
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        return self.n * DT


class _Builder:
    def __init__(self, q0: np.ndarray) -> None:
        self.q: list[np.ndarray] = []
        self.qd: list[np.ndarray] = []
        self.qdd: list[np.ndarray] = []
        self.action: list[np.ndarray] = []
        self.last = q0.copy()
        self.events: dict[str, float] = {}
        self.n = 0

    def _push(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, action: int) -> None:
        self.q.append(q)
        self.qd.append(qd)
        self.qdd.append(qdd)
        self.action.append(np.full(len(q), action, np.uint8))
        self.n += len(q)
        self.last = q[-1].copy()

    def wait(self, seconds: float, action: str) -> None:
        k = max(1, int(round(seconds / DT)))
        self.events[action] = self.n * DT
        self._push(np.repeat(self.last[None], k, 0), np.zeros((k, 6)), np.zeros((k, 6)), ACTION_IDS[action])

    def ptp(self, q1: np.ndarray, action: str) -> None:
        q0 = self.last
        dq = q1 - q0
        total, ta = trapezoid(np.array(0.2), dq, V_MAX, A_MAX)
        s, sd, sdd = smooth_profile(total, ta)
        self.events[action] = self.n * DT
        self._push(q0 + s[:, None] * dq, sd[:, None] * dq, sdd[:, None] * dq, ACTION_IDS[action])

    def lin(self, arm: Arm, target: pin.SE3, action: str, knots: int = 5) -> None:
        q0 = self.last
        start = arm.tcp(q0)
        length = float(np.linalg.norm(target.translation - start.translation))
        full = length > V_LIN**2 / A_LIN
        total = length / V_LIN + V_LIN / A_LIN if full else 2 * np.sqrt(length / A_LIN)
        ta = V_LIN / A_LIN if full else total / 2
        grid = np.linspace(0, 1, knots)
        qs = [q0]
        for u in grid[1:]:
            pose = pin.SE3(target.rotation, start.translation + u * (target.translation - start.translation))
            qs.append(ik(arm, pose, qs[-1]))
        spline = CubicSpline(grid, np.array(qs), axis=0)
        s, sd, sdd = smooth_profile(total, ta)
        d1 = spline(s, 1)
        self.events[action] = self.n * DT
        self._push(spline(s), d1 * sd[:, None], spline(s, 2) * sd[:, None] ** 2 + d1 * sdd[:, None], ACTION_IDS[action])

    def mark(self, name: str) -> None:
        self.events[name] = self.n * DT

    def build(self, can_xy: np.ndarray, yaw: float) -> Plan:
        return Plan(
            np.concatenate(self.q),
            np.concatenate(self.qd),
            np.concatenate(self.qdd),
            np.concatenate(self.action),
            dict(self.events),
            np.asarray(can_xy, float),
            float(yaw),
        )


def start_pose() -> np.ndarray:
    """The cycle's start (init / place-up) pose q: (6,): ``START_SHOULDER_ELBOW`` with the wrist
    that points the tool straight down (axis 5 at +pi/2, axes 2 + 3 + 4 = -3 pi / 2, axis 6 at 0)."""
    q2, q3 = START_SHOULDER_ELBOW[1:]
    return np.r_[START_SHOULDER_ELBOW, -1.5 * np.pi - q2 - q3, 0.5 * np.pi, 0.0]


def _facing(q1: float, q_ref: np.ndarray, arm: Arm) -> float:
    """The base-frame direction (rad) in which the TCP lies when axis 1 stands at ``q1`` and the
    other axes as in ``q_ref``."""
    xy = arm.tcp(q_ref).translation[:2]
    return float(np.arctan2(xy[1], xy[0]) + q1 - q_ref[0])


@dataclass(frozen=True)
class StopGrid:
    """When the recording host stops the recorder: at the first instant ``phase + k * period``
    (s, k integer) that lies at least ``min_idle`` after the last move (and its ``T_END_WAIT``)."""

    period: float
    phase: float
    min_idle: float = 0.0


class Planner:
    """Plans cycles for one arm; the fixed poses (init/place, scan) are solved once.

    The start pose is the init pose and the place-up pose (the program's last move returns there);
    the place point lies straight below it on the table.
    """

    def __init__(self, arm: Arm) -> None:
        self.arm = arm
        self.q_init = start_pose()
        self.place_up_pose = arm.tcp(self.q_init)
        self.place_pose = pin.SE3(self.place_up_pose.rotation, np.r_[self.place_up_pose.translation[:2], CAN_HEIGHT - PRESS_DEPTH])
        self.q_scan = self.q_init + SCAN_TURN * JOINT_SIGNS * SCAN_RATIOS
        facing = _facing(self.q_scan[0], self.q_init, arm)
        self.pick_center = PICK_RADIUS * np.array([np.cos(facing), np.sin(facing)])
        self._start_facing = _facing(self.q_init[0], self.q_init, arm)  # the same for every plan

    def plan(
        self,
        can_xy: np.ndarray,
        yaw: float,
        *,
        detect_extra: float = 0.0,
        end_extra: float = 0.0,
        pick_dz: float = 0.0,
        start_delay: float = 0.0,
        stop_grid: StopGrid | None = None,
        gripper_waits: bool = True,
    ) -> Plan:
        """The target trajectory for a can at ``can_xy`` gripped with ``yaw``.

        ``start_delay`` (s) shifts the first move within the recording, ``detect_extra`` (s)
        lengthens the detection wait, ``end_extra`` (s) the idle time before the recording stops;
        ``pick_dz`` (m) shifts the pick height. ``stop_grid``: the recording then stops at the
        grid's first instant at least ``stop_grid.min_idle`` after the last move, plus
        ``end_extra`` (``cycle.STOP_GRID``). ``gripper_waits=False``: the program does not wait
        for the gripper at the pick and the place (a switched-off gripper: the misgrip of
        ``anomalies``); those pauses last ``T_SETTLE``.
        """
        arm = self.arm
        b = _Builder(self.q_init)
        b.wait(T_START_WAIT + start_delay, "VOID_1")
        b.ptp(self.q_scan, "TO_SCAN_PTP")
        b.wait(T_DETECTED - b.n * DT + detect_extra, "VOID_2")
        b.mark("detected")
        # the tool turned with axis 1 from the start pose towards the can, then by the grasp yaw
        seed = self.q_init.copy()
        seed[0] += np.arctan2(can_xy[1], can_xy[0]) - self._start_facing
        rot = pin.utils.rotate("z", yaw + seed[0] - self.q_init[0]) @ self.place_up_pose.rotation
        over = pin.SE3(rot, np.r_[can_xy, CAN_HEIGHT + APPROACH_HEIGHT])
        q_over = ik(arm, over, wrap_near(seed, self.q_scan))
        b.ptp(q_over, "OVER_OBJECT_PTP")
        b.wait(T_SETTLE, "VOID_3")
        b.lin(arm, pin.SE3(rot, np.r_[can_xy, CAN_HEIGHT - PRESS_DEPTH + pick_dz]), "DOWN_PICK_LIN")
        b.mark("grip")
        b.wait(T_GRIP if gripper_waits else T_SETTLE, "VOID_4")
        b.lin(arm, over, "UP_PICK_LIN")
        b.wait(T_SETTLE, "VOID_5")
        b.ptp(self.q_init, "TO_PLACE_PTP")
        b.wait(T_SETTLE, "VOID_6")
        b.lin(arm, self.place_pose, "DOWN_PLACE_LIN")
        b.mark("release")
        b.wait(T_RELEASE if gripper_waits else T_SETTLE, "VOID_7")
        b.lin(arm, self.place_up_pose, "UP_PLACE_LIN")
        idle = T_END_WAIT
        if stop_grid is not None:
            period, phase = stop_grid.period, stop_grid.phase
            earliest = b.n * DT + idle + stop_grid.min_idle
            idle = phase + period * np.ceil((earliest - phase) / period - 1e-9) - b.n * DT
        b.wait(idle + end_extra, "VOID_8")
        return b.build(can_xy, yaw)

    def random_can(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """A uniformly random can position on the conveyor and its grasp yaw."""
        xy = self.pick_center + rng.uniform(-1, 1, 2) * PICK_HALF_RANGE
        return xy, self.grasp_yaw(xy)

    def grasp_yaw(self, can_xy: np.ndarray) -> float:
        """The program turns the gripper with the can's place on the belt (so axes 4-6 all move)."""
        u = (np.asarray(can_xy) - self.pick_center) / PICK_HALF_RANGE
        return float(0.45 * u[0] + 0.25 * u[1])
