"""The generic long-table format (your own robot's data) in CSV and parquet."""


import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from vorausad.data import load_episodes
from vorausad.errors import ConfigError, DataError


def _table(n_cycles=10, rows=30, anomalous=(7, 9), categories=True, split=False, seed=0) -> pa.Table:
    rng = np.random.default_rng(seed)
    cols: dict[str, list] = {"sample": [], "time": [], "anomaly": [], "torque_1": [], "torque_2": [], "current_1": []}
    if categories:
        cols["category"] = []
    if split:
        cols["split"] = []
    for c in range(n_cycles):
        n = rows - (c % 3)
        t = np.arange(n) * 0.02
        cols["sample"].append(np.full(n, 100 + c))
        cols["time"].append(t)
        is_anom = c in anomalous
        cols["anomaly"].append(np.full(n, is_anom))
        cols["torque_1"].append(np.sin(t * 3) + rng.normal(0, 0.01, n) + (3.0 if is_anom else 0.0))
        cols["torque_2"].append(np.cos(t * 2) + rng.normal(0, 0.01, n))
        cols["current_1"].append(2 * np.sin(t * 3) + rng.normal(0, 0.01, n))
        if categories:
            cols["category"].append(np.full(n, ("collision" if c == 7 else "wear") if is_anom else "ok", dtype=object))
        if split:
            cols["split"].append(np.full(n, "train" if c < 4 else "test", dtype=object))
    return pa.table({k: np.concatenate(v) for k, v in cols.items()})


def test_parquet_with_default_split_rule(tmp_path):
    path = tmp_path / "cell.parquet"
    pq.write_table(_table(), path)
    ds = load_episodes(path)
    # 8 normal cycles (all but 107, 109): the first 70 % (5) train, in file order
    assert ds.train.sample_id.tolist() == [100, 101, 102, 103, 104]
    assert sorted(ds.test.sample_id.tolist()) == [105, 106, 107, 108, 109]
    assert ds.signal_names == ("torque_1", "torque_2", "current_1")
    assert ds.hz == 50.0
    assert ds.train.n_steps == 30 and ds.train.lengths.tolist() == [30, 29, 28, 30, 29]
    names = {ds.test.category_name(c) for c in ds.test.category[ds.test.anomaly]}
    assert names == {"collision", "wear"}
    assert {ds.test.category_name(c) for c in ds.test.category[ds.test.normal]} == {"NORMAL"}


def test_csv_with_split_column_and_globs(tmp_path):
    path = tmp_path / "cell.csv"
    pacsv.write_csv(_table(split=True, anomalous=(8,)), path)
    ds = load_episodes(path, signals="torque_*")
    assert ds.train.sample_id.tolist() == [100, 101, 102, 103]
    assert len(ds.test) == 6
    assert ds.signal_names == ("torque_1", "torque_2")


def test_anomalous_cycle_in_train_split_is_an_error(tmp_path):
    path = tmp_path / "cell.csv"
    pacsv.write_csv(_table(split=True, anomalous=(2,)), path)
    with pytest.raises(DataError, match="training cycle 102 is labelled anomalous"):
        load_episodes(path)


def test_without_labels_every_cycle_is_normal(tmp_path):
    t = _table(categories=False).drop_columns(["anomaly"])
    path = tmp_path / "plain.parquet"
    pq.write_table(t, path)
    ds = load_episodes(path)
    assert len(ds.train) == 7 and len(ds.test) == 3 and not ds.test.anomaly.any()


def test_required_columns_named(tmp_path):
    path = tmp_path / "bad.parquet"
    pq.write_table(_table().drop_columns(["time"]), path)
    with pytest.raises(DataError, match="lacks required column.*time"):
        load_episodes(path)


def test_non_numeric_signal_is_named(tmp_path):
    t = _table()
    t = t.append_column("operator", pa.array(["anna"] * t.num_rows))
    path = tmp_path / "bad.parquet"
    pq.write_table(t, path)
    with pytest.raises(DataError, match="'operator' is not numeric"):
        load_episodes(path)
    assert load_episodes(path, signals=["torque_1"]).signal_names == ("torque_1",)


def test_time_going_backwards(tmp_path):
    t = _table()
    time = t.column("time").to_numpy().copy()
    time[5] = -1.0
    t = t.set_column(t.column_names.index("time"), "time", pa.array(time))
    path = tmp_path / "bad.parquet"
    pq.write_table(t, path)
    with pytest.raises(DataError, match="time goes backwards within cycle 100"):
        load_episodes(path)


def test_bad_split_values_and_share(tmp_path):
    t = _table(split=True)
    split = t.column("split").to_numpy(zero_copy_only=False).copy()
    split[0] = "validation"
    t = t.set_column(t.column_names.index("split"), "split", pa.array(split))
    path = tmp_path / "bad.parquet"
    pq.write_table(t, path)
    with pytest.raises(DataError, match="'train' or 'test', found validation"):
        load_episodes(path)
    with pytest.raises(ConfigError, match="train_share"):
        load_episodes(path, train_share=1.5)


def test_nan_in_csv_and_unknown_signal(tmp_path):
    t = _table()
    v = t.column("torque_2").to_numpy().copy()
    v[40] = np.nan
    t = t.set_column(t.column_names.index("torque_2"), "torque_2", pa.array(v))
    path = tmp_path / "nan.csv"
    pacsv.write_csv(t, path)
    with pytest.raises(DataError, match=r"NaN in cycle 101, signal 'torque_2'"):
        load_episodes(path)
    assert len(load_episodes(path, nan_policy="drop-cycle").train) == 4
    with pytest.raises(ConfigError, match="did you mean.*torque_1"):
        load_episodes(path, signals=["torque_l"])


def test_empty_table(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("sample,time,torque_1\n")
    with pytest.raises(DataError, match="has no rows"):
        load_episodes(path)
