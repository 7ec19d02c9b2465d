"""The official loader on the real 4-cycle fixture and on edited copies of it."""

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from vorausad import schema
from vorausad.data import load_voraus
from vorausad.errors import ConfigError, DataError

FIXTURE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"
needs_fixture = pytest.mark.skipif(not FIXTURE.exists(), reason=f"real-data fixture not present at {FIXTURE}")


def _raw():
    return pq.read_table(FIXTURE)


def _write(table: pa.Table, tmp_path: Path, name: str = "edited.parquet") -> Path:
    path = tmp_path / name
    pq.write_table(table, path)
    return path


def _set_column(table: pa.Table, name: str, values: np.ndarray) -> pa.Table:
    i = table.column_names.index(name)
    return table.set_column(i, name, pa.array(values))


@needs_fixture
def test_fixture_splits_labels_and_signals():
    ds = load_voraus(FIXTURE)
    assert ds.train.sample_id.tolist() == [755, 1702]
    assert ds.test.sample_id.tolist() == [12, 1703]
    assert ds.test.category.tolist() == [0, 12] and ds.test.variant.tolist() == [1, 73]
    assert ds.test.anomaly.tolist() == [True, False] and not ds.train.anomaly.any()
    assert ds.signal_names == schema.MACHINE_SIGNALS
    assert ds.train.x.dtype == np.float32 and ds.train.x.shape == (2, 100, 130)
    assert ds.hz == 100.0


@needs_fixture
def test_mask_marks_real_rows_only():
    raw = _raw().to_pandas()
    ds = load_voraus(FIXTURE)
    counts = raw.groupby("sample").size()
    for ep in (ds.train, ds.test):
        for i, sid in enumerate(ep.sample_id):
            n = int(counts[sid])
            assert ep.mask[i, :n].all() and not ep.mask[i, n:].any()
            assert (ep.x[i, n:] == 0).all()


@needs_fixture
def test_standardisation_uses_training_rows_only():
    raw = _raw().to_pandas()
    ds = load_voraus(FIXTURE)
    train_rows = raw[raw.setting == 72]
    sig = "motor_iq_2"
    j = ds.signal_names.index(sig)
    assert ds.scaler.mean[j] == pytest.approx(train_rows[sig].mean(), rel=1e-6, abs=1e-9)
    assert ds.scaler.std[j] == pytest.approx(train_rows[sig].std(ddof=0), rel=1e-4)
    real = ds.train.x[ds.train.mask][:, j]
    assert real.mean() == pytest.approx(0.0, abs=1e-4)
    # test values use the training statistics, not their own
    test_rows = raw[raw["sample"] == 12][sig].to_numpy()
    expect = (test_rows - train_rows[sig].mean()) / train_rows[sig].std(ddof=0)
    np.testing.assert_allclose(ds.test.x[0, : len(test_rows), j], expect, rtol=1e-4, atol=1e-4)


@needs_fixture
def test_frequency_divider_counts_rows_per_cycle():
    raw = _raw().to_pandas()
    ds = load_voraus(FIXTURE, frequency_divider=3, signals=["joint_position_1"])
    assert ds.hz == pytest.approx(100 / 3)
    for ep in (ds.train, ds.test):
        for i, sid in enumerate(ep.sample_id):
            rows = raw[raw["sample"] == sid]["joint_position_1"].to_numpy()[::3]
            got = ep.x[i, ep.mask[i], 0] * ds.scaler.std[0] + ds.scaler.mean[0]
            np.testing.assert_allclose(got, rows, rtol=1e-5, atol=1e-5)


@needs_fixture
def test_pads_to_longest_training_cycle_and_truncates_longer_test_cycles(tmp_path):
    table = _raw()
    # drop the last 10 rows of training cycle 755 and 1702 -> training max = 90, test cycles are longer
    sample = table.column("sample").to_numpy()
    pos = np.zeros(len(sample), dtype=int)
    for s in np.unique(sample):
        idx = np.flatnonzero(sample == s)
        pos[idx] = np.arange(len(idx))
    keep = ~(np.isin(sample, [755, 1702]) & (pos >= 90))
    path = _write(table.filter(pa.array(keep)), tmp_path)
    ds = load_voraus(path)
    assert ds.train.n_steps == 90 and ds.test.n_steps == 90
    assert ds.test.mask.all()
    assert ds.source["truncated_test_cycles"] == 2


@needs_fixture
def test_signal_groups_and_globs():
    ds = load_voraus(FIXTURE, signals="electrical")
    assert ds.signal_names == schema.ELECTRICAL_SIGNALS
    ds = load_voraus(FIXTURE, signals="torque_sensor_*_2,robot_voltage")
    assert ds.signal_names == ("robot_voltage", "torque_sensor_a_2", "torque_sensor_b_2")


@needs_fixture
def test_train_fraction_is_a_seeded_subset():
    a = load_voraus(FIXTURE, train_fraction=0.5, seed=3)
    b = load_voraus(FIXTURE, train_fraction=0.5, seed=3)
    assert len(a.train) == 1 and a.train.sample_id.tolist() == b.train.sample_id.tolist()
    seen = {int(load_voraus(FIXTURE, train_fraction=0.5, seed=s).train.sample_id[0]) for s in range(8)}
    assert seen == {755, 1702}
    with pytest.raises(ConfigError, match="train_fraction"):
        load_voraus(FIXTURE, train_fraction=0.0)


@needs_fixture
def test_unknown_signal_suggests_close_matches():
    with pytest.raises(ConfigError, match=r"unknown signal or signal group 'motor_iq_7'.*did you mean"):
        load_voraus(FIXTURE, signals=["motor_iq_7"])
    with pytest.raises(ConfigError, match="electrical"):
        load_voraus(FIXTURE, signals="electrcal")


def test_missing_file():
    with pytest.raises(DataError, match="file not found"):
        load_voraus("/no/such/file.parquet")


def test_not_parquet(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00\x01garbage")
    with pytest.raises(DataError, match="neither a parquet file nor a CSV"):
        load_voraus(p)
    q = tmp_path / "trunc.parquet"
    q.write_bytes(b"PAR1" + b"\x00" * 50)
    with pytest.raises(DataError, match="truncated or corrupt"):
        load_voraus(q)


@needs_fixture
def test_missing_required_columns_are_named(tmp_path):
    path = _write(_raw().drop_columns(["setting", "anomaly"]), tmp_path)
    with pytest.raises(DataError, match="lacks required column.*anomaly, setting"):
        load_voraus(path)


@needs_fixture
def test_non_numeric_signal(tmp_path):
    table = _raw()
    table = _set_column(table, "motor_iq_1", np.array(["a"] * table.num_rows))
    path = _write(table, tmp_path)
    with pytest.raises(DataError, match="'motor_iq_1' is not numeric"):
        load_voraus(path)


@needs_fixture
def test_nan_is_reported_with_cycle_and_signal_and_policies_work(tmp_path):
    table = _raw()
    values = table.column("motor_iq_3").to_numpy().copy()
    sample = table.column("sample").to_numpy()
    row = int(np.flatnonzero(sample == 1703)[10])
    values[row] = np.nan
    values[int(np.flatnonzero(sample == 1703)[11])] = np.inf
    path = _write(_set_column(table, "motor_iq_3", values), tmp_path)
    with pytest.raises(DataError, match=r"NaN in cycle 1703, signal 'motor_iq_3'.*nan-policy"):
        load_voraus(path)
    dropped = load_voraus(path, nan_policy="drop-cycle")
    assert dropped.test.sample_id.tolist() == [12]
    filled = load_voraus(path, nan_policy="interpolate", signals=["motor_iq_3"])
    x = filled.test.x[filled.test.sample_id.tolist().index(1703), :, 0]
    assert np.isfinite(x).all()
    assert x[10] == pytest.approx(x[9] + (x[12] - x[9]) / 3, abs=1e-4)  # on the line from step 9 to 12
    assert x[11] == pytest.approx(x[9] + 2 * (x[12] - x[9]) / 3, abs=1e-4)
    with pytest.raises(ConfigError, match="NaN policy"):
        load_voraus(path, nan_policy="ignore")  # type: ignore[arg-type]


@needs_fixture
def test_short_cycle(tmp_path):
    with pytest.raises(DataError, match=r"cycle \d+ has \d+ rows, fewer than the minimum of 120"):
        load_voraus(FIXTURE, min_rows=120)


@needs_fixture
def test_label_varying_within_cycle(tmp_path):
    table = _raw()
    cat = table.column("category").to_numpy().copy()
    sample = table.column("sample").to_numpy()
    cat[np.flatnonzero(sample == 12)[50]] = 3
    path = _write(_set_column(table, "category", cat), tmp_path)
    with pytest.raises(DataError, match="label 'category' varies within cycle 12"):
        load_voraus(path)


@needs_fixture
def test_non_contiguous_cycle(tmp_path):
    table = _raw()
    sample = table.column("sample").to_numpy()
    order = np.concatenate([np.flatnonzero(sample == 755)[:50], np.flatnonzero(sample == 12), np.flatnonzero(sample == 755)[50:],
                            np.flatnonzero(sample == 1702), np.flatnonzero(sample == 1703)])
    path = _write(table.take(pa.array(order)), tmp_path)
    with pytest.raises(DataError, match="rows of cycle 755 are not contiguous"):
        load_voraus(path)


@needs_fixture
def test_empty_train_split(tmp_path):
    table = _raw()
    setting = table.column("setting").to_numpy().copy()
    setting[setting == 72] = 73
    path = _write(_set_column(table, "setting", setting), tmp_path)
    with pytest.raises(DataError, match="train split is empty"):
        load_voraus(path)


def test_events_are_read_only_when_asked(official_parquet, tmp_path):
    table = pq.read_table(official_parquet)
    anomalous = np.unique(table.filter(pc.field("anomaly")).column("sample").to_numpy())
    events = [{"sample": int(anomalous[0]), "onset": 0.12, "end": None}, {"sample": int(anomalous[1]), "onset": None, "end": None}]
    import json

    table = table.replace_schema_metadata({b"vorausad.events": json.dumps(events).encode()})
    path = _write(table, tmp_path, "events.parquet")
    assert load_voraus(path).test.onset is None
    ds = load_voraus(path, with_events=True)
    i = ds.test.sample_id.tolist().index(int(anomalous[0]))
    assert ds.test.onset[i] == pytest.approx(0.12) and np.isnan(ds.test.end[i])
    assert np.isnan(ds.test.onset[ds.test.normal]).all()


def test_synthetic_official_file(official_parquet):
    ds = load_voraus(official_parquet)
    assert len(ds.train) == 6 and len(ds.test) == 7
    assert set(ds.test.category[ds.test.anomaly].tolist()) == {0, 1, 2}


def test_same_table_ignores_layout_and_metadata_but_not_values(tmp_path):
    from vorausad.data.files import same_table

    x = np.arange(1000, dtype=np.float64)
    x[7] = np.nan
    table = pa.table({"sample": np.repeat(np.arange(10), 100), "v": x, "w": x.astype(np.float32)})
    pq.write_table(table, tmp_path / "a.parquet", row_group_size=100)
    # another layout, compression and key-value metadata, the same rows: the same table
    pq.write_table(table.replace_schema_metadata({"simulator": "other build"}), tmp_path / "b.parquet", row_group_size=333, compression="zstd")
    assert same_table(tmp_path / "a.parquet", tmp_path / "b.parquet")
    assert same_table(tmp_path / "a.parquet", tmp_path / "b.parquet", batch_rows=64)
    changed = x.copy()
    changed[999] += 1e-9
    pq.write_table(table.set_column(1, "v", pa.array(changed)), tmp_path / "c.parquet")
    assert not same_table(tmp_path / "a.parquet", tmp_path / "c.parquet")
    pq.write_table(table.select(["sample", "w", "v"]), tmp_path / "d.parquet")  # other column order
    assert not same_table(tmp_path / "a.parquet", tmp_path / "d.parquet")
    pq.write_table(table.slice(0, 999), tmp_path / "e.parquet")
    assert not same_table(tmp_path / "a.parquet", tmp_path / "e.parquet")
    # ground-truth events in the metadata are data: other events, another table
    events = table.replace_schema_metadata({"vorausad.events": "[1, 2]"})
    pq.write_table(events, tmp_path / "g.parquet")
    pq.write_table(events.replace_schema_metadata({"vorausad.events": "[1, 3]"}), tmp_path / "h.parquet")
    assert not same_table(tmp_path / "g.parquet", tmp_path / "h.parquet") and not same_table(tmp_path / "a.parquet", tmp_path / "g.parquet")
    # nulls and NaN at the same rows: the same table
    with_null = table.set_column(1, "v", pa.array([None if i == 3 else v for i, v in enumerate(x.tolist())], pa.float64()))
    pq.write_table(with_null, tmp_path / "n1.parquet")
    pq.write_table(with_null, tmp_path / "n2.parquet", row_group_size=250)
    assert same_table(tmp_path / "n1.parquet", tmp_path / "n2.parquet")
    assert not same_table(tmp_path / "n1.parquet", tmp_path / "a.parquet")
    (tmp_path / "f.parquet").write_text("not parquet")
    with pytest.raises(DataError):
        same_table(tmp_path / "a.parquet", tmp_path / "f.parquet")


def test_aligned_batches_cut_two_streams_to_the_same_rows():
    from vorausad.data.files import _aligned_batches

    rows = pa.record_batch({"v": np.arange(10)})
    xs = iter([rows.slice(0, 3), rows.slice(3, 7)])
    ys = iter([rows.slice(0, 5), rows.slice(5, 1), rows.slice(6, 4)])
    pairs = list(_aligned_batches(xs, ys))
    assert [len(x) for x, _ in pairs] == [3, 2, 1, 4]
    assert all(x.equals(y) for x, y in pairs)
