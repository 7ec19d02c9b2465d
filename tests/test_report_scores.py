"""Per-cycle scores kept by the benchmark (scores.parquet) and the report built from them (ROC,
histograms, the self-contained HTML file, checked in headless Chromium where it is installed)."""

import base64
import re
import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from vorausad.benchmark import run_benchmark
from vorausad.benchmark.single import CYCLE_SCORE_COLUMNS, read_cycle_scores
from vorausad.cli.main import cli
from vorausad.models.knn import NearestNeighborDetector
from vorausad.models.pca import PCADetector


def _rows(table, method):
    sel = [m == method for m in table.column("method").to_pylist()]
    return table.filter(sel)


def test_scores_round_trip_through_the_results_folder_and_resume(tmp_path, make_dataset):
    ds = make_dataset(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32, n_signals=4)
    path = tmp_path / "scores.parquet"
    first = run_benchmark(ds, ["1nn", "pca"], preset="quick", scores_path=path)
    table = read_cycle_scores(path)
    assert table.column_names == list(CYCLE_SCORE_COLUMNS)
    assert table.num_rows == 2 * len(ds.test)
    knn = _rows(table, "1nn")
    expected = NearestNeighborDetector().fit(ds.train).score(ds.test)
    np.testing.assert_array_equal(knn.column("sample").to_numpy(), ds.test.sample_id)
    np.testing.assert_allclose(knn.column("score").to_numpy(), expected)
    assert knn.column("seed").to_pylist() == [None] * len(ds.test)
    assert knn.column("anomaly").to_pylist() == ds.test.anomaly.tolist()
    # resume with pca redone: 1-NN's rows kept, pca's replaced (not duplicated)
    run_benchmark(ds, ["1nn", "pca"], preset="quick", scores_path=path, resume=first.results, rerun=["pca"])
    again = read_cycle_scores(path)
    assert again.num_rows == 2 * len(ds.test)
    np.testing.assert_allclose(_rows(again, "1nn").column("score").to_numpy(), expected)
    pca = PCADetector.from_preset("quick").fit(ds.train).score(ds.test)
    np.testing.assert_allclose(_rows(again, "pca").column("score").to_numpy(), pca, rtol=1e-6)


def test_scores_of_runs_the_resume_does_not_keep_are_dropped(tmp_path, make_dataset):
    ds = make_dataset(n_train=10, n_test_normal=4, n_anomalous=3, n_steps=24, n_signals=3)
    path = tmp_path / "scores.parquet"
    run_benchmark(ds, ["1nn", "pca"], preset="quick", scores_path=path)
    kept = run_benchmark(ds, ["1nn"], preset="quick")  # results that hold only 1-NN (pca's run was lost)
    run_benchmark(ds, ["1nn"], preset="quick", scores_path=path, resume=kept.results)
    assert set(read_cycle_scores(path).column("method").to_pylist()) == {"1nn"}


@pytest.fixture(scope="module")
def benchmark_folder(tmp_path_factory):
    from conftest import write_official_parquet

    root = tmp_path_factory.mktemp("bench")
    data = write_official_parquet(root / "tiny.parquet", n_train=8, n_test_normal=6, anomalies_per_category=3)
    out = root / "results"
    res = CliRunner().invoke(cli, ["benchmark", "--data", str(data), "--methods", "1nn,pca", "--preset", "quick", "--out", str(out)])
    assert res.exit_code == 0, res.output
    (out / "explain").mkdir()
    (out / "explain" / "localisation.md").write_text("| category | curve | n |\n|---|---|---:|\n| COLLISION_FOAM | 1nn score | 3 |\n")
    res = CliRunner().invoke(cli, ["report", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_benchmark_keeps_scores_and_report_draws_them(benchmark_folder):
    table = read_cycle_scores(benchmark_folder / "scores.parquet")
    assert set(table.column("method").to_pylist()) == {"1nn", "pca"}
    for name in ("roc_per_category.png", "score_histograms.png", "time_vs_auroc.png"):
        png = (benchmark_folder / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000, name


def test_html_report_is_self_contained(benchmark_folder):
    page = (benchmark_folder / "report.html").read_text()
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(images) == 3
    assert all(base64.b64decode(img)[:4] == b"\x89PNG" for img in images)
    assert "http://" not in page and "https://" not in page and "<script" not in page
    assert "Localisation: explain" in page and "COLLISION_FOAM" in page
    assert "AUROC % per category" in page and "torch" in page  # the results table and the environment


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed")
def test_html_report_renders_in_headless_chromium(benchmark_folder):
    from PIL import Image

    shot = benchmark_folder / "report_screenshot.png"
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", f"--screenshot={shot}",
           "--window-size=1280,2400", (benchmark_folder / "report.html").as_uri()]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    img = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert img.shape == (2400, 1280)
    dark = (img < 128).mean()  # text, table lines and plot lines
    assert 0.005 < dark < 0.5 and img.std() > 10, (dark, img.std())


def test_merged_report_takes_each_runs_scores_from_the_last_folder(tmp_path, make_dataset):
    import pyarrow as pa

    from vorausad.benchmark.single import write_cycle_scores
    from vorausad.report.build import _scores

    ds = make_dataset(n_train=8, n_test_normal=3, n_anomalous=3, n_steps=16, n_signals=3)
    a, b = tmp_path / "a", tmp_path / "b"
    first = run_benchmark(ds, ["1nn", "pca"], preset="quick", scores_path=a / "scores.parquet")
    assert first.results.runs
    table = read_cycle_scores(a / "scores.parquet")
    pca = table.filter(pa.array([m == "pca" for m in table.column("method").to_pylist()]))
    doubled = pca.set_column(pca.column_names.index("score"), "score", pa.array(np.asarray(pca.column("score")) * 2))
    write_cycle_scores(doubled, b / "scores.parquet")
    merged, notes = _scores([a, b, tmp_path / "none"])
    assert len(notes) == 1 and "none" in notes[0]
    rows = merged.filter(pa.array([m == "pca" for m in merged.column("method").to_pylist()]))
    np.testing.assert_allclose(rows.column("score").to_numpy(), doubled.column("score").to_numpy())  # b's, not a's
    assert merged.num_rows == 2 * len(ds.test)
