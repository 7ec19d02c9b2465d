"""One recorded cycle: draw the normal variance, apply the anomaly, simulate, and measure."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from vorausad.schema import NORMAL_CATEGORY
from vorausad.simulate.arm import CAN_MASS, Arm, load_arm
from vorausad.simulate.dynamics import Feedforward, Motion, Scenario, feedforward, simulate_batch, standstill_hold
from vorausad.simulate.sensors import machine_signals
from vorausad.simulate.sessions import NOMINAL, Conditions
from vorausad.simulate.trajectory import DT, OUTPUT_PERIOD_100HZ, SUBSTEPS, Plan, Planner, StopGrid

if TYPE_CHECKING:
    from vorausad.simulate.anomalies import Modification

#: Sample rates the simulator writes, with the number of simulation steps per output row.
SUBSTEPS_FOR_HZ = {100: SUBSTEPS, 500: 1}


@dataclass(frozen=True)
class CycleSpec:
    """What to simulate: ids of the cycle, its independent random stream, the state of the cell
    when it was recorded (``sessions.Conditions``) and its position in the recording order."""

    sample: int
    category: int
    setting: int
    seed: np.random.SeedSequence
    hz: int = 100
    conditions: Conditions = NOMINAL
    order: int = -1

    @property
    def anomaly(self) -> bool:
        return self.category != NORMAL_CATEGORY


@dataclass
class CycleResult:
    """Columns of one cycle at the output rate, plus its ground-truth event (seconds)."""

    sample: int
    category: int
    setting: int
    time: np.ndarray
    action: np.ndarray
    signals: dict[str, np.ndarray]
    onset: float | None
    end: float | None

    @property
    def n_rows(self) -> int:
        return int(self.time.shape[0])


class _Workspace:
    """A planning arm, its planner, and a pool of arm copies for batched simulation."""

    def __init__(self) -> None:
        self.arm = load_arm()
        self.planner = Planner(self.arm)
        self.pool: list[Arm] = []

    def arms(self, k: int) -> list[Arm]:
        while len(self.pool) < k:
            self.pool.append(self.arm.copy())
        return self.pool[:k]


@lru_cache(maxsize=1)
def _workspace() -> _Workspace:
    return _Workspace()


#: Time stamp of a recording's first row: 0 in two of the fixture's four cycles, 0.004 and
#: 0.008 s in the others (the recorder starts at a random phase of its 10 ms period).
FIRST_STAMP_ZERO_P = 0.5
#: Jitter of the first move's start within the recording (s, uniform +-): the fixture's four
#: first moves start within 10 ms of each other (std about 4 ms); the facts file's estimate of
#: the start-timing jitter is +-10-50 ms.
START_JITTER_S = 0.010
#: The recording stops on a grid: at the first instant ``STOP_PHASE_S + k * STOP_PERIOD_S`` at
#: least ``STOP_MIN_IDLE_S`` after the last move. The real file's cycle durations (time of the last row, all 2,122 cycles; the
#: published per-cycle table of the real-file analysis, reports/cycle_metadata.csv) take a few
#: levels only: 10.60, 10.74, 10.88, 11.02, 11.16, 11.30, 11.44, 11.58, 11.71 s (9.92-10.47 s
#: in the misgrips, 10.34-10.47 s in a few normals), each level spread over one 10 ms row, with a
#: few dozen cycles between the levels. The recording host starts and stops the recorder from a
#: loop with this period, so a cycle lasts a whole number of its periods plus a constant
#: (levels fitted to the real last rows' times: period 0.1393 s, phase 0.017 s). Lengths at 100 Hz
#: then come close to the real file's (training cycles 1028-1164 rows, median 1083; version 8,
#: seed 0: 1039-1137, median 1082). The grid acts on the plan's end, whose last recorded 10 ms
#: row comes 2-10 ms earlier, so its phase is the real last rows' 0.017 s plus about half a row,
#: 0.022 s (version 8 used 0.017 s and its levels sat about one row early). The recorder writes at least
#: one row of the final wait (``STOP_MIN_IDLE_S``): every real cycle has a VOID_8 row, while a
#: few per cent of version 8's 100 Hz recordings ended on UP_PLACE_LIN.
STOP_PERIOD_S = 0.1393
STOP_PHASE_S = 0.022
STOP_MIN_IDLE_S = 0.010
STOP_GRID = StopGrid(STOP_PERIOD_S, STOP_PHASE_S, STOP_MIN_IDLE_S)
#: Share of recordings whose stop the host delays beyond the grid (uniformly up to one period):
#: the real cycles that lie between the levels (a few dozen of 2,122).
STOP_LATE_P = 0.02
#: Spread of the can's mass around the nominal 241 g (E: +-2-5 g between cans and fillings).
CAN_MASS_STD_KG = 0.003


@dataclass
class Draw:
    """The normal variance of one cycle (continuous draws; ``end_extra`` is 0 but for a late stop)."""

    can_xy: np.ndarray
    yaw: float
    detect_extra: float
    end_extra: float = 0.0
    start_delay: float = 0.0
    can_mass: float = CAN_MASS


def _children(seed: np.random.SeedSequence, k: int) -> list[np.random.SeedSequence]:
    """``k`` child sequences of ``seed`` without mutating it (spawn() would)."""
    return [np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (j,)) for j in range(k)]


def draw_normal(planner: Planner, rng: np.random.Generator) -> Draw:
    """Random can position and grasp yaw, detection time, the host's extra delay of the stop (0
    for most recordings, ``STOP_LATE_P``), the start of the first move within the recording, the
    can's mass."""
    xy, yaw = planner.random_can(rng)
    detect = float(rng.uniform(0.3, 0.95))
    end = float(rng.uniform(0.0, STOP_PERIOD_S)) if rng.random() < STOP_LATE_P else 0.0
    start = float(rng.uniform(-START_JITTER_S, START_JITTER_S))
    mass = CAN_MASS + float(np.clip(rng.normal(0.0, CAN_MASS_STD_KG), -3 * CAN_MASS_STD_KG, 3 * CAN_MASS_STD_KG))
    return Draw(xy, yaw, detect, end, start, mass)


@dataclass
class _Prepared:
    spec: CycleSpec
    plan: Plan
    scenario: Scenario
    ff: Feedforward
    mod: Modification | None
    noise_seed: np.random.SeedSequence
    time_seed: np.random.SeedSequence


def _prepare(spec: CycleSpec, anomaly: bool) -> _Prepared:
    ws = _workspace()
    arm, planner = ws.arm, ws.planner
    # independent streams: the normal draw, the anomaly parameters, the sensor noise, the clock
    s_draw, s_anom, s_noise, s_time, s_hold = _children(spec.seed, 5)
    draw = draw_normal(planner, np.random.default_rng(s_draw))
    cond = spec.conditions
    scenario = Scenario(can_mass=draw.can_mass, coulomb_scale=cond.coulomb_scale, viscous_scale=cond.viscous_scale)
    mod = None
    can_xy, detect = draw.can_xy, draw.detect_extra
    if anomaly and spec.anomaly:
        from vorausad.simulate.anomalies import apply_anomaly

        mod = apply_anomaly(spec.category, spec.setting, arm, planner, draw, scenario, np.random.default_rng(s_anom))
        can_xy, detect = mod.can_xy, detect + mod.detect_delay
    yaw = draw.yaw if mod is None else planner.grasp_yaw(can_xy)
    waits = mod is None or mod.gripper_waits
    plan = planner.plan(
        can_xy, yaw, detect_extra=detect, end_extra=draw.end_extra, start_delay=draw.start_delay, stop_grid=STOP_GRID, gripper_waits=waits
    )
    if mod is not None:
        mod.finish(arm, plan, scenario)
    coulomb = arm.drive.coulomb * scenario.coulomb_scale + scenario.extra_coulomb
    scenario.hold = standstill_hold(plan, coulomb, np.random.default_rng(s_hold))
    substeps = SUBSTEPS_FOR_HZ[spec.hz]
    grip_step = int(round(plan.events["grip"] / DT))
    release_step = int(round(plan.events["release"] / DT))
    ff = feedforward(arm, plan, grip_step, release_step, substeps)
    return _Prepared(spec, plan, scenario, ff, mod, s_noise, s_time)


def _finish(p: _Prepared, arm: Arm, motion: Motion) -> CycleResult:
    spec, plan = p.spec, p.plan
    substeps = SUBSTEPS_FOR_HZ[spec.hz]
    clock = np.random.default_rng(p.time_seed)
    first = first_stamp(substeps, clock)
    start = min(substeps - 1, int(round(first / DT)))  # the first row is sampled ``first`` s in
    signals = machine_signals(arm, plan, motion, p.ff, p.scenario, spec.conditions, np.random.default_rng(p.noise_seed), substeps, start)
    m = len(signals["robot_voltage"])
    time = recorder_time(m, substeps, first, clock)
    onset, end = p.scenario.onset, p.scenario.end
    if p.mod is not None:
        onset, end = p.mod.ground_truth(plan, p.scenario, motion)
    return CycleResult(spec.sample, spec.category, spec.setting, time, plan.action[start::substeps][:m], signals, onset, end)


#: Time-stamp jitter of the recorder (s): a cumulative part and a part around the grid. The
#: fixture's steps have a std of 1.5-1.8e-5 s and a lag-1 autocorrelation of -0.19 to -0.31.
STAMP_WALK_S, STAMP_GRID_S = 1.0e-5, 0.8e-5


def first_stamp(substeps: int, rng: np.random.Generator) -> float:
    """Time (s) of a recording's first row after its trigger: 0, or a random phase of the
    recorder's period (``FIRST_STAMP_ZERO_P``)."""
    period = OUTPUT_PERIOD_100HZ * substeps / SUBSTEPS
    return 0.0 if rng.random() < FIRST_STAMP_ZERO_P else float(rng.uniform(0.0, period))


def recorder_time(m: int, substeps: int, first: float, rng: np.random.Generator) -> np.ndarray:
    """(m,) time stamps of a recording of ``m`` rows at the rate given by ``substeps`` whose
    first row is at ``first`` s (the rows sample the simulation at those instants)."""
    period = OUTPUT_PERIOD_100HZ * substeps / SUBSTEPS
    scale = np.sqrt(substeps / SUBSTEPS)
    walk = np.r_[0.0, np.cumsum(rng.normal(0.0, STAMP_WALK_S * scale, m - 1))]
    grid = np.r_[0.0, rng.normal(0.0, STAMP_GRID_S * scale, m - 1)]
    return first + np.arange(m) * period + walk + grid


def simulate_cycles(specs: list[CycleSpec], *, anomaly: bool = True) -> list[CycleResult]:
    """Simulate cycles in one lock-step batch. ``anomaly=False`` drops every anomaly but keeps
    each cycle's draw (can position, noise): the normal twin of an anomalous cycle."""
    if not specs:
        return []
    prepared = [_prepare(spec, anomaly) for spec in specs]
    arms = _workspace().arms(len(prepared))
    motions = simulate_batch(arms, [p.plan for p in prepared], [p.scenario for p in prepared], [p.ff for p in prepared])
    return [_finish(p, arms[i], motions[i]) for i, p in enumerate(prepared)]


def simulate_cycle(spec: CycleSpec, *, anomaly: bool = True) -> CycleResult:
    """Simulate one cycle (a batch of one)."""
    return simulate_cycles([spec], anomaly=anomaly)[0]
