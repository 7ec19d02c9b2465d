"""Session recalibration and the monitor's NaN policy."""

from __future__ import annotations

import json

import numpy as np
from click.testing import CliRunner
from conftest import write_official_parquet

from vorausad.cli.main import cli
from vorausad.data.episodes import Scaler
from vorausad.deploy.conformal import Calibration, apply
from vorausad.deploy.drift import (
    recalibrate,
    remove_offset,
    session_offset,
    shifted_scaler,
)
from vorausad.deploy.monitor import CycleMonitor
from vorausad.models.knn import NearestNeighborDetector
from vorausad.models.pca import PCADetector


def test_offsets_and_shift_bring_a_drifted_session_back(make_episodes) -> None:
    ep = make_episodes(n_normal=160, n_anomalous=0, n_steps=24, n_signals=4, seed=7)
    det = PCADetector(n_components=3).fit(ep[np.arange(40)])
    cal = Calibration.from_scores(det.score(ep[np.arange(40, 100)]), 0.05)
    session = ep[np.arange(100, 160)]
    drift = np.array([0.8, -0.5, 0.0, 0.3], dtype=np.float32)  # a new power-on: new sensor zeros
    drifted = remove_offset(session, -drift)
    assert (det.score(drifted[np.arange(5, 60)]) > cal.threshold).mean() > 0.5
    rec = recalibrate(det, cal, drifted[np.arange(5)], offsets=True, shift=False)
    np.testing.assert_allclose(rec.offset, drift, atol=0.15)
    fixed = det.score(remove_offset(drifted[np.arange(5, 60)], rec.offset)) > rec.threshold
    assert fixed.mean() <= 0.15
    only_shift = recalibrate(det, cal, drifted[np.arange(5)], offsets=False, shift=True)
    assert only_shift.shift > 0 and only_shift.threshold > cal.threshold
    sc = shifted_scaler(Scaler(np.zeros(4), np.full(4, 2.0), session.signal_names), rec.offset)
    np.testing.assert_allclose(sc.mean, 2.0 * rec.offset)
    assert np.allclose(session_offset(session), 0.0, atol=0.2)


def test_cli_session_recalibration_rewrites_scaler_and_threshold(tmp_path) -> None:
    f = write_official_parquet(tmp_path / "f.parquet", n_train=40, n_test_normal=12, anomalies_per_category=1, n_steps=40)
    run = CliRunner()
    assert run.invoke(cli, ["train", "--data", str(f), "--method", "pca", "--out", str(tmp_path / "m"),
                            "--signals", "axis1", "--param", "n_components=3"]).exit_code == 0
    res = run.invoke(cli, ["calibrate", "--model", str(tmp_path / "m"), "--fpr", "0.1", "--normals", str(f)])
    assert res.exit_code == 0, res.output
    cal = json.loads((tmp_path / "m" / "calibration.json").read_text())
    assert cal["n_calibration"] == 12 and cal["source"]["splits"] == "test" and cal["online"] is None
    before = json.loads((tmp_path / "m" / "scaler.json").read_text())["scaler"]["mean"]
    res = run.invoke(cli, ["calibrate", "--model", str(tmp_path / "m"), "--session", str(f), "--first", "3", "--offsets"])
    assert res.exit_code == 0, res.output
    after = json.loads((tmp_path / "m" / "scaler.json").read_text())
    assert after["previous_scaler"]["mean"] == before and after["scaler"]["mean"] != before
    cal2 = json.loads((tmp_path / "m" / "calibration.json").read_text())
    assert cal2["recalibrated"]["k"] == 3 and cal2["recalibrated"]["threshold_before"] == cal["threshold"]
    res = run.invoke(cli, ["calibrate", "--model", str(tmp_path / "m"), "--session", str(f), "--fpr", "0.1"])
    assert res.exit_code == 2 and res.output.startswith("error:")


def test_nan_policy_holds_the_last_value(make_episodes) -> None:
    ep = make_episodes(n_normal=40, n_anomalous=0, n_steps=30, n_signals=4, seed=2)
    det = NearestNeighborDetector().fit(ep[np.arange(20)])
    cal = Calibration.from_scores(det.score(ep[np.arange(20, 40)]), 0.1)
    apply(det, cal)
    scaler = Scaler(np.zeros(4), np.ones(4), ep.signal_names)
    rows = ep.x[25].astype(np.float64)
    holed = rows.copy()
    holed[7, 1] = np.nan  # a missing value: held from row 6
    holed[0, 2] = np.inf  # at the cycle's first row: the training mean
    expect = rows.copy()
    expect[7, 1] = rows[6, 1]
    expect[0, 2] = 0.0
    out = {}
    for name, data in (("holed", holed), ("expect", expect)):
        mon = CycleMonitor(det, scaler, cal)
        for r in data:
            mon.push(1, r)
        out[name] = mon.end_cycle()
    assert out["holed"]["filled"] == 2 and out["expect"]["filled"] == 0
    assert out["holed"]["score"] == out["expect"]["score"]
    assert out["holed"]["unreliable"] is True  # 2 of 120 values > 1 %


def test_online_threshold_follows_the_session_per_elapsed_time(make_episodes) -> None:
    from vorausad.deploy.calibrate import calibrate
    from vorausad.deploy.drift import apply_recalibration
    from vorausad.deploy.online import OnlineThreshold
    from vorausad.deploy.streaming import trajectories

    ep = make_episodes(n_normal=140, n_anomalous=0, n_steps=24, n_signals=4, seed=5)
    det = NearestNeighborDetector().fit(ep[np.arange(20)])
    cal = calibrate(det, 0.1, normals=ep[np.arange(20, 80)]).calibration
    drifted = remove_offset(ep[np.arange(80, 140)], -np.array([0.6, 0.0, -0.4, 0.2], dtype=np.float32))
    before = OnlineThreshold.from_json(cal.online)
    assert (before.alarm_step(trajectories(det, drifted[np.arange(5, 60)])) >= 0).mean() > 0.5
    rec = recalibrate(det, cal, drifted[np.arange(5)], offsets=False)
    assert rec.online_shift is not None and rec.online_shift.shape == (24,) and np.isfinite(rec.online_shift).all()
    assert rec.online_shift[-1] > rec.online_shift[0] > 0  # the prefix distance's drift accumulates
    after = OnlineThreshold.from_json(apply_recalibration(cal, rec).online)
    np.testing.assert_allclose(after.mu, before.mu + rec.online_shift)
    rate_after = (after.alarm_step(trajectories(det, drifted[np.arange(5, 60)])) >= 0).mean()
    # all alarm before; a location shift from 5 cycles halves that but cannot undo the wider
    # spread the offsets give the nearest-neighbour distance (100 % -> 47 % here)
    assert rate_after <= 0.6
    # removing the session's offsets as well brings the online false alarms back to alpha (10 %)
    both = recalibrate(det, cal, drifted[np.arange(5)], offsets=True)
    corrected = remove_offset(drifted[np.arange(5, 60)], both.offset)
    np.testing.assert_allclose(both.offset, [0.6, 0.0, -0.4, 0.2], atol=0.15)
    rate_both = (OnlineThreshold.from_json(apply_recalibration(cal, both).online).alarm_step(trajectories(det, corrected)) >= 0).mean()
    undrifted = (before.alarm_step(trajectories(det, ep[np.arange(85, 140)])) >= 0).mean()
    assert rate_both <= 0.15 and rate_both <= undrifted + 0.1
