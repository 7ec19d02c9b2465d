"""The arm: a UR5 rigid-body model (pinocchio) plus the drive parameters of each axis.

The link masses, centres of mass and inertias are the published UR5 values shipped with
``example-robot-data``. The drive side (gears, rotor inertia, friction, gear stiffness, motor
constants) is a UR5-class set chosen so that torques, currents and voltages fall in the ranges of
the real voraus-AD recordings (see docs/simulator.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pinocchio as pin

N_AXES = 6
GRAVITY = 9.81

#: Tool (vacuum gripper) mass in kg and its centre of mass along the flange z axis (m).
GRIPPER_MASS = 0.35
GRIPPER_COM = 0.045
#: Distance from the flange to the suction cup (the TCP) along the flange z axis (m).
TCP_OFFSET = 0.10
#: The can: nominal mass (kg), radius and height (m). Its centre hangs below the TCP.
CAN_MASS = 0.241
CAN_RADIUS = 0.033
CAN_HEIGHT = 0.115


@dataclass(frozen=True)
class Drive:
    """Per-axis drive parameters, all referred to the joint (output) side.

    Attributes (each (6,)):
        armature: reflected rotor inertia gear^2 * J_rotor, kg m^2.
        coulomb: Coulomb friction torque, Nm (smoothed by tanh(v / eps)).
        viscous: viscous friction, Nm s/rad.
        stiffness: gear stiffness, Nm/rad (joint position = motor position - tau / k).
        k_torque: torque per torque-forming current, Nm/A.
        k_emf: back-EMF per joint velocity, V s/rad.
        resistance: winding resistance, Ohm. inductance: H (joint-side equivalent).
        mode_hz / mode_zeta: frequency (gear stiffness against the axis' effective inertia) and
            damping of the lightly damped elastic mode seen by the torque sensors.
        mode_share: the share of that mode's oscillation in the transmitted torque (1: all of it;
            below 1 where the mode is the arm's, in which each joint takes part only partly).
        kp / kd / ki: joint PID gains, Nm/rad, Nm s/rad and Nm/(rad s). The integral part
            (corner at 1.5 Hz) brings a standing joint onto its target whatever the payload, as
            the real joints do (the fixture's joint positions at rest equal the targets to an
            encoder step).
    """

    armature: np.ndarray
    coulomb: np.ndarray
    viscous: np.ndarray
    stiffness: np.ndarray
    k_torque: np.ndarray
    k_emf: np.ndarray
    resistance: np.ndarray
    inductance: np.ndarray
    mode_hz: np.ndarray
    mode_zeta: np.ndarray
    mode_share: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    friction_eps: float = 0.05


def _a(*values: float) -> np.ndarray:
    out = np.array(values, dtype=np.float64)
    out.flags.writeable = False
    return out


def default_drive() -> Drive:
    """The drive parameter set used by the simulator."""
    armature = _a(0.45, 0.45, 0.22, 0.06, 0.06, 0.05)
    # effective inertia per axis (typical link inertia + armature) sets a ~9 Hz position loop
    j_eff = _a(3.2, 3.8, 1.0, 0.25, 0.2, 0.07)
    w = 2 * np.pi * 9.0
    return Drive(
        armature=armature,
        coulomb=_a(5.0, 5.5, 3.5, 1.2, 1.1, 0.9),
        viscous=_a(6.0, 6.5, 4.0, 1.5, 1.4, 1.1),
        stiffness=_a(4.5e4, 4.5e4, 3.5e4, 1.2e4, 1.2e4, 1.0e4),
        k_torque=_a(15.5, 15.5, 12.0, 9.4, 9.4, 8.5),
        k_emf=_a(8.5, 8.5, 6.6, 5.2, 5.2, 4.7),
        resistance=_a(0.9, 0.9, 1.1, 1.6, 1.6, 1.8),
        inductance=_a(2.0e-3, 2.0e-3, 2.4e-3, 3.0e-3, 3.0e-3, 3.2e-3),
        # Axes 1, 5, 6: gear stiffness against the effective inertia, sqrt(k / J) / 2 pi = 19, 39,
        # 60 Hz. Axes 2-4: the arm's first structural mode, which the fixture's torque sensors
        # show ringing after the scan move's jerk in all three normal cycles, in both sensors a and
        # b: a damped sine fitted to rows 58-98 (trend removed) gives 8.6-8.9 Hz on axis 2, 9.1-10.2
        # on axis 3 (one fit of six at 6.4) and 9.5-10.2 on axis 4, with damping 0-0.025 in most
        # fits; the fits' medians 8.8 / 9.6 / 9.95 Hz, damping 0.02 (versions 1-5 had
        # 17, 30 and 35 Hz at damping 0.10-0.15 there).
        mode_hz=_a(*np.where(
            [False, True, True, True, False, False], [0.0, 8.8, 9.6, 9.95, 0.0, 0.0],
            np.sqrt(np.array([4.5e4, 4.5e4, 3.5e4, 1.2e4, 1.2e4, 1.0e4]) / j_eff) / (2 * np.pi))),
        mode_zeta=_a(0.12, 0.02, 0.02, 0.02, 0.15, 0.15),
        # The ringing's amplitude in those fits is 0.67-0.81 Nm on axis 2, 0.42-0.91 on axis 3 and
        # 0.09-0.14 on axis 4; the whole mode on the simulated link torque rings at 1.25-2.55,
        # 1.1-1.7 and 0.43-0.84 Nm (six training normals of the development set, seed 1, the same
        # fit): each joint takes that share of the arm's mode (the ratios of the medians).
        mode_share=_a(1.0, 0.43, 0.46, 0.2, 1.0, 1.0),
        kp=_a(*(j_eff * w * w)),
        kd=_a(*(j_eff * 2 * 0.8 * w)),
        ki=_a(*(j_eff * w * w * 2 * np.pi * 1.5)),
    )


@dataclass
class Arm:
    """A pinocchio model of the arm with the gripper mounted, and its drive parameters.

    ``model`` is private to this object (each simulated cycle may change payloads on it);
    ``link_inertias`` keeps the unloaded inertias to restore them.
    """

    model: pin.Model
    data: pin.Data
    drive: Drive
    flange_frame: int
    tcp_frame: int
    link_inertias: list[pin.Inertia] = field(default_factory=list)
    _can_cache: dict[float, pin.Inertia] = field(default_factory=dict, repr=False)

    def copy(self) -> Arm:
        model = self.model.copy()
        return Arm(model, model.createData(), self.drive, self.flange_frame, self.tcp_frame, list(self.link_inertias))

    def reset_payloads(self) -> None:
        """Restore the unloaded link inertias and gravity."""
        for j, inertia in enumerate(self.link_inertias):
            self.model.inertias[j] = inertia.copy()
        self.model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY]), np.zeros(3))
        self.set_can(0.0)

    def flange_point(self, z: float) -> np.ndarray:
        """A point on the tool axis, ``z`` m from the flange, in the joint-6 frame: (3,)."""
        placement = self.model.frames[self.flange_frame].placement
        return placement.act(np.array([0.0, 0.0, z]))

    def add_point_mass(self, joint: int, mass: float, point: np.ndarray) -> None:
        """Attach a point mass (kg) at ``point`` (3,) in the frame of ``joint`` (1..6)."""
        self.model.inertias[joint] = self.model.inertias[joint] + pin.Inertia(mass, np.asarray(point, float), np.eye(3) * 1e-7)

    def can_inertia(self, mass: float) -> pin.Inertia:
        """Inertia of a can of ``mass`` kg held at the suction cup, in the joint-6 frame."""
        key = round(float(mass), 9)
        if key not in self._can_cache:
            self._can_cache[key] = self._can_inertia(key)
        return self._can_cache[key].copy()

    def _can_inertia(self, mass: float) -> pin.Inertia:
        com = self.flange_point(TCP_OFFSET + CAN_HEIGHT / 2)
        r, h = CAN_RADIUS, CAN_HEIGHT
        ixx = mass * (3 * r * r + h * h) / 12
        rot = self.model.frames[self.flange_frame].placement.rotation
        inertia = rot @ np.diag([ixx, ixx, mass * r * r / 2]) @ rot.T
        return pin.Inertia(mass, com, inertia)

    def set_can(self, mass: float) -> None:
        """Set the payload at the tool to a can of ``mass`` kg (0 = nothing held)."""
        base = self.link_inertias[N_AXES] + self.gripper
        self.model.inertias[N_AXES] = base + self.can_inertia(mass) if mass > 0 else base

    @property
    def gripper(self) -> pin.Inertia:
        """Inertia of the vacuum gripper in the joint-6 frame."""
        com = self.flange_point(GRIPPER_COM)
        return pin.Inertia(GRIPPER_MASS, com, np.eye(3) * GRIPPER_MASS * 0.04**2 / 2)

    def tcp(self, q: np.ndarray) -> pin.SE3:
        """Pose of the TCP (suction cup) for joint angles ``q``: (6,)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tcp_frame].copy()


@lru_cache(maxsize=1)
def _base_model() -> tuple[pin.Model, int]:
    import example_robot_data as erd

    model = erd.load("ur5").model
    return model, model.getFrameId("tool0")


def load_arm(drive: Drive | None = None) -> Arm:
    """A fresh UR5 arm with gripper, rotor inertia and a TCP frame 0.10 m below the flange."""
    base, flange = _base_model()
    model = base.copy()
    drive = drive or default_drive()
    model.armature = np.array(drive.armature, dtype=np.float64)
    parent = model.frames[flange].parentJoint
    tcp_place = model.frames[flange].placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, TCP_OFFSET]))
    tcp = model.addFrame(pin.Frame("tcp", parent, flange, tcp_place, pin.FrameType.OP_FRAME))
    link_inertias = [model.inertias[j].copy() for j in range(model.njoints)]
    arm = Arm(model, model.createData(), drive, flange, tcp, link_inertias)
    arm.reset_payloads()
    return arm
