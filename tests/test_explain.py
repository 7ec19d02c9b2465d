"""vorausad.explain: the input gradient, localisation of planted events, attribution, the CLI."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from vorausad import schema
from vorausad.cli.main import cli
from vorausad.explain.attribution import GROUPS, group_attribution, peak_step, setting_axis, signal_attribution, top_axis
from vorausad.explain.curves import input_gradient, per_step_curves, step_gradient
from vorausad.explain.localise import CurveSet, first_crossing, localisation_markdown, localisation_rows, step_threshold
from vorausad.explain.run import analyse
from vorausad.models.knn import NearestNeighborDetector
from vorausad.models.mvt_flow.detector import MVTFlowDetector
from vorausad.models.mvt_flow.network import MVTFlow
from vorausad.models.pca import PCADetector

#: 12 real signal names, two per axis, so that group attribution has axes to find.
AXIS_NAMES = tuple(f"{stem}_{a}" for a in range(1, 7) for stem in ("motor_torque", "joint_velocity"))


@pytest.mark.parametrize("fft", [None, 16])
def test_input_gradient_matches_finite_differences(fft):
    torch.manual_seed(0)
    net = MVTFlow(3, n_blocks=2, scale=1, kernels=(3, 1, 1), dilations=(1, 1, 1), n_hidden_layers=0, perm_seed=1).set_fft(fft).double()
    x = torch.randn(2, 10, 3, dtype=torch.float64)
    mask = torch.ones(2, 10, dtype=torch.bool)
    mask[1, 7:] = False  # the second cycle has 7 real steps
    x[1, 7:] = 0.0
    grad, _ = step_gradient(lambda xx, mm: net.nll_steps(xx, mm), x, mask)

    def loss(xx: torch.Tensor) -> float:
        with torch.no_grad():
            return float((net.nll_steps(xx, mask) * mask).sum())

    eps = 1e-6
    for n, t, s in [(0, 0, 0), (0, 5, 2), (0, 9, 1), (1, 3, 0), (1, 6, 2)]:
        up, down = x.clone(), x.clone()
        up[n, t, s] += eps
        down[n, t, s] -= eps
        fd = (loss(up) - loss(down)) / (2 * eps)
        assert float(grad[n, t, s]) == pytest.approx(fd, rel=1e-5, abs=1e-7), (n, t, s)
    assert torch.all(grad[1, 7:] == 0)  # padding gets no gradient


def test_detector_gradient_is_the_networks(make_dataset):
    ds = make_dataset(n_train=8, n_test_normal=2, n_anomalous=2, n_steps=32, n_signals=4)
    det = MVTFlowDetector.from_preset("quick", epochs=1, device="cpu", precision="fp32").fit(ds.train)
    grad = input_gradient(det, ds.test)
    x = torch.from_numpy(ds.test.x)
    m = torch.from_numpy(ds.test.mask)
    ref, _ = step_gradient(lambda xx, mm: det.network_.nll_steps(xx, mm), x, m)
    np.testing.assert_allclose(grad, ref.numpy(), rtol=1e-5, atol=1e-6)
    curves, maps = per_step_curves(det, ds.test)
    np.testing.assert_allclose(curves["gradient"], np.abs(grad).sum(-1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(curves["score"], det.score_timesteps(ds.test), rtol=1e-4, atol=1e-4)
    assert maps["score"] is None and maps["gradient"] is not None


def _spiked(make_episodes, step: int, signal: str, size: float = 8.0):
    train = replace(make_episodes(16, 0, 60, 12, seed=0), signal_names=AXIS_NAMES)
    test = replace(make_episodes(3, 0, 60, 12, seed=5), signal_names=AXIS_NAMES)
    x = test.x.copy()
    j = AXIS_NAMES.index(signal)
    x[:, step : step + 2, j] += size
    onset = np.full(len(test), step / test.hz)
    test = replace(test, x=x, anomaly=np.ones(len(test), bool), category=np.full(len(test), 2, np.int64),
                   onset=onset, end=onset + 0.02)
    return train, test


@pytest.mark.parametrize("detector", [NearestNeighborDetector(), PCADetector(n_components=4)])
def test_planted_spike_is_localised_and_attributed(make_episodes, detector):
    train, test = _spiked(make_episodes, 37, "motor_torque_4")
    detector.fit(train)
    a = analyse(detector, test)
    peaks = peak_step(a.curves["score"], test.mask)
    assert np.all(np.abs(peaks - 37) <= 1), peaks
    attr = a.signals["score"]
    assert attr is not None and np.all(np.argmax(attr, axis=1) == AXIS_NAMES.index("motor_torque_4"))
    groups = a.groups["score"]
    assert groups is not None and np.all(top_axis(groups) == 4)


def test_mvt_flow_gradient_localises_a_planted_spike(make_episodes):
    train, test = _spiked(make_episodes, 41, "joint_velocity_2", size=10.0)
    det = MVTFlowDetector.from_preset("quick", epochs=3, device="cpu", precision="fp32").fit(train)
    a = analyse(det, test, kinds=["gradient"])
    peaks = peak_step(a.curves["gradient"], test.mask)
    assert np.all(np.abs(peaks - 41) <= 2), peaks
    assert np.all(top_axis(a.groups["gradient"]) == 2)


def test_attribution_window_and_groups():
    smap = np.zeros((1, 20, 12))
    smap[0, 10, 3] = 5.0  # inside the window around the peak
    smap[0, 0, 0] = 100.0  # far from it: not counted
    curve = np.zeros((1, 20))
    curve[0, 10] = 1.0
    mask = np.ones((1, 20), bool)
    attr = signal_attribution(smap, curve, mask, hz=10.0, window_s=1.0)  # +-5 steps
    assert attr[0, 3] == 5.0 and attr[0, 0] == 0.0
    groups = group_attribution(attr, AXIS_NAMES)
    assert groups.shape == (1, len(GROUPS)) and groups[0, 1] == 5.0  # index 3 = joint_velocity_2
    assert top_axis(groups)[0] == 2


def test_setting_axis_parses_the_official_settings():
    by_name = {v: k for k, v in schema.SETTINGS.items()}
    assert setting_axis(by_name["A3_B"]) == 3
    assert setting_axis(by_name["A6_231G"]) == 6
    assert setting_axis(by_name["A2_MEDIUM"]) == 2
    assert setting_axis(by_name["LARGE_FULL"]) is None
    assert setting_axis(schema.TRAIN_SETTING) is None


def test_localisation_rows_on_known_curves(make_episodes):
    ep = make_episodes(0, 4, 50, 6, n_categories=1)
    by_name = {v: k for k, v in schema.SETTINGS.items()}
    onset = np.array([0.10, 0.20, 0.30, 0.40])
    ep = replace(ep, onset=onset, end=onset + 0.05, variant=np.full(4, by_name["A4_A"]))
    curve = np.zeros((4, 50))
    for i, o in enumerate(onset):
        curve[i, int(round(o * 100)) + 3] = 5.0  # the peak 30 ms after the onset
    curve[3, 5] = 2.0  # cycle 3 crosses early, at 50 ms (its onset is 400 ms)
    groups = np.zeros((4, 7))
    groups[:, 3] = 1.0  # axis 4 for everyone
    groups[0, 0] = 2.0  # but axis 1 for cycle 0
    rows = localisation_rows([CurveSet("c", curve, threshold=1.0, groups=groups)], ep)
    (row,) = rows
    assert row["peak"]["median_s"] == pytest.approx(0.03) and row["peak"]["hit"] == 1.0
    assert row["crossing"]["hit"] == 1.0 and row["crossing"]["q25_s"] < 0  # -0.35 s is still within 0.5 s
    assert row["axis_right"] == pytest.approx(0.75)
    assert "| c | 4 |" in localisation_markdown(rows)
    assert list(first_crossing(curve, ep.mask, 1.0)) == [13, 23, 33, 5]
    assert step_threshold(np.arange(100.0).reshape(1, 100), np.ones((1, 100), bool), 99.0) == pytest.approx(98.01)


def _train_model(tmp_path, parquet, method="1nn"):
    model = tmp_path / f"model-{method}"
    args = ["train", "--data", str(parquet), "--method", method, "--preset", "quick", "--out", str(model)]
    if method == "mvt-flow":
        args += ["--param", "epochs=1", "--device", "cpu"]
    out = CliRunner().invoke(cli, args)
    assert out.exit_code == 0, out.output
    return model


def test_explain_cli_writes_curves_attribution_and_figures(tmp_path, official_parquet):
    import pyarrow.parquet as pq

    model = _train_model(tmp_path, official_parquet)
    out = tmp_path / "explained"
    res = CliRunner().invoke(cli, ["explain", "--model", str(model), "--data", str(official_parquet), "--out", str(out),
                                   "--category", "AXIS_FRICTION", "--events", "--normals", str(official_parquet)])
    assert res.exit_code == 0, res.output
    table = pq.read_table(out / "curves.parquet")
    assert table.column_names == ["sample", "category", "category_name", "step", "time", "kind", "value"]
    assert set(table.column("kind").to_pylist()) == {"score"}
    assert set(table.column("category_name").to_pylist()) == {"AXIS_FRICTION"}
    figures = list((out / "figures").glob("*.png"))
    assert figures and figures[0].read_bytes()[:4] == b"\x89PNG"
    assert "top_axis" in (out / "attribution.csv").read_text().splitlines()[0]
    assert (out / "localisation.md").is_file()  # setting 0 = A1_A names axis 1


def test_explain_mvt_flow_cli(tmp_path, official_parquet):
    model = _train_model(tmp_path, official_parquet, "mvt-flow")
    out = tmp_path / "explained"
    res = CliRunner().invoke(cli, ["explain", "--model", str(model), "--data", str(official_parquet), "--out", str(out),
                                   "--samples", "10,11", "--signals", "motor_torque_1"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (out / "figures").glob("*.png")) == ["10.png", "11.png"]
    text = (out / "attribution.csv").read_text()
    assert "gradient" in text and "score" in text


@pytest.mark.parametrize("extra, needle", [
    (["--samples", "1,x"], "--samples"),
    (["--samples", "99999"], "not in the data"),
    (["--category", "NO_SUCH"], "unknown category"),
    (["--samples", "10", "--category", "AXIS_FRICTION"], "not both"),
    (["--max-figures", "-1"], "--max-figures"),
    (["--signals", "no_such_signal"], "not in the data"),
])
def test_explain_cli_bad_input_is_one_error_line(tmp_path, official_parquet, extra, needle):
    model = _train_model(tmp_path, official_parquet)
    res = CliRunner().invoke(cli, ["explain", "--model", str(model), "--data", str(official_parquet), "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], res.output


def test_explain_cli_missing_model(tmp_path, official_parquet):
    res = CliRunner().invoke(cli, ["explain", "--model", str(tmp_path / "none"), "--data", str(official_parquet), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and res.output.startswith("error: ") and len(res.output.strip().splitlines()) == 1


def test_nn_curve_is_its_score_timesteps(make_dataset):
    ds = make_dataset(n_train=6, n_test_normal=3, n_anomalous=3, n_steps=20, n_signals=3, ragged=True)
    det = NearestNeighborDetector().fit(ds.train)
    curves, maps = per_step_curves(det, ds.test)
    np.testing.assert_allclose(curves["score"], det.score_timesteps(ds.test), rtol=1e-6, atol=1e-6)
    assert maps["score"] is not None and maps["score"].shape == ds.test.x.shape


def test_edge_steps_are_kept_out_of_the_peak_search():
    from vorausad.explain.attribution import search_mask

    mask = np.zeros((2, 10), bool)
    mask[0, :10] = True
    mask[1, :3] = True  # too short to lose its ends
    inner = search_mask(mask, 2)
    assert inner[0].tolist() == [False, False] + [True] * 6 + [False, False]
    assert inner[1].tolist() == mask[1].tolist()
    curve = np.zeros((2, 10))
    curve[:, 0] = 9.0  # an edge spike, as MVT-Flow's gradient has at the cycle's first step
    curve[0, 5] = 1.0
    assert peak_step(curve, inner).tolist() == [5, 0]


def test_smoothing_averages_real_steps_only():
    from vorausad.explain.localise import smooth

    curve = np.array([[0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 9.0, 5.0]])
    mask = np.array([[True] * 7 + [False]])
    np.testing.assert_allclose(smooth(curve, mask, 3), [[0.0, 1.0, 1.0, 1.0, 0.0, 3.0, 4.5, 0.0]])
    assert smooth(curve, mask, 1) is curve


@pytest.mark.parametrize("name", ["cae", "lstm-vae", "ganf", "hmm"])
def test_every_detector_gives_its_curves(make_dataset, name):
    from vorausad.explain.curves import curve_kinds
    from vorausad.models.registry import get_detector_class

    ds = make_dataset(n_train=10, n_test_normal=2, n_anomalous=2, n_steps=40, n_signals=4, ragged=True)
    cls = get_detector_class(name)
    params = dict(cls.presets["quick"].params)
    params.update({k: v for k, v in {"epochs": 1, "device": "cpu"}.items() if k in cls.param_names()})
    det = cls(**params).fit(ds.train)
    a = analyse(det, ds.test)
    assert list(a.curves) == curve_kinds(det) and ("gradient" in a.curves) == (name != "hmm")
    for curve in a.curves.values():
        assert curve.shape == ds.test.mask.shape and np.isfinite(curve).all() and np.all(curve[~ds.test.mask] == 0)
    if "gradient" in a.curves:
        assert a.groups["gradient"] is not None and a.groups["gradient"].shape == (len(ds.test), len(GROUPS))
