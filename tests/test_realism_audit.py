"""The realism report and the trivial-statistics audit (benchmark.realism, benchmark.audit)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from vorausad import schema
from vorausad.benchmark.audit import (
    PUBLISHED_CHANNELS,
    REAL_PER_CATEGORY,
    REAL_PUBLISHED,
    REAL_SETTING_MEDIAN_MAX_Z,
    REAL_SETTING_TREND,
    AuditRow,
    CycleStatistics,
    cycle_statistics,
    deciding_signals,
    drift_profile,
    format_audit,
    format_deciding,
    format_drift,
    format_setting_medians,
    format_trends,
    max_abs_z,
    pca_residual,
    published_feature_names,
    published_features,
    real_agreement,
    run_audit,
    setting_trend,
)
from vorausad.benchmark.realism import (
    JOINT_COUNT,
    REPEAT_ROWS,
    REST_ROWS,
    WINDOW_ROWS,
    best_lag_correlation,
    bus_slip_rows,
    current_torque_split,
    following_lag,
    format_report,
    joint_reading_coupling,
    percentile,
    read_windows,
    realism_report,
    ripple_compensation_fit,
    trio_values,
    window_stats,
)
from vorausad.errors import DataError
from vorausad.simulate import dataset as ds_mod
from vorausad.simulate import simulate_dataset
from vorausad.simulate.anomalies import CATEGORY_SETTINGS

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "voraus-ad-fixture-4samples.parquet"
REAL_SCORES = Path(__file__).resolve().parents[1] / "docs" / "experiments" / "real-file-published-scores.txt"


@pytest.fixture
def few(monkeypatch: pytest.MonkeyPatch) -> None:
    """Cut the simulated dataset to three PRE_A, two PRE_B and two anomalous cycles."""
    full = ds_mod.plan_cycles

    def pick(scale: float = 1.0, *, hz: int = 100, seed: int = 0):
        specs = full(0.05, hz=hz, seed=seed)
        out = [s for s in specs if s.setting == 72][:3] + [s for s in specs if s.setting == 73][:2]
        out += [next(s for s in specs if s.category == 1), next(s for s in specs if s.category == 7)]
        return sorted(out, key=lambda s: s.sample)

    monkeypatch.setattr(ds_mod, "plan_cycles", pick)


def test_percentile_is_a_mid_rank_with_ties_and_nan() -> None:
    sim = np.array([[1.0, np.nan, 0.0], [2.0, np.nan, 0.0], [3.0, 1.0, 0.0], [4.0, np.nan, 0.0]])
    np.testing.assert_allclose(percentile(np.array([2.5, np.nan, 0.0]), sim), [50.0, 50.0, 50.0])
    np.testing.assert_allclose(percentile(np.array([0.0, 5.0, 1.0]), sim), [0.0, 100.0, 100.0])
    np.testing.assert_allclose(percentile(np.array([2.0, 1.0, 0.0]), sim), [37.5, 50.0, 50.0])
    # within the tolerance a draw counts as a tie
    np.testing.assert_allclose(percentile(np.array([2.001]), sim[:, :1], tol=0.01), [37.5])


def test_window_stats_on_known_windows() -> None:
    rng = np.random.default_rng(0)
    k, w, s = 4, WINDOW_ROWS, len(schema.MACHINE_SIGNALS)
    x = rng.standard_normal((k, w, s))
    x[:, :, 0] = 0.0  # constant: no quantisation step, no autocorrelation
    x[:, :10, 1] = 0.0  # a tenth exact zeros
    x[:, :, 2] = np.round(x[:, :, 2] / 0.25) * 0.25  # quantised by 0.25
    st = window_stats(x)
    assert np.isnan(st.quant[:, 0]).all() and np.isnan(st.ac1[:, 0]).all()
    np.testing.assert_allclose(st.zeros[:, 1], 10 / w)
    np.testing.assert_allclose(st.quant[:, 2], np.log10(0.25))
    # white noise through "x - moving average of 5" has a lag-1 autocorrelation of -6/20
    assert abs(np.median(st.ac1[:, 3:]) + 0.30) < 0.03
    np.testing.assert_allclose(st.psd.sum(-1), 1.0, rtol=1e-9)
    vals = trio_values(st, np.array([[0, 1, 2]]))
    m = x[:3].mean(1)
    sd = x[:3].std(1)
    np.testing.assert_allclose(vals["mean spread"][0, 3:], (m.max(0) - m.min(0))[3:] / sd.mean(0)[3:])


def test_residual_repeat_finds_a_structure_that_two_cycles_share_at_a_shift() -> None:
    rng = np.random.default_rng(3)
    k, w, s = 4, WINDOW_ROWS, len(schema.MACHINE_SIGNALS)
    pattern = rng.standard_normal(w + 10)
    x = 0.01 * rng.standard_normal((k, w, s))  # independent noise on every signal
    x[0, :, 5] += pattern[2 : 2 + w]
    x[1, :, 5] += pattern[4 : 4 + w]  # the same structure, two rows later in the window
    x[:, :, 0] = 1.0  # constant: no correlation defined
    st = window_stats(x)
    assert st.move_residual.shape == (k, REPEAT_ROWS.stop - REPEAT_ROWS.start, s)
    corr = best_lag_correlation(st.move_residual[:1], st.move_residual[1:2])
    assert corr[0, 5] > 0.99
    assert np.isnan(corr[0, 0])
    # noise alone: the best of seven shifts of 35 rows, well below a shared structure
    assert np.nanmedian(corr[0, 10:]) < 0.5
    # the matching pair as the trio's first, second (swapped: a lag the other way) or third pair
    vals = trio_values(st, np.array([[0, 1, 2], [2, 1, 0], [3, 0, 1], [1, 2, 3], [3, 2, 0]]))["residual repeat"]
    assert (vals[:3, 5] > 0.99).all() and vals[3, 5] < 0.7 and vals[4, 5] < 0.7
    assert np.isnan(vals[:, 0]).all()
    with pytest.raises(ValueError, match="equal"):
        best_lag_correlation(st.move_residual[:1], st.move_residual[:2])


def test_max_abs_z_and_pca_residual_by_hand() -> None:
    train = np.array([[0.0, 1.0, 5.0], [2.0, 3.0, 5.0], [4.0, 5.0, 5.0]])
    test = np.array([[2.0, 3.0, 7.0], [6.0, 3.0, 5.0]])
    sd = train.std(0)
    np.testing.assert_allclose(max_abs_z(train, test), [0.0, 4.0 / sd[0]])  # the constant feature is left out
    rng = np.random.default_rng(1)
    base = rng.standard_normal((200, 1))
    tr = np.hstack([base, 2 * base + 0.01 * rng.standard_normal((200, 1))])
    on_line, off_line = np.array([[1.0, 2.0]]), np.array([[1.0, -2.0]])
    r = pca_residual(tr, np.vstack([on_line, off_line]), variance=0.95)
    assert r[0] < 0.05 * r[1]


def _synthetic_stats(n_train: int = 40, n_normal: int = 20, n_anom: int = 12, shift: float = 6.0) -> CycleStatistics:
    rng = np.random.default_rng(3)
    c = n_train + n_normal + n_anom
    s = len(schema.MACHINE_SIGNALS)
    setting = np.r_[np.full(n_train, 72), np.tile([73, 74, 75, 76], n_normal // 4 + 1)[:n_normal], np.arange(n_anom) % 14]
    category = np.r_[np.full(n_train + n_normal, 12), np.arange(n_anom) % 12]
    anomaly = category != 12
    mean = rng.standard_normal((c, s))
    mean[anomaly, 7] += shift  # one signal's mean moves on every anomaly
    stats = {k: rng.standard_normal((c, s)) for k in ("std", "min", "max", "rms", "zeros")}
    return CycleStatistics(
        sample_id=np.arange(c), setting=setting, category=category, anomaly=anomaly, length=np.full(c, 1000) + rng.integers(0, 5, c),
        signals=schema.MACHINE_SIGNALS, mean=mean, q95=rng.standard_normal((c, len(PUBLISHED_CHANNELS))), **stats,
    )


def test_audit_finds_a_shift_in_one_mean_and_nothing_in_noise() -> None:
    audit = run_audit(_synthetic_stats())
    assert audit.row("signal means").mean > 0.9
    assert 0.2 < audit.row("signal stds").mean < 0.8 and 0.2 < audit.row("cycle length").mean < 0.8
    assert audit.single_statistic_max.name in ("signal means", "means + stds")
    for name in ("108-feature max |z|", "108-feature PCA"):
        row = audit.row(name)
        assert row.false_alarms is not None and set(row.false_alarms_per_setting) == {73, 74, 75, 76}
    text = format_audit(audit)
    assert "strongest single statistic" in text and "108-feature PCA" in text


def test_deciding_signals_names_the_shifted_signal_for_the_anomalies_only() -> None:
    stats = _synthetic_stats(n_anom=24, shift=20.0)  # signal 7's mean moves by 20 sigma on every anomaly
    # and gets a known training spread
    mean = stats.mean.copy()
    mean[:, 7] += 10.0  # |mean| 10 over the training normals, std about 1: std / |mean| about 0.1
    result = deciding_signals(CycleStatistics(**{**stats.__dict__, "mean": mean}), "mean", top=2)
    name = schema.MACHINE_SIGNALS[7]
    assert result.stat == "mean" and result.groups["normal"][0] == 20
    for c in range(12):  # two anomalies per category, each decided by the shifted signal
        n, median, pairs = result.groups[schema.category_name(c)]
        assert n == 2 and pairs == [(name, 2)] and median > 10.0
    assert result.groups["normal"][2][0][1] <= 5  # the test normals' maxima: noise, spread over the signals
    assert 0.05 < result.train_cv[name] < 0.2
    text = format_deciding(result)
    assert text.splitlines()[0].startswith("signal means, max |z| detector") and name in text
    constant = CycleStatistics(**{**stats.__dict__, "zeros": np.zeros_like(stats.zeros)})
    with pytest.raises(DataError, match="constant over the training normals"):
        deciding_signals(constant, "zeros")
    other = schema.MACHINE_SIGNALS[0]
    assert other in deciding_signals(stats, "mean", also=(other,)).train_cv
    with pytest.raises(DataError, match="no such signal: nope"):
        deciding_signals(stats, "mean", also=("nope",))


def test_drift_profile_finds_the_setting_and_the_channel_that_drift() -> None:
    stats = _synthetic_stats(n_train=80, n_normal=40)
    assert len(published_feature_names()) == 108 and published_feature_names()[0] == "mean:motor_iq_1"
    before = drift_profile(stats)
    # BETWEEN_B's motor currents drift: their cycle means move by 4 training sds
    mean = stats.mean.copy()
    between_b = (stats.setting == 75) & ~stats.anomaly
    iq = [schema.MACHINE_SIGNALS.index(f"motor_iq_{i}") for i in range(1, 7)]
    mean[np.ix_(between_b, iq)] += 4.0 * stats.mean[stats.train][:, iq].std(0)
    after = drift_profile(CycleStatistics(**{**stats.__dict__, "mean": mean}))
    assert set(after.counts) == {72, 73, 74, 75, 76} and after.counts[72] == 20  # 80 training normals: 60 fit / 20 held out
    assert set(after.median_abs_z) == {"motor_iq", "joint_velocity", "torque_sensor_a"}
    # only the mean is one of six statistics: the group's median |z| rises, the others' do not
    assert after.median_abs_z["motor_iq"][75] > before.median_abs_z["motor_iq"][75] + 0.1
    for s in (72, 73, 74, 76):
        assert after.median_abs_z["motor_iq"][s] == pytest.approx(before.median_abs_z["motor_iq"][s])
    assert after.median_abs_z["joint_velocity"][75] == pytest.approx(before.median_abs_z["joint_velocity"][75])
    top = [name for name, _ in after.top_residual[75]]
    assert all(name.startswith("mean:motor_iq_") for name in top[:5])
    assert all(0 < share <= 1 for _, share in after.top_residual[75])
    text = format_drift(after)
    assert "(1.51)" in text and "BETWEEN_B" in text and "PRE_A held-out" in text


def test_audit_needs_training_normals_and_both_kinds_of_test_cycles() -> None:
    stats = _synthetic_stats()
    no_anomaly = CycleStatistics(**{**stats.__dict__, "anomaly": np.zeros_like(stats.anomaly)})
    with pytest.raises(DataError, match="normal and anomalous"):
        run_audit(no_anomaly)
    no_train = CycleStatistics(**{**stats.__dict__, "setting": np.where(stats.setting == 72, 73, stats.setting)})
    with pytest.raises(DataError, match="training normals"):
        run_audit(no_train)


def test_cycle_statistics_of_a_simulated_file(tmp_path: Path, few: None) -> None:
    path = simulate_dataset(tmp_path / "sim.parquet", seed=7)
    st = cycle_statistics(path)
    import pyarrow.parquet as pq

    table = pq.read_table(path, columns=["sample", "motor_iq_2", "motor_velocity_4"]).to_pandas()
    first = table[table["sample"] == st.sample_id[0]]
    j = schema.MACHINE_SIGNALS.index("motor_iq_2")
    np.testing.assert_allclose(st.mean[0, j], first["motor_iq_2"].mean())
    np.testing.assert_allclose(st.std[0, j], first["motor_iq_2"].std(ddof=0), rtol=1e-9)
    np.testing.assert_allclose(st.zeros[0, schema.MACHINE_SIGNALS.index("motor_velocity_4")], (first["motor_velocity_4"] == 0).mean())
    q = st.column("q95", "motor_iq_2")[0]
    np.testing.assert_allclose(q, np.quantile(np.abs(first["motor_iq_2"]), 0.95))
    assert published_features(st).shape == (len(st.sample_id), 108)


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_report_reads_the_fixture_and_ranks_it_against_simulated_trios(tmp_path: Path, few: None) -> None:
    real = read_windows(FIXTURE)
    assert real[72].shape == (2, WINDOW_ROWS, 130) and real[73].shape == (1, WINDOW_ROWS, 130)
    path = simulate_dataset(tmp_path / "sim.parquet", seed=9)
    sim = read_windows(path)
    report = realism_report(real, sim, draws=50)
    for stat, p in report.percentiles.items():
        assert p.shape == (len(report.names[stat]),) and ((p >= 0) & (p <= 100)).all()
    assert "mean spread" in format_report(report)
    # the real trio against itself sits inside its own band
    self_report = realism_report(real, {72: np.concatenate([real[72]] * 3), 73: np.concatenate([real[73]] * 3)}, draws=50)
    assert self_report.fraction_inside("zero fraction") == 1.0


def test_read_windows_names_a_missing_setting(tmp_path: Path, few: None) -> None:
    path = simulate_dataset(tmp_path / "sim.parquet", seed=7)
    with pytest.raises(DataError, match="no normal cycle of setting"):
        read_windows(path, settings=(72, 73, 75, 99))


def test_following_lag_reads_a_known_delay_and_the_offset_at_rest() -> None:
    s = len(schema.MACHINE_SIGNALS)
    t = np.arange(WINDOW_ROWS) * 0.01
    windows = np.zeros((2, WINDOW_ROWS, s))
    acc = np.where(t >= 0.52, 3.0, 0.0)
    for a in range(5):  # axis 6 stands: NaN
        sign = 1.0 if a % 2 == 0 else -1.0
        for k, delay in enumerate((0.004, 0.009)):
            target = sign * 0.5 * acc * (t - 0.52) ** 2
            measured = sign * 0.5 * acc * np.clip(t - 0.52 - delay, 0.0, None) ** 2 + 0.01 * (a + 1)
            windows[k, :, schema.MACHINE_SIGNALS.index(f"target_position_{a + 1}")] = target
            windows[k, :, schema.MACHINE_SIGNALS.index(f"target_velocity_{a + 1}")] = sign * acc * (t - 0.52)
            windows[k, :, schema.MACHINE_SIGNALS.index(f"joint_position_{a + 1}")] = measured
    lag = following_lag(windows, "joint_position")
    np.testing.assert_allclose(lag[:, :5], [[0.004] * 5, [0.009] * 5], atol=2e-4)
    assert np.isnan(lag[:, 5]).all()
    with pytest.raises(ValueError, match="windows must be"):
        following_lag(windows[:, :50])


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_measured_positions_trail_their_targets_by_about_ten_ms() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    for measured in ("motor_position", "joint_position"):
        lag = following_lag(real, measured)
        assert lag.shape == (3, 6)
        assert ((lag > 0.0085) & (lag < 0.0112)).all(), lag


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_joint_velocity_shares_the_joint_encoders_reading() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    c = joint_reading_coupling(real)
    assert c.shape == (3, 6, 3)
    assert ((c[..., 0] > 1.2) & (c[..., 0] < 2.4)).all(), c[..., 0]
    assert ((c[..., 1] > 0.35) & (c[..., 1] < 0.7)).all(), c[..., 1]
    assert ((c[..., 2] > -0.7) & (c[..., 2] < -0.4)).all(), c[..., 2]


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_drives_slip_at_their_own_rows() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    motor, joint = bus_slip_rows(real), bus_slip_rows(real, "joint_position")
    np.testing.assert_array_equal(motor, joint)  # one clock per drive, for both its encoders
    for row in motor:
        found = row[row >= 0]
        assert len(found) >= 3 and len(set(found.tolist())) == len(found), motor


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_torque_and_current_are_one_reading_at_rest_and_two_in_motion() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    split = current_torque_split(real)
    assert (split[3:5, 0] < 1e-5).all(), split[:, 0]  # axes 4 and 5: k x iq + b to float32
    assert (split[:, 0] < 0.1).all(), split[:, 0]
    assert ((split[:, 3] > 0.35) & (split[:, 3] < 0.9)).all(), split[:, 3]
    assert (split[:, 1] > split[:, 2]).all(), split  # the logged current carries more noise


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_wrist_currents_repeat_their_values_at_rest() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    for a, expected in ((4, 14), (5, 14), (6, 19)):
        iq = real[:, REST_ROWS, schema.MACHINE_SIGNALS.index(f"motor_iq_{a}")]
        assert np.median([len(np.unique(x)) for x in iq]) == expected


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_torque_less_current_is_a_sinusoid_of_the_motor_angle() -> None:
    real = np.concatenate(list(read_windows(FIXTURE).values()))
    slopes = (14.55, 14.55, 12.15, 9.2362, 9.2362, 9.2362)  # at rest, rows 0-44
    for a, (order, least) in enumerate(((12, 0.55), (12, 0.6), (10, 0.75), (18, 0.3), (9, 0.9), (9, 0.8))):
        share = ripple_compensation_fit(real, a + 1, order, slopes[a])[2]
        assert share > least, (a + 1, share)
        # a quarter-period off in order, or half an order: far less
        assert ripple_compensation_fit(real, a + 1, order + 0.5, slopes[a])[2] < 0.7 * share, a + 1


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_motors_trail_their_targets_at_the_start_and_their_velocity_is_noisy_in_motion() -> None:
    from vorausad.benchmark.realism import motor_velocity_noise, start_overshoot

    real = np.concatenate(list(read_windows(FIXTURE).values()))
    lead = start_overshoot(real)
    assert np.isfinite(lead).all() and (lead < 0.01).all()
    noise = motor_velocity_noise(real)
    assert ((noise > 0.0015) & (noise < 0.0035)).all(), noise


def test_start_overshoot_measures_a_motor_that_passes_its_target() -> None:
    from vorausad.benchmark.realism import START_ROWS, start_overshoot

    s = len(schema.MACHINE_SIGNALS)
    windows = np.zeros((2, WINDOW_ROWS, s))
    t = np.clip(np.arange(WINDOW_ROWS) - 50.0, 0.0, None) ** 2 * 1e-4  # starts after row 50
    for a in range(1, 7):
        windows[:, :, schema.MACHINE_SIGNALS.index(f"target_position_{a}")] = -t
        windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_position_{a}")] = -np.roll(t, 2)  # trails by 2 rows
    j = schema.MACHINE_SIGNALS.index("motor_position_5")
    windows[1, :, j] = -np.roll(t, 2) - np.where(np.arange(WINDOW_ROWS) > 55, 0.01, 0.0)  # a jump ahead
    out = start_overshoot(windows)
    assert (out[0] == 0.0).all() and (np.delete(out[1], 4) == 0.0).all()
    total = t[50 + START_ROWS] - t[50]
    assert out[1, 4] > 0.0 and abs(out[1, 4] - max(0.0, float(np.max(np.roll(t, 2)[50 : 51 + START_ROWS] + 0.01 * (np.arange(50, 51 + START_ROWS) > 55) - t[50 : 51 + START_ROWS]))) / total) < 1e-9


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_d_current_is_a_sinusoid_of_the_motor_angle_at_six_times_the_electrical_frequency() -> None:
    from vorausad.benchmark.realism import angle_sinusoid_fit

    real = np.concatenate(list(read_windows(FIXTURE).values()))
    for axis, order, least in ((1, 36, 0.35), (2, 36, 0.3), (3, 30, 0.3), (6, 18, 0.25)):
        share = angle_sinusoid_fit(real, "motor_id", axis, order)[2]
        assert share > least, (axis, share)
        assert angle_sinusoid_fit(real, "motor_id", axis, order + 0.5)[2] < 0.5 * share, axis
    assert angle_sinusoid_fit(real, "motor_id", 5, 18)[2] < 0.05  # axis 5: none


def test_angle_sinusoid_fit_reads_a_known_sinusoid_about_each_windows_constant() -> None:
    from vorausad.benchmark.realism import angle_sinusoid_fit

    rng = np.random.default_rng(5)
    windows = np.zeros((3, WINDOW_ROWS, len(schema.MACHINE_SIGNALS)))
    angle = np.cumsum(rng.uniform(0.0, 0.002, (3, WINDOW_ROWS)), axis=1)
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_position_3")] = angle
    phase = 30 * 101 * angle
    offsets = np.array([0.5, -0.2, 0.1])[:, None]  # a level per window, which the fit must not count
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_id_3")] = offsets + 0.05 * np.sin(phase) + 0.02 * np.cos(phase) + 0.005 * rng.standard_normal((3, WINDOW_ROWS))
    c_sin, c_cos, share = angle_sinusoid_fit(windows, "motor_id", 3, 30)
    assert abs(c_sin - 0.05) < 0.003 and abs(c_cos - 0.02) < 0.003 and share > 0.9
    assert np.isnan(angle_sinusoid_fit(np.zeros_like(windows), "motor_id", 3, 30)[2])


@pytest.mark.skipif(not FIXTURE.is_file(), reason="the real fixture ../shared/data/voraus-ad-fixture-4samples.parquet is absent")
def test_the_fixtures_gears_have_a_transmission_error_at_twice_the_motor_revolution() -> None:
    from vorausad.benchmark.realism import transmission_error_fit

    real = np.concatenate(list(read_windows(FIXTURE).values()))
    for axis, order, least in ((2, 3, 0.5), (3, 2, 0.65), (4, 2, 0.9), (6, 2, 0.2)):
        share = transmission_error_fit(real, axis, order)[2]
        assert share > least, (axis, share)
        assert transmission_error_fit(real, axis, order + 0.5)[2] < 0.6 * share, axis
    for axis in (1, 5):  # none at twice the revolution
        assert transmission_error_fit(real, axis, 2)[2] < 0.1, axis
    c_sin, c_cos, _ = transmission_error_fit(real, 4, 2)
    assert 1.8e-4 < np.hypot(c_sin, c_cos) < 2.4e-4  # 0.7 arcmin


def test_transmission_error_fit_reads_a_known_sinusoid_beside_a_deflection() -> None:
    from vorausad.benchmark.realism import transmission_error_fit

    rng = np.random.default_rng(8)
    windows = np.zeros((3, WINDOW_ROWS, len(schema.MACHINE_SIGNALS)))
    motor = np.cumsum(rng.uniform(0.0, 0.003, (3, WINDOW_ROWS)), axis=1)
    phase = 2 * 101 * motor
    deflection = 1e-4 * np.linspace(0.0, 1.0, WINDOW_ROWS) ** 2 * rng.uniform(0.5, 2.0, (3, 1))
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_position_4")] = motor
    windows[:, :, schema.MACHINE_SIGNALS.index("joint_position_4")] = motor - deflection + 2e-4 * np.sin(phase) + 4e-5 * np.cos(phase)
    c_sin, c_cos, share = transmission_error_fit(windows, 4, 2)
    assert abs(c_sin - 2e-4) < 5e-6 and abs(c_cos - 4e-5) < 5e-6 and share > 0.99


def test_ripple_compensation_fit_reads_a_known_sinusoid() -> None:
    rng = np.random.default_rng(2)
    s = len(schema.MACHINE_SIGNALS)
    windows = np.zeros((3, WINDOW_ROWS, s))
    angle = np.cumsum(rng.uniform(0.0, 0.002, (3, WINDOW_ROWS)), axis=1)  # rad, joint side
    phase = 7 * 101 * angle
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_position_2")] = angle
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_iq_2")] = 0.3
    # an offset of 0.4 Nm over 10 x iq (a standstill term) besides the sinusoid
    noise = 0.05 * rng.standard_normal((3, WINDOW_ROWS))
    windows[:, :, schema.MACHINE_SIGNALS.index("motor_torque_2")] = 3.4 + 0.8 * np.sin(phase) - 0.2 * np.cos(phase) + noise
    c_sin, c_cos, share = ripple_compensation_fit(windows, 2, 7, 10.0)
    assert abs(c_sin - 0.8) < 0.03 and abs(c_cos + 0.2) < 0.03 and share > 0.9
    assert 0.0 <= ripple_compensation_fit(windows, 2, 11, 10.0)[2] < 0.1
    windows[1, 70, schema.MACHINE_SIGNALS.index("motor_iq_2")] = np.nan  # a row with a NaN is left out
    assert abs(ripple_compensation_fit(windows, 2, 7, 10.0)[0] - c_sin) < 0.01
    assert np.isnan(ripple_compensation_fit(windows, 3, 7, 10.0)).all()  # axis 3 constant: nothing to fit
    with pytest.raises(ValueError, match="windows must be"):
        ripple_compensation_fit(windows[:, :60], 2, 7, 10.0)
    with pytest.raises(ValueError, match="axis must be"):
        ripple_compensation_fit(windows, 0, 7, 10.0)


def test_current_torque_split_of_constant_windows_is_nan_not_a_warning() -> None:
    windows = np.zeros((2, WINDOW_ROWS, len(schema.MACHINE_SIGNALS)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        split = current_torque_split(windows)
    assert (split[:, 0] == 0.0).all() and np.isnan(split[:, 1:]).all()


def test_the_realism_modules_gear_ratio_is_the_simulators() -> None:
    from vorausad.benchmark import realism
    from vorausad.simulate import sensors

    assert realism.GEAR_RATIO == sensors.GEAR_RATIO


def test_current_torque_split_of_one_reading_and_of_two() -> None:
    rng = np.random.default_rng(5)
    s = len(schema.MACHINE_SIGNALS)
    windows = np.zeros((20, WINDOW_ROWS, s))
    current = 0.5 + 0.02 * rng.standard_normal((20, WINDOW_ROWS, 6))
    ripple = 0.02 * rng.standard_normal((20, WINDOW_ROWS, 6))
    ripple[:, :50] = 0.0  # at rest one reading
    for a in range(6):
        windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_iq_{a + 1}")] = current[..., a] + (ripple[..., a] if a else 0.0)
        windows[:, :, schema.MACHINE_SIGNALS.index(f"motor_torque_{a + 1}")] = 10.0 * current[..., a] - 0.3
    split = current_torque_split(windows)
    assert split.shape == (6, 4)
    assert (split[:, 0] < 1e-9).all()
    assert abs(split[0, 3] - 1.0) < 1e-9 and abs(split[0, 1] - split[0, 2]) < 1e-9
    # an extra noise of the current's own size: correlation 1 / sqrt(2)
    assert (np.abs(split[1:, 3] - 2**-0.5) < 0.06).all(), split[:, 3]
    with pytest.raises(ValueError, match="windows must be"):
        current_torque_split(windows[:, :60])


def test_bus_slip_rows_finds_a_longer_step_and_ignores_a_standing_axis() -> None:
    s = len(schema.MACHINE_SIGNALS)
    windows = np.zeros((1, WINDOW_ROWS, s))
    for a in range(5):  # axis 6 stands
        target_steps = 0.002 + 1e-4 * np.arange(WINDOW_ROWS - 1)  # accelerating
        steps = np.concatenate([[0.0], target_steps[:-1]])  # a row late
        steps[75 + 3 * a] *= 1.2  # the step into row 76 + 3 a spans a tick more
        windows[0, 1:, schema.MACHINE_SIGNALS.index(f"target_position_{a + 1}")] = np.cumsum(target_steps)
        windows[0, 1:, schema.MACHINE_SIGNALS.index(f"motor_position_{a + 1}")] = np.cumsum(steps)
    np.testing.assert_array_equal(bus_slip_rows(windows), [[76, 79, 82, 85, 88, -1]])
    with pytest.raises(ValueError, match="windows must be"):
        bus_slip_rows(windows[:, :50])


def test_joint_reading_coupling_reads_a_shared_reading_and_a_constant_window() -> None:
    rng = np.random.default_rng(3)
    s = len(schema.MACHINE_SIGNALS)
    k = 60
    windows = np.zeros((k, WINDOW_ROWS, s))
    reading = 1.17 * rng.standard_normal((k, WINDOW_ROWS, 6))  # counts
    earlier = 1.17 * rng.standard_normal((k, WINDOW_ROWS, 6))
    for a in range(6):
        windows[:, :, schema.MACHINE_SIGNALS.index(f"joint_position_{a + 1}")] = np.round(reading[..., a]) * JOINT_COUNT
        windows[:, :, schema.MACHINE_SIGNALS.index(f"joint_velocity_{a + 1}")] = (reading[..., a] - earlier[..., a]) * JOINT_COUNT / 0.006
    windows[0, :, schema.MACHINE_SIGNALS.index("joint_velocity_1")] = 0.0  # a constant velocity
    c = joint_reading_coupling(windows)
    assert c.shape == (k, 6, 3)
    assert np.isnan(c[0, 0, 1:]).all() and np.isfinite(c[1:]).all()
    step, into, out = np.median(c[1:], axis=(0, 1))
    assert abs(step - np.sqrt(2 * (1.17**2 + 1 / 12))) < 0.1
    assert abs(into - 0.49) < 0.06 and abs(out + 0.49) < 0.06
    with pytest.raises(ValueError, match="windows must be"):
        joint_reading_coupling(windows[:, :40])


def test_trios_from_the_recordings_ends_see_the_drift_that_random_trios_miss() -> None:
    """A signal that drifts along the PRE_A recording: the fixture's trio (first and last PRE_A
    cycle, first PRE_B) spans the drift; trios drawn at the same places span it too (the real
    spread sits inside their band), random PRE_A pairs mostly do not (above their band)."""
    rng = np.random.default_rng(5)
    s = len(schema.MACHINE_SIGNALS)
    j = schema.MACHINE_SIGNALS.index("motor_iq_2")

    def windows(n: int, drift: np.ndarray) -> np.ndarray:
        w = rng.standard_normal((n, WINDOW_ROWS, s))
        w[:, :, j] += drift[:, None]
        return w

    sim = {72: windows(100, np.linspace(0.0, 3.0, 100)), 73: windows(30, np.full(30, 1.5))}
    real = {72: windows(2, np.array([0.1, 2.85])), 73: windows(1, np.array([1.5]))}
    random_trios = realism_report(real, sim, draws=400)
    at_ends = realism_report(real, sim, draws=400, ends=10)
    assert at_ends.ends == 10 and random_trios.ends is None
    assert random_trios.percentiles["mean spread"][j] > 95
    assert 5 <= at_ends.percentiles["mean spread"][j] <= 95
    assert "one of the first and one of the last 10 PRE_A cycles" in format_report(at_ends)
    with pytest.raises(DataError, match="need at least 80 PRE_A"):
        realism_report(real, sim, ends=40)  # 30 PRE_B cycles: too few as well
    with pytest.raises(DataError, match="need at least 120 PRE_A and 60 PRE_B"):
        realism_report(real, {72: sim[72], 73: windows(100, np.full(100, 1.5))}, ends=60)  # PRE_A alone short
    with pytest.raises(ValueError, match="ends must be at least 1"):
        realism_report(real, sim, ends=0)


def test_read_windows_takes_the_first_and_last_cycles(tmp_path: Path, few: None) -> None:
    path = simulate_dataset(tmp_path / "sim.parquet", seed=7)
    every = read_windows(path)
    ends = read_windows(path, ends=1)
    for s, w in every.items():
        if len(w) > 2:
            np.testing.assert_array_equal(ends[s], w[[0, -1]])
        else:  # a setting of at most 2 cycles: all of them
            np.testing.assert_array_equal(ends[s], w)
    with pytest.raises(ValueError, match="not both"):
        read_windows(path, per_setting=2, ends=1)
    with pytest.raises(ValueError, match="ends must be at least 1"):
        read_windows(path, ends=0)


def _real_scores() -> dict[int, np.ndarray]:
    """setting -> (n, 2) published real-file scores (max |z|, PCA) of the test cycles."""
    rows = {}
    for line in REAL_SCORES.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            setting, rest = line.split(":", 1)
            rows[int(setting)] = np.array([[float(v) for v in pair.split("/")] for pair in rest.split()])
    return rows


def test_the_real_per_category_numbers_are_those_of_the_published_per_cycle_scores() -> None:
    from sklearn.metrics import roc_auc_score

    rows = _real_scores()
    normal = np.concatenate([rows[s] for s in schema.NORMAL_TEST_SETTINGS])
    anomalous = np.concatenate([rows[s] for s in range(72)])
    assert len(normal) == 419 and len(anomalous) == 755 and [len(rows[s]) for s in schema.NORMAL_TEST_SETTINGS] == [319, 37, 44, 19]
    labels = np.r_[np.zeros(len(normal)), np.ones(len(anomalous))]
    # the transcription reproduces what the analysis published: pooled ROC-AUC, false alarms per setting
    for j, (name, threshold) in enumerate((("108-feature max |z|", 4.0485), ("108-feature PCA", 0.10401))):
        pooled = roc_auc_score(labels, np.r_[normal[:, j], anomalous[:, j]])
        assert pooled == pytest.approx(REAL_PUBLISHED[name]["pooled"], abs=0.001)
        for s, rate in REAL_PUBLISHED[name]["per_setting"].items():
            assert (rows[s][:, j] > threshold).mean() == pytest.approx(rate, abs=0.01)
        for category, settings in CATEGORY_SETTINGS.items():
            scores = np.concatenate([rows[s] for s in settings])[:, j]
            auc = roc_auc_score(np.r_[np.zeros(len(normal)), np.ones(len(scores))], np.r_[normal[:, j], scores])
            assert REAL_PER_CATEGORY[name][category] == pytest.approx(auc, abs=0.0005)
    for s, median in REAL_SETTING_MEDIAN_MAX_Z.items():
        assert median == pytest.approx(np.median(rows[s][:, 0]), rel=0.005)


def test_real_agreement_and_the_setting_table() -> None:
    real = REAL_PER_CATEGORY["108-feature max |z|"]
    same = real_agreement(AuditRow("108-feature max |z|", dict(real), 0.0, 0.0))
    assert same.spearman == pytest.approx(1.0) and same.mean_abs_difference == pytest.approx(0.0)
    moved = dict(real)
    moved[11] = real[11] + 0.2  # one category 20 points easier than on the real file
    agreement = real_agreement(AuditRow("108-feature max |z|", moved, 0.0, 0.0))
    assert agreement.largest[0] == (11, pytest.approx(20.0)) and agreement.mean_abs_difference == pytest.approx(20.0 / 12)
    stats = _synthetic_stats()
    audit = run_audit(stats)
    medians = audit.row("108-feature max |z|").median_per_setting
    assert set(medians) == set(np.unique(stats.setting[~stats.train]))
    text = format_setting_medians(audit)
    assert "71 HIGH_DAMPING" in text and "73 PRE_B" in text
    assert "Spearman rho" in format_audit(audit)


def test_setting_trend_by_hand_and_in_sample_id_order() -> None:
    scores = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    rising = setting_trend(scores, np.arange(7))
    assert rising.n == 7 and rising.thirds == (2.0, 4.5, 6.5) and rising.spearman == pytest.approx(1.0)
    # the same scores, the ids reversed: the trend is read along the ids, not the array order
    falling = setting_trend(scores, np.arange(7)[::-1] + 100)
    assert falling.thirds == (6.0, 3.5, 1.5) and falling.spearman == pytest.approx(-1.0)
    with pytest.raises(DataError, match="at least 3 cycles"):
        setting_trend(scores[:2], np.arange(2))
    with pytest.raises(DataError, match="one length"):
        setting_trend(scores, np.arange(6))
    with pytest.raises(DataError, match="distinct sample ids"):
        setting_trend(scores, np.array([1, 2, 3, 3, 4, 5, 6]))
    flat = setting_trend(np.full(5, 2.0), np.arange(5))
    assert flat.thirds == (2.0, 2.0, 2.0) and np.isnan(flat.spearman)


def test_the_audit_reads_a_drift_along_the_ids_and_the_real_trends_are_the_published_scores() -> None:
    stats = _synthetic_stats(n_train=80, n_normal=80)
    pre_b = np.flatnonzero((stats.setting == 73) & ~stats.anomaly)
    mean = stats.mean.copy()
    iq = schema.MACHINE_SIGNALS.index("motor_iq_2")
    mean[pre_b, iq] += np.linspace(0.0, 12.0, len(pre_b))  # PRE_B drifts further along its ids
    audit = run_audit(CycleStatistics(**{**stats.__dict__, "mean": mean}))
    trends = audit.row("108-feature max |z|").trend_per_setting
    assert set(trends) == {73, 74, 75, 76} and trends[73].n == len(pre_b)
    assert trends[73].spearman > 0.8 and trends[73].thirds[0] < trends[73].thirds[1] < trends[73].thirds[2]
    assert abs(trends[74].spearman) < 0.8  # noise only
    text = format_trends(audit)
    assert "PRE_B" in text and "2.89 / 3.40 / 3.92" in text and "+0.66" in text
    pre_b_row = next(line for line in text.splitlines() if line.startswith("PRE_B"))
    sim_cells = pre_b_row[:46]  # setting (12), n (5), thirds (22), rho (7); the real cells follow
    assert f"{len(pre_b):>5}" in sim_cells and f"{trends[73].spearman:+.2f}" in sim_cells
    # a setting without cycles prints dashes; a normal setting outside the official table its id
    setting = stats.setting.copy()
    setting[(stats.setting == 76) & ~stats.anomaly] = 80
    other = run_audit(CycleStatistics(**{**stats.__dict__, "setting": setting}))
    lines = format_trends(other).splitlines()
    assert next(line for line in lines if line.startswith("BETWEEN_C")).split()[1] == "-"
    assert any(line.startswith("SETTING_80") for line in lines)
    rows = _real_scores()
    for s, real in REAL_SETTING_TREND.items():
        computed = setting_trend(rows[s][:, 0], np.arange(len(rows[s])))  # the transcription is in sample-id order
        assert computed.n == real.n
        assert computed.thirds == pytest.approx(real.thirds, abs=0.006) and computed.spearman == pytest.approx(real.spearman, abs=0.006)
