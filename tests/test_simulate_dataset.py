"""Dataset-level checks: counts, file layout, determinism, atomic write, cache, CLI errors."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from vorausad import schema
from vorausad.cli.main import cli
from vorausad.errors import ConfigError, DataError
from vorausad.simulate import dataset as ds_mod
from vorausad.simulate import default_dataset, plan_cycles, read_events, simulate_dataset
from vorausad.simulate.anomalies import CATEGORY_SETTINGS
from vorausad.simulate.writer import EVENTS_KEY, arrow_schema

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"


def test_full_scale_counts_match_the_paper() -> None:
    specs = plan_cycles(1.0)
    assert len(specs) == 2122
    cats = np.array([s.category for s in specs])
    settings = np.array([s.setting for s in specs])
    assert ((cats == 12) & (settings == schema.TRAIN_SETTING)).sum() == 948
    assert ((cats == 12) & np.isin(settings, schema.NORMAL_TEST_SETTINGS)).sum() == 419
    for c, n in schema.PAPER_TEST_COUNTS.items():
        assert (cats == c).sum() == n
        assert set(settings[cats == c]) == set(CATEGORY_SETTINGS[c])  # every variant appears
    assert sorted(s.sample for s in specs) == list(range(2122))


def test_settings_belong_to_the_real_files_categories() -> None:
    """The real file's per-cycle table (real-file analysis, reports/cycle_metadata.csv): the
    cable collisions are settings 38-41, the cardboard ones 42-44, the misgrip only 45; every
    setting 0-71 belongs to exactly one anomaly category."""
    assert CATEGORY_SETTINGS[3] == (38, 39, 40, 41)
    assert CATEGORY_SETTINGS[4] == (42, 43, 44)
    assert CATEGORY_SETTINGS[5] == (45,)
    flat = [s for c in schema.ANOMALY_CATEGORIES for s in CATEGORY_SETTINGS[c]]
    assert sorted(flat) == list(range(72))
    assert [schema.SETTINGS[s] for s in CATEGORY_SETTINGS[3]] == ["CONNECTOR_TOP", "CONNECTOR_SIDE", "LAN", "STRIPE"]
    assert schema.SETTINGS[45] == "NO_VACUUM"


def test_sample_ids_run_in_the_real_files_order() -> None:
    """The real file (the analysis' per-cycle tables): ids 0-754 the anomalies by category and
    setting, 755-1702 the training normals, 1703-2121 the test normals PRE_B, BETWEEN_A..C;
    within a setting the ids follow the recording order."""
    specs = plan_cycles(1.0, seed=5)
    anomalous = [s for s in specs if s.category != schema.NORMAL_CATEGORY]
    assert [s.sample for s in anomalous] == list(range(755))
    assert [(s.category, s.setting) for s in anomalous] == sorted((s.category, s.setting) for s in anomalous)
    assert {s.setting for s in specs[755:1703]} == {schema.TRAIN_SETTING}
    assert [s.setting for s in specs[1703:]] == sorted(s.setting for s in specs[1703:])
    assert [sum(1 for s in specs if s.setting == t) for t in schema.NORMAL_TEST_SETTINGS] == [319, 37, 44, 19]
    for setting in range(77):
        orders = [s.order for s in specs if s.setting == setting]
        assert orders == sorted(orders), setting
    # the training normals were recorded before every test cycle
    assert max(s.order for s in specs[755:1703]) < min(s.order for s in specs if s.sample < 755 or s.sample >= 1703)


def test_small_scale_keeps_every_category() -> None:
    specs = plan_cycles(0.05, seed=3)
    cats = [s.category for s in specs]
    for c in schema.ANOMALY_CATEGORIES:
        assert cats.count(c) >= 3
        assert all(s.setting in CATEGORY_SETTINGS[c] for s in specs if s.category == c)
    assert cats.count(12) == round(948 * 0.05) + round(419 * 0.05)
    assert len({s.sample for s in specs}) == len(specs)


@pytest.mark.parametrize("kwargs, error", [({"hz": 250}, ConfigError), ({"scale": 0}, ConfigError), ({"scale": -1.0}, ConfigError), ({"workers": 0}, ConfigError)])
def test_bad_options_raise_config_error(tmp_path: Path, kwargs: dict, error: type) -> None:
    with pytest.raises(error):
        simulate_dataset(tmp_path / "x.parquet", **kwargs)


def test_existing_or_unwritable_output_raises_data_error(tmp_path: Path) -> None:
    existing = tmp_path / "x.parquet"
    existing.write_bytes(b"old")
    with pytest.raises(DataError, match="already exists"):
        simulate_dataset(existing)
    with pytest.raises(DataError, match="does not exist"):
        simulate_dataset(tmp_path / "missing" / "x.parquet")


@pytest.fixture
def tiny(monkeypatch: pytest.MonkeyPatch):
    """Cut the dataset to a few cycles (a train normal, a test normal, two anomalies)."""
    full = ds_mod.plan_cycles

    def few(scale: float = 1.0, *, hz: int = 100, seed: int = 0):
        specs = full(scale, hz=hz, seed=seed)
        pick = [next(s for s in specs if s.setting == 72), next(s for s in specs if s.setting in schema.NORMAL_TEST_SETTINGS)]
        pick += [next(s for s in specs if s.category == 2), next(s for s in specs if s.category == 10)]
        return sorted(pick, key=lambda s: s.sample)

    monkeypatch.setattr(ds_mod, "plan_cycles", few)
    monkeypatch.setattr(ds_mod, "BATCH_CYCLES", 2)
    return few


def test_file_has_the_official_layout_and_events(tmp_path: Path, tiny) -> None:
    out = simulate_dataset(tmp_path / "sim.parquet", scale=0.01, seed=5)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask
    pf = pq.ParquetFile(out)
    schema_ = pf.schema_arrow
    assert schema_.names == [schema.INDEX_COLUMN, *schema.ALL_COLUMNS]
    assert len(schema_.names) == 138
    assert pf.metadata.num_row_groups == 2
    for field, expected in zip(schema_, arrow_schema()):
        assert field.type == expected.type, field.name
    if FIXTURE.is_file():
        ref = pq.read_schema(FIXTURE)
        assert [(f.name, f.type) for f in schema_] == [(f.name, f.type) for f in ref]
    table = pf.read()
    n = table.num_rows
    np.testing.assert_array_equal(table.column("index").to_numpy(), np.arange(n))
    sample = table.column("sample").to_numpy()
    time = table.column("time").to_numpy()
    starts = np.r_[0, np.flatnonzero(np.diff(sample)) + 1]
    assert len(starts) == 4 and np.all(np.diff(sample) >= 0)
    assert np.all((time[starts] >= 0.0) & (time[starts] < 0.0101))  # the recorder's phase
    active = table.column("active").to_numpy()
    action = table.column("action").to_numpy()
    np.testing.assert_array_equal(active, action % 2)
    events = json.loads(pf.schema_arrow.metadata[EVENTS_KEY])
    anomalous = sorted(set(sample[table.column("anomaly").to_numpy()]))
    assert sorted(e["sample"] for e in events) == anomalous
    collision = [e for e in events if e["onset"] is not None]
    assert len(collision) == 1 and collision[0]["end"] >= collision[0]["onset"]
    assert read_events(out) == events
    import pandas as pd

    frame = pd.read_parquet(out)
    assert frame.index.name == "index" and list(frame.columns) == list(schema.ALL_COLUMNS)


def test_result_does_not_depend_on_worker_count(tmp_path: Path, tiny) -> None:
    one = simulate_dataset(tmp_path / "one.parquet", seed=2, workers=1)
    two = simulate_dataset(tmp_path / "two.parquet", seed=2, workers=2)
    assert pq.read_table(one).equals(pq.read_table(two))
    other = simulate_dataset(tmp_path / "other.parquet", seed=3, workers=1)
    a = pq.read_table(one).column("torque_sensor_a_2").to_numpy()
    b = pq.read_table(other).column("torque_sensor_a_2").to_numpy()
    assert len(a) != len(b) or not np.array_equal(a, b)


def test_interrupted_write_leaves_no_file(tmp_path: Path, tiny, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"n": 0}

    def progress(done: int, total: int) -> None:
        calls["n"] += 1
        if done >= 2:
            raise KeyboardInterrupt

    out = tmp_path / "sim.parquet"
    with pytest.raises(KeyboardInterrupt):
        simulate_dataset(out, progress=progress)
    assert not out.exists()
    assert os.listdir(tmp_path) == []


def test_default_dataset_is_generated_once_and_cached(tmp_path: Path, tiny, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("VORAUSAD_CACHE", str(tmp_path / "cache"))
    seen: list[tuple[int, int]] = []
    path = default_dataset(scale=0.02, progress=lambda d, t: seen.append((d, t)))
    assert path.parent == tmp_path / "cache" and path.is_file()
    assert ds_mod.SIMULATOR_VERSION in path.name and "0.02" in path.name
    assert seen[-1] == (4, 4)
    stamp = path.stat().st_mtime_ns
    assert default_dataset(scale=0.02) == path
    assert path.stat().st_mtime_ns == stamp


def test_cache_key_follows_the_simulator_code(monkeypatch: pytest.MonkeyPatch) -> None:
    fp = ds_mod.source_fingerprint()
    before = ds_mod.default_path(scale=0.5)
    assert len(fp) == 12 and fp in before.name
    ds_mod.source_fingerprint.cache_clear()
    monkeypatch.setattr(ds_mod, "SIMULATOR_VERSION", "999")  # any change of the hashed inputs
    try:
        assert ds_mod.source_fingerprint() != fp
        assert ds_mod.default_path(scale=0.5) != before
    finally:
        ds_mod.source_fingerprint.cache_clear()


# --- CLI ---------------------------------------------------------------------------------------
def _run(args: list[str]):
    return CliRunner().invoke(cli, ["simulate", *args])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--hz", "250"], "sample rate"),
        (["--scale", "0"], "scale"),
        (["--scale", "-0.5"], "scale"),
    ],
)
def test_cli_bad_options_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    result = _run(["--out", str(tmp_path / "x.parquet"), *args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]


def test_cli_unwritable_and_existing_output(tmp_path: Path) -> None:
    result = _run(["--out", str(tmp_path / "nope" / "x.parquet")])
    assert result.exit_code == 2 and result.output.strip().startswith("error:")
    existing = tmp_path / "x.parquet"
    existing.write_bytes(b"old")
    result = _run(["--out", str(existing), "--scale", "0.01"])
    assert result.exit_code == 2 and "already exists" in result.output
    assert existing.read_bytes() == b"old"


def test_cli_writes_file(tmp_path: Path, tiny) -> None:
    out = tmp_path / "x.parquet"
    out.write_bytes(b"old")
    result = _run(["--out", str(out), "--scale", "0.01", "--seed", "4", "--force"])
    assert result.exit_code == 0, result.output
    assert pq.ParquetFile(out).metadata.num_rows > 3000
