"""The gripper's rotational inertia that the fixture's computed_inertia_5 and _6 show.

The controller logs the diagonal of its model's mass matrix (``computed_inertia_i``, joint side).
In a UR-type wrist, M_66 is the inertia of the last link and the tool about axis 6, a constant,
and M_55 depends on axis 6's angle alone: the last body turns about axis 6, which is
perpendicular to axis 5, so M_55 = A + C cos(2 q6) + S sin(2 q6), where (C, S) are half the
difference of that body's principal inertias across the flange axis. The fixture's three normal
cycles fit that law to its float32 resolution (the scan move turns axis 6 by 0.32 rad). This
prints the fixture's A, C, S and M_66, the simulator's arm's (``simulate.arm``) along the same
targets, and the gripper inertia about its centre of mass, in the flange frame, with which the
arm has the fixture's (C, S) and M_66: Izz from M_66, the in-plane difference from (C, S), and
Ixx + Iyy = Izz (the limit of a flat body, the least in-plane inertia that Izz allows, which
leaves A and the other axes' inertias least changed)::

    python benchmarks/gripper_inertia_fit.py
"""

from __future__ import annotations

import sys

import _fixture
import numpy as np
import pinocchio as pin

from vorausad import schema
from vorausad.benchmark.realism import read_windows
from vorausad.simulate import arm as arm_module
from vorausad.simulate.sensors import LOGGED_START_POSE
from vorausad.simulate.trajectory import JOINT_SIGNS, start_pose


def harmonic(q6: np.ndarray, m55: np.ndarray) -> tuple[np.ndarray, float]:
    """(A, C, S) of m55 = A + C cos 2 q6 + S sin 2 q6, least squares, and the residual std."""
    design = np.stack([np.ones_like(q6), np.cos(2 * q6), np.sin(2 * q6)], 1)
    coef, *_ = np.linalg.lstsq(design, m55, rcond=None)
    return coef, float(np.std(m55 - design @ coef))


def diagonal(arm: arm_module.Arm, q: np.ndarray, gripper_inertia: np.ndarray) -> np.ndarray:
    """(N, 6) mass-matrix diagonal less the rotor inertia for model angles q (N, 6), with the
    gripper's inertia about its centre of mass ``gripper_inertia`` (3, 3) in the flange frame."""
    model, data = arm.model, arm.data
    model.inertias[6] = arm.link_inertias[6] + arm_module.gripper_inertia(model.frames[arm.flange_frame].placement, gripper_inertia)
    out = np.array([np.diag(pin.crba(model, data, row)) for row in q]) - model.armature
    arm.reset_payloads()
    return out


def main() -> int:
    if not _fixture.FIXTURE.is_file():
        print(f"error: file not found: {_fixture.FIXTURE}", file=sys.stderr)
        return 2
    windows = np.concatenate(list(read_windows(_fixture.FIXTURE).values()))[:3]
    logged = windows[:, :, [schema.MACHINE_SIGNALS.index(f"target_position_{a}") for a in range(1, 7)]].reshape(-1, 6)
    inertia = windows[:, :, [schema.MACHINE_SIGNALS.index(f"computed_inertia_{a}") for a in (5, 6)]].reshape(-1, 2)
    q6 = logged[:, 5]
    (a, c, s), resid = harmonic(q6, inertia[:, 0])
    m66 = float(inertia[:, 1].mean())
    print(f"fixture: {len(q6)} rows, q6 {q6.min():.3f} ... {q6.max():.3f} rad")
    print(f"  M55 = {a:.6f} + {c:+.3e} cos 2q6 + {s:+.3e} sin 2q6 (residual {resid:.1e}); M66 {m66:.6f} (std {inertia[:, 1].std():.1e})")

    q = JOINT_SIGNS * (logged - LOGGED_START_POSE) + start_pose()  # the model's convention
    arm = arm_module.load_arm()
    current = arm_module.GRIPPER_INERTIA

    def law(tensor: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """M55's harmonic (A, C, S), the mean M66 and the mean diagonal (6,) with ``tensor``."""
        diag = diagonal(arm, q, tensor)
        coef, _ = harmonic(q6, diag[:, 4])
        return coef, float(diag[:, 5].mean()), diag.mean(0)

    (a0, c0, s0), m66_0, current_diag = law(current)
    print(f"simulator ({'flange-frame gripper inertia ' + np.array2string(np.diag(current), precision=6)}):")
    print(f"  M55 = {a0:.6f} + {c0:+.3e} cos 2q6 + {s0:+.3e} sin 2q6; M66 {m66_0:.6f}")
    # M is linear in the tensor: the responses, around a flat reference body, to a change of Izz
    # (a flat body: Ixx + Iyy change with it), of the in-plane difference Ixx - Iyy, and of Ixy
    ref, h = np.diag([1e-3, 1e-3, 2e-3]), 2e-4
    basis = {"izz": np.diag([0.5, 0.5, 1.0]), "diff": np.diag([0.5, -0.5, 0.0]), "ixy": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])}
    (_, c_ref, s_ref), m66_ref, _ = law(ref)
    unit = {}
    for key, tensor in basis.items():
        (_, ck, sk), mk, _ = law(ref + h * tensor)
        unit[key] = (np.array([ck - c_ref, sk - s_ref]) / h, (mk - m66_ref) / h)
    d_izz = (m66 - m66_ref) / unit["izz"][1]
    target = np.array([c - c_ref, s - s_ref]) - unit["izz"][0] * d_izz
    diff, ixy = np.linalg.solve(np.stack([unit["diff"][0], unit["ixy"][0]], 1), target)
    fitted = ref + basis["izz"] * d_izz + basis["diff"] * diff + basis["ixy"] * ixy
    eig = np.linalg.eigvalsh(fitted)
    (a1, c1, s1), m66_1, fitted_diag = law(fitted)
    print(f"fitted gripper inertia about its centre of mass (flange frame, kg m^2): Ixx {fitted[0, 0]:.4e} Iyy {fitted[1, 1]:.4e} Ixy {fitted[0, 1]:+.4e} Izz {fitted[2, 2]:.4e} (principal {np.array2string(eig, precision=6)})")
    print(f"  with it: M55 = {a1:.6f} + {c1:+.3e} cos 2q6 + {s1:+.3e} sin 2q6; M66 {m66_1:.6f}")
    real_diag = windows[:, :, [schema.MACHINE_SIGNALS.index(f"computed_inertia_{a}") for a in range(1, 7)]].reshape(-1, 6).mean(0)
    print("mean mass-matrix diagonal over the rows, axes 1-6 (kg m^2):")
    for name, values in (("fixture", real_diag), ("simulator", current_diag), ("with the fit", fitted_diag)):
        print(f"  {name:13s}" + " ".join(f"{v:9.6f}" for v in values))
    return 0 if eig.min() >= -1e-12 else 1


if __name__ == "__main__":
    raise SystemExit(main())
