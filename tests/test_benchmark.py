"""The benchmark runner: methods x seeds, presets, frequency dividers, failures, results."""

from __future__ import annotations

import json
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
import pytest
import torch

from vorausad.benchmark import (
    BenchmarkProgress,
    downsample,
    method_plan,
    resolve_methods,
    run_benchmark,
    seeds_for,
)
from vorausad.errors import ConfigError
from vorausad.evaluate.results import Results
from vorausad.models.mvt_flow.detector import MVTFlowDetector
from vorausad.models.params import Preset
from vorausad.models.registry import available_detectors

TINY_FLOW = {"n_blocks": 2, "scale": 1, "kernels": (5, 1, 1), "n_hidden_layers": 0, "epochs": 2, "batch_size": 4}


class Recorder(BenchmarkProgress):
    def __init__(self) -> None:
        self.events: list[tuple[Any, ...]] = []

    def run_started(self, method, seed, index, total, epochs):
        self.events.append(("start", method, seed, index, total, epochs))

    def epoch(self, done, total, info):
        self.events.append(("epoch", done, total))

    def run_finished(self, record):
        self.events.append(("done", record.method, record.seed))

    def run_failed(self, method, seed, error):
        self.events.append(("failed", method, seed, str(error)))


def test_resolve_methods() -> None:
    assert resolve_methods("all") == available_detectors()
    assert resolve_methods("mvt-flow, pca") == ["mvt-flow", "pca"]
    with pytest.raises(ConfigError, match="did you mean mvt-flow"):
        resolve_methods("mvt-flo")
    with pytest.raises(ConfigError, match="twice"):
        resolve_methods("pca,pca")


def test_method_plan_pops_frequency_divider_and_seeds() -> None:
    cls, kwargs, divider = method_plan("mvt-flow", "paper")
    assert cls is MVTFlowDetector and kwargs == {} and divider == 1
    assert seeds_for(cls, kwargs, 3) == [177, 178, 179]
    if "lstm-vae" in available_detectors():
        _, kw, div = method_plan("lstm-vae", "paper")
        assert div == 10 and "frequency_divider" not in kw
    if "1nn" in available_detectors():
        knn, kw, _ = method_plan("1nn", "quick")
        assert seeds_for(knn, kw, 9) == [None]
    with pytest.raises(ConfigError, match="unknown preset"):
        method_plan("mvt-flow", "huge")


def test_fast_preset_is_a_cheaper_flow_and_the_paper_baselines() -> None:
    """``fast``: MVT-Flow's own entry (half the rate, fewer epochs: at least 5x less training
    work than ``paper``); a detector without one runs its ``paper`` setting."""
    _, kwargs, divider = method_plan("mvt-flow", "fast")
    paper = MVTFlowDetector()
    fast = MVTFlowDetector(**kwargs)
    assert divider * paper.epochs / fast.epochs >= 5.0
    assert max(fast.decay_epochs) < fast.epochs
    for name in ("pca", "1nn", "lstm-vae"):
        if name in available_detectors():
            assert method_plan(name, "fast") == method_plan(name, "paper")


def test_downsample_keeps_every_kth_step(make_episodes) -> None:
    ep = make_episodes(n_normal=2, n_anomalous=0, n_steps=20, n_signals=3, seed=0, ragged=True)
    half = downsample(ep, 2)
    assert half.hz == ep.hz / 2 and half.n_steps == 10
    assert np.array_equal(half.x, ep.x[:, ::2]) and np.array_equal(half.mask, ep.mask[:, ::2])


def test_run_benchmark_seeds_progress_and_results(make_dataset, tmp_path) -> None:
    torch.set_num_threads(1)
    ds = make_dataset(n_train=10, n_test_normal=6, n_anomalous=6, n_steps=32, n_signals=4, seed=0)
    rec = Recorder()
    methods = ["mvt-flow"] + (["1nn"] if "1nn" in available_detectors() else [])
    out = run_benchmark(ds, methods, preset="quick", n_seeds=2, progress=rec, overrides={"mvt-flow": TINY_FLOW})
    res = out.results
    assert not out.failures
    assert [(r.method, r.seed) for r in res.runs][:2] == [("mvt-flow", 177), ("mvt-flow", 178)]
    if "1nn" in methods:
        assert [(r.method, r.seed) for r in res.runs][2:] == [("1nn", None)]
        assert res.summary("1nn").overall_std == 0.0
    assert rec.events[0] == ("start", "mvt-flow", 177, 0, len(res.runs), 2)
    assert ("epoch", 2, 2) in rec.events
    assert res.categories() == [0, 1, 2]
    assert set(res.skipped()) == set(range(3, 12))  # official names: the other nine are reported
    assert res.config["preset"] == "quick" and res.environment["device"] == "cpu"
    assert all(r.infer_ms_per_cycle > 0 and r.train_seconds > 0 for r in res.runs)
    header, rows = res.table()
    assert header[1:] == methods and rows[-3][0] == "Mean"
    # a deep detector's per-epoch training loss is kept with its run (2 epochs); 1-NN has none
    flow = res.runs[0]
    assert len(flow.history["loss"]) == 2 and all(np.isfinite(flow.history["loss"]))
    assert all(not r.history for r in res.runs if r.method == "1nn")
    paths = res.save(tmp_path / "r")
    assert all(p.is_file() for p in paths.values())
    back = Results.from_json(json.loads(paths["json"].read_text()))
    assert back.runs[0].history == flow.history
    if "1nn" in methods:  # no empty curves in the file
        assert "history" not in json.loads(paths["json"].read_text())["runs"][-1]


def test_frequency_divider_loads_once_per_divider(make_dataset, monkeypatch) -> None:
    calls: list[int] = []
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=40, n_signals=4)

    def loader(divider: int):
        calls.append(divider)
        return replace(ds, train=downsample(ds.train, divider), test=downsample(ds.test, divider))

    class Slow(MVTFlowDetector):
        presets: ClassVar[dict[str, Preset]] = {"quick": Preset(TINY_FLOW, frequency_divider=2), "paper": Preset()}

    import vorausad.benchmark.runner as runner

    real = runner.get_detector_class
    monkeypatch.setattr(runner, "get_detector_class", lambda n: Slow if n == "slow" else real(n))
    out = run_benchmark(loader, ["mvt-flow", "slow"], preset="quick", n_seeds=1,
                        overrides={"mvt-flow": TINY_FLOW})
    assert calls == [1, 2]
    assert out.results.config["frequency_divider"] == {"mvt-flow": 1, "slow": 2}
    assert len(out.results.runs) == 2


def test_a_failing_run_is_recorded_and_the_rest_goes_on(make_dataset) -> None:
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=24, n_signals=4)
    x = ds.train.x.copy()
    x[0, 0, 0] = np.nan
    bad = replace(ds, train=replace(ds.train, x=x))
    rec = Recorder()
    out = run_benchmark(bad, ["mvt-flow"], preset="quick", n_seeds=2, progress=rec, overrides={"mvt-flow": TINY_FLOW})
    assert len(out.failures) == 2 and "epoch 1/2" in out.failures[0].error
    assert out.results.runs == [] and rec.events[1][0] == "failed"


def test_unknown_override_parameter(make_dataset) -> None:
    ds = make_dataset()
    with pytest.raises(ConfigError, match="unknown parameter"):
        run_benchmark(ds, ["mvt-flow"], overrides={"mvt-flow": {"depth": 3}})


def test_presets_of_every_detector_are_valid_kwargs() -> None:
    for name in available_detectors():
        for preset in ("quick", "paper"):
            cls, kwargs, divider = method_plan(name, preset)
            assert divider >= 1
            cls(**kwargs)
