"""The voraus-AD file layout: one source of truth for names, ids and signal groups.

Everything that needs a column name, a category id, a setting (variant) id, an action id or a
signal group imports it from here. Nothing in this module reads a file.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from types import MappingProxyType

N_AXES = 6

#: Meta columns, in file order. They label the data and must never be fed to a model.
META_COLUMNS: tuple[str, ...] = ("time", "sample", "anomaly", "category", "setting", "action", "active")

#: The four robot-level signals, in file order.
ROBOT_SIGNALS: tuple[str, ...] = ("robot_voltage", "robot_current", "io_current", "system_current")

#: The 21 per-axis signal stems, in file order (column = f"{stem}_{axis}", axis 1..6).
AXIS_SIGNAL_STEMS: tuple[str, ...] = (
    "target_position",
    "target_velocity",
    "target_acceleration",
    "target_torque",
    "computed_inertia",
    "computed_torque",
    "motor_position",
    "motor_velocity",
    "joint_position",
    "joint_velocity",
    "motor_torque",
    "torque_sensor_a",
    "torque_sensor_b",
    "motor_iq",
    "motor_id",
    "power_motor_el",
    "power_motor_mech",
    "power_load_mech",
    "motor_voltage",
    "supply_voltage",
    "brake_voltage",
)

#: The 130 machine signals in file order.
MACHINE_SIGNALS: tuple[str, ...] = ROBOT_SIGNALS + tuple(
    f"{stem}_{axis}" for axis in range(1, N_AXES + 1) for stem in AXIS_SIGNAL_STEMS
)

#: All 137 columns of the official file, in order (the parquet file also carries a pandas
#: index column named ``index`` in front of them).
ALL_COLUMNS: tuple[str, ...] = META_COLUMNS + MACHINE_SIGNALS
INDEX_COLUMN = "index"

#: Arrow/numpy dtypes of the official file.
META_DTYPES: Mapping[str, str] = MappingProxyType(
    {
        "time": "float64",
        "sample": "int64",
        "anomaly": "bool",
        "category": "int64",
        "setting": "int64",
        "action": "uint8",
        "active": "int64",
    }
)
SIGNAL_DTYPE = "float64"

#: Anomaly categories (id -> name). 12 is the normal class.
CATEGORIES: Mapping[int, str] = MappingProxyType(
    {
        0: "AXIS_FRICTION",
        1: "AXIS_WEIGHT",
        2: "COLLISION_FOAM",
        3: "COLLISION_CABLE",
        4: "COLLISION_CARTON",
        5: "MISS_CAN",
        6: "LOSE_CAN",
        7: "CAN_WEIGHT",
        8: "ENTANGLED",
        9: "INVALID_POSITION",
        10: "MOTOR_COMMUTATION",
        11: "WOBBLING_STATION",
        12: "NORMAL_OPERATION",
    }
)
NORMAL_CATEGORY = 12
ANOMALY_CATEGORIES: tuple[int, ...] = tuple(range(12))

#: Row labels of the paper's results table, per category id.
CATEGORY_LABELS: Mapping[int, str] = MappingProxyType(
    {
        0: "Add. Friction",
        1: "Add. axis weight",
        2: "Coll. foam",
        3: "Coll. cables",
        4: "Coll. cardboard",
        5: "Misgrip can",
        6: "Losing can",
        7: "Var. can weight",
        8: "Cable at robot",
        9: "Invalid grip. pos.",
        10: "Miscommutation",
        11: "Unstable platform",
        12: "Normal",
    }
)

#: Anomalies per category in the real test split (948 train normals, 419 test normals).
PAPER_TEST_COUNTS: Mapping[int, int] = MappingProxyType(
    {0: 144, 1: 156, 2: 72, 3: 48, 4: 22, 5: 11, 6: 74, 7: 80, 8: 10, 9: 12, 10: 89, 11: 37}
)
PAPER_TRAIN_NORMALS = 948
PAPER_TEST_NORMALS = 419

_SETTING_NAMES = (
    "A1_A A1_B A2_A A2_B A3_A A3_B A3_C A4_A A4_B A4_C A5_A A5_B A6_A A6_B "
    "A1_115G A1_231G A1_500G A2_500G A2_231G A2_115G A3_115G A3_231G A3_500G "
    "A4_500G A4_231G A4_115G A5_115G A5_231G A5_500G A6_500G A6_231G A6_115G "
    "LARGE_FULL SMALL_FULL SMALL_STRIPE SMALL_HANGING_FULL LARGE_HANGING_FULL "
    "SMALL_HANGING_STRIPE CONNECTOR_TOP CONNECTOR_SIDE LAN STRIPE FULL_A FULL_B "
    "CONVEYOR NO_VACUUM DEFECT_GRIPPER_DROP_CAN DROP_1400MS DROP_1100MS DROP_100MS "
    "DROP_200MS LOSE_200MS LOSE_300MS LOSE_PLACE_100MS DECREASE_95G DECREASE_165G "
    "EMPTY INCREASE_242G INCREASE_373G INCREASE_407G CABLE PICK A1_HIGH A1_MEDIUM "
    "A2_MEDIUM A3_MEDIUM A4_MEDIUM A5_MEDIUM A6_MEDIUM LOW_DAMPING MEDIUM_DAMPING "
    "HIGH_DAMPING PRE_A PRE_B BETWEEN_A BETWEEN_B BETWEEN_C"
).split()

#: Settings (variants, id -> name). The official train split is setting 72 (PRE_A).
SETTINGS: Mapping[int, str] = MappingProxyType(dict(enumerate(_SETTING_NAMES)))
TRAIN_SETTING = 72
NORMAL_TEST_SETTINGS: tuple[int, ...] = (73, 74, 75, 76)

#: Actions (id -> name), per row.
ACTIONS: Mapping[int, str] = MappingProxyType(
    dict(
        enumerate(
            (
                "VOID_1 TO_SCAN_PTP VOID_2 OVER_OBJECT_PTP VOID_3 DOWN_PICK_LIN VOID_4 "
                "UP_PICK_LIN VOID_5 TO_PLACE_PTP VOID_6 DOWN_PLACE_LIN VOID_7 UP_PLACE_LIN VOID_8"
            ).split()
        )
    )
)


def signal_stem(name: str) -> str:
    """``supply_voltage_3`` -> ``supply_voltage``: a per-axis signal's stem; a robot-level signal
    (``robot_voltage``) is its own."""
    stem, _, axis = name.rpartition("_")
    return stem if axis.isdigit() and stem else name


def axis_signals(stems: tuple[str, ...] | list[str], axes: range = range(1, N_AXES + 1)) -> tuple[str, ...]:
    """Per-axis column names for ``stems`` on ``axes``, in file order."""
    wanted = set(stems)
    return tuple(f"{stem}_{a}" for a in axes for stem in AXIS_SIGNAL_STEMS if stem in wanted)


def _in_file_order(names: set[str]) -> tuple[str, ...]:
    return tuple(s for s in MACHINE_SIGNALS if s in names)


_ELECTRICAL_STEMS = ("motor_iq", "motor_id", "power_motor_el", "motor_voltage", "supply_voltage", "brake_voltage")
_MEASURED_STEMS = (
    "motor_position",
    "motor_velocity",
    "joint_position",
    "joint_velocity",
    "torque_sensor_a",
    "torque_sensor_b",
    "motor_voltage",
    "supply_voltage",
    "brake_voltage",
)

ELECTRICAL_SIGNALS = _in_file_order(set(ROBOT_SIGNALS) | set(axis_signals(_ELECTRICAL_STEMS)))
MECHANICAL_SIGNALS = _in_file_order(set(MACHINE_SIGNALS) - set(ELECTRICAL_SIGNALS))
MEASURED_SIGNALS = _in_file_order(set(ROBOT_SIGNALS) | set(axis_signals(_MEASURED_STEMS)))
COMPUTED_SIGNALS = _in_file_order(set(MACHINE_SIGNALS) - set(MEASURED_SIGNALS))

#: Named signal groups: the paper's ablation groups, the robot level, and one group per axis.
SIGNAL_GROUPS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "machine": MACHINE_SIGNALS,
        "electrical": ELECTRICAL_SIGNALS,
        "mechanical": MECHANICAL_SIGNALS,
        "measured": MEASURED_SIGNALS,
        "computed": COMPUTED_SIGNALS,
        "robot": ROBOT_SIGNALS,
        **{f"axis{a}": axis_signals(AXIS_SIGNAL_STEMS, range(a, a + 1)) for a in range(1, N_AXES + 1)},
    }
)


def close_matches(name: str, candidates: tuple[str, ...] | list[str], n: int = 3) -> list[str]:
    """Up to ``n`` names from ``candidates`` that look like ``name`` (for error messages)."""
    return difflib.get_close_matches(name, list(candidates), n=n, cutoff=0.6)


def category_name(category: int) -> str:
    """Name of a category id; ``"CATEGORY_<id>"`` for ids outside the official table."""
    return CATEGORIES.get(int(category), f"CATEGORY_{int(category)}")


def setting_name(setting: int) -> str:
    """Name of a setting (variant) id; ``"SETTING_<id>"`` for ids outside the official table."""
    return SETTINGS.get(int(setting), f"SETTING_{int(setting)}")
