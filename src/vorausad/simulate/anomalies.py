"""The 12 anomaly types of voraus-AD, each induced by its physical mechanism.

``apply_anomaly`` turns a (category, setting) pair into changes of the cycle's ``Scenario`` (what
the plant does) and, where the anomaly changes the program, of the plan (where and when the robot
picks). The controller never knows: its feed-forward model stays nominal, so every deviation
reaches the signals through the closed loop, as on the real robot.

Ground truth per cycle (seconds from the cycle start; ``None`` = not defined):
- friction, axis weight, cable at robot, miscommutation, unstable platform: whole cycle (onset None).
- misgrip, can weight: onset = grip instant (the load differs from then on), end = release.
- losing the can: onset = the instant the can comes off, end None.
- collisions: onset = first contact, end = last contact (including after-swing contacts).
- invalid gripping position: onset = the instant the normal program would have left the scan
  pose (the software delay starts there), end None.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.signal import bilinear, lfilter

from vorausad.schema import SETTINGS
from vorausad.simulate.arm import CAN_MASS, GRAVITY, Arm
from vorausad.simulate.dynamics import Motion, Scenario
from vorausad.simulate.trajectory import DT, PICK_HALF_RANGE, Plan, Planner

if TYPE_CHECKING:
    from vorausad.simulate.cycle import Draw

#: Official setting ids per category (the variants of each anomaly type).
CATEGORY_SETTINGS: dict[int, tuple[int, ...]] = {
    0: tuple(range(0, 14)),
    1: tuple(range(14, 32)),
    2: tuple(range(32, 38)),
    3: (38, 39, 40, 41),
    4: (42, 43, 44),
    5: (45,),
    6: tuple(range(46, 54)),
    7: tuple(range(54, 60)),
    8: (60,),
    9: (61,),
    10: tuple(range(62, 69)),
    11: (69, 70, 71),
}

#: Can masses (kg) of the can-weight settings: the empty can weighs 41 g, the normal one 241 g.
CAN_WEIGHT_KG = {54: 0.241 - 0.095, 55: 0.241 - 0.165, 56: 0.041, 57: 0.041 + 0.242, 58: 0.041 + 0.373, 59: 0.041 + 0.407}
# Magnitudes nobody published (how hard the brake was set, where the weight was clamped, how far
# the encoder was turned, how stiff the obstacles and how damped the platform were): per setting,
# fitted to the real file's published feature shift of that setting (the median 108-feature max
# |z| of its test cycles, ``benchmark.audit.REAL_SETTING_MEDIAN_MAX_Z``) on the development seeds 1
# and 2, never on the benchmark's seed 0, by ``benchmarks/anomaly_magnitudes.py`` (all but the
# platform's stiffness, set by hand on the same seeds; docs/experiments/simulator-v9-dev.md; version
# 14 applied one more iteration on its own development seeds 1 and 2, whose wrists' heavier rotors
# changed the responses: docs/experiments/simulator-v14-dev.md, part 9). The real shifts do not follow the setting names' order:
# A4_A moves the features ten times more than A4_C.
#: Extra output-side friction per friction setting, as a fraction of the axis' nominal friction.
FRICTION_LEVEL: dict[int, float] = {0: 0.124, 1: 0.134, 2: 0.266, 3: 0.021, 4: 0.297, 5: 0.25, 6: 0.273, 7: 0.621, 8: 0.108, 9: 0.026, 10: 0.21, 11: 0.431, 12: 0.174, 13: 0.049}
#: Commutation offset (rad) per miscommutation setting.
COMMUTATION: dict[int, float] = {62: float(np.deg2rad(40.2))} | {s: float(np.deg2rad(34.2)) for s in range(63, 69)}
#: Where the extra weight sits, per axis: a factor on its lever (1.3 x the link's centre of mass
#: plus a radial offset), i.e. how far out on the link it was clamped.
AXIS_WEIGHT_LEVER: dict[int, float] = {0: 1.0, 1: 0.905, 2: 0.606, 3: 1.474, 4: 0.23, 5: 2.2}
#: Force scale of the obstacle per collision setting (multiplies its contact stiffness, its
#: damping and the force at which it gives way).
OBSTACLE_FORCE: dict[int, float] = {32: 2.825, 33: 1.0, 34: 1.0, 35: 0.777, 36: 1.039, 37: 1.0, 38: 1.0, 39: 0.136, 40: 0.179, 41: 0.326, 42: 0.223, 43: 0.07, 44: 0.239}
#: Platform damping ratios of the unstable-platform levels.
PLATFORM_ZETA: dict[int, float] = {69: 0.102, 70: 0.137, 71: 1.0}
#: Platform stiffness factor per level: the elastomer pads that damp the high-damping platform
#: also stiffen it (E; set by hand on the development seeds, not by the script: even critical
#: damping leaves the quasi-static tilt, a median max |z| of 6.5 on seeds 1 / 2, 4.4 with 2.5x
#: the stiffness, where the real file shows none; the tilt scales as 1 / stiffness).
PLATFORM_STIFFNESS: dict[int, float] = {69: 1.0, 70: 1.0, 71: 8.0}


@dataclass
class Modification:
    """What an anomaly changes beyond the scenario: the pick position, a program delay, whether
    the program waits for the gripper, and steps that need the final plan (``finish``) or the
    simulated motion (``ground_truth``)."""

    can_xy: np.ndarray
    detect_delay: float = 0.0
    gripper_waits: bool = True
    on_plan: list[Callable[[Arm, Plan, Scenario], None]] = field(default_factory=list)
    truth: Callable[[Plan, Scenario, Motion], tuple[float | None, float | None]] | None = None

    def finish(self, arm: Arm, plan: Plan, scenario: Scenario) -> None:
        for step in self.on_plan:
            step(arm, plan, scenario)

    def ground_truth(self, plan: Plan, scenario: Scenario, motion: Motion) -> tuple[float | None, float | None]:
        if self.truth is not None:
            return self.truth(plan, scenario, motion)
        return scenario.onset, scenario.end


def _axis(setting: int) -> int:
    """Axis index 0..5 of settings named A<i>_..."""
    return int(SETTINGS[setting][1]) - 1


def _whole_cycle(plan: Plan, scenario: Scenario, motion: Motion) -> tuple[None, None]:
    return None, None


def _grip_to_release(plan: Plan, scenario: Scenario, motion: Motion) -> tuple[float, float]:
    return plan.events["grip"], plan.events["release"]


def _from_disturbance(plan: Plan, scenario: Scenario, motion: Motion) -> tuple[float | None, float | None]:
    hit = np.flatnonzero(motion.ext_torque > 0)
    if len(hit) == 0:
        return None, None
    return float(hit[0] * DT), float(hit[-1] * DT)


# ---------------------------------------------------------------------------------------------
def _friction(setting: int, arm: Arm, scenario: Scenario, rng: np.random.Generator) -> None:
    axis = _axis(setting)
    level = FRICTION_LEVEL[setting] * rng.uniform(0.8, 1.2)
    scenario.extra_coulomb[axis] += level * arm.drive.coulomb[axis]
    scenario.extra_viscous[axis] += 0.6 * level * arm.drive.viscous[axis]


def _axis_weight(setting: int, arm: Arm, scenario: Scenario, rng: np.random.Generator) -> None:
    axis = _axis(setting)
    grams = int(SETTINGS[setting].split("_")[1][:-1])
    joint = axis + 1
    com = arm.link_inertias[joint].lever
    # the weight is clamped on the link's surface, off the joint's axis: joints 1 and 5 turn
    # about their z axis, the others about y (version 8 put the offset along y for all but joint
    # 1, i.e. on the axis of joints 2, 3, 4 and 6, where it adds no torque about that axis)
    radial = np.array([0.12, 0.0, 0.0]) if joint == 1 else (np.array([0.0, 0.1, 0.0]) if joint == 5 else np.array([0.1, 0.0, 0.0]))
    scenario.extra_masses.append((joint, grams / 1000.0, AXIS_WEIGHT_LEVER[axis] * (1.3 * com + radial) + rng.normal(0, 0.01, 3)))


def _commutation(setting: int, scenario: Scenario, rng: np.random.Generator) -> None:
    axis = _axis(setting)
    scenario.commutation_error = scenario.commutation_error.copy()
    scenario.commutation_error[axis] = COMMUTATION[setting] * rng.uniform(0.9, 1.1)


def _cable_at_robot(arm: Arm, scenario: Scenario, rng: np.random.Generator) -> None:
    """A cable tied along the arm: its weight on links 2-4, bending stiffness and friction."""
    per_metre = rng.uniform(0.15, 0.22)  # kg/m
    for joint, length in ((2, 0.42), (3, 0.39), (4, 0.1)):
        lever = arm.link_inertias[joint].lever
        scenario.extra_masses.append((joint, per_metre * length, lever + np.array([0.0, 0.045, 0.0])))
    stiffness = np.array([0.0, 0.3, 0.45, 0.27, 0.15, 0.06]) * rng.uniform(0.8, 1.2)
    rub = np.array([0.045, 0.14, 0.18, 0.1, 0.075, 0.03]) * rng.uniform(0.8, 1.2)
    scenario.extra_coulomb = scenario.extra_coulomb + rub
    rest: dict[str, np.ndarray] = {}

    def hook(k: int, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if "q" not in rest:
            rest["q"] = q.copy()
        return -stiffness * (q - rest["q"])

    scenario.hooks.append((0, 10**9, hook))


# --- collisions --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Obstacle:
    """A light object in the path: contact stiffness/damping, the force at which it gives way
    (slides or topples), the depth after which the arm has pushed it out of the way, and for
    hanging objects the pendulum length and restitution of the swing back."""

    stiffness: float
    damping: float
    give_way: float
    depth: float
    frames: tuple[str, ...]
    pendulum: float | None = None
    restitution: float = 0.0


def _obstacle(setting: int, rng: np.random.Generator) -> Obstacle:
    name = SETTINGS[setting]
    u = rng.uniform
    tcp, wrist, elbow = "tcp", "wrist_2_joint", "wrist_1_joint"
    if setting in range(32, 38):  # foam blocks, standing or hanging
        large = "LARGE" in name
        stripe = "STRIPE" in name
        return Obstacle(
            stiffness=u(500, 800) if large else u(350, 600),
            damping=u(8, 14),
            give_way=u(11, 18) if large else u(6, 11),
            depth=u(0.015, 0.03) if stripe else (u(0.12, 0.24) if large else u(0.08, 0.16)),
            frames=(tcp, wrist),
            pendulum=u(0.3, 0.6) if "HANGING" in name else None,
            restitution=u(0.35, 0.6),
        )
    if setting in (38, 39, 40, 41):  # hanging cables: soft, dragging, long contact
        connector = name.startswith("CONNECTOR")
        return Obstacle(
            stiffness=u(160, 300),
            damping=u(4, 8),
            give_way=u(5.0, 8.0) if connector else u(3.0, 5.5),
            depth=u(0.25, 0.45),
            frames=(elbow, wrist) if name.endswith("TOP") else (tcp, wrist),
            pendulum=u(0.5, 0.9),
            restitution=u(0.4, 0.7) if connector else u(0.15, 0.35),
        )
    # empty cardboard boxes (FULL_A, FULL_B, and one standing on the conveyor): stiff impact,
    # then the box slides along
    return Obstacle(
        stiffness=u(1500, 2500),
        damping=u(15, 30),
        give_way=u(12, 21),
        depth=u(0.2, 0.45),
        frames=(tcp, wrist, elbow),
    )


@dataclass
class _ContactState:
    """Progress of one collision: steps of first/last contact (-1: none yet), peak force."""

    gone: bool = False
    first: int = -1
    last: int = -1
    peak: float = 0.0
    pen: float = 0.0


_MOVES = ("OVER_OBJECT_PTP", "UP_PICK_LIN", "TO_PLACE_PTP", "DOWN_PLACE_LIN", "UP_PLACE_LIN", "TO_SCAN_PTP")
_MOVE_WEIGHTS = np.array([0.3, 0.08, 0.4, 0.07, 0.1, 0.05])


def _collision(setting: int, rng: np.random.Generator) -> Callable[[Arm, Plan, Scenario], None]:
    obstacle = _obstacle(setting, rng)
    gain = OBSTACLE_FORCE[setting]
    obstacle = replace(obstacle, stiffness=gain * obstacle.stiffness, damping=gain * obstacle.damping, give_way=gain * obstacle.give_way)
    move = _MOVES[rng.choice(len(_MOVES), p=_MOVE_WEIGHTS)]
    frame_name = obstacle.frames[rng.integers(len(obstacle.frames))]
    where = rng.uniform(0.2, 0.8)

    def place(arm: Arm, plan: Plan, scenario: Scenario) -> None:
        model, data = arm.model, arm.data
        frame = arm.tcp_frame if frame_name == "tcp" else model.getFrameId(frame_name)
        names = list(plan.events)
        start = plan.events[move]
        stop = plan.events[names[names.index(move) + 1]] if names.index(move) + 1 < len(names) else plan.duration
        k_hit = int((start + where * (stop - start)) / DT)
        q, qd = plan.q[k_hit], plan.qd[k_hit]
        pin.forwardKinematics(model, data, q, qd)
        pin.updateFramePlacement(model, data, frame)
        p0 = data.oMf[frame].translation.copy()
        vel = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
        normal = vel / max(np.linalg.norm(vel), 1e-9)
        p0 = p0 + normal * 0.003  # the object's surface just ahead of the arm
        period = None if obstacle.pendulum is None else 2 * np.pi * np.sqrt(obstacle.pendulum / GRAVITY)
        state = _ContactState()

        def hook(k: int, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
            if state.gone and (period is None or (k - state.last) * DT > period + 0.2):
                return None
            pin.forwardKinematics(model, data, q, v)
            pin.updateFramePlacement(model, data, frame)
            p = data.oMf[frame].translation
            force = 0.0
            if not state.gone:
                pen = float(normal @ (p - p0))
                if pen > obstacle.depth:
                    state.gone = True
                    state.last = k if state.last < 0 else state.last
                elif pen > 0.0:
                    rate = (pen - state.pen) / DT
                    force = min(obstacle.stiffness * pen + obstacle.damping * max(rate, 0.0), obstacle.give_way)
                    state.first = k if state.first < 0 else state.first
                    state.last = k
                    state.peak = max(state.peak, force)
                state.pen = max(pen, 0.0)
                if state.first >= 0 and pen <= 0.0 and k > state.last + 5:
                    state.gone = True  # the arm has left the object (touch only)
            if force == 0.0 and period is not None and state.gone and state.last >= 0:
                # the hanging object swings back and hits the arm again if it is still near
                since = (k - state.last) * DT
                for bounce in (1, 2):
                    t_b = bounce * period / 2
                    if t_b <= since < t_b + 0.12 and np.linalg.norm(p - p0) < 0.2:
                        force = state.peak * obstacle.restitution**bounce * np.sin(np.pi * (since - t_b) / 0.12)
            if force <= 0.0:
                return None
            jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
            return jac[:3].T @ (-force * normal)  # the object pushes against the arm's motion

        lo = max(0, k_hit - int(0.3 / DT))
        scenario.hooks.append((lo, plan.n, hook))

    return place


# --- the can -----------------------------------------------------------------------------------
def _lose_can(setting: int, plan_events: dict[str, float], rng: np.random.Generator) -> tuple[float, bool]:
    """(drop time in s, whether the vacuum is switched off at that time)."""
    name = SETTINGS[setting]
    ev = plan_events
    if name == "DEFECT_GRIPPER_DROP_CAN":
        start, stop = ev["TO_PLACE_PTP"], ev["VOID_6"]
        return start + rng.uniform(0.1, 0.9) * (stop - start), False
    ms = int(name.split("_")[-1][:-2]) / 1000.0
    if name.startswith("DROP_"):
        return ev["UP_PICK_LIN"] + ms + rng.uniform(-0.03, 0.03), True
    if name == "LOSE_PLACE_100MS":
        return ev["VOID_6"] - ms + rng.uniform(-0.03, 0.03), True
    return ev["TO_PLACE_PTP"] + ms + rng.uniform(-0.03, 0.03), True


# --- unstable platform -------------------------------------------------------------------------
PIVOT_DEPTH = 0.35  # m below the robot base


def _platform(setting: int, rng: np.random.Generator) -> Callable[[Arm, Plan, Scenario], None]:
    zeta = PLATFORM_ZETA[setting] * rng.uniform(0.85, 1.15)
    hz = rng.uniform(3.2, 4.6)
    stiffness = rng.uniform(3.5e3, 5.5e3) * PLATFORM_STIFFNESS[setting]  # Nm/rad
    ambient = rng.uniform(3.5, 6.5)  # Nm, floor excitation

    def place(arm: Arm, plan: Plan, scenario: Scenario) -> None:
        model, data = arm.model, arm.data
        n = plan.n
        knots = np.unique(np.r_[np.arange(0, n, 10), n - 1])
        moment = np.empty((len(knots), 2))
        arm.reset_payloads()
        held = False
        for j, k in enumerate(knots):
            if held != (plan.events["grip"] <= k * DT < plan.events["release"]):
                held = not held
                arm.set_can(CAN_MASS if held else 0.0)
            pin.rnea(model, data, plan.q[k], plan.qd[k], plan.qdd[k])
            wrench = data.oMi[1].act(data.f[1])
            # moment of the arm on the platform about a pivot axis PIVOT_DEPTH below the base
            f, m = wrench.linear, wrench.angular
            r = np.array([0.0, 0.0, PIVOT_DEPTH])
            total = m + np.cross(r, f)
            moment[j] = total[:2]
        arm.reset_payloads()
        steps = np.arange(n)
        load = np.stack([np.interp(steps, knots, moment[:, i]) for i in range(2)], 1)
        load -= load[0]
        load += lfilter([1.0], [1.0, -0.97], rng.normal(0, ambient, (n, 2)), axis=0) * 0.25
        w = 2 * np.pi * hz
        inertia = stiffness / w**2
        b, a = bilinear([1.0 / inertia], [1.0, 2 * zeta * w, w * w], fs=1.0 / DT)
        tilt = lfilter(b, a, load, axis=0)
        tilt_acc = np.gradient(np.gradient(tilt, DT, axis=0), DT, axis=0)
        # the base origin sits PIVOT_DEPTH above the pivot: tilting accelerates it sideways
        base_acc = np.zeros((n, 3))
        base_acc[:, 0] = PIVOT_DEPTH * tilt_acc[:, 1]
        base_acc[:, 1] = -PIVOT_DEPTH * tilt_acc[:, 0]
        scenario.base_accel = base_acc
        scenario.base_tilt = tilt

    return place


# ---------------------------------------------------------------------------------------------
def apply_anomaly(
    category: int, setting: int, arm: Arm, planner: Planner, draw: Draw, scenario: Scenario, rng: np.random.Generator
) -> Modification:
    """Change ``scenario`` for anomaly ``category`` / ``setting``; returns the plan-level changes."""
    if setting not in CATEGORY_SETTINGS.get(category, ()):
        raise ValueError(f"setting {setting} is not a variant of category {category}")
    can_xy = np.array(draw.can_xy, dtype=np.float64)
    mod = Modification(can_xy=can_xy, truth=_whole_cycle)
    if category == 0:
        _friction(setting, arm, scenario, rng)
    elif category == 1:
        _axis_weight(setting, arm, scenario, rng)
    elif category in (2, 3, 4):
        mod.on_plan.append(_collision(setting, rng))
        mod.truth = _from_disturbance
    elif category == 5:
        # NO_VACUUM, the only variant: the gripper is switched off, so nothing is gripped. The
        # real file's 11 misgrip cycles last 9.92-10.75 s (986-1069 rows, median 1014), 0.4-0.8 s
        # less than the normal ones (median 1083 rows; the per-cycle table of the real-file
        # analysis, ``cycle.STOP_PERIOD_S``); 8 of the 11 are shorter than every training cycle.
        # The simulator's reading (E): with the gripper off the program does not wait for it at
        # the pick (``trajectory.T_GRIP``) and the place (``T_RELEASE``).
        scenario.grip = False
        scenario.vacuum_on = False
        mod.gripper_waits = False
        mod.truth = _grip_to_release
    elif category == 6:

        def drop(arm: Arm, plan: Plan, scenario: Scenario) -> None:
            scenario.drop_time, vacuum_off = _lose_can(setting, plan.events, rng)
            scenario.onset = scenario.drop_time
            if vacuum_off:
                scenario.vacuum_off_time = scenario.drop_time

        mod.on_plan.append(drop)
        mod.truth = lambda plan, scenario, motion: (scenario.drop_time, None)
    elif category == 7:
        scenario.can_mass = CAN_WEIGHT_KG[setting]
        mod.truth = _grip_to_release
    elif category == 8:
        _cable_at_robot(arm, scenario, rng)
    elif category == 9:
        # the real file's 12 invalid-position cycles last 1082-1151 rows (median 1116.5), about
        # 0.3 s more than the normal ones (median 1083; the real-file analysis' per-cycle table)
        delay = rng.uniform(0.1, 0.5)
        mod.detect_delay = delay
        # the belt ran on during the delay: the can lies beyond the usual pick area
        mod.can_xy[0] = planner.pick_center[0] + PICK_HALF_RANGE[0] + rng.uniform(0.005, 0.035)
        mod.can_xy[1] = planner.pick_center[1] + rng.uniform(-1, 1) * PICK_HALF_RANGE[1]
        mod.truth = lambda plan, scenario, motion: (plan.events["detected"] - delay, None)
    elif category == 10:
        _commutation(setting, scenario, rng)
    elif category == 11:
        mod.on_plan.append(_platform(setting, rng))
    else:  # pragma: no cover - guarded above
        raise ValueError(f"unknown category {category}")
    return mod
