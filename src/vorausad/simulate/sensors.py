"""From simulated states to the 130 recorded machine signals (official names and units).

Per axis: the elastic mode of the gear seen by the torque sensors, the gear compliance between
motor and joint position, two torque sensors with their own offset, gain and noise, the motor's
electrical model (torque-forming current iq under a commutation error, the small d-axis current,
the q-axis voltage R i + L di/dt + back-EMF) and the three powers. Robot level: DC-bus voltage and
current (sum of the axes' electrical power), IO current (vacuum valve) and system current, with
the quantisation steps seen in the real files.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi

from vorausad.schema import AXIS_SIGNAL_STEMS, MACHINE_SIGNALS
from vorausad.simulate.arm import Arm
from vorausad.simulate.dynamics import MOTOR_COUNT, Feedforward, Hold, Motion, Scenario
from vorausad.simulate.sessions import SENSOR_FULL_SCALE, Conditions
from vorausad.simulate.trajectory import DT, JOINT_SIGNS, OUTPUT_PERIOD_100HZ, SUBSTEPS, Plan, start_pose

BUS_VOLTAGE = 48.58

#: The real robot's joint convention (version 16). The simulator's arm is the UR10 model
#: (``trajectory.START_SHOULDER_ELBOW``: model q = ``JOINT_SIGNS`` x real q + offset), but the
#: controller logs its angles in its own frame: every fixture cycle starts at target_position =
#: these values (the same float32 values in all four cycles), where the model stands at
#: ``trajectory.start_pose()`` = -0.341 / -0.643 / -2.238 / -1.831 / 1.571 / 0 rad. The logged
#: angles are ``JOINT_SIGNS`` x (q - start_pose()) + this (``logged_angle``), and every signal that
#: turns its sign with the joint's direction (``SIGNED_STEMS``) is logged times ``JOINT_SIGNS``:
#: the fixture's first move runs axes 2-4 the other way than the model's (its target_position_2
#: falls from 1.581 while the model's rises from -0.643) and its gravity torques at rest carry
#: the other sign there (computed_torque_2..4 +36.95 / -37.71 / -6.11 Nm, the model's -36.3 /
#: +37.9 / +4.1). What it changes: the float32 steps of the logged angles (their binades: axis 2
#: logs 1.5-1.6 rad, not 0.6; axis 6 0.5-0.84, not 0-0.3), and the angle at which the fixture's
#: fits of functions of the logged motor angle (``RIPPLE_COMPENSATION``, ``D_RIPPLE``,
#: ``TRANSMISSION_ERROR``) are read. The d-axis current and the powers keep their sign (products
#: of two signed values).
LOGGED_START_POSE = np.array([-0.34143314, 1.5812194, 2.2061057, -2.1965337, -1.5551897, -0.8355639])
SIGNED_STEMS = (
    "target_velocity",
    "target_acceleration",
    "target_torque",
    "computed_torque",
    "motor_velocity",
    "joint_velocity",
    "motor_torque",
    "torque_sensor_a",
    "torque_sensor_b",
    "motor_iq",
    "motor_voltage",
)


def logged_angle(q: np.ndarray) -> np.ndarray:
    """q: (..., 6) model joint angles (rad) -> the same angles in the real robot's convention
    (``LOGGED_START_POSE``)."""
    return JOINT_SIGNS * (np.asarray(q, dtype=np.float64) - start_pose()) + LOGGED_START_POSE


#: Quantisation steps of the real file's signals (the fixture; continuous signals are float32).
IO_STEP = 0.0146484375  # A: io_current, robot_current, system_current
SUPPLY_STEP = 0.0201035  # V: supply_voltage_i
ROBOT_VOLTAGE_STEP = 0.0208  # V
#: torque_sensor_a_i / _b_i steps (Nm), per axis.
SENSOR_A_STEP = np.array([0.01122, 0.01101, 0.01095, 0.002856, 0.002934, 0.002763])
SENSOR_B_STEP = np.array([0.01123, 0.01100, 0.01094, 0.002858, 0.002925, 0.002760])
#: joint_position_i step (rad): a 20-bit output encoder (the fixture: 5.99e-6 rad).
JOINT_STEP = 2 * np.pi / 2**20
#: The absolute output encoder's reading at the start pose (rad, in [0, 2 pi)): the controller
#: forms the angle in float32 as the reading minus the encoder's zero, so the logged steps are
#: whole float32 ulps of the *reading*, not of the joint angle. The fixture's joint_position steps
#: are 25 or 26 ulps of [2, 4) on axes 1-3 (5.96 / 6.20e-6 rad) and 12 or 13 ulps of [4, 8) on axes
#: 4-6 (5.72 / 6.20e-6 rad; one count, 5.99e-6, cannot be one of them), at joint angles of
#: -0.3...2.2 rad whose own ulps are 3e-8...2.4e-7: the readings lie in [2, 4) and [4, 2 pi).
#: Where in those ranges is not known (E: their middles).
ENCODER_READING_AT_START = np.array([3.0, 3.0, 3.0, 5.14, 5.14, 5.14])
#: (``dynamics.MOTOR_COUNT``, the motor encoder count: the real motor_velocity at rest jumps to
#: ~1e-3 rad/s when a count changes, i.e. one count per bus period.)
#: motor_velocity is the count difference per bus period through a first-order filter with
#: this pole: after a count change the real value decays by 2.6e-10 per 10 ms row (0.0122 per bus
#: period) through float32 subnormals to exactly 0. The filter's state is double precision and
#: only the logged value is float32: in the fixture power_motor_mech_1 (motor torque times this
#: state) still reads 1.4e-45 (= 7.56 Nm x 9.7e-37 rad/s x 2.6e-10) on a row where the logged
#: velocity is already exactly 0.
MOTOR_VEL_POLE = 0.01222
#: Bus clock of the drives (s): their values are sampled at its ticks, and the recorder's rows
#: (``OUTPUT_PERIOD_100HZ``, 10.066 ms) take the latest tick's values. The fixture's measured
#: positions show the slip: every 31-34 rows one row's step is a tick longer (the high-pass
#: residual of motor_position_1 in motion jumps by 0.4 of its range, at rows 65 / 98, 60 / 91,
#: 64 / 98 of the three normal cycles; 10.066 ms / (10.066 - 10) ms = 30 rows), while the
#: target positions, computed for the recorder's instants, are smooth.
BUS_PERIOD = 0.002
#: Where each drive's bus tick falls against the recorder's rows: the row (100 Hz, counted from
#: the recording's first row) at which its measured position slips by a tick for the first time
#: in the first move, and how that row scatters between recordings. The fixture's first slips
#: (steps of motor_position over 12 % longer than the target's, rows 63-92;
#: docs/experiments/simulator-v19-dev.md) fall at rows 68 / 63 / 64 / 81 / 89 / 79 for axes 1-6
#: in cycle 755, 63 / 69 / 67 / 66 / 68 / 81 in 1702 and 67 / 73 / 71 / 69 / 72 / 84 in 1703: 13
#: of the 15 of axes 1-5 within rows 63-73, 11 of the 30.3-row period (uniform phases, as versions
#: 12-18 drew them per cycle and drive, give that with a chance of about 9e-5). The simulator
#: reads that as the drives' ticks keeping their place against the recording's start, each drive
#: at its own offset; three cycles cannot rule out another reading (755 lies in another part of
#: the training recording than 1702 and 1703, which share their offsets). The fit
#: (``slip_row_fit``): per axis a row, per recording a shift common to the drives (std 2.5 rows)
#: and a rest per drive (std 2.3 rows), on the 16 rows within 10 of their axis's median; the
#: other two (755's axes 4 and 5, 17 and 22 rows off) are drives whose phase was set anew, 2 of
#: the 18 drive recordings (``BUS_RESYNC_SHARE``; such a drive draws its phase uniformly). A
#: first estimate: the detection window (rows 63-92) censors early slips, so the fit's round
#: trip on simulated cycles returns 66.8 / 68.5 / 68.0 / 66.4 / 69.1 / 81.4, wanders of 1.7 / 2.7
#: rows and a resync share of 0.09 (docs/experiments/simulator-v19-dev.md, part 2).
BUS_SLIP_ROW = np.array([66.0, 68.33, 67.33, 66.38, 68.88, 81.33])
BUS_SLIP_WANDER_ROWS = (2.47, 2.34)
BUS_RESYNC_SHARE = 2 / 18
#: Age of the measured motion the controller logs beside its targets and torques, in simulation
#: steps (``DT``, 2.01 ms; 3 steps = 6.0 ms, three bus periods): the encoders' positions and
#: velocities reach the controller through the drives and the bus, while the currents and torques
#: it logs are the drives' own. The fixture's measured positions trail their targets by 8.6-10.9 ms
#: on all six axes while the first move accelerates (rows 80-98, ``benchmarks/following_error.py``),
#: on axes whose inertia differs 40-fold, so it is a delay and not the loop's dynamics; the motor
#: torque answers the start of the move's acceleration within the same row as the simulator's.
#: Without the delay the simulated positions trail by 1.6-3.4 ms (the bus latency, the sampling at
#: the latest bus tick and the loop's own following error; docs/experiments/simulator-v7-dev.md,
#: part 6).
FEEDBACK_DELAY_STEPS = 3
#: Creep slips per second while a joint stands: the motor creeps under its held torque
#: (pre-sliding). Fixture: 4-5 decays per 0.5 s at rest on axes 1-3, none on axes 4-6.
CREEP_RATE = np.array([8.0, 8.0, 8.0, 0.0, 0.0, 0.0])
#: Size of one creep slip (motor counts, ``dynamics.MOTOR_COUNT``), log-normal: the fixture's
#: three normal cycles move their logged motor_position at rest on axes 1-3 by 35 steps of
#: 0.19-3.77 counts (median 1.68, std of the log 0.48; 10/90 % 1.08 / 2.34), 29 of them more
#: than 0.05 counts off a whole count: a slip is a continuous displacement, not a count.
CREEP_STEP_MEDIAN = 1.68
CREEP_STEP_LOG_STD = 0.48
#: The held torque (``dynamics.standstill_hold``) fades in and out over this time in the
#: measured motor torque.
HELD_RAMP_S = 0.02


@dataclass(frozen=True)
class SensorConstants:
    """Fixed properties of this particular robot's sensors (the same in every cycle and session).

    ``sensor_a_offset`` / ``sensor_b_offset``: calibration offsets of the torque sensors (the
    fixture's sensors on the unloaded axes 1, 5, 6 read -0.43...+0.05 Nm at rest, i.e. fixed
    offsets of up to a few tenths of a Nm, different for the two sensors of an axis).
    ``hysteresis_a`` / ``hysteresis_b``: full width (Nm) of each torque sensor's hysteresis
    (strain-gauge transducers: 0.05-0.2 % FS; drawn per sensor as a fraction of
    ``sessions.SENSOR_FULL_SCALE``): a standing joint's reading sits somewhere within it, so the
    fixture's sensor readings at rest differ between cycles by up to 0.2 % FS.
    ``phase``: signal -> offset of its quantisation grid in steps (the fixture's torque-sensor,
    supply and bus-voltage levels sit at 0.61, 0.94, 0.895 and 0.961 of a step, so a reading
    of exactly 0 does not occur).
    """

    sensor_a_offset: np.ndarray
    sensor_b_offset: np.ndarray
    sensor_b_gain: np.ndarray
    hysteresis_a: np.ndarray
    hysteresis_b: np.ndarray
    joint_offset: np.ndarray
    supply_drop: np.ndarray
    supply_res: np.ndarray
    brake_offset: np.ndarray
    phase: dict[str, np.ndarray]


@lru_cache(maxsize=1)
def robot_constants() -> SensorConstants:
    rng = np.random.default_rng(20230511)
    weight = np.array([1, 1, 1, 0.25, 0.25, 0.25])
    return SensorConstants(
        sensor_a_offset=rng.normal(0, 0.2, 6) * weight,
        sensor_b_offset=rng.normal(0, 0.2, 6) * weight,
        sensor_b_gain=1 + rng.normal(0, 0.006, 6),
        hysteresis_a=rng.uniform(0.0005, 0.002, 6) * SENSOR_FULL_SCALE,
        hysteresis_b=rng.uniform(0.0005, 0.002, 6) * SENSOR_FULL_SCALE,
        joint_offset=rng.normal(0, 3e-5, 6),
        supply_drop=np.array([0.88, 1.09, 0.71, 0.76, 0.94, 0.78]),
        supply_res=np.array([0.030, 0.034, 0.026, 0.028, 0.032, 0.027]),
        brake_offset=rng.normal(0, 0.08, 6),
        phase={name: rng.uniform(0.05, 0.95, 6) for name in ("torque_sensor_a", "torque_sensor_b", "joint_position", "supply_voltage", "brake_voltage")}
        | {name: rng.uniform(0.05, 0.95, 1) for name in ("robot_voltage",)},
    )


#: Noise standard deviations of the measured signals: the fixture's three normal cycles at rest
#: (first 0.45 s, same pose), median within-window std per signal (quantisation included).
SENSOR_NOISE = np.array([0.045, 0.05, 0.045, 0.012, 0.012, 0.009])
#: Reading noise of the joint-side encoder (rad, white from one reading to the next), before its
#: 20-bit quantisation: the joint position and the joint velocity come from the same reading. In
#: the fixture's three normal cycles at rest (first 0.45 s, all six axes) the row-to-row steps of
#: joint_position have a std of 1.2-2.3 counts (median 1.7) and a lag-1 autocorrelation of -0.2
#: to -0.5 (white readings: -0.5); a step variance of 1.7^2 counts^2 = 2 (sigma^2 + 1/12) gives
#: sigma 1.17 counts (7.0e-6 rad). Version 11 had 4e-6 (steps of 0.85-1.36 counts).
JOINT_POS_NOISE = 7.0e-6
#: The joint velocity is the difference of the (unquantised) encoder readings over this many
#: simulation steps (6.0 ms), so it carries the reading noise's difference: in the fixture at rest
#: joint_velocity_i correlates with the step of joint_position into its row by +0.39...+0.68 and
#: with the step out of it by -0.43...-0.68 on every axis (rows 0-44; a common reading: +-0.5
#: before quantisation, about +-0.49 after), and its std is 0.0013-0.0022 rad/s: sqrt(2) 7.0e-6
#: rad / 6.0 ms = 0.0016. Its values are not multiples of a count per 6 ms (1e-3 rad/s): the difference
#: is of the encoder's interpolated reading, the logged position its whole counts. Version 11
#: drew the velocity's noise (0.0019 rad/s) independently of the position's.
JOINT_VELOCITY_BASE_STEPS = 3
IQ_NOISE = np.array([0.0127, 0.0213, 0.0252, 0.0106, 0.0091, 0.0102])
ID_NOISE = np.array([0.0085, 0.009, 0.0085, 0.008, 0.007, 0.009])
VOLT_NOISE = np.array([0.047, 0.062, 0.069, 0.10, 0.14, 0.10])
ROBOT_CURRENT_NOISE, SYSTEM_CURRENT_NOISE, IO_CURRENT_NOISE = 0.17, 0.08, 0.0045
ROBOT_VOLTAGE_NOISE, SUPPLY_NOISE = 0.006, 0.011
#: Colour of the measurement noise of some channels: their noise is a first-order (AR(1))
#: sequence whose correlation from one 100 Hz row to the next is this pole (0: white; at 500 Hz
#: pole ** (1 / 5) per row), i.e. the noise reaching the converter passes a first-order low-pass
#: of time constant -10 ms / ln(pole) (5.6-8.8 ms for 0.17-0.32). The poles come from the
#: fixture: the realism report's statistic (lag-1 autocorrelation of the high-pass residual over
#: the first second, median of the three normal cycles) is -0.30 for white noise and rises by
#: about 0.044 per 0.1 of pole (-0.26 at 0.1, -0.17 at 0.3), so the pole is (fixture's value +
#: 0.30) / 0.44, and 0 where the fixture's value is -0.28 or lower. The wrist drives' supply
#: voltages read -0.21 / -0.18 / -0.22 against the base drives' -0.30 / -0.30 / -0.33, the robot
#: current -0.20, the system current -0.23, motor_iq_2 and _4 -0.18 / -0.16 (at rest too: -0.17 /
#: -0.12); simulated white noise gives -0.27...-0.31 on each (version 14, dev seed 1). Two poles
#: are off the formula by a slip of the first fit, kept for the records: supply_voltage_6 0.19
#: and system_current 0.17 where it gives 0.17 and 0.15. The simulated statistic stays short of
#: the fixture's on the currents (seed 0: motor_iq_2 / _4 -0.24 / -0.26), which also carry
#: white parts (quantisation); and the robot current's colour reaches the base drives' supply
#: voltages through the cable drop (-0.27...-0.28 on seed 0). On the currents the pole colours
#: the whole current chain's noise (at rest and in motion, ``CURRENT_RIPPLE``,
#: ``TORQUE_OWN_NOISE``). The brake voltages (-0.16...-0.26) are left white: their residual is
#: dominated by the chopper's glitches and alternation (``BRAKE_NOISE``), which a pole on the
#: noise does not reach (0.33 on axis 2 moved it from -0.29 to -0.25 only).
#: docs/experiments/simulator-v15-dev.md.
NOISE_POLE = {
    "supply_voltage": np.array([0.0, 0.0, 0.0, 0.21, 0.28, 0.19]),
    "motor_iq": np.array([0.0, 0.28, 0.0, 0.32, 0.0, 0.0]),
    "robot_current": np.array([0.24]),
    "system_current": np.array([0.17]),
}


#: Gain drift of each drive's supply-voltage measurement (divider and ADC reference) with the
#: drive's temperature, which is the joint's (the drives sit in the joints), per kelvin from the
#: fully warm state at nominal lab temperature (where ``supply_drop`` holds). The fixture's axis
#: supply readings fall by 0.016-0.026 V from the first training cycle (755, 30 min after power-on)
#: to the last (1702, hours later) while the bus reading stays within 0.001 V; the thermal model
#: warms the joints by 4.7-11.3 K in between (``sessions``: 47 % of ``JOINT_RISE_K`` left after the
#: warm-up), and a least-squares fit over the six axes gives -48 ppm/K (largest residual 5 mV, the
#: noise of a 99-row mean is about 3 mV; resistor dividers and ADC references drift 25-100 ppm/K).
SUPPLY_READING_PER_K = -48e-6
#: The brake voltage between its glitches (below): the fixture's within-window std with the
#: glitches left out is 0.098-0.120 V (all 24 axis-cycles, median 0.106; the 20.1 mV
#: quantisation is 0.006 of it). Modelled white. It is not: the real readings alternate (lag-1
#: autocorrelation -0.4...-0.7, 60-70 % of the variance at 0.4-0.5 cycles per row, a quarter
#: near 9/37 or 10/37), the brake chopper seen stroboscopically by the recorder (the readings
#: repeat every 37 rows: correlation of x[k] and x[k + 37] +0.2...+0.8). A square wave sampled
#: at 18/37 of its period a row alternates far more than the real readings (residual lag-1
#: autocorrelation -0.63 against -0.16...-0.26 with the glitches): docs/experiments/simulator-v7-dev.md.
BRAKE_NOISE = 0.106

#: Brake-voltage glitches (the fixture, all 24 axis-cycles): single rows 0.4-1.35 V off the
#: level, recurring every 37 rows (0.372 s, the chopper's beat against the recorder's period)
#: at a phase of their own per axis and cycle, each beat's glitch often followed by a second 4
#: or 6 rows later; 2-5 glitches in a first second (mean 3.6). The size
#: is nearly the same within an axis-cycle (e.g. -1.27 / -1.27, -0.63 / -0.63, -0.51...-0.55)
#: and differs between them. Axes 1-5 dip (1 of 20 axis-cycles also rises); axis 6 rises in
#: three of the fixture's four cycles. Each beat's first glitch shows with probability
#: ``BRAKE_GLITCH_P[0]``, its second with ``BRAKE_GLITCH_P[1]`` (0.36 extra glitches a beat
#: if the first always showed; the fixture has beats without one).
BRAKE_GLITCH_BEAT_S = 37 * OUTPUT_PERIOD_100HZ
BRAKE_GLITCH_SECOND_ROWS = (4, 6)
BRAKE_GLITCH_P = (0.85, 0.5)
BRAKE_GLITCH_SIZE_V = (0.5, 1.3)
BRAKE_GLITCH_RISE_P = np.array([0.05, 0.05, 0.05, 0.05, 0.05, 0.75])


#: Phase currents: the drives measure two phase currents with this ADC step (A) and turn them
#: into iq / id with the electrical angle (Park transform), so iq, id and motor_torque repeat
#: values at rest as the real ones do. Axes 1-3: E, from the lattice of the fixture's iq values
#: at rest, whose steps are 1.4-7.7 mA (their creep slips turn the angle, which makes new values
#: at rest, so their repeats do not tell the step). Axes 4-6 (version 13; versions up to 12:
#: 3.5 mA): at rest (rows 0-44, no creep) the fixture's iq and id take only 14 / 14 / 19 distinct
#: values in 45 rows (medians of the three cycles) at stds of 0.009-0.011 A (iq) and
#: 0.007-0.009 A (id); Gaussian currents of those stds at a fixed random angle give 15 / 16 / 17
#: distinct values with a 9 mA step and 32-35 with 3.5 mA (version 12's simulated windows: 35 /
#: 32 / 36). 9 mA is one step of a 12-bit converter over +-18 A.
PHASE_CURRENT_STEP = np.array([0.0025, 0.0025, 0.0025, 0.009, 0.009, 0.009])
#: What a phase current reads at the converter's zero code (A): not exactly 0. In the fixture,
#: where axis 5's current at rest hits that code in both phases (21 rows of its three normal
#: windows), motor_iq_5 / motor_id_5 read 8.83-8.90e-18 / 1.162-1.167e-17 A in 19 of them and
#: exactly 0 in 2: the drive's offset correction leaves a residue of float arithmetic. Both
#: phases at this value give (iq, id) of length 2 x it at any angle (the fixture: 1.46e-17).
#: Version 13 (with the ripple compensation, axis 5's simulated current at rest lies near 0 as
#: the real one does); before, the zero code read exactly 0 (the two exact zeros of the fixture
#: are not modelled).
PHASE_CURRENT_ZERO = 7.3e-18
#: Torque-ripple compensation (version 13): the logged current carries a sinusoid of the motor
#: angle, ``-(c_sin sin(n theta) + c_cos cos(n theta)) / k`` with ``theta`` = gear ratio x the
#: logged motor_position and n periods per motor revolution, that the controller's torque
#: estimate leaves out: motor_torque = k x (motor_iq - that current), so ``motor_torque - k x
#: motor_iq`` is the sinusoid. In the fixture's three normal cycles (rows 56-97, while the first
#: move runs; slopes k = 14.55, 14.55, 12.15, 9.2362, 9.2362, 9.2362 from rows 0-44) one sinusoid
#: of the logged motor angle for all three cycles explains 59, 63, 84, 36, 92 and 85 % of that
#: difference's variance (``realism.ripple_compensation_fit``; orders 12, 12, 10, 18, 9, 9: the
#: best of 0.5-60 in quarter steps on every axis, half an order off explains 6-43 %; the angle
#: taken 0.5 ms later fits as well, 2 ms later worse, 6 ms much worse). Fitted to each cycle
#: alone, the amplitude and phase agree within 0.35 Nm and 0.25 rad on five axes; axis 4's
#: phases differ by 1.1 rad. The coefficients below are the fit without the constant term
#: (amplitudes 2.05, 2.10, 1.53, 0.20, 0.60, 0.50 Nm; with it they move by 0.07 Nm or less).
#: What it is, is not known: a cogging compensation current of the drive, or an error of the
#: phase-current measurement (a phase offset gives a ripple at the electrical frequency, a gain
#: mismatch one at twice it: the orders fit motors of 6 / 6 / 5 / 9 / 9 / 9 pole pairs, not the
#: simulator's 5 on every axis, ``POLE_PAIRS``, E). Either way it is in the logged current and not
#: in the torque; the simulator does not make it a torque on the plant. Extrapolated to the
#: standstill before the move it gives the sign and 58-116 % of the offset that the fixture's
#: torque has over k x iq there on axes 1-3, 5 and 6 (2.04 / 1.75-2.02 / 1.59 / -0.48 / -0.36 Nm
#: against 2.36 / 3.02 / 1.37 / -0.52 / -0.35), on axis 4 -0.19 Nm in two cycles and -0.01 in the
#: third against -0.30 in all three: the offset at rest is not only this sinusoid (not modelled;
#: ``k_torque``, the median ratio of torque to current, folds the rest in). At rest the fixture's
#: difference also jumps by 0.008-0.014 Nm where a creep slip of axes 1-3 changes the angle; this
#: sinusoid changes by at most 0.005 Nm per count, 0.008 per median slip (``CREEP_STEP_MEDIAN``,
#: version 17; a one-count step before). Since version 16
#: it is read at the logged motor angle in the real robot's convention (``LOGGED_START_POSE``),
#: where it was fitted (versions 13-15 read it at the UR10 model's angles, another point of the
#: same sinusoid). docs/experiments/simulator-v13-dev.md.
RIPPLE_ORDER = np.array([12, 12, 10, 18, 9, 9])
RIPPLE_COMPENSATION = np.array([[1.636, 1.243], [2.075, 0.339], [0.201, -1.512], [-0.196, -0.046], [-0.379, -0.460], [-0.496, 0.002]])
#: Beyond the compensation, the logged current and the torque estimate are two readings of the
#: drive's current while the motor turns and one at rest: at rest the fixture's torque is k x
#: iq + the compensation's constant to float32 (axes 4 and 5), while iq scatters by 0.01-0.03 A
#: from row to row. In the first move's cruise (rows 62-96, pooled) the high-pass residuals of
#: motor_iq without the compensation and motor_torque / k correlate by 0.85 / 0.55 / 0.88 / 0.89
#: / 0.95 / 0.94; their covariance is the part they share (the plant's: 1.70 / 0.81 / 1.06 /
#: 0.37 / 0.37 / 0.37 Nm, ``dynamics.VELOCITY_QUANT_GAIN``), and what each carries beyond it is
#: its own: ``CURRENT_RIPPLE`` (A, std) in the logged current (the instantaneous phase-current
#: reading of a turning motor) and ``TORQUE_OWN_NOISE`` (A, std, as current) in the torque
#: estimate. Both white from row to row and zero on a standing motor.
CURRENT_RIPPLE = np.array([0.072, 0.081, 0.031, 0.017, 0.018, 0.016])
TORQUE_OWN_NOISE = np.array([0.015, 0.015, 0.034, 0.009, 0.0, 0.0])
#: Noise of the logged motor velocity while the motor turns (rad/s, std, white from row to row;
#: zero on a standing motor, whose logged velocity stays the count filter's, ``MOTOR_VEL_POLE``).
#: In the fixture's first move (rows 62-96, ``benchmarks/motion_noise.py``) the high-pass residual
#: of motor_velocity has a std of 0.0017-0.0033 rad/s on every axis, at 0.1-1.5 rad/s, and its lag-1
#: autocorrelation over those rows is -0.27...+0.06 (white: -0.3); the simulated plant's own velocity
#: fluctuation and the count quantisation give 0.0004-0.0013 (development seed 1, version 14's
#: wrist). This is the rest: sqrt(real^2 - simulated^2) / sqrt(0.8) (the residual of white noise has
#: 0.8 of its variance). It is in the log only: the velocity the loop feeds back cannot carry it,
#: since through the loop's high-frequency gain (``dynamics.VELOCITY_QUANT_GAIN``) 0.0034 rad/s
#: would be 15 Nm of torque noise on axis 1, where the fixture's motor torque has 1.7 Nm. Its origin
#: (the encoder's interpolation, the logged estimate's own filter) the fixture does not show. Below
#: a count per bus period (9.5e-4 rad/s) there is none: in their first moving rows the fixture's
#: wrist motors log 1e-6...6e-5 rad/s, single counts decaying through the count filter.
MOTOR_VELOCITY_NOISE = np.array([0.0034, 0.0019, 0.0027, 0.0020, 0.0021, 0.0025])


def ripple_compensation(motor_position: np.ndarray) -> np.ndarray:
    """(n, 6) the torque (Nm, joint side) that the drives' ripple compensation current stands for,
    at the logged motor positions (n, 6) (rad, joint side): ``RIPPLE_COMPENSATION`` and
    ``RIPPLE_ORDER`` of the motor angle (gear ratio x position)."""
    phase = RIPPLE_ORDER * GEAR_RATIO * np.asarray(motor_position, dtype=np.float64)
    return RIPPLE_COMPENSATION[:, 0] * np.sin(phase) + RIPPLE_COMPENSATION[:, 1] * np.cos(phase)


POLE_PAIRS, GEAR_RATIO = 5, 101


#: The logged d-axis current carries a sinusoid of the motor angle too, at three times the
#: q-axis one's order on axes 1-3 (36 / 36 / 30 per motor revolution: six times the electrical
#: frequency of motors with 6 / 6 / 5 pole pairs, the dq frame's usual harmonic of a three-phase
#: drive) and at 18 on the wrist (twice 9 pole pairs). The fixture (``realism.angle_sinusoid_fit``,
#: rows 56-97, three normal cycles, a constant per cycle): amplitudes 0.098 / 0.026 / 0.053 /
#: 0.007 / - / 0.011 A, explaining 42 / 36 / 36 / 21 / - / 32 % of motor_id's variance while the
#: arm moves (half an order off: 0-15 %); fitted to each cycle alone, axes 1, 3 and 6 give one
#: phase within 0.4 rad, axes 2 and 4 within 1-1.4 rad. Axis 5 shows none (0.6 mA, share 0.3 %).
#: motor_id_1's noise while the first move cruises is 0.11 A against 0.009 A without it. Its
#: cause (dead time, the back-EMF's harmonics, the phase currents' sampling) the fixture does not
#: show; like ``RIPPLE_COMPENSATION`` it is a function of the logged angle and does not act on
#: the plant (the d-axis current makes no torque). Coefficients (sin, cos) in A.
D_RIPPLE_ORDER = np.array([36, 36, 30, 18, 18, 18])
D_RIPPLE = np.array([[-0.0592, -0.0785], [0.0232, 0.0105], [-0.0462, -0.0262], [-0.0045, 0.0059], [0.0, 0.0], [0.0109, -0.0015]])

#: Beyond its sinusoid, the logged d-axis current's noise while the motor turns (A, std, white
#: from row to row, zero on a standing motor, like ``CURRENT_RIPPLE``): the fixture's motor_id
#: high-pass residual over rows 62-96 has a std of 0.117 / 0.028 / 0.052 / 0.010 / 0.006 / 0.012 A
#: against the simulator's 0.064 / 0.018 / 0.035 / 0.010 / 0.007 / 0.011 with the sinusoid and
#: ``ID_NOISE`` (development seed 1; ``benchmarks/motion_noise.py``'s motor_id column); this is
#: sqrt(real^2 - simulated^2) / sqrt(0.8). Its mask is the plant's motion (``turning``): a joint
#: that slides at rest (static friction let go of it) gets it too, a simplification.
D_MOTION_NOISE = np.array([0.110, 0.024, 0.043, 0.001, 0.0, 0.007])
#: Transmission error of the strain-wave gears: the output angle less the motor angle (both joint
#: side) carries a sinusoid of the motor angle, the wave generator's, at twice its revolution on
#: axes 3, 4 and 6 and three times on axis 2 (the fixture, rows 60-98 of the three normal cycles,
#: joint_position - motor_position less a quadratic trend per cycle, ``realism.
#: transmission_error_fit``: axis 2 3.4e-5 rad explaining 57 % of what is left, axis 3 1.1e-4 rad
#: 72 %, axis 4 2.1e-4 rad 96 %, axis 6 3.1e-5 rad 28 %; fitted to each cycle alone the amplitudes
#: agree within 20 % and the phases within 0.2 rad; half an order off explains 3-37 %).
#: Strain-wave gear makers give a transmission error of 0.5-1.5 arcmin (1.5-4.4e-4 rad) at twice the
#: wave generator's revolution. Axes 1 and 5 show none at orders 2 or 3 (share 1-8 %). The joint
#: encoder reads it, and the joint velocity its rate; the link's own motion by it (0.3 rad/s^2 on
#: axis 4 at 0.2 rad/s) is left out of the plant. Coefficients (sin, cos) in rad.
TRANSMISSION_ERROR_ORDER = np.array([2, 3, 2, 2, 2, 2])
TRANSMISSION_ERROR = np.array([[0.0, 0.0], [2.88e-5, -1.75e-5], [2.26e-5, 1.10e-4], [2.06e-4, 3.67e-5], [0.0, 0.0], [1.32e-5, -2.79e-5]])


#: Graduation error of the joint (output-side) encoders: their reading errs by a fixed function of
#: the joint angle, rough on a short scale, so that two readings a travel d apart differ by an
#: error of variance ``JOINT_SCALE_DIFFUSION`` x d (rad^2 per rad) for d well below
#: ``JOINT_SCALE_LENGTH`` (and above the table's step, below which the linear interpolation makes
#: it a local gain error: under about 8 mrad/s of speed), and by at most sqrt(2) x the error's std
#: beyond it. That std, sqrt(diffusion x length / 2), is 3.1e-5 / 3.5e-5 / 0 / 1.5e-5 / 1.0e-4 /
#: 3.1e-5 rad (6 / 7 / 0 / 3 / 21 / 6 arcsec; E: this robot's encoders are not published, and
#: absolute encoders are commonly specified to some tens of arcsec). The joint velocity is the
#: difference of two readings 6 ms apart (``JOINT_VELOCITY_BASE_STEPS``), so it carries a noise of
#: variance diffusion x |v| / 6 ms that grows with the square root of the speed, while the joint
#: position carries the error itself. The fixture: the high-pass residual of joint_velocity grows
#: with the speed on every axis (axis 5: 1.9e-3 rad/s at rest, 3.3 / 5.7 / 9.2e-3 at <0.05 /
#: 0.05-0.15 / 0.15-0.3 rad/s; axis 6: 1.75 at rest, 4.8 / 7.8 / 8.5e-3 at 0.3-0.6 / 0.6-1 / >1
#: rad/s), while version 14's stayed at 1.6-2.4e-3 above 0.05 rad/s on axes 1, 2 and 5 (only the
#: reading noise ``JOINT_POS_NOISE``; axes 3, 4 and 6 carry other terms); the excess over the
#: simulator's, squared, is proportional to the speed (least squares over the speed bins above
#: 0.05 rad/s, development seed 1): 5.7 / 6.4 / 0 / 2.7 / 19.0 / 5.7e-3 rad/s per sqrt(rad/s),
#: i.e. diffusion = that^2 x 6 ms. Axis 3's is 0: there the simulator's joint velocity is already
#: 2-2.5x noisier than the fixture's (not by the gear's ``TRANSMISSION_ERROR``: without it the
#: same). It is the encoder's and not noise: the residuals of two fixture cycles through the same
#: scan move correlate by +0.2...+0.8 at equal joint angles (axes 1, 2, 5, 6; 0 for noise, +-0.17
#: by chance), i.e. the error repeats where the joint passes again. The correlation length is an
#: estimate (E: the scale of an encoder's graduation period, 2pi / 512-2048 = 3-12 mrad); at the
#: fastest 6-ms travel of the first second (8 mrad on axis 6) it lowers the velocity's excess by
#: 17 % against the short-scale law; the fixture's axis 6 drops more at >1 rad/s (5.0 against
#: 6.2-7.3e-3 per sqrt(rad/s) at lower speeds). docs/experiments/simulator-v15-dev.md.
JOINT_SCALE_DIFFUSION = np.array([1.95e-7, 2.49e-7, 0.0, 4.5e-8, 2.17e-6, 1.95e-7])
JOINT_SCALE_LENGTH = 0.01
#: The error is tabulated over the joints' range at this step (rad), and read by interpolation.
JOINT_SCALE_GRID_STEP = 5e-5
JOINT_SCALE_RANGE = 2 * np.pi + 0.5


@lru_cache(maxsize=1)
def joint_scale_profile() -> tuple[np.ndarray, np.ndarray]:
    """The joint encoders' graduation error (``JOINT_SCALE_DIFFUSION``): the robot's own, the same
    in every cycle and dataset. Returns (grid (G,) joint angles in rad, error (6, G) in rad, one
    contiguous row per axis, read-only): an Ornstein-Uhlenbeck function of the angle with
    correlation length ``JOINT_SCALE_LENGTH``."""
    grid = np.arange(-JOINT_SCALE_RANGE, JOINT_SCALE_RANGE + JOINT_SCALE_GRID_STEP / 2, JOINT_SCALE_GRID_STEP)
    rho = np.full(6, np.exp(-JOINT_SCALE_GRID_STEP / JOINT_SCALE_LENGTH))
    white = np.random.default_rng(20261224).standard_normal((len(grid), 6))
    std = np.sqrt(JOINT_SCALE_DIFFUSION * JOINT_SCALE_LENGTH / 2.0)
    # rows, not columns: np.interp copies a strided table on every call
    error = np.ascontiguousarray((std * coloured(white, rho, SUBSTEPS)).T)
    grid.flags.writeable = error.flags.writeable = False
    return grid, error


def joint_scale_error(theta: np.ndarray) -> np.ndarray:
    """(n, 6) the joint encoders' graduation error (rad) at the joint angles ``theta`` (n, 6)."""
    grid, error = joint_scale_profile()
    return np.column_stack([np.interp(theta[:, a], grid, error[a]) if JOINT_SCALE_DIFFUSION[a] > 0 else np.zeros(len(theta)) for a in range(6)])


def transmission_error(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gears' transmission error (rad) and its rate (rad/s), both (n, 6), at the motor angles
    ``q`` (n, 6) (joint side) turning at ``v`` (n, 6) (``TRANSMISSION_ERROR``)."""
    rate = TRANSMISSION_ERROR_ORDER * GEAR_RATIO
    phase = rate * np.asarray(q, dtype=np.float64)
    sin, cos = np.sin(phase), np.cos(phase)
    c_sin, c_cos = TRANSMISSION_ERROR[:, 0], TRANSMISSION_ERROR[:, 1]
    return c_sin * sin + c_cos * cos, rate * v * (c_sin * cos - c_cos * sin)

def d_ripple(motor_position: np.ndarray) -> np.ndarray:
    """(n, 6) the d-axis current's sinusoid (A, ``D_RIPPLE``) at the logged motor positions (n, 6)."""
    phase = D_RIPPLE_ORDER * GEAR_RATIO * np.asarray(motor_position, dtype=np.float64)
    return D_RIPPLE[:, 0] * np.sin(phase) + D_RIPPLE[:, 1] * np.cos(phase)




def brake_glitches(m: int, row_period: float, rng: np.random.Generator) -> np.ndarray:
    """(m, 6) glitches (V) of the six brake voltages over ``m`` rows ``row_period`` s apart
    (``BRAKE_GLITCH_*``): per axis a comb with the beat's period at a random phase, each tooth
    one row wide (at 500 Hz the fixture's 100 Hz pattern is assumed to hold per beat, E)."""
    out = np.zeros((m, 6))
    beat = BRAKE_GLITCH_BEAT_S / row_period  # rows
    teeth = np.arange(-1, int(np.ceil(m / beat)) + 1)
    for axis in range(6):
        phase = rng.uniform(0.0, beat)
        second = float(rng.choice(BRAKE_GLITCH_SECOND_ROWS)) * OUTPUT_PERIOD_100HZ / row_period
        size = rng.uniform(*BRAKE_GLITCH_SIZE_V) * (1.0 if rng.random() < BRAKE_GLITCH_RISE_P[axis] else -1.0)
        for offset, p in zip((0.0, second), BRAKE_GLITCH_P):
            rows = np.floor(phase + offset + beat * teeth[rng.random(len(teeth)) < p]).astype(np.int64)
            rows = rows[(rows >= 0) & (rows < m)]
            out[rows, axis] = size * rng.normal(1.0, 0.08, len(rows))
    return out


def coloured(white: np.ndarray, pole: np.ndarray, substeps: int) -> np.ndarray:
    """white: (m, ...) noise, white along axis 0 -> AR(1) noise of the same variance whose
    correlation between neighbouring rows is ``pole`` (broadcast over the last axis) per 100 Hz
    row, ``pole ** (substeps / SUBSTEPS)`` at the log's rate; it starts in its stationary state."""
    rho = np.broadcast_to(np.asarray(pole, dtype=float) ** (substeps / SUBSTEPS), white.shape[1:])
    if not np.any(rho):
        return white
    out = white.copy()
    for j in np.ndindex(rho.shape):
        if rho[j] > 0.0:
            col = white[(slice(None), *j)]
            gain = np.sqrt(1.0 - rho[j] ** 2)
            out[(slice(None), *j)] = lfilter([gain], [1.0, -rho[j]], col, zi=[(1.0 - gain) * col[0]])[0]
    return out


def _child_stream(rng: np.random.Generator, child: int = 0) -> np.random.Generator:
    """Child stream number ``child`` of ``rng``'s seed sequence, made without spawning (``spawn``
    would count the child on the parent, and a second call would give another one)."""
    seq = rng.bit_generator.seed_seq
    if not isinstance(seq, np.random.SeedSequence):
        raise TypeError("machine_signals needs a generator made from a SeedSequence")
    return np.random.default_rng(np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, child), pool_size=seq.pool_size))


def measured_currents(iq: np.ndarray, i_d: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """iq, id (n, 6) as the drive measures them: back to the phase currents a, b (c = -a-b) at
    the electrical angle ``theta`` (n, 6), a and b quantised by ``PHASE_CURRENT_STEP``, then the
    Park transform again, in float32."""
    c, s = np.cos(theta), np.sin(theta)
    alpha, beta = i_d * c - iq * s, i_d * s + iq * c
    zero = PHASE_CURRENT_ZERO / PHASE_CURRENT_STEP
    a = quantise(alpha, PHASE_CURRENT_STEP, zero)
    b = quantise(-0.5 * alpha + np.sqrt(3) / 2 * beta, PHASE_CURRENT_STEP, zero)
    alpha, beta = a, (a + 2 * b) / np.sqrt(3)
    return f32(-alpha * s + beta * c), f32(alpha * c + beta * s)


def quantise(x: np.ndarray, step: np.ndarray | float, phase: np.ndarray | float = 0.0) -> np.ndarray:
    """``x`` rounded to the grid ``(k + phase) * step`` (broadcast over the last axis)."""
    return (np.round(x / step - phase) + phase) * step


def absolute_encoder(q: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """q: (n, 6) joint angles in the logged convention (``logged_angle``) -> (n, 6) float32 angles
    as the controller forms them from a 20-bit
    absolute encoder: the reading, a whole count in float32, minus the encoder's zero in float32
    (``ENCODER_READING_AT_START``). ``phase``: (6,) where the count grid lies in joint angles, as
    a fraction of a count (the zero's position between two counts). The reading counts on over
    a turn (no wrap at 2 pi). The zero lies on the reading's float32 grid (version 16): in the
    robot's convention axis 3 stands at 2.2 rad, in the reading's binade [2, 4), and the fixture's
    steps there are still 25 or 26 of its ulps, which a zero between two of its float32 values
    (0.79 rad, of finer ulps) would break by rounding (24 and 27 as well)."""
    grid = np.spacing(ENCODER_READING_AT_START.astype(np.float32)).astype(np.float64)
    zero = (np.round((ENCODER_READING_AT_START - LOGGED_START_POSE) / JOINT_STEP) - phase) * JOINT_STEP
    zero = np.round(zero / grid) * grid
    reading = np.float32(np.round((q + zero) / JOINT_STEP) * JOINT_STEP)
    return np.asarray(reading - np.float32(zero), dtype=np.float32)


def f32(x: np.ndarray) -> np.ndarray:
    """The float32 value the controller logs (the real file holds float32 values as float64)."""
    return np.asarray(x, dtype=np.float32)


def measured_hold(hold: Hold | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The held torque as the motor current shows it (n, 6), faded over ``HELD_RAMP_S``, and its
    sign (n, 6); zeros without a hold."""
    if hold is None:
        return np.zeros((n, 6)), np.zeros((n, 6))
    width = max(1, int(round(HELD_RAMP_S / DT)))
    box = np.full(width, 1.0 / width)
    # builds up as the joint comes to rest (held already before the recording started); at the
    # release it passes into the plant at once
    padded = np.concatenate([np.repeat(hold.level[:1], width, 0), hold.level])
    level = np.stack([np.convolve(padded[:, j], box)[width : width + n] for j in range(6)], 1) * (hold.level != 0.0)
    return level, np.sign(hold.level)


#: Share of the holding friction of a standing joint that acts on the link side of the torque
#: sensors, so that the sensors see that share of the held torque. The fixture's sensor readings
#: at rest vary between cycles by 6-10 % of the variation of the motor torque held (axes 1, 4, 6:
#: 0.087 / 1.44, 0.057 / 0.59, 0.035 / 0.39 Nm).
SENSOR_HELD_SHARE = 0.08


# How the torque sensors see the velocity loop's quantisation torque (``machine_signals``).
# The velocity loop's count-quantisation torque (``dynamics.VELOCITY_QUANT_GAIN``), broadband up
# to the loop's rate, reaches the torque sensors on the gear output only through the joint's
# compliance: its share in the rigid link torque (the link's part of the joint's inertia) passes
# the axis's elastic mode (``arm.Drive.mode_hz``) on every axis, also on axes 2-4, whose sensors
# see the rest of the link torque through the arm's mode only in part (``mode_share``). Versions
# 13-20 let the sensors see it directly (-0.29 / -0.46 / -0.38 / 0.24 / 0.34 / -0.19 times it,
# from the ratio of the fixture's sensor and motor-torque residuals in the first move) and, on
# axes 2-4, through the unfiltered part: a random fine structure drawn anew in every cycle. The
# fixture's sensors repeat theirs (``SENSOR_ANGLE_PROFILE``): what two of its cycles with the same
# sampling phase do not share (1702 and 1703, the best of seven shifts) is 0.164 / 0.097 / 0.089 /
# 0.029 / 0.030 / 0.018 Nm on the a sensors in the first move (rows 56-93), where version 20's
# trios' most alike pairs differ by a median 0.39 / 0.20 / 0.24 / 0.11 / 0.10 / 0.06 Nm (the
# fixture's below their 5 % on every axis) and version 21's by 0.22 / 0.08 / 0.12 / 0.066 / 0.025
# / 0.028 (the fixture inside the 5-95 % band on axes 1, 2, 5 and 6, at its lower edge on axis 3
# and below it on axis 4, whose sensors stay too random; development seed 1, scale 0.1; the v21
# dev log).


#: The torque sensors' reading error as a fixed function of the motor angle: per sensor (a, b),
#: axis and order k = 1-12 of the motor's revolution, the (sin, cos) coefficients (Nm) of
#: ``k x GEAR_RATIO x motor_position`` in the robot's logged convention (angle and sign), added to
#: the reading less its value at the scan pose (``LOGGED_START_POSE``, where the sensors' offsets
#: were read). The fixture's sensors' high-pass residual in the first move repeats from cycle to
#: cycle (+0.85...+0.95 between cycles 1702 and 1703, the v19 dev log part 5) and follows the
#: motor angle rather than the time since the move's start (``benchmarks/sensor_angle_scan.py``,
#: the v20 dev log part 4): what a strain gauge on a strain-wave gear reads of the wave
#: generator's passing ellipse (order 2, the best single order of both of axis 6's sensors in
#: that scan) and of the motor's torque ripple.
#: One motor revolution is the period (the wave generator turns with the motor); the profile is
#: the robot's own, the same in every cycle and dataset. The coefficients are the ridge fit of
#: ``python benchmarks/sensor_angle_profile.py`` to the three normal cycles' first move (rows
#: 50-96), beside the free response of the axis's elastic mode (which the simulator makes
#: itself), orders and ridge weight chosen by leave-one-cycle-out prediction on the fixture (one
#: standard error rule): a held-out cycle's residual is predicted by 0.24-0.28 on axis 1 (whose
#: motor turns at up to 25 rev/s, beyond what 100 Hz resolves), 0.37-0.80 on axes 2-6. Not
#: constrained by the fixture: the series' levels at other angles (the first move turns the motors
#: of axes 2 and 5 by less than a revolution; the fit sees only the high-passed residual, so the
#: low orders' size comes from the fast part of the move), which put pose-dependent offsets of up
#: to about 1 Nm into the sensors at rest; and at 500 Hz output (``hz=500``) its content above
#: 50 Hz, which the 100 Hz fixture cannot show (on axis 1 the higher orders may be aliases).
SENSOR_ANGLE_PROFILE = np.array([
    [  # torque_sensor_a
        [[0.1093, -0.0596], [-0.3070, -0.0212], [0.0779, 0.1298], [0.0237, -0.2463], [-0.1892, 0.3732], [-0.1046, -0.0367], [-0.0028, 0.0775], [-0.0610, 0.0384], [0.1060, 0.0370], [-0.0506, -0.0792], [0.3210, -0.0342], [-0.1048, 0.1358]],
        [[0.0132, 0.0044], [-0.0103, 0.0113], [-0.0411, -0.0106], [-0.2001, -0.0331], [-0.0437, -0.2167], [0.1507, 0.0817], [-0.0329, 0.0911], [0.0253, -0.0543], [0.0210, -0.0780], [0.1096, 0.0245], [0.1295, 0.1502], [-0.0296, -0.1115]],
        [[-0.0057, 0.0220], [0.0293, -0.2021], [-0.1757, 0.1365], [0.1900, 0.1476], [0.2784, -0.4620], [0.0022, 0.1068], [-0.0544, -0.0058], [0.0437, -0.0757], [0.0836, 0.0026], [-0.0034, -0.0342], [-0.0440, 0.0465], [-0.0083, 0.1172]],
        [[0.0055, 0.0030], [-0.0202, -0.0373], [0.0025, 0.0330], [-0.0287, 0.0008], [0.0318, 0.0051], [-0.0060, 0.0133], [-0.0160, 0.0143], [-0.0137, 0.0172], [0.0135, 0.0033], [-0.0556, -0.0147], [0.0175, 0.0295], [0.0147, -0.0183]],
        [[-0.0011, 0.0025], [0.0220, 0.0025], [0.0071, -0.0150], [-0.0004, 0.0008], [-0.0124, -0.0115], [0.0137, 0.0116], [0.0228, -0.0064], [-0.0399, -0.0180], [-0.0248, -0.0251], [-0.0346, 0.0519], [0.1021, 0.0222], [-0.0200, -0.0001]],
        [[0.0009, 0.0079], [-0.0367, 0.0366], [0.0167, 0.0139], [0.0013, 0.0043], [0.0006, -0.0037], [0.0108, -0.0123], [0.0004, 0.0095], [-0.0161, -0.0103], [-0.0454, 0.0427], [-0.0090, -0.0293], [-0.0072, 0.0129], [0.0109, -0.0058]],
    ],
    [  # torque_sensor_b
        [[0.1038, 0.0385], [-0.2368, 0.1430], [0.1852, 0.1024], [0.1049, -0.2545], [-0.2702, 0.0826], [0.2573, -0.2407], [0.0644, 0.2248], [0.0982, 0.0980], [-0.1137, 0.1965], [-0.1622, 0.0817], [0.2338, 0.0431], [-0.0346, 0.0800]],
        [[0.0227, -0.0003], [0.0514, 0.1255], [-0.1116, 0.1496], [-0.1954, -0.1667], [-0.1195, -0.1576], [-0.1561, 0.0746], [-0.0409, 0.0084], [-0.0129, -0.0112], [0.0130, -0.0729], [0.0587, 0.0416], [0.1658, 0.1642], [-0.0632, -0.0660]],
        [[0.0217, -0.0012], [-0.0445, 0.0871], [-0.1207, 0.0907], [0.2576, 0.1227], [-0.2073, 0.1748], [0.0445, 0.0760], [-0.0621, -0.0323], [0.0287, -0.0549], [0.1028, -0.0199], [-0.0172, -0.0707], [-0.0216, 0.0519], [-0.0321, 0.1666]],
        [[0.0101, -0.0005], [-0.0498, 0.0164], [0.0115, 0.0329], [-0.0332, -0.0062], [0.0333, 0.0089], [-0.0101, 0.0102], [-0.0189, 0.0013], [0.0062, 0.0078], [-0.0331, -0.0339], [-0.0590, -0.0129], [0.0317, 0.0276], [0.0208, -0.0023]],
        [[-0.0009, -0.0020], [-0.0171, 0.0099], [0.0165, 0.0010], [-0.0037, 0.0154], [-0.0033, -0.0056], [0.0215, 0.0159], [0.0162, -0.0045], [-0.0432, -0.0303], [-0.0170, 0.0346], [-0.0295, 0.0487], [0.0985, 0.0249], [-0.0173, 0.0019]],
        [[-0.0096, -0.0059], [0.0434, -0.0423], [-0.0004, 0.0136], [0.0135, 0.0033], [-0.0046, 0.0008], [0.0041, -0.0013], [-0.0052, -0.0065], [0.0048, 0.0037], [0.0421, -0.0401], [-0.0267, -0.0197], [-0.0012, 0.0279], [0.0294, -0.0070]],
    ],
])


def sensor_angle_profile(motor_position: np.ndarray) -> np.ndarray:
    """(2, n, 6) the a and b torque sensors' reading error (Nm, logged sign) at the logged motor
    positions ``motor_position`` (n, 6), zero at the scan pose (``SENSOR_ANGLE_PROFILE``)."""
    orders = np.arange(1, SENSOR_ANGLE_PROFILE.shape[2] + 1)

    def series(position: np.ndarray) -> np.ndarray:
        phase = GEAR_RATIO * np.asarray(position, dtype=np.float64)[..., None] * orders  # (n, 6, K)
        return np.einsum("nak,sak->sna", np.sin(phase), SENSOR_ANGLE_PROFILE[..., 0]) + np.einsum("nak,sak->sna", np.cos(phase), SENSOR_ANGLE_PROFILE[..., 1])

    return series(motor_position) - series(LOGGED_START_POSE[None])


#: The same for target_torque: 0.65 times the motor torque's residual in motion, plus its own
#: noise at rest (the fixture's target torques at rest scatter by 0.11-0.28 Nm).
TARGET_QUANT_SHARE = 0.65
#: target_torque's smooth part: ``TARGET_TORQUE_PER_VELOCITY x target velocity +
#: TARGET_TORQUE_PER_ACCELERATION x target acceleration`` per axis (Nm per rad/s, Nm per
#: rad/s^2). What the signal is inside the controller is not known; the fixture shows what it is
#: not. Over the first move of the fixture's three normal cycles (constant acceleration on every
#: axis from row ~52) it rises smoothly from its rest noise, in proportion to the axis's target
#: velocity (correlation 0.90-0.99 on axes 1-5, 0.34-0.45 on axis 6), without the step at the
#: acceleration's start that an inertial (M qdd) or Coulomb friction feed-forward makes, and with
#: signs that follow neither the motion (axes 2 and 5 move negatively and read positive) nor the
#: friction. Versions 1-17 logged the feed-forward's dynamic part (axis 1: 27-31 Nm seven rows
#: after the acceleration starts, where the fixture's reads 1.0-1.1 Nm, rising to 18-24 Nm over
#: 0.45 s). The coefficients are the least-squares fit without lag or constant of ``python
#: benchmarks/target_torque_fit.py`` (rows 20-96; residual 1.24 / 0.67 / 0.92 / 0.64 / 0.53 /
#: 0.65 Nm; a lag of the velocity, which that window cannot tell from the acceleration term under
#: a constant acceleration, lowers it to 1.03 on axis 1 and by 0-0.07 Nm elsewhere). Outside the
#: first move, which the fixture does not show, the same law is assumed.
TARGET_TORQUE_PER_VELOCITY = np.array([15.73, -27.11, 25.32, 14.15, -46.41, -1.76])
TARGET_TORQUE_PER_ACCELERATION = np.array([-0.73, -2.01, 2.29, 1.33, 1.37, 0.38])
TARGET_TORQUE_NOISE = np.array([0.147, 0.225, 0.281, 0.21, 0.109, 0.111])
#: target_torque's one-row events (version 20): for single rows the logged value of every axis of
#: a group departs from its neighbours together, axes 2-4 as one group and axes 1, 5 and 6 as
#: another, as if the controller's computation of that period had dropped its velocity term or
#: counted it twice. The fixture's four cycles show seven (the v18 dev log, part 5; the rows
#: ``TARGET_EVENT_ROWS``): the group's deviation from the mean of its two neighbour rows is, as a
#: multiple of the axis's velocity term of the law above (``TARGET_TORQUE_PER_VELOCITY`` x target
#: velocity), -1.21...-1.58 on axes 1-4 in five of them ("dropped"; the fitted law carries about
#: 3/4 of the velocity term it drops) and +0.79...+0.95 in two ("doubled"); axes 5 and 6 of the
#: second group move by other multiples of their small fitted terms (-0.39 / -0.68 and +0.09;
#: -8.7 / -9.2 and +8.3: axis 6's law barely follows the velocity, its events do). Per axis
#: ``TARGET_EVENT_RATIO`` holds the mean multiple of each kind (drop, double); the events come
#: at ``TARGET_EVENT_RATE`` per row in which any axis of the group moves (the fixture: 4 in 184
#: such rows on axes 2-4, 3 in 185 on axes 1, 5 and 6), a double with ``TARGET_EVENT_DOUBLE_SHARE``
#: (2 of the 7). They do not line up with the drives' bus slips nor with the time stamps' long
#: steps. Outside the first move, which the fixture does not show, the same law is assumed; at
#: rest the velocity term is 0 and so are the events.
TARGET_EVENT_GROUPS = ((1, 2, 3), (0, 4, 5))
TARGET_EVENT_ROWS = {755: {(1, 2, 3): (94,)}, 1702: {(1, 2, 3): (67,), (0, 4, 5): (63,)}, 1703: {(1, 2, 3): (73,), (0, 4, 5): (67,)}, 12: {(1, 2, 3): (89,), (0, 4, 5): (83,)}}
TARGET_EVENT_RATE = (4 / 184, 3 / 185)
TARGET_EVENT_DOUBLE_SHARE = 2 / 7
TARGET_EVENT_RATIO = np.array([[-1.37, -1.267, -1.30, -1.467, -0.535, -8.96], [0.87, 0.95, 0.79, 0.95, 0.09, 8.29]])


def target_torque_events(qd: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(m, 6) what target_torque's one-row events (``TARGET_EVENT_RATIO``) add to the rows of a
    cycle whose target velocities are ``qd`` (m, 6) (rad/s): per group of axes, each moving row
    is an event with ``TARGET_EVENT_RATE``, a double with ``TARGET_EVENT_DOUBLE_SHARE``."""
    m = len(qd)
    u = rng.random((len(TARGET_EVENT_GROUPS), 2, m))
    out = np.zeros((m, 6))
    for g, axes in enumerate(TARGET_EVENT_GROUPS):
        cols = list(axes)
        moving = (qd[:, cols] != 0.0).any(1)
        event = moving & (u[g, 0] < TARGET_EVENT_RATE[g])
        kind = (u[g, 1] < TARGET_EVENT_DOUBLE_SHARE).astype(int)
        out[:, cols] = event[:, None] * TARGET_EVENT_RATIO[kind][:, cols] * TARGET_TORQUE_PER_VELOCITY[cols] * qd[:, cols]
    return out


#: Lost motion of the gears between motor and output (rad, full width): the fixture's motor
#: positions at rest differ from the joint positions by amounts that vary from cycle to cycle
#: by up to 3e-5, 2e-4, 1e-4, 7e-4, 2e-5 and 1.2e-4 rad on axes 1-6.
LOST_MOTION = np.array([3e-5, 2e-4, 1e-4, 7e-4, 2e-5, 1.2e-4])
LOST_MOTION_RAMP_S = 0.05


def lost_motion(v: np.ndarray, still: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 6) offset of the motor angle against the output by the gears' lost motion."""
    return play_offset(v, still, LOST_MOTION, rng)


def play_offset(v: np.ndarray, still: np.ndarray, width: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 6) offset within a play (backlash or hysteresis) of full ``width`` (6,): taken up in
    the direction of motion while a joint moves (velocity ``v`` (n, 6)), somewhere within it at
    each standstill (``still`` (n, 6)), with transitions over ``LOST_MOTION_RAMP_S`` after the
    change."""
    n = len(v)
    out = 0.5 * width * np.tanh(v / 0.01)
    # one stream per axis, so that a standstill more or less on one axis (an anomaly changes
    # when the joints stand) draws nothing that another axis or another signal would have drawn
    base = int(rng.integers(2**62))
    for j in range(6):
        axis_rng = np.random.default_rng([base, j])
        edges = np.flatnonzero(np.diff(np.r_[0, still[:, j].astype(np.int8), 0]))
        for lo, hi in zip(edges[::2], edges[1::2]):
            out[lo:hi, j] = width[j] * (axis_rng.random() - 0.5)
    ramp = max(1, int(round(LOST_MOTION_RAMP_S / DT)))
    box = np.full(ramp, 1.0 / ramp)
    # causal: the play is taken up after the motion starts, not before
    padded = np.concatenate([np.repeat(out[:1], ramp, 0), out])
    return np.stack([np.convolve(padded[:, j], box)[ramp : ramp + n] for j in range(6)], 1)


#: Velocity below which a standing joint's static friction holds the motor (E): from then on
#: until the next move the encoder angle stays where it stopped (but for creep slips).
V_LOCK = 2e-3


def _locked_angle(q: np.ndarray, v: np.ndarray, still: np.ndarray) -> np.ndarray:
    """(n,) motor angle of one axis with static friction: during each standstill, from the step
    the motor slows below ``V_LOCK`` on, the angle stays at the locked value; after it the angle
    continues from there (the difference to the simulated angle is lost motion of the gear)."""
    out = q.copy()
    offset = 0.0
    edges = np.flatnonzero(np.diff(np.r_[0, still.astype(np.int8), 0]))
    pos = 0
    for lo, hi in zip(edges[::2], edges[1::2]):
        out[pos:lo] = q[pos:lo] + offset
        slow = np.flatnonzero(np.abs(v[lo:hi]) < V_LOCK)
        lock = lo + (slow[0] if len(slow) else hi - lo)
        out[lo:lock] = q[lo:lock] + offset
        if lock < hi:
            held = q[lock] + offset
            out[lock:hi] = held
            offset = held - q[hi - 1] if hi < len(q) else offset
        pos = hi
    out[pos:] = q[pos:] + offset
    return out


def motor_encoder(q: np.ndarray, v: np.ndarray, still: np.ndarray, creep_sign: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motor-side encoder angle and velocity as the drive measures them, at the simulation rate.

    q, v: (n, 6) simulated motor angle and velocity (joint side). still: (n, 6) bool: the
    target stands. creep_sign: (n, 6) direction of the held torque. Returns (position,
    velocity, slips) (n, 6): the encoder angle in counts (static friction holds a standing motor;
    ``_locked_angle``; ``CREEP_RATE`` slips of ``CREEP_STEP_MEDIAN`` counts; its floor is the
    count), and the count difference per bus period through the ``MOTOR_VEL_POLE`` filter, the
    filter's double-precision state (logged as float32 it decays after a count change through
    subnormals to exactly 0, as in the real file); and the slips' running sum in counts (a step
    function, part of the position: a slip has happened at a bus tick or not, so it is sampled
    at the nearest tick and not interpolated between two simulation steps).
    """
    angle = np.stack([_locked_angle(q[:, j], v[:, j], still[:, j]) for j in range(6)], 1)
    angle += lost_motion(v, still, rng)
    creep = np.zeros(q.shape, dtype=bool)
    slips = np.zeros(q.shape)
    # the slips' sizes from a child stream, so that ``rng``'s draws stay version 16's, one
    # stream per axis, drawn at the events only (a standstill more or less on one axis changes
    # no other axis's slips)
    base = int(_child_stream(rng, 4).integers(2**62))
    for j in range(6):
        if CREEP_RATE[j] > 0:
            creep[:, j] = still[:, j] & (rng.random(len(q)) < CREEP_RATE[j] * DT)
            events = np.flatnonzero(creep[:, j])
            size = CREEP_STEP_MEDIAN * np.exp(CREEP_STEP_LOG_STD * np.random.default_rng([base, j]).standard_normal(len(events)))
            step = np.zeros(len(q))
            step[events] = creep_sign[events, j] * size
            slips[:, j] = np.cumsum(step)
    angle = angle / MOTOR_COUNT + slips
    counts = np.floor(angle)
    diff = np.diff(counts, axis=0, prepend=counts[:1]) * (MOTOR_COUNT / DT)
    a = MOTOR_VEL_POLE
    # a creep slip falls at a random instant of the bus period: the drive's faster filter has
    # decayed it by a fraction of a period when the bus samples it (the real values at rest
    # spread evenly over 1e-3 ... 1e-13 rad/s on a log scale)
    diff[creep] *= a ** rng.random(creep.shape)[creep]
    velocity = lfilter(np.array([1 - a]), np.array([1, -a]), diff, axis=0)
    return angle, velocity, slips


@lru_cache(maxsize=16)
def _mode_filter(hz: float, zeta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = 2 * np.pi * hz
    b, a = bilinear([w * w], [1.0, 2 * zeta * w, w * w], fs=1.0 / DT)
    return b, a, lfilter_zi(b, a)


def _elastic_mode(tau: np.ndarray, hz: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Pass each column of ``tau`` (n, 6) through a lightly damped 2nd-order mode (unit DC gain)."""
    out = np.empty_like(tau)
    for i in range(tau.shape[1]):
        b, a, zi = _mode_filter(float(hz[i]), float(zeta[i]))
        out[:, i], _ = lfilter(b, a, tau[:, i], zi=zi * tau[0, i])
    return out


VALVE_CURRENT = 0.05  # A drawn from the IO supply by the energised vacuum valve
GRIPPER_ELECTRONICS = 0.03  # A drawn by the vacuum generator's controller and sensor while powered
EVACUATE_S, PULSE_EVERY_S, PULSE_S, BLOW_OFF_S = 0.15, 1.1, 0.05, 0.1


def vacuum_valve(command: np.ndarray, holding: np.ndarray) -> np.ndarray:
    """Valve state (n,) bool of a vacuum generator with air-saving control.

    Commanded on: the valve evacuates for EVACUATE_S; once the can seals the cup it only pulses
    briefly every PULSE_EVERY_S to make up for leakage; with no can sealing the cup (a can lost
    with the valve left on) it stays open. Commanded off: one blow-off pulse of BLOW_OFF_S.
    """
    n = len(command)
    valve = command & ~holding
    edges = np.flatnonzero(np.diff(command.astype(np.int8)))
    evac, every, pulse, blow = (int(round(x / DT)) for x in (EVACUATE_S, PULSE_EVERY_S, PULSE_S, BLOW_OFF_S))
    for e in edges:
        k = e + 1
        if command[k]:
            valve[k : k + evac] = True
            for j in range(k + evac + every, n, every):
                if command[j] and holding[j]:
                    valve[j : j + pulse] = True
        else:
            valve[k : k + blow] = True
    return valve


def machine_signals(
    arm: Arm,
    plan: Plan,
    motion: Motion,
    ff: Feedforward,
    scenario: Scenario,
    conditions: Conditions,
    rng: np.random.Generator,
    substeps: int,
    start: int = 0,
) -> dict[str, np.ndarray]:
    """All 130 machine signals at the output rate (every ``substeps``-th simulation step from
    step ``start``: the recorder's first row falls at a random phase of its period).

    Measured signals carry their sensor's noise, offset (``conditions``: current calibration at power-on,
    temperature drift) and quantisation; derived signals (powers) are computed from the measured
    values as the controller computes them; everything is logged as float32.
    """
    d = arm.drive
    c = robot_constants()
    idx = np.arange(start, plan.n, substeps)
    m = len(idx)
    # the drives' values reach the recorder from the latest tick of their own bus clock
    # (``BUS_PERIOD``): a delay ``lag`` (m, 6) (in simulation steps) that grows by 0.066 ms a row
    # and wraps every ~30 rows, at each drive's own phase (version 12: each joint position slips
    # with its motor position, each axis at its own row). The phases are in step with the
    # recording's start (version 19, ``BUS_SLIP_ROW``), but for a drive whose phase was set anew
    # (``BUS_RESYNC_SHARE``): the wrap falls just before the row drawn for each drive, so that
    # row's step is a tick longer.
    if substeps > 1:
        common_rows, own_rows = BUS_SLIP_WANDER_ROWS
        slip_row = BUS_SLIP_ROW + rng.normal(0.0, common_rows) + rng.normal(0.0, own_rows, 6)
        period = BUS_PERIOD / (SUBSTEPS * (DT - BUS_PERIOD))  # rows from one slip to the next
        anew = rng.random(6) < BUS_RESYNC_SHARE
        slip_row = np.where(anew, BUS_SLIP_ROW + rng.uniform(0.0, period, 6), slip_row)
        # a row's sample moves against the bus by ``drift`` (0.066 ms a row; whole rows are
        # whole ticks, so a fraction of a row is that fraction of the drift): the lag wraps half
        # a row before the drawn row (a measured slip row is the first row after its wrap), so
        # the first row with the fresh sample is the drawn row rounded
        drift = SUBSTEPS * (DT - BUS_PERIOD)
        at_wrap = start * DT + (slip_row - 0.5) * drift
        lag = np.mod(idx[:, None] * DT - at_wrap, BUS_PERIOD) / DT
    else:
        lag = np.zeros((m, 6))
    rows = np.broadcast_to(idx[:, None], (m, 6))
    before = np.maximum(rows - 1, 0)
    nearest = np.where(lag >= 0.5, before, rows)

    def at(x: np.ndarray, per_axis_rows: np.ndarray) -> np.ndarray:
        """x: (n, 6) at per-axis rows (m, 6)."""
        return np.take_along_axis(x, per_axis_rows, axis=0)

    def sampled(x: np.ndarray, at_rows: np.ndarray, rows_before: np.ndarray) -> np.ndarray:
        """A continuous plant quantity (n, 6) at ``at_rows`` (m, 6) as the drives sample it (``lag``)."""
        now = at(x, at_rows)
        return now - lag * (now - at(x, rows_before))

    def drive(x: np.ndarray) -> np.ndarray:
        """A continuous plant quantity (n, 6) at the recorder's rows as the drives sample it."""
        return sampled(x, rows, before)

    # the measured motion as logged: ``FEEDBACK_DELAY_STEPS`` older, sampled at the bus tick alike
    idx_fb = np.maximum(rows - FEEDBACK_DELAY_STEPS, 0)
    before_fb = np.maximum(idx_fb - 1, 0)
    nearest_fb = np.where(lag >= 0.5, before_fb, idx_fb)

    def feedback(x: np.ndarray) -> np.ndarray:
        """An encoder quantity (n, 6) as the controller logs it: ``drive`` on the delayed rows."""
        return sampled(x, idx_fb, before_fb)

    def noise(scale: np.ndarray | float, shape: tuple[int, ...] = (m, 6)) -> np.ndarray:
        return rng.standard_normal(shape) * scale

    # transmitted torque at the gear output (what the sensors see), with the elastic mode
    tau_link = motion.tau_motor - d.armature * motion.a - motion.friction
    tau_s = tau_link + d.mode_share * (_elastic_mode(tau_link, d.mode_hz, d.mode_zeta) - tau_link)
    if motion.tau_quant is not None:
        # the velocity loop's count-quantisation torque reaches the gear output only through the
        # joint's compliance, on every axis (the comment before ``SENSOR_ANGLE_PROFILE``): its part
        # of the rigid link torque less the part the mix above let through unfiltered
        q_link = motion.tau_quant * (ff.inertia / (ff.inertia + d.armature))
        tau_s = tau_s + (1.0 - d.mode_share) * (_elastic_mode(q_link, d.mode_hz, d.mode_zeta) - q_link)
    deflection = tau_s / d.stiffness
    # the gears' error as the fixture's fit gives it, a function of the logged motor angle
    error, error_rate = transmission_error(logged_angle(motion.q), JOINT_SIGNS * motion.v)
    error, error_rate = JOINT_SIGNS * error, JOINT_SIGNS * error_rate
    joint_pos = motion.q - deflection + error
    joint_vel = motion.v - np.gradient(deflection, DT, axis=0) + error_rate
    # the joint encoder reads its graduation error (``JOINT_SCALE_DIFFUSION``) in the position and
    # in the difference of its readings ``JOINT_VELOCITY_BASE_STEPS`` apart, the velocity
    scale = joint_scale_error(joint_pos)
    base = JOINT_VELOCITY_BASE_STEPS
    joint_vel = joint_vel + np.concatenate([np.zeros((base, 6)), scale[base:] - scale[:-base]]) / (base * DT)
    joint_pos = joint_pos + scale
    # the motors' torque: what the closed loop produced plus what static friction holds at rest
    held, held_sign = measured_hold(scenario.hold, plan.n)
    tau_motor = motion.tau_motor + held
    diq = np.gradient(tau_motor, DT, axis=0)
    # a standing motor: static friction holds it (exactly zero speed in the plant, ``dynamics``)
    still = motion.v == 0.0
    motor_angle, motor_vel, slips = motor_encoder(motion.q, motion.v, still, held_sign, rng)

    # drive quantities: continuous states interpolated at the bus tick, discrete ones (the
    # velocity loop's quantisation torque, the encoder's velocity filter) at the nearest tick
    v = drive(motion.v)
    tau_m = at(tau_motor, nearest)
    quant = at(motion.tau_quant, nearest) if motion.tau_quant is not None else np.zeros((m, 6))
    ts = drive(tau_s) + SENSOR_HELD_SHARE * at(held, nearest)
    jv = feedback(joint_vel)
    # the drive commutates with its own encoder reading (``motor_pos``); the log's is older
    motor_pos = f32(np.floor(drive(motor_angle)) * MOTOR_COUNT)
    # the logged motor position, in the robot's own convention (``logged_angle``): the encoder's
    # fine angle, not its count. The fixture's normal cycles' distinct values lie whole float32
    # ulps apart, down to two or three ulps (axis 3 at 2.2 rad: 2 ulps = 0.25 counts; axis 2 at
    # 1.58 rad: 3 ulps = 0.19 counts), so what the controller logs resolves far below a count;
    # the count (its floor) is what the drive commutates and differentiates (``motor_pos``, the
    # velocity). The angle's motion is interpolated at the bus tick; its slips, steps, are taken
    # at the nearest tick (interpolating them would split one slip in five over two rows)
    logged_pos = f32(logged_angle((feedback(motor_angle - slips) + at(slips, nearest_fb)) * MOTOR_COUNT))
    cos_d = np.cos(scenario.commutation_error)
    sin_d = np.sin(scenario.commutation_error)
    k_t = d.k_torque * conditions.magnet_scale
    resistance = d.resistance * conditions.resistance_scale

    iq_true = tau_m / (k_t * cos_d)
    id_true = 0.05 * v * iq_true + 0.2 * sin_d * v * np.sign(iq_true)
    # the drive commutates with its encoder: the Park transform's angle is the measured motor
    # angle (counts held at rest, creep slips, lost motion), not the true one
    theta = POLE_PAIRS * GEAR_RATIO * motor_pos.astype(np.float64)
    # the ripple compensation's current, at the logged motor angle (``RIPPLE_COMPENSATION``)
    # (fitted in the logged convention; here turned into the model's)
    i_comp = -JOINT_SIGNS * ripple_compensation(logged_pos) / d.k_torque
    iq_read = iq_true + i_comp + conditions.current_offset + IQ_NOISE * coloured(noise(1.0), NOISE_POLE["motor_iq"], substeps)
    id_read = id_true + conditions.id_offset + noise(ID_NOISE)
    # in motion the logged current and the torque estimate are two readings (``CURRENT_RIPPLE``,
    # ``TORQUE_OWN_NOISE``; drawn from a child stream, so that ``rng``'s draws stay version 12's)
    turning = ~at(still, nearest)
    own = _child_stream(rng, 1).standard_normal((2, m, 6))
    own = np.stack([coloured(o, NOISE_POLE["motor_iq"], substeps) for o in own])
    d_noise = turning * D_MOTION_NOISE * _child_stream(rng, 3).standard_normal((m, 6))
    iq, i_d = measured_currents(iq_read + turning * CURRENT_RIPPLE * own[0], id_read, theta)
    # the d-axis current's sinusoid and noise in motion are in its logged value, not in the phase
    # currents (``D_RIPPLE``; there the sinusoid would change how motor_iq's values repeat at rest)
    i_d = f32(i_d + d_ripple(logged_pos) + d_noise)
    iq_torque, _ = measured_currents(iq_read + turning * TORQUE_OWN_NOISE * own[1], id_read, theta)
    u = resistance * iq_true + d.inductance * at(diq, nearest) / (k_t * cos_d) + d.k_emf * conditions.magnet_scale * cos_d * v
    u = f32(u + noise(VOLT_NOISE))
    p_el = f32(u.astype(np.float64) * iq + resistance * i_d.astype(np.float64) ** 2)
    # the controller's torque estimate: the nominal torque constant times its own current reading
    # less the compensation's current
    motor_torque = f32((iq_torque.astype(np.float64) - i_comp) * d.k_torque)
    # the logged motor velocity's own noise while the motor turns by a count per bus period or
    # more (``MOTOR_VELOCITY_NOISE``; a child stream, so that ``rng``'s draws stay version 13's)
    turning_fb = np.abs(at(motion.v, nearest_fb)) >= MOTOR_COUNT / BUS_PERIOD
    mv = at(motor_vel, nearest_fb) + turning_fb * MOTOR_VELOCITY_NOISE * _child_stream(rng, 2).standard_normal((m, 6))
    hyst_a = play_offset(motion.v, still, c.hysteresis_a, rng)[idx]
    hyst_b = play_offset(motion.v, still, c.hysteresis_b, rng)[idx]
    # each sensor's reading error at the motor angle (``SENSOR_ANGLE_PROFILE``), in the model's sign
    angle_a, angle_b = JOINT_SIGNS * sensor_angle_profile(logged_pos)
    sens_a = f32(quantise(ts + angle_a + hyst_a + c.sensor_a_offset + conditions.zero_a + noise(SENSOR_NOISE), SENSOR_A_STEP, c.phase["torque_sensor_a"]))
    sens_b = f32(quantise(ts * c.sensor_b_gain + angle_b + hyst_b + c.sensor_b_offset + conditions.zero_b + noise(SENSOR_NOISE * 1.05), SENSOR_B_STEP, c.phase["torque_sensor_b"]))
    # the joint encoder's reading noise JOINT_VELOCITY_BASE_STEPS steps before the logged one
    # (the reading after it is drawn below, where version 11 drew the position's noise)
    reading_noise_before = noise(JOINT_POS_NOISE)

    # robot level
    p_total = p_el.astype(np.float64).sum(1)
    robot_current = 0.24 + np.maximum(p_total, -0.25 * np.abs(p_total)) / 46.0 + 0.006 * (iq.astype(np.float64) ** 2).sum(1)
    robot_current = np.maximum(robot_current + ROBOT_CURRENT_NOISE * coloured(noise(1.0, (m, 1)), NOISE_POLE["robot_current"], substeps)[:, 0], 0.12)
    bus = BUS_VOLTAGE * conditions.supply_scale
    robot_voltage = bus - 0.02 * robot_current + noise(ROBOT_VOLTAGE_NOISE, (m,))
    supply = robot_voltage[:, None] - c.supply_drop - c.supply_res * robot_current[:, None] + SUPPLY_NOISE * coloured(noise(1.0), NOISE_POLE["supply_voltage"], substeps)
    # the drives measure their supply and brake voltages with a gain that drifts with their temperature
    reading_gain = 1.0 + SUPPLY_READING_PER_K * conditions.warm_delta_k
    # brake holding voltage: a PWM stage on the axis supply that sags with the bus load
    nominal_supply = bus - c.supply_drop
    brake = 11.0 + c.brake_offset + 0.25 * (supply - nominal_supply) - 0.08 * robot_current[:, None] + noise(BRAKE_NOISE)
    supply = quantise(supply * reading_gain, SUPPLY_STEP, c.phase["supply_voltage"])
    # the same 20.1 mV converter as the supply voltage; its float conversion leaves one-ulp
    # differences between readings of the same level (the fixture's levels differ by 9.5e-7 V)
    brake = brake * reading_gain + brake_glitches(m, DT * substeps, rng)
    brake = quantise(brake, SUPPLY_STEP, c.phase["brake_voltage"]) + noise(6e-7)
    valve = vacuum_valve(motion.vacuum, motion.holding)[idx].astype(float)
    electronics = GRIPPER_ELECTRONICS if scenario.vacuum_on else 0.0  # a switched-off gripper draws nothing
    io_current = quantise(0.058 + electronics + VALVE_CURRENT * valve + noise(IO_CURRENT_NOISE, (m,)), IO_STEP)
    system_current = quantise(np.maximum(0.25 + 0.012 * np.abs(iq.astype(np.float64)).sum(1) + SYSTEM_CURRENT_NOISE * coloured(noise(1.0, (m, 1)), NOISE_POLE["system_current"], substeps)[:, 0], 0.1), IO_STEP)

    target_torque_noise = noise(TARGET_TORQUE_NOISE)
    reading_noise = noise(JOINT_POS_NOISE)
    if JOINT_VELOCITY_BASE_STEPS % substeps == 0:
        # the earlier reading is a logged row's (500 Hz: three rows back); otherwise it falls
        # between rows and its noise is the independent draw above
        back = JOINT_VELOCITY_BASE_STEPS // substeps
        reading_noise_before = np.concatenate([reading_noise_before[:back], reading_noise[:-back]])
    velocity_noise = (reading_noise - reading_noise_before) / (JOINT_VELOCITY_BASE_STEPS * DT)
    joint_velocity = f32(jv + velocity_noise)

    per_axis = {
        "target_position": logged_angle(plan.q[idx]),
        "target_velocity": plan.qd[idx],
        "target_acceleration": plan.qdd[idx],
        "target_torque": TARGET_TORQUE_PER_VELOCITY * plan.qd[idx]
        + TARGET_TORQUE_PER_ACCELERATION * plan.qdd[idx]
        + TARGET_QUANT_SHARE * quant
        + target_torque_noise
        # a child stream: the cycle's other draws stay version 19's
        + target_torque_events(plan.qd[idx], _child_stream(rng, 5)),
        "computed_inertia": ff.inertia[idx],
        "computed_torque": ff.rigid[idx],
        "motor_position": logged_pos,
        "motor_velocity": f32(mv),
        "joint_position": absolute_encoder(logged_angle(feedback(joint_pos) + c.joint_offset + reading_noise), c.phase["joint_position"]),
        "joint_velocity": joint_velocity,
        "motor_torque": motor_torque,
        "torque_sensor_a": sens_a,
        "torque_sensor_b": sens_b,
        "motor_iq": iq,
        "motor_id": i_d,
        "power_motor_el": p_el,
        # the controller's products of its own measured values, in float32
        "power_motor_mech": f32(motor_torque.astype(np.float64) * mv),
        "power_load_mech": f32(0.5 * (sens_a.astype(np.float64) + sens_b) * joint_velocity),
        "motor_voltage": u,
        "supply_voltage": supply,
        "brake_voltage": brake,
    }
    out: dict[str, np.ndarray] = {
        "robot_voltage": quantise(robot_voltage, ROBOT_VOLTAGE_STEP, c.phase["robot_voltage"][0]),
        "robot_current": quantise(robot_current, IO_STEP),
        "io_current": io_current,
        "system_current": system_current,
    }
    # the robot's own convention (``LOGGED_START_POSE``); the powers are products of the model's
    # values above and keep their sign
    for stem in SIGNED_STEMS:
        per_axis[stem] = JOINT_SIGNS * per_axis[stem]
    for axis in range(6):
        for stem in AXIS_SIGNAL_STEMS:
            out[f"{stem}_{axis + 1}"] = per_axis[stem][:, axis]
    assert tuple(out) == MACHINE_SIGNALS
    return {k: f32(v).astype(np.float64) for k, v in out.items()}
