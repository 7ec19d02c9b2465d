"""Evaluation protocol: AUROC per category vs all normals, seed aggregation, results rendering."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from vorausad.errors import DataError
from vorausad.evaluate import (
    CategoryAUROC,
    Results,
    RunRecord,
    aggregate_seeds,
    inference_ms_per_cycle,
    per_category_auroc,
    roc_auc,
    row_order,
)


def test_roc_auc_hand_made_with_ties() -> None:
    # positives 3, 2 ; negatives 1, 2 -> pairs: (3>1)=1 (3>2)=1 (2>1)=1 (2=2)=0.5 -> 3.5/4
    assert roc_auc(np.array([True, True, False, False]), np.array([3.0, 2.0, 1.0, 2.0])) == pytest.approx(0.875)
    rng = np.random.default_rng(0)
    y = rng.random(200) < 0.3
    s = np.round(rng.normal(size=200) + y, 1)  # many ties
    assert roc_auc(y, s) == pytest.approx(roc_auc_score(y, s))


def test_per_category_against_all_normals_hand_made() -> None:
    # normals score 1,2,3,4 ; category 0 anomalies 5,6 (perfect) ; category 1 anomalies 0.5, 2.5
    scores = np.array([1, 2, 3, 4, 5, 6, 0.5, 2.5])
    anomaly = np.array([0, 0, 0, 0, 1, 1, 1, 1], bool)
    category = np.array([12, 12, 12, 12, 0, 0, 1, 1])
    res = per_category_auroc(scores, anomaly, category)
    assert res.auroc == {0: 1.0, 1: pytest.approx(2 / 8)}  # 0.5 beats none, 2.5 beats 2 of 4
    assert res.mean == pytest.approx((1.0 + 0.25) / 2)  # unweighted, not one pooled ROC
    assert res.n_normal == 4 and res.n_anomalous == {0: 2, 1: 2}


def test_unweighted_mean_ignores_category_sizes() -> None:
    rng = np.random.default_rng(1)
    normals = rng.normal(size=50)
    big = rng.normal(loc=3, size=500)  # easy, many
    small = rng.normal(loc=0, size=5)  # hard, few
    scores = np.concatenate([normals, big, small])
    anomaly = np.r_[np.zeros(50, bool), np.ones(505, bool)]
    category = np.r_[np.full(50, 12), np.zeros(500, int), np.ones(5, int)]
    res = per_category_auroc(scores, anomaly, category)
    assert res.mean == pytest.approx((res.auroc[0] + res.auroc[1]) / 2)
    assert roc_auc(anomaly, scores) > res.mean + 0.1


def test_missing_categories_are_skipped_and_reported() -> None:
    scores = np.array([0.0, 1.0, 2.0])
    res = per_category_auroc(scores, np.array([0, 1, 1], bool), np.array([12, 3, 3]), expected=range(12))
    assert list(res.auroc) == [3]
    assert set(res.skipped) == set(range(12)) - {3}
    assert "no anomalous" in res.skipped[0]


def test_no_normals_no_anomalies_and_nan_scores_raise() -> None:
    with pytest.raises(DataError, match="no normal cycles"):
        per_category_auroc(np.array([1.0, 2.0]), np.array([1, 1], bool), np.array([0, 1]))
    with pytest.raises(DataError, match="no anomalous cycles"):
        per_category_auroc(np.array([1.0, 2.0]), np.array([0, 0], bool), np.array([12, 12]))
    with pytest.raises(DataError, match="1 of 3 scores are NaN.*cycle 42"):
        per_category_auroc(
            np.array([1.0, np.nan, 2.0]), np.array([0, 1, 1], bool), np.array([12, 0, 0]), sample_id=np.array([7, 42, 9])
        )


def test_seed_aggregation_mean_and_std() -> None:
    runs = [
        CategoryAUROC(auroc={0: 0.8, 1: 0.6}, n_anomalous={0: 1, 1: 1}, n_normal=3),
        CategoryAUROC(auroc={0: 1.0, 1: 0.6}, n_anomalous={0: 1, 1: 1}, n_normal=3),
    ]
    s = aggregate_seeds(runs)
    assert s.mean == {0: pytest.approx(0.9), 1: pytest.approx(0.6)}
    assert s.std[0] == pytest.approx(np.std([0.8, 1.0], ddof=1)) and s.std[1] == pytest.approx(0.0)
    assert s.overall_mean == pytest.approx(0.75)
    assert s.overall_std == pytest.approx(np.std([0.7, 0.8], ddof=1))
    assert aggregate_seeds(runs[:1]).overall_std == 0.0


def test_row_order_follows_the_paper() -> None:
    assert row_order(range(12)) == [0, 10, 5, 6, 1, 2, 3, 4, 7, 8, 9, 11]
    assert row_order([11, 40, 0]) == [0, 11, 40]


def _results() -> Results:
    def run(method: str, seed: int | None, a0: float, a10: float) -> RunRecord:
        auroc = CategoryAUROC(auroc={0: a0, 10: a10}, n_anomalous={0: 3, 10: 2}, n_normal=5, skipped={4: "no anomalous cycles in the test data"})
        return RunRecord(method, seed, auroc, train_seconds=2.0, infer_ms_per_cycle=1.5, params={"k": 1})

    return Results(
        runs=[run("mvt-flow", 0, 0.9, 1.0), run("mvt-flow", 1, 0.8, 1.0), run("1nn", None, 0.7, 0.6)],
        config={"preset": "quick"},
        environment={"torch": "x"},
        data={"path": "sim.parquet", "n_train": 95},
    )


def test_results_table_text_markdown_csv_json(tmp_path) -> None:
    res = _results()
    header, rows = res.table()
    assert header == ["Category", "mvt-flow", "1nn"]
    assert [r[0] for r in rows] == ["Add. Friction", "Miscommutation", "Mean", "Inference ms/cycle", "Train s"]
    assert rows[0][1] == f"85.0 ± {100 * np.std([0.9, 0.8], ddof=1):.1f}"
    assert rows[2][1] == f"92.5 ± {100 * np.std([0.95, 0.9], ddof=1):.1f}" and rows[2][2] == "65.0 ± 0.0"
    text = res.to_text()
    assert "Miscommutation" in text and "skipped (no anomalous cycles in the test data): Coll. cardboard" in text
    md = res.to_markdown()
    assert md.startswith("| Category | mvt-flow | 1nn |") and "preset" in md and "Data: path sim.parquet, n_train 95" in md
    csv_lines = res.to_csv().splitlines()
    assert csv_lines[0] == "row,category_id,mvt-flow_mean,mvt-flow_std,1nn_mean,1nn_std"
    assert csv_lines[1].startswith("Add. Friction,0,85.0000,")
    paths = res.save(tmp_path / "out")
    back = Results.from_json(json.loads(paths["json"].read_text()))
    assert back.table() == res.table()
    assert json.loads(paths["json"].read_text())["summary"]["1nn"]["mean"] == pytest.approx(0.65)


def test_inference_ms_per_cycle_counts_calls(make_episodes) -> None:
    ep = make_episodes(n_normal=5, n_anomalous=0, n_steps=10, n_signals=2, seed=0)
    calls = []

    class Fake:
        def score(self, e):
            calls.append(len(e))
            return np.zeros(len(e))

    ms = inference_ms_per_cycle(Fake(), ep, batch_size=2, repeats=2)
    assert ms >= 0 and calls == [2, 2, 1, 2, 2, 1]


def test_results_methods_follow_the_planned_column_order():
    from vorausad.evaluate.auroc import CategoryAUROC
    from vorausad.evaluate.results import Results, RunRecord

    auroc = CategoryAUROC(auroc={0: 0.5}, n_anomalous={0: 1}, n_normal=1)
    runs = [RunRecord(m, None, auroc, 0.0, 0.0) for m in ("b", "a", "c")]
    assert Results(runs=runs, config={"methods": ["a", "b", "c"]}).methods() == ["a", "b", "c"]
    assert Results(runs=runs).methods() == ["b", "a", "c"]  # old files: the order of the first runs
    assert Results(runs=runs, config={"methods": ["c"]}).methods() == ["c", "b", "a"]  # unplanned after, as they came


def test_training_curves_go_through_the_results_file_and_old_files_have_none(tmp_path) -> None:
    """A non-finite epoch value is written as null (standard JSON) and read back as None; a
    results.json of before the curves were kept reads with empty ones."""
    from dataclasses import replace

    from vorausad.cli._common import read_results

    res = _results()
    res.runs[0] = replace(res.runs[0], history={"loss": [2.0, 1.5, 1.25], "val_loss": [3.0, None, 2.5]})
    paths = res.save(tmp_path / "out")
    text = paths["json"].read_text()
    assert "NaN" not in text and "null" in text
    back = read_results(paths["json"])
    assert back.runs[0].history == res.runs[0].history and back.runs[2].history == {}
    obj = json.loads(text)
    for run in obj["runs"]:
        run.pop("history", None)
    old = tmp_path / "old.json"
    old.write_text(json.dumps(obj))
    assert all(r.history == {} for r in read_results(old).runs)
    obj["runs"][0]["history"] = {"loss": ["x"]}
    old.write_text(json.dumps(obj))
    with pytest.raises(DataError, match="not a vorausad results file"):
        read_results(old)
