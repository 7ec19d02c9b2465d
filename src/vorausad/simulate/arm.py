"""The arm: a UR10 rigid-body model (pinocchio) plus the drive parameters of each axis.

The kinematics and the base, shoulder and wrist links are the published UR10 values shipped with
``example-robot-data``. Why a UR10 (versions 1-6 had a UR5): the real controller logs its own
rigid-body model's values (``computed_torque``: gravity 0 / 36.95 / -37.71 Nm on axes 1-3 at
rest; ``computed_inertia``: 2.25 / 4.00 / 2.57 kg m^2), and of the arms of
``example-robot-data`` only the UR10 reproduces them, at rest and along the fixture's first move
(``benchmarks/arm_model_fit.py``, docs/experiments/arm-model-fit.txt; a UR5 carries about half
of those torques in any pose). Its wrist does not: the fixture's axis 4 holds 6.1 Nm of gravity
torque at rest and has 0.165 kg m^2 of inertia, a UR10 with the gripper 0.6 Nm and 0.025 kg m^2.
The Yu-Cobot's wrist (its integrated camera, the vacuum generator) is heavier, so the upper
arm's and forearm's masses and a wrist body are fitted to the fixture's model values at the
start pose (``YU_COBOT_MASSES``; ``benchmarks/arm_model_fit.py --wrist``). The drive side
(gears, rotor inertia, friction, gear stiffness, motor constants) is read off the fixture where
it shows them (``benchmarks/drive_fit.py``) and elsewhere a set chosen so that torques, currents
and voltages fall in the ranges of the real voraus-AD recordings (see docs/simulator.md).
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
#: The gripper's rotational inertia about its centre of mass, in the flange frame (kg m^2). The
#: fixture's model values say what the controller takes the last link and the tool to be: M_66
#: (computed_inertia_6) 0.002211, constant, and M_55 = 0.068196 - 0.000431 cos(2 q6) to the
#: file's float32 resolution (residual 1.6e-9 over three cycles' first move, q6 -0.84 ... -0.52
#: rad); the in-plane difference of principal inertias that this harmonic needs sits in the
#: tool, the only body of the cell's that is not the published arm's. ``python
#: benchmarks/gripper_inertia_fit.py`` fits Izz to M_66 and the in-plane part to the harmonic,
#: with Ixx + Iyy = Izz (a flat body, the least in-plane inertia that Izz allows): principal
#: 0.00041 / 0.00127 / 0.00168, the radii of gyration of a 0.35 kg plate of about 12 x 21 cm.
#: Versions 1-17 had a 4 cm disc (0.00028 each), M_66 0.0008 and a harmonic of 2e-5.
GRIPPER_INERTIA = np.array([[8.2010e-4, -4.2843e-4, 0.0], [-4.2843e-4, 8.6462e-4, 0.0], [0.0, 0.0, 1.6847e-3]])
#: Height of the robot's base below the conveyor and place-table surfaces (m; the world frame's z = 0
#: is the surfaces). It puts the start pose's suction cup 0.12 m above a placed can's top
#: (``trajectory.PLACE_HEIGHT``), as in versions 1-6, so that the cycle keeps the real file's
#: length (median 1096 rows at 100 Hz, ../shared/data/README.md); the real cell's heights are not
#: published (E).
BASE_BELOW_SURFACE = 0.215
#: Distance from the flange to the suction cup (the TCP) along the flange z axis (m).
TCP_OFFSET = 0.10
#: The can: nominal mass (kg), radius and height (m). Its centre hangs below the TCP.
CAN_MASS = 0.241
CAN_RADIUS = 0.033
CAN_HEIGHT = 0.115


@dataclass(frozen=True)
class LinkMasses:
    """Where the simulated arm's masses differ from the UR10's.

    Attributes:
        upper_arm: (mass factor, centre-of-mass lever factor) of link 2 (its inertia scales with
            the mass).
        forearm: the same for link 3.
        wrist_mass: a point mass (kg) on link 5 (the wrist-2 body, which carries the wrist-3
            motor and, in the Yu-Cobot, the camera) ...
        wrist_point: ... at this point of the joint-5 frame (m), (3,).
    """

    upper_arm: tuple[float, float] = (1.0, 1.0)
    forearm: tuple[float, float] = (1.0, 1.0)
    wrist_mass: float = 0.0
    wrist_point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def apply(self, model: pin.Model) -> None:
        """Change ``model``'s link inertias (joints 2, 3, 5) in place."""
        for joint, (mass, lever) in ((2, self.upper_arm), (3, self.forearm)):
            link = model.inertias[joint]
            model.inertias[joint] = pin.Inertia(link.mass * mass, link.lever * lever, link.inertia * mass)
        if self.wrist_mass > 0:
            model.inertias[5] = model.inertias[5] + pin.Inertia(self.wrist_mass, np.array(self.wrist_point, float), np.eye(3) * 1e-6)


#: The published UR10's masses, unchanged.
UR10_MASSES = LinkMasses()
#: The least-squares fit of the gravity torques of axes 2-5 and the mass-matrix diagonal (joint
#: side, rotor inertia excluded) at the simulator's start pose to the fixture's model values at
#: rest (``python benchmarks/arm_model_fit.py --wrist``, docs/experiments/arm-wrist-fit.txt;
#: gripper mounted). With it: gravity 0 / 36.4 / -37.9 / -4.1 / 0.4 Nm on axes 1-5 (fixture 0 /
#: 36.95 / -37.71 / -6.11 / 0.03; UR10 0 / 35.8 / -35.4 / -0.6 / 0), inertias 2.65 / 4.04 / 2.53 /
#: 0.170 / 0.064 / 0.001 kg m^2 (fixture 2.25 / 4.00 / 2.57 / 0.165 / 0.068 / 0.002; UR10 2.12 /
#: 3.86 / 1.97 / 0.025 / 0.013 / 0.001). Axis 4 stays short of the fixture at this pose (one-off
#: fits with a mass on link 4 too stopped at 4.2 Nm; with axes 2-3 of the pose free, 0.2 rad from
#: the convention fit, at 5.3 Nm, a pose that no longer follows the fixture's first move). Link
#: masses 15.5 kg upper arm (UR10 12.9), 1.63 kg forearm (3.87), 3.30 kg wrist 2 (1.96): 30.7 kg
#: in all with the gripper (UR10 29.1).
YU_COBOT_MASSES = LinkMasses(upper_arm=(1.200, 1.033), forearm=(0.421, 0.513), wrist_mass=1.336, wrist_point=(-0.028, 0.194, 0.267))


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


#: The links' inertia per axis (kg m^2): the median of the arm's mass-matrix diagonal without the
#: rotor inertia (gripper mounted, nothing held) over six normal cycles' targets, sampled every
#: 0.1 s (``benchmarks/arm_model_fit.py --wrist``). The candidate's UR10 values before the wrist
#: fit, 2.65 / 5.34 / 2.22 / 0.085 / 0.073 / 0.051, held the rotor inertia on axes 4-6.
#: Version 18's gripper (``GRIPPER_INERTIA``) moved axes 5 and 6 to 0.065 / 0.002; the gains
#: were kept (axis 6's effective inertia with its rotor changes by 0.2 %).
LINK_INERTIA = (2.74, 5.32, 2.69, 0.170, 0.064, 0.001)


def _a(*values: float) -> np.ndarray:
    out = np.array(values, dtype=np.float64)
    out.flags.writeable = False
    return out


def default_drive() -> Drive:
    """The drive parameter set used by the simulator."""
    # Rotor inertia and friction: where the fixture shows them (``benchmarks/drive_fit.py``,
    # docs/experiments/drive-fit.txt), from it, the rest estimates (E) kept from versions 1-6
    # (armature 0.45 / 0.45 / 0.22 / 0.06 / 0.06 / 0.05 kg m^2, Coulomb 5.0 / 5.5 / 3.5 / 1.2 / 1.1
    # / 0.9 Nm, viscous 6.0 / 6.5 / 4.0 / 1.5 / 1.4 / 1.1 Nm s/rad).
    # - Coulomb: a standing joint holds 0.6-0.8 x its Coulomb friction (``dynamics.standstill_hold``);
    #   the fixture's held torques (motor torque minus the model's torque at rest, three normal
    #   cycles) average 6.74 / 3.95 / 1.83 / 1.66 / 0.65 / 0.96 Nm, i.e. Coulomb = held / 0.7.
    # - Axes 1 and 6, the two that move fast in the fixture's first second: the extra torque of the
    #   scan move (constant acceleration 3.67 / 3.34 rad/s^2) is 20.15 + 8.74 v Nm on axis 1 and
    #   3.38 + 2.73 v on axis 6 (least squares over rows 60-98): viscous 8.7 / 2.7 Nm s/rad, and
    #   the rotor inertia = (intercept - Coulomb) / acceleration: 2.9 kg m^2 on axis 1 and 0.59 on
    #   axis 6. Axes 4 and 5 have axis 6's motor (the fixture's torque over current at rest is
    #   9.2362 Nm/A on all three wrist axes, 14.55 on axes 1 and 2; ``k_torque`` below still has
    #   the older estimates 9.6 / 9.6 / 8.5) and gear, so the same 0.59 (version 14; versions 1-13 had 0.06 / 0.06 / 0.05 (E) on the wrist, because with
    #   0.59 and the loop's gains scaled to it the simulated wrist sensor of development seed 1's
    #   warm sessions read -1.4 Nm for 0.2 s at rest: a stick-slip flaw of ``dynamics``, fixed in
    #   version 14, not the inertia). With 0.05 the simulated wrists overshot their targets' speed
    #   2-fold at the first move's start and their motor velocities had 2-5x the fixture's noise in
    #   motion; with 0.59 they start as smoothly as the fixture's (docs/experiments/simulator-v14-dev.md).
    armature = _a(2.9, 0.45, 0.22, 0.59, 0.59, 0.59)
    # effective inertia per axis (link inertia + armature) sets a ~9 Hz position loop (versions
    # 1-6, UR5: 3.2, 3.8, 1.0, 0.25, 0.2, 0.07)
    link = _a(*LINK_INERTIA)
    j_eff = link + armature
    stiffness = _a(4.5e4, 4.5e4, 3.5e4, 1.2e4, 1.2e4, 1.0e4)
    w = 2 * np.pi * 9.0
    return Drive(
        armature=armature,
        coulomb=_a(9.6, 5.6, 2.6, 2.4, 0.93, 1.4),
        viscous=_a(8.7, 6.5, 4.0, 1.5, 1.4, 2.7),
        stiffness=stiffness,
        # The controller's own torque constants: its motor-torque estimate over its iq, 16.0 /
        # 11.7 / 9.6 Nm/A on axes 2-4 (the medians of the ratio, at which most rows sit; drive_fit.py). Axis 1
        # is the shoulder's drive size and axis 5 the wrist's (their ratios scatter, 13.6-24.4 and
        # 6.3-13.4); axis 6 is an estimate (E). The back-EMF constants keep the ratio k_e / k_t =
        # 0.55 of one motor type (versions 1-6: 15.5 / 15.5 / 12 / 9.4 / 9.4 / 8.5 Nm/A, set
        # against the UR5's torques).
        k_torque=_a(16.0, 16.0, 11.7, 9.6, 9.6, 8.5),
        k_emf=_a(8.8, 8.8, 6.4, 5.3, 5.3, 4.7),
        resistance=_a(0.9, 0.9, 1.1, 1.6, 1.6, 1.8),
        inductance=_a(2.0e-3, 2.0e-3, 2.4e-3, 3.0e-3, 3.0e-3, 3.2e-3),
        # The frequency of the lightly damped mode each torque sensor shows, from the fixture: a
        # damped sine fitted to rows 58-98 of its three normal cycles, both sensors a and b
        # (``benchmarks/torque_ringing.py``), the fits' medians. Axes 2-4 ring with the arm's first
        # structural mode after the scan move's jerk: 8.6-8.9 Hz on axis 2, 9.1-10.2 on axis 3 (one
        # fit of six at 6.4), 9.5-10.2 on axis 4, damping 0-0.025 in most fits; medians 8.8 / 9.6 /
        # 9.95 Hz, damping 0.02 (version 6; versions 1-5 had 17, 30 and 35 Hz at damping 0.10-0.15).
        # Axes 1, 5, 6, the gears' own modes (version 7; searched within 12-30 Hz on axis 1 and
        # 25-49 Hz on axes 5 and 6): axis 1 16.7-17.8 Hz in sensor a and 12.0-12.5 in sensor b
        # (median 14.6; those fits sat at the damping grid's edge, 0.195: on a grid to 0.95 both
        # sensors respond heavily damped, 0.64-0.90, v18 dev log part 6), axis 5 38.6-39.2 in four fits, 42.5 and 46 (median 39.0), axis 6 43-49 in
        # four fits and 29.3 in two (median 44.0). Versions 1-6 computed them as sqrt(k / J_eff):
        # 19, 39, 60 Hz; with version 7's inertias that would give 14, 48 and 50 Hz.
        mode_hz=_a(14.6, 8.8, 9.6, 9.95, 39.0, 44.0),
        # Axes 1, 5 and 6's dampings are version 1's estimates (E); the candidate with the
        # fixture's (0.7 / 0.02 / 0.02) was not merged (the v18 dev log, part 6).
        mode_zeta=_a(0.12, 0.02, 0.02, 0.02, 0.15, 0.15),
        # The ringing's amplitude in those fits is 0.67-0.81 Nm on axis 2 (median 0.80), 0.42-0.91
        # on axis 3 (0.63) and 0.09-0.14 on axis 4 (0.115). Each joint takes that share of the
        # arm's mode: the share that gave the simulated sensors' median amplitude times the ratio of
        # the medians, real to simulated (the same fit on the development set, seed 1, six training
        # normals: with the UR10 and shares 0.43 / 0.46 / 0.2, the simulated medians were 0.43 /
        # 1.19 / 0.12 Nm; version 6, UR5, had 0.43 / 0.46 / 0.2 from the same procedure).
        mode_share=_a(1.0, 0.80, 0.245, 0.2, 1.0, 1.0),
        kp=_a(*(j_eff * w * w)),
        kd=_a(*(j_eff * 2 * 0.8 * w)),
        ki=_a(*(j_eff * w * w * 2 * np.pi * 1.5)),
    )


def gripper_inertia(flange: pin.SE3, tensor: np.ndarray = GRIPPER_INERTIA) -> pin.Inertia:
    """The gripper as a body of the last joint: ``GRIPPER_MASS`` at ``GRIPPER_COM`` m down the tool
    axis, with ``tensor`` (3, 3), its inertia about its centre of mass in the flange frame, turned
    into the joint's frame. ``flange``: the flange's placement in that frame."""
    rot = flange.rotation
    return pin.Inertia(GRIPPER_MASS, flange.act(np.array([0.0, 0.0, GRIPPER_COM])), rot @ tensor @ rot.T)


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
        return gripper_inertia(self.model.frames[self.flange_frame].placement)

    def tcp(self, q: np.ndarray) -> pin.SE3:
        """Pose of the TCP (suction cup) for joint angles ``q``: (6,)."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tcp_frame].copy()


@lru_cache(maxsize=1)
def _ur10() -> pin.Model:
    import example_robot_data as erd

    model = erd.load("ur10").model
    base = model.jointPlacements[1]
    model.jointPlacements[1] = pin.SE3(base.rotation, base.translation - np.array([0.0, 0.0, BASE_BELOW_SURFACE]))
    return model


@lru_cache(maxsize=4)
def _base_model(masses: LinkMasses) -> tuple[pin.Model, int]:
    model = _ur10().copy()
    masses.apply(model)
    return model, model.getFrameId("tool0")


def load_arm(drive: Drive | None = None, masses: LinkMasses = YU_COBOT_MASSES) -> Arm:
    """A fresh arm (UR10 kinematics, ``masses``) with gripper, rotor inertia and a TCP frame 0.10 m
    below the flange."""
    base, flange = _base_model(masses)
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
