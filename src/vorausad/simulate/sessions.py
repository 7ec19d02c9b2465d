"""Recording sessions: the order in which the cell was recorded and what drifts with it.

The real file was recorded in sessions (paper, section on the dataset): the training normals
(PRE_A) first, then the test recordings, normal data and anomalies alternately, each recording
after a warm-up of half an hour. Between sessions and within them the cell is not the same: the
joints warm up (friction, winding resistance and magnet strength follow their temperature), the
torque sensors' zero drifts with their temperature, the drives calibrate their current offsets
at every power-on, the gears' friction differs from day to day at equal temperature, and the
lab's temperature differs from day to day. docs/simulator.md ("Sessions and drift") lists every
constant below with its source; E marks an assumption where no published number was found.

Recording plan (``recording_blocks``): a block is one recording (session) of one setting.
PRE_A comes first, one long recording on each of ``TRAIN_DAYS`` days. The test campaign runs
over ``TEST_DAYS`` days: the anomaly variants (one recording per setting, in random order) with
the normal recordings BETWEEN_A, BETWEEN_B and BETWEEN_C after a quarter, half and three
quarters of them; each day also holds recordings of PRE_B normals (at most
``PRE_B_RECORDING`` cycles each) at random places among its recordings (E: the real file's
setting names say only that PRE_B precedes the anomalies and BETWEEN_x lie between them; a
PRE_B recorded always first of a day would always be the coolest recording, unlike the real
file, whose PRE_B and BETWEEN false-alarm rates are alike). Every
recording is preceded by a set-up pause (the anomaly is installed; the joints cool) and a
30-minute warm-up. At the power-on of each day the drives calibrate their current offsets (E)
and each joint's friction takes the day's factor ``FRICTION_DAY_STD`` (E).

A consequence of the protocol: with a thermal time constant of 20-60 min a 30-minute warm-up
leaves the joints short of their operating temperature, so the long training recordings run
mostly warm while the short test recordings, each after a set-up pause, run cooler, with more
friction (the real file's test normals drift in their motor currents, not in their velocities).

``session_conditions`` turns the plan into per-cycle ``Conditions`` by running a first-order
thermal model of each joint through the days: heating towards ambient + ``JOINT_RISE_K`` while
the robot runs (warm-up and recording), cooling towards ambient in pauses, time constant
``THERMAL_TAU_S``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vorausad.schema import NORMAL_CATEGORY, NORMAL_TEST_SETTINGS, TRAIN_SETTING

#: Days over which the training normals were recorded: one (the paper: "up to a certain period of
#: time, only training data ... was recorded"; 948 cycles at CYCLE_PERIOD_S are 6.6 h, one working
#: day). E; version 4 had 2, see docs/simulator.md ("Sessions and drift") for the dev-set comparison.
TRAIN_DAYS = 1
#: Days of the test campaign (E). Each holds its share of the anomaly and BETWEEN recordings and
#: of the PRE_B normals, the latter in recordings at random places among the others.
TEST_DAYS = 4
#: Seconds from one recorded cycle to the next: the recorded cycle plus the unrecorded random
#: placement and the conveyor's return of the can (E).
CYCLE_PERIOD_S = 25.0
#: Warm-up before every recording (paper: "half an hour").
WARM_UP_S = 30 * 60.0
#: Set-up pause between two recordings of a day (the robot stands powered but idle while the
#: next anomaly is installed or the cell is reset), uniform in this range (E).
PAUSE_S = (20 * 60.0, 60 * 60.0)
#: PRE_B is recorded in recordings of at most this many cycles, spread over the test days (E).
PRE_B_RECORDING = 40
#: Lab temperature: nominal and day-to-day standard deviation, random walk over days (E: a lab
#: without climate control; UR uses 21 degC as the reference joint temperature).
AMBIENT_C, AMBIENT_DAY_STD_K = 21.0, 2.5
#: The test campaign's lab temperature against the training day's: the test days were recorded
#: after the training set, in other weeks (paper: training data first, then the test recordings),
#: so beyond the day-to-day walk their mean lab temperature differs by an offset of this std (E:
#: a lab without climate control follows the season; ISO 7730 / ASHRAE 55 comfort ranges span
#: 20-26 degC between the cooler and the warmer season).
CAMPAIGN_AMBIENT_STD_K = 4.0
#: Joint temperature rise above ambient in continuous operation, per axis (E: +10-25 K).
JOINT_RISE_K = np.array([22.0, 24.0, 20.0, 14.0, 12.0, 10.0])
#: Thermal time constant of a joint (E: 20-60 min).
THERMAL_TAU_S = 40 * 60.0
#: Friction change per kelvin of joint temperature (E: viscous -1...-2 %/K, Coulomb -0.3...-1 %/K).
VISCOUS_PER_K, COULOMB_PER_K = -0.015, -0.006
#: Copper winding resistance +0.393 %/K; NdFeB magnets (torque and back-EMF constant) -0.12 %/K.
COPPER_PER_K, MAGNET_PER_K = 0.00393, -0.0012
#: Torque-sensor full scale (Nm): 150 Nm (axes 1-3) and 28 Nm (axes 4-6), the UR5's joint torque
#: limits, kept in version 7 with the UR10 arm (E: the Yu-Cobot's sensor ranges are not published;
#: the hysteresis and zero drift scale with them, and the fixture's wrist sensors carry tiny
#: signals, axis 6: 0.07 Nm rms in the scan move).
SENSOR_FULL_SCALE = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
#: The joint torque sensors are not zeroed at power-on: a joint under gravity load has no known
#: zero, so their offsets are the calibration's (``sensors.SensorChannels.sensor_a_offset``, fixed
#: for the robot) plus the zero point's temperature drift below. Version 4 re-zeroed them at every
#: power-on with an error of 0.04 % FS; on the development set (seed 1) those per-day errors of
#: six sensors alone put the published PCA detector's false alarms at 0.53 (real 0.27), driven by
#: the means of the wrist sensors (docs/experiments/simulator-drift-dev.md).
#: What the sensors' zero does at a power-on: the strain-gauge amplifier's zero comes back only
#: within a repeatability (std, fraction of full scale, drawn per sensor at each day's power-on).
#: E: no datasheet number was found; strain-gauge transducers' warm-up drift after power-on lies
#: mostly in the first 20-30 min (HBM), i.e. within the warm-up before a recording, and its
#: remainder is bounded by the temperature coefficient's order (< 0.05 % FS per 10 K).
SENSOR_POWER_ON_STD_FS = 0.0
#: Zero-point temperature coefficient, bound as a fraction of full scale per kelvin (HBM: < 0.05 % FS / 10 K),
#: acting on the sensor's temperature difference from the calibration temperature ``AMBIENT_C``.
SENSOR_ZERO_TC_FS = 0.00005
#: Current-sensor offset left after the drives' start-up calibration (A, std) and its drift per
#: kelvin (TI INA240: ~0.1 mA/K). Before calibration a shunt amplifier's offset is 5-25 mA; the
#: fixture's motor_id means at rest agree within their noise (1-3 mA), which bounds the residual.
CURRENT_OFFSET_STD_A, CURRENT_DRIFT_A_PER_K = 0.0005, 0.0001
#: Day-to-day change of each joint's friction at equal temperature (std of the log of a factor on
#: its Coulomb and viscous parts, drawn per joint at each day's power-on). E: the grease film of a
#: strain-wave gear redistributes during a night's standstill; no published magnitude was found.
#: 0 since version 6. Version 5 had 0.02, chosen on the development set (seed 1) to give the test
#: normals the real file's drift of the motor currents; but seed 1's test campaign ran 5.3 K
#: warmer than its training day, which cancels the warm-up deficit of the test recordings, so that
#: value made up for one draw of the lab temperature, and with version 6's exact jerk profile the
#: independent per-joint jumps put the published PCA detector's false alarms at 0.85 (real 0.27;
#: docs/experiments/simulator-v6-dev.md). Kept as a constant for development grids.
FRICTION_DAY_STD = 0.0
#: 48 V supply: temperature coefficient of the set point with the lab temperature. A switching
#: supply regulates its output against a TL431-class shunt reference through a resistor divider;
#: the reference's typical drift is 4-6 mV over 0-70 degC (TI TL431 datasheet, "typical temperature
#: drift", i.e. an average 23-34 ppm/K, with its maximum near room temperature), the divider's
#: ratio adds about as much, so 50 ppm/K (0.005 %/K). Versions 4-9 used 0.02 %/K, the bound that
#: supply datasheets guarantee ("temperature coefficient +-0.02-0.03 %/degC"), not what one unit
#: does. With it the test campaign's lab temperature (std 4.7 K) moved the bus by 0.046 V (std),
#: whereas the fixture's one test-campaign cycle (sample 12) reads it only 0.020 V above the
#: training cycles (1.8 std at 50 ppm/K; docs/experiments/simulator-v10-dev.md).
SUPPLY_PER_K = 0.00005


@dataclass(frozen=True)
class Conditions:
    """The state of the cell when one cycle is recorded.

    Attributes:
        day, block: indices of the recording day and block (session) in recording order.
        ambient_c: lab temperature. joint_c: (6,) joint (gear, motor, sensor) temperatures.
        zero_a, zero_b: (6,) zero errors of the two torque sensors at this temperature (Nm).
        current_offset: (6,) offset of the iq measurement (A). id_offset: (6,) of the id one.
        friction_day: (6,) the day's friction factor per joint at equal temperature.
    """

    day: int = 0
    block: int = 0
    ambient_c: float = AMBIENT_C
    joint_c: np.ndarray = None  # type: ignore[assignment]
    zero_a: np.ndarray = None  # type: ignore[assignment]
    zero_b: np.ndarray = None  # type: ignore[assignment]
    current_offset: np.ndarray = None  # type: ignore[assignment]
    id_offset: np.ndarray = None  # type: ignore[assignment]
    friction_day: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        defaults = {"joint_c": AMBIENT_C + JOINT_RISE_K, "zero_a": np.zeros(6), "zero_b": np.zeros(6), "current_offset": np.zeros(6), "id_offset": np.zeros(6), "friction_day": np.ones(6)}
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.array(value, dtype=np.float64))

    @property
    def warm_delta_k(self) -> np.ndarray:
        """(6,) joint temperature minus the fully warm state at nominal ambient (the reference
        at which the drive constants of ``arm.default_drive`` hold)."""
        return self.joint_c - (AMBIENT_C + JOINT_RISE_K)

    @property
    def coulomb_scale(self) -> np.ndarray:
        return np.maximum(1.0 + COULOMB_PER_K * self.warm_delta_k, 0.2) * self.friction_day

    @property
    def viscous_scale(self) -> np.ndarray:
        return np.maximum(1.0 + VISCOUS_PER_K * self.warm_delta_k, 0.2) * self.friction_day

    @property
    def resistance_scale(self) -> np.ndarray:
        return 1.0 + COPPER_PER_K * self.warm_delta_k

    @property
    def magnet_scale(self) -> np.ndarray:
        return 1.0 + MAGNET_PER_K * self.warm_delta_k

    @property
    def supply_scale(self) -> float:
        return 1.0 + SUPPLY_PER_K * (self.ambient_c - AMBIENT_C)


NOMINAL = Conditions()


@dataclass(frozen=True)
class Block:
    """One recording (session): ``n`` consecutive cycles of one setting on one day."""

    category: int
    setting: int
    n: int
    day: int


def _split(category: int, setting: int, n: int, day: int) -> list[Block]:
    return [Block(category, setting, int(n), day)] if n > 0 else []


def recording_blocks(train: int, normal_test: dict[int, int], anomalies: list[tuple[int, int, int]], rng: np.random.Generator) -> list[Block]:
    """The recording order as recordings (sessions).

    train: number of PRE_A cycles. normal_test: setting -> count of the test normal settings.
    anomalies: (category, setting, count) per anomaly variant. Returns the recordings in order.
    """
    blocks: list[Block] = []
    sizes = np.diff(np.round(np.linspace(0, train, TRAIN_DAYS + 1)).astype(int))
    for day, n in enumerate(sizes):
        blocks += _split(NORMAL_CATEGORY, TRAIN_SETTING, int(n), day)
    first, *between = NORMAL_TEST_SETTINGS
    order = [anomalies[i] for i in rng.permutation(len(anomalies))]
    campaign: list[tuple[int, int, int]] = []
    for j, item in enumerate(order):
        for k, setting in enumerate(between):
            if j == round((k + 1) * len(order) / (len(between) + 1)) and normal_test.get(setting, 0):
                campaign.append((NORMAL_CATEGORY, setting, normal_test[setting]))
        campaign.append(item)
    for setting in between:  # too few anomaly recordings to place them among: append
        if normal_test.get(setting, 0) and all(s != setting for _, s, _ in campaign):
            campaign.append((NORMAL_CATEGORY, setting, normal_test[setting]))
    pre_b = np.diff(np.round(np.linspace(0, normal_test.get(first, 0), TEST_DAYS + 1)).astype(int))
    total = sum(n for _, _, n in campaign)
    day_of = [min(TEST_DAYS - 1, int(TEST_DAYS * sum(n for _, _, n in campaign[:i]) / max(total, 1))) for i in range(len(campaign))]
    for d in range(TEST_DAYS):
        todays: list[Block] = [b for (c, s, n), dd in zip(campaign, day_of) if dd == d for b in _split(c, s, n, TRAIN_DAYS + d)]
        parts = -(-int(pre_b[d]) // PRE_B_RECORDING)
        for size in np.diff(np.round(np.linspace(0, int(pre_b[d]), parts + 1)).astype(int)):
            # PRE_B recordings take random places among the day's recordings, so that they run
            # at the same thermal states as the anomaly recordings of the day
            todays.insert(int(rng.integers(0, len(todays) + 1)), Block(NORMAL_CATEGORY, first, int(size), TRAIN_DAYS + d))
        blocks += todays
    return blocks


def _relax(temp: np.ndarray, target: np.ndarray, seconds: float) -> np.ndarray:
    return target + (temp - target) * np.exp(-seconds / THERMAL_TAU_S)


def session_conditions(blocks: list[Block], rng: np.random.Generator) -> list[list[Conditions]]:
    """Per recording, the ``Conditions`` of each of its cycles, from the thermal model, the
    lab temperature of its day, the current calibration and the friction factor of the day's
    power-on. Deterministic for ``rng``'s
    state."""
    n_days = max(b.day for b in blocks) + 1 if blocks else 0
    ambient = AMBIENT_C + np.cumsum(rng.normal(0.0, AMBIENT_DAY_STD_K, n_days))
    ambient -= ambient.mean() - AMBIENT_C  # the walk wanders around the nominal lab temperature
    ambient[TRAIN_DAYS:] += rng.normal(0.0, CAMPAIGN_AMBIENT_STD_K)  # the test campaign's weeks
    # zero-point temperature coefficients of this robot's sensors (fixed for the robot)
    tc_a = rng.uniform(-1.0, 1.0, 6) * SENSOR_ZERO_TC_FS * SENSOR_FULL_SCALE
    tc_b = rng.uniform(-1.0, 1.0, 6) * SENSOR_ZERO_TC_FS * SENSOR_FULL_SCALE
    out: list[list[Conditions]] = []
    day = -1
    temp = np.zeros(6)
    for index, block in enumerate(blocks):
        if block.day != day:  # power-on after a night: joints at ambient; current calibration
            day = block.day
            temp = np.full(6, ambient[day])
            calibrated_at = temp.copy()
            iq_off = rng.normal(0.0, CURRENT_OFFSET_STD_A, 6)
            id_off = rng.normal(0.0, CURRENT_OFFSET_STD_A, 6)
            friction_day = np.exp(rng.normal(0.0, FRICTION_DAY_STD, 6))
            power_on_a = rng.normal(0.0, SENSOR_POWER_ON_STD_FS, 6) * SENSOR_FULL_SCALE
            power_on_b = rng.normal(0.0, SENSOR_POWER_ON_STD_FS, 6) * SENSOR_FULL_SCALE
        else:
            temp = _relax(temp, np.full(6, ambient[day]), rng.uniform(*PAUSE_S))
        hot = ambient[day] + JOINT_RISE_K
        temp = _relax(temp, hot, WARM_UP_S)
        cycles = []
        for _ in range(block.n):
            drift = temp - calibrated_at
            cycles.append(
                Conditions(
                    day=day,
                    block=index,
                    ambient_c=float(ambient[day]),
                    joint_c=temp.copy(),
                    zero_a=power_on_a + tc_a * (temp - AMBIENT_C),
                    zero_b=power_on_b + tc_b * (temp - AMBIENT_C),
                    current_offset=iq_off + CURRENT_DRIFT_A_PER_K * drift,
                    id_offset=id_off + CURRENT_DRIFT_A_PER_K * drift,
                    friction_day=friction_day.copy(),
                )
            )
            temp = _relax(temp, hot, CYCLE_PERIOD_S)
        out.append(cycles)
    return out
