"""Which published arm model can produce the fixture's own model values at its start pose?

The fixture's controller writes its rigid-body model's values: at rest (the first 0.45 s, the
start pose) ``computed_torque`` is the gravity torque and ``computed_inertia`` the diagonal of
the mass matrix (joint side). The joint-angle convention of the Yu-Cobot is unknown, so for each
``example-robot-data`` arm the script searches the pose (any joint angles, ``--starts`` random
starts of a least-squares fit) whose gravity torques and mass-matrix diagonal come closest to
the real twelve numbers, with the simulator's gripper (0.35 kg) at the flange, and prints the
best pose's values and the fit's cost (half the sum of squared residuals in units of 5 Nm and
0.5 kg m^2). It says whether a model can be posed to match, not which pose the cell uses.

``--motion``: also fit the joint convention (q_model = sign * q_real + offset, ``--signs``, or
all 32 sign patterns with ``--search-signs``: slow) so that the model's inverse dynamics of the
fixture's own target trajectory (rest and the scan move's first 0.45 s) reproduces its
computed_torque on axes 1-4 and computed_inertia on axes 1-3, and print both along the move.

``--wrist``: the masses of the simulator's arm (``simulate.arm.YU_COBOT_MASSES``). The UR10's
wrist carries 0.6 Nm of gravity torque on axis 4 at the simulator's start pose, the fixture's
6.1. With the start pose fixed (axes 1-3 from the convention fit, the tool pointing down), fit a
point mass on link 5 (mass and point in the joint-5 frame) and the mass and centre-of-mass lever
factors of the upper arm and forearm to the fixture's gravity torques of axes 2-5 (units of 1
Nm) and its mass-matrix diagonal (units of 0.2 kg m^2 on axes 1-3, 0.02 on axes 4-6; rotor
inertia excluded), 60 random starts within the bounds printed; then print the fitted arm's link
inertias over six normal cycles (``simulate.arm.LINK_INERTIA``, the position loops' gains).

    python benchmarks/arm_model_fit.py [--arms ur5,ur10] [--starts 300] [--motion [--signs +,-,-,-,+,+ | --search-signs]]
    python benchmarks/arm_model_fit.py --wrist
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from vorausad import schema
from vorausad.benchmark.realism import read_windows
from vorausad.simulate.arm import GRIPPER_MASS, UR10_MASSES, LinkMasses, gripper_inertia, load_arm
from vorausad.simulate.trajectory import JOINT_SIGNS, SCAN_RATIOS, SCAN_TURN, Planner, start_pose

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"
REST_ROWS = 45  # the arm stands for the first 0.52 s of every fixture cycle
#: A scan turn of axis 1 of the simulator's size in the fixture's direction (positive), along
#: the fixture's joint ratios (real convention, ``SCAN_RATIOS``).
SCAN_TURN_FIXTURE = abs(SCAN_TURN)


def real_model_values(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Median over the fixture's normal cycles' rest rows of computed_torque and computed_inertia: (6,), (6,)."""
    windows = read_windows(path)
    rest = np.concatenate([w[:, :REST_ROWS] for w in windows.values()]).reshape(-1, len(schema.MACHINE_SIGNALS))
    cols = {stem: [schema.MACHINE_SIGNALS.index(f"{stem}_{i}") for i in range(1, 7)] for stem in ("computed_torque", "computed_inertia")}
    return np.median(rest[:, cols["computed_torque"]], 0), np.median(rest[:, cols["computed_inertia"]], 0)


def arm_with_gripper(name: str) -> tuple[pin.Model, pin.Data]:
    """The ``example-robot-data`` arm ``name`` with the simulator's gripper at its flange
    (``GRIPPER_INERTIA`` since version 18; the records in docs/experiments/arm-*-fit.txt were
    made with versions 7-17's round 4 cm disc, 0.00028 kg m^2 on every axis)."""
    import example_robot_data as erd

    model = erd.load(name).model
    last = model.njoints - 1
    model.inertias[last] = model.inertias[last] + gripper_inertia(model.frames[model.getFrameId("tool0")].placement)
    return model, model.createData()


def fit_arm(name: str, gravity: np.ndarray, inertia: np.ndarray, starts: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """(cost, pose, gravity torques, mass-matrix diagonal, link masses) of the best pose of arm ``name``."""
    model, data = arm_with_gripper(name)

    def residual(q: np.ndarray) -> np.ndarray:
        g = pin.computeGeneralizedGravity(model, data, q)
        m = np.diag(pin.crba(model, data, q))
        return np.r_[(np.abs(g) - np.abs(gravity)) / 5.0, (m - inertia) / 0.5]  # signs follow the unknown convention

    rng = np.random.default_rng(0)
    best = min((least_squares(residual, rng.uniform(-np.pi, np.pi, model.nq)) for _ in range(starts)), key=lambda r: r.cost)
    q = (best.x + np.pi) % (2 * np.pi) - np.pi
    return float(best.cost), q, pin.computeGeneralizedGravity(model, data, q), np.diag(pin.crba(model, data, q)), [model.inertias[j].mass for j in range(1, model.njoints)]


def fit_convention(name: str, path: Path, signs: list[np.ndarray], starts: int = 8) -> None:
    """Fit the joint offsets (and pick the best of ``signs``) of arm ``name`` to the fixture's
    model values along its first cycle's first second; print the fit and both torques."""
    model, data = arm_with_gripper(name)
    windows = np.concatenate(list(read_windows(path).values()))
    cols = {st: [schema.MACHINE_SIGNALS.index(f"{st}_{i}") for i in range(1, 7)] for st in ("target_position", "target_velocity", "target_acceleration", "computed_torque", "computed_inertia")}
    q, qd, qdd, tau, inertia = (windows[:, :, cols[st]] for st in cols)
    rows = np.r_[0, 20, np.arange(56, 99, 3)]

    def model_values(sign: np.ndarray, offset: np.ndarray, c: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        qq = sign * q[c, k] + offset
        return sign * pin.rnea(model, data, qq, sign * qd[c, k], sign * qdd[c, k]), np.diag(pin.crba(model, data, qq))

    def residual(offset: np.ndarray, sign: np.ndarray) -> np.ndarray:
        out = []
        for k in rows:
            t, m = model_values(sign, offset, 0, k)
            out.append(np.r_[(t - tau[0, k])[:4] / 2.0, (m - inertia[0, k])[:3] / 0.3])
        return np.concatenate(out)

    rng = np.random.default_rng(2)
    fits = []
    for sign in signs:
        for _ in range(starts):
            r = least_squares(residual, np.r_[0.0, rng.uniform(-np.pi, np.pi, 5)], args=(sign,), max_nfev=300)
            fits.append((float(r.cost), sign, r.x))
    cost, sign, offset = min(fits, key=lambda f: f[0])
    print(f"{name} along the move: signs {sign.astype(int)}, offsets {(offset + np.pi) % (2 * np.pi) - np.pi} rad, cost {cost:.1f}")
    flange = model.getFrameId("tool0")
    for label, q_real in (("start pose", q[0, 0]), (f"after a scan turn of {SCAN_TURN_FIXTURE:+.2f} rad", q[0, 0] + SCAN_TURN_FIXTURE * SCAN_RATIOS)):
        qq = sign * q_real + offset
        pin.framesForwardKinematics(model, data, qq)
        pose = data.oMf[flange]
        print(f"  {label}: q_{name} {(qq + np.pi) % (2 * np.pi) - np.pi} rad, flange at {pose.translation} m, its z axis {pose.rotation[:, 2]}")
    shown = np.arange(56, 99, 6)
    for c in range(len(windows)):
        values = [model_values(sign, offset, c, k) for k in shown]
        for a in range(4):
            print(f"  cycle {c} axis {a + 1} computed_torque real {tau[c, shown, a]} model {np.array([v[0][a] for v in values])}")
        print(f"  cycle {c} axis 1 computed_inertia real {inertia[c, shown, 0]} model {np.array([v[1][0] for v in values])}")


#: Bounds of the wrist fit: link-5 mass (kg), its point (m, joint-5 frame), then the (mass, lever)
#: factors of the upper arm and of the forearm.
WRIST_LOW = np.array([0.0, -0.3, -0.3, -0.3, 0.3, 0.5, 0.3, 0.5])
WRIST_HIGH = np.array([5.0, 0.3, 0.3, 0.3, 1.5, 1.5, 1.5, 1.5])


def masses_of(p: np.ndarray) -> LinkMasses:
    """The ``LinkMasses`` of the wrist fit's parameter vector ``p``: (8,)."""
    m, x, y, z, s2, c2, s3, c3 = (float(v) for v in p)
    return LinkMasses(upper_arm=(s2, c2), forearm=(s3, c3), wrist_mass=m, wrist_point=(x, y, z))


def rest_values(masses: LinkMasses) -> tuple[np.ndarray, np.ndarray]:
    """Gravity torques (real convention's signs) and mass-matrix diagonal without rotor inertia
    of the simulator's arm with ``masses`` at the start pose: (6,), (6,)."""
    arm = load_arm(masses=masses)
    q = start_pose()
    g = pin.computeGeneralizedGravity(arm.model, arm.data, q)
    return JOINT_SIGNS * g, np.diag(pin.crba(arm.model, arm.data, q)) - arm.model.armature


def fit_wrist(gravity: np.ndarray, inertia: np.ndarray, starts: int = 60) -> tuple[float, np.ndarray]:
    """(cost, parameters) of the wrist fit (module docstring) to the fixture's rest values."""

    def residual(p: np.ndarray) -> np.ndarray:
        g, m = rest_values(masses_of(p))
        return np.r_[g[1:5] - gravity[1:5], (m - inertia) / np.array([0.2, 0.2, 0.2, 0.02, 0.02, 0.02])]

    rng = np.random.default_rng(0)
    best = min((least_squares(residual, rng.uniform(WRIST_LOW, WRIST_HIGH), bounds=(WRIST_LOW, WRIST_HIGH)) for _ in range(starts)), key=lambda r: r.cost)
    return float(best.cost), best.x


def link_inertia_medians(masses: LinkMasses, cycles: int = 6) -> np.ndarray:
    """Median over ``cycles`` planned normal cycles' targets, every 0.1 s, of the mass-matrix
    diagonal without rotor inertia (gripper mounted, nothing held): (6,)."""
    arm = load_arm(masses=masses)
    planner = Planner(arm)
    rng = np.random.default_rng(0)
    diag = []
    for _ in range(cycles):
        plan = planner.plan(*planner.random_can(rng))
        for q in plan.q[::10]:
            diag.append(np.diag(pin.crba(arm.model, arm.data, q)) - arm.model.armature)
    return np.median(np.array(diag), 0)


def wrist_report(gravity: np.ndarray, inertia: np.ndarray) -> None:
    """Print the wrist fit, the fitted arm's rest values against the fixture's and UR10's, and
    its link inertias."""
    print(f"wrist fit bounds: low {WRIST_LOW}, high {WRIST_HIGH} (link-5 mass kg, point m, upper arm mass / lever, forearm mass / lever)")
    cost, p = fit_wrist(gravity, inertia)
    masses = masses_of(p)
    print(f"fit: cost {cost:.3f}, parameters {np.round(p, 3)}")
    print(f"  {masses}")
    for label, m in (("UR10", UR10_MASSES), ("fitted", masses)):
        g, diag = rest_values(m)
        arm = load_arm(masses=m)
        total = sum(arm.model.inertias[j].mass for j in range(1, arm.model.njoints))
        print(f"  {label}: gravity torque {g} Nm, mass-matrix diagonal {diag} kg m^2, link masses {np.round([arm.model.inertias[j].mass for j in range(1, 7)], 2)} kg ({total:.1f} in all, gripper included)")
    print(f"  fitted arm's link inertias, median over six normal cycles: {link_inertia_medians(masses)} kg m^2")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", default="ur5,ur10")
    parser.add_argument("--starts", type=int, default=300)
    parser.add_argument("--fixture", type=Path, default=FIXTURE)
    parser.add_argument("--motion", action="store_true", help="also fit the joint convention along the scan move")
    parser.add_argument("--signs", default="+,-,-,-,+,+", help="joint signs of the convention (--motion)")
    parser.add_argument("--search-signs", action="store_true", help="try all 32 sign patterns (axis 1 +; slow)")
    parser.add_argument("--wrist", action="store_true", help="fit the simulator's arm masses at its start pose (and nothing else)")
    args = parser.parse_args()
    if not args.fixture.is_file():
        print(f"error: fixture not found: {args.fixture}", file=sys.stderr)
        return 2
    if len(args.signs.split(",")) != 6 or any(c.strip() not in "+-" or not c.strip() for c in args.signs.split(",")):
        print(f"error: --signs needs six of + or -, comma-separated: {args.signs!r}", file=sys.stderr)
        return 2
    gravity, inertia = real_model_values(args.fixture)
    np.set_printoptions(precision=3, suppress=True)
    print(f"fixture at rest: gravity torque {gravity} Nm, mass-matrix diagonal {inertia} kg m^2")
    if args.wrist:
        wrist_report(gravity, inertia)
        return 0
    for name in args.arms.split(","):
        cost, q, g, m, masses = fit_arm(name.strip(), gravity, inertia, args.starts)
        print(f"{name}: link masses {np.round(masses, 2)} kg (+ gripper {GRIPPER_MASS} kg)")
        print(f"  best pose {q} rad, cost {cost:.3f}")
        print(f"  gravity torque {g} Nm, mass-matrix diagonal {m} kg m^2")
        if args.motion:
            if args.search_signs:
                signs = [np.r_[1.0, np.array(p, float)] for p in itertools.product((1, -1), repeat=5)]
            else:
                signs = [np.array([1.0 if c.strip() == "+" else -1.0 for c in args.signs.split(",")])]
            fit_convention(name.strip(), args.fixture, signs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
