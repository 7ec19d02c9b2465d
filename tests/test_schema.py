from vorausad import schema


def test_machine_signals_follow_the_file_order():
    assert len(schema.MACHINE_SIGNALS) == 130
    assert schema.MACHINE_SIGNALS[:5] == ("robot_voltage", "robot_current", "io_current", "system_current", "target_position_1")
    assert schema.MACHINE_SIGNALS[-1] == "brake_voltage_6"
    assert len(schema.ALL_COLUMNS) == 137 and schema.ALL_COLUMNS[:7] == schema.META_COLUMNS


def test_group_sizes_are_the_papers():
    sizes = {k: len(v) for k, v in schema.SIGNAL_GROUPS.items()}
    assert sizes["machine"] == 130
    assert sizes["electrical"] == 40 and sizes["mechanical"] == 90
    assert sizes["measured"] == 58 and sizes["computed"] == 72
    assert all(sizes[f"axis{a}"] == 21 for a in range(1, 7)) and sizes["robot"] == 4


def test_groups_partition_the_machine_signals():
    machine = set(schema.MACHINE_SIGNALS)
    for a, b in (("electrical", "mechanical"), ("measured", "computed")):
        ga, gb = set(schema.SIGNAL_GROUPS[a]), set(schema.SIGNAL_GROUPS[b])
        assert ga | gb == machine and not ga & gb
    assert "motor_iq_3" in schema.COMPUTED_SIGNALS and "torque_sensor_a_3" in schema.MEASURED_SIGNALS
    # every group keeps the file order
    order = {s: i for i, s in enumerate(schema.MACHINE_SIGNALS)}
    for group in schema.SIGNAL_GROUPS.values():
        assert [order[s] for s in group] == sorted(order[s] for s in group)


def test_ids():
    assert schema.CATEGORIES[0] == "AXIS_FRICTION" and schema.CATEGORIES[12] == "NORMAL_OPERATION"
    assert schema.SETTINGS[1] == "A1_B" and schema.SETTINGS[72] == "PRE_A" and schema.SETTINGS[76] == "BETWEEN_C"
    assert len(schema.SETTINGS) == 77
    assert schema.ACTIONS[0] == "VOID_1" and schema.ACTIONS[14] == "VOID_8" and schema.ACTIONS[9] == "TO_PLACE_PTP"
    assert sum(schema.PAPER_TEST_COUNTS.values()) == 755
