"""Physics-based simulator of the voraus-AD pick-and-place cell (the toolkit's default data).

A UR10 rigid-body model (pinocchio) with rotor inertia, joint friction, gear elasticity, torque
sensors and a motor electrical model runs the paper's pick-and-place cycle at 500 Hz under a
feed-forward + PD controller; the 12 anomaly types are induced by their physical mechanisms.
See docs/simulator.md.
"""

from vorausad.simulate.dataset import (
    SIMULATOR_VERSION,
    cache_dir,
    cycle_counts,
    default_dataset,
    default_path,
    plan_cycles,
    simulate_dataset,
)
from vorausad.simulate.writer import EVENTS_KEY, arrow_schema, read_events

__all__ = [
    "SIMULATOR_VERSION",
    "EVENTS_KEY",
    "arrow_schema",
    "cache_dir",
    "cycle_counts",
    "default_dataset",
    "default_path",
    "plan_cycles",
    "read_events",
    "simulate_dataset",
]
