"""One recorded cycle: draw the normal variance, apply the anomaly, simulate, and measure."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from vorausad.schema import NORMAL_CATEGORY
from vorausad.simulate.arm import Arm, load_arm
from vorausad.simulate.dynamics import Feedforward, Motion, Scenario, feedforward, simulate_batch
from vorausad.simulate.sensors import machine_signals
from vorausad.simulate.trajectory import DT, OUTPUT_PERIOD_100HZ, SUBSTEPS, Plan, Planner, grasp_yaw

if TYPE_CHECKING:
    from vorausad.simulate.anomalies import Modification

#: Sample rates the simulator writes, with the number of simulation steps per output row.
SUBSTEPS_FOR_HZ = {100: SUBSTEPS, 500: 1}


@dataclass(frozen=True)
class CycleSpec:
    """What to simulate: ids of the cycle and its independent random stream."""

    sample: int
    category: int
    setting: int
    seed: np.random.SeedSequence
    hz: int = 100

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


@dataclass
class Draw:
    """The normal (continuous) variance of one cycle."""

    can_xy: np.ndarray
    yaw: float
    detect_extra: float
    friction_scale: np.ndarray
    end_extra: float = 0.0


def _children(seed: np.random.SeedSequence, k: int) -> list[np.random.SeedSequence]:
    """``k`` child sequences of ``seed`` without mutating it (spawn() would)."""
    return [np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (j,)) for j in range(k)]


def draw_normal(planner: Planner, rng: np.random.Generator) -> Draw:
    """Random can position and grasp yaw, detection time, the cycle's friction level, and the
    latency with which the recording stops after the last move."""
    xy, yaw = planner.random_can(rng)
    return Draw(xy, yaw, float(rng.uniform(0.3, 0.95)), 1.0 + rng.normal(0, 0.02, 6), float(rng.uniform(0.0, 0.8)))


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
    s_draw, s_anom, s_noise, s_time = _children(spec.seed, 4)
    draw = draw_normal(planner, np.random.default_rng(s_draw))
    scenario = Scenario(friction_scale=draw.friction_scale)
    mod = None
    can_xy, detect = draw.can_xy, draw.detect_extra
    if anomaly and spec.anomaly:
        from vorausad.simulate.anomalies import apply_anomaly

        mod = apply_anomaly(spec.category, spec.setting, arm, planner, draw, scenario, np.random.default_rng(s_anom))
        can_xy, detect = mod.can_xy, detect + mod.detect_delay
    yaw = draw.yaw if mod is None else grasp_yaw(can_xy)
    plan = planner.plan(can_xy, yaw, detect_extra=detect, end_extra=draw.end_extra)
    if mod is not None:
        mod.finish(arm, plan, scenario)
    substeps = SUBSTEPS_FOR_HZ[spec.hz]
    grip_step = int(round(plan.events["grip"] / DT))
    release_step = int(round(plan.events["release"] / DT))
    ff = feedforward(arm, plan, grip_step, release_step, substeps)
    return _Prepared(spec, plan, scenario, ff, mod, s_noise, s_time)


def _finish(p: _Prepared, arm: Arm, motion: Motion) -> CycleResult:
    spec, plan = p.spec, p.plan
    substeps = SUBSTEPS_FOR_HZ[spec.hz]
    signals = machine_signals(arm, plan, motion, p.ff, p.scenario, np.random.default_rng(p.noise_seed), substeps)
    m = len(signals["robot_voltage"])
    period = OUTPUT_PERIOD_100HZ * substeps / SUBSTEPS
    jitter = np.random.default_rng(p.time_seed).normal(0, 6e-6 * substeps / SUBSTEPS, m - 1)
    time = np.arange(m) * period + np.r_[0.0, jitter]
    onset, end = p.scenario.onset, p.scenario.end
    if p.mod is not None:
        onset, end = p.mod.ground_truth(plan, p.scenario, motion)
    return CycleResult(spec.sample, spec.category, spec.setting, time, plan.action[::substeps][:m], signals, onset, end)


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
