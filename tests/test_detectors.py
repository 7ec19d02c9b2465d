"""One integration test over every registered, importable detector (same contract for all).

Each detector is built from its "quick" preset (``frequency_divider`` ignored: the data is
already tiny) plus the tiny overrides below, fitted on small synthetic normal cycles, and must:
give finite (N,) scores, rank obvious spike / offset anomalies above normals, round-trip through
save/load with identical scores, and repeat its scores for the same seed.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
import torch

from vorausad.errors import ConfigError
from vorausad.evaluate import roc_auc
from vorausad.models.base import Detector
from vorausad.models.registry import available_detectors, get_detector_class

#: Extra-small settings per method, applied on top of its quick preset (unknown keys are dropped).
TINY: dict[str, dict[str, Any]] = {
    "mvt-flow": {"n_blocks": 2, "scale": 1, "kernels": (5, 1, 1), "n_hidden_layers": 0, "epochs": 4, "batch_size": 4, "lr": 3e-3},
    "cae": {"hidden_channels": 16, "latent_channels": 8, "epochs": 4, "batch_size": 4},
    "lstm-vae": {"hidden_size": 16, "latent_size": 4, "epochs": 4, "batch_size": 4},
    "ganf": {"hidden_size": 8, "patch_len": 4, "max_outer": 2, "final_epochs": 1, "batch_size": 4},
    "hmm": {"n_states": 3, "max_fit_cycles": 16, "n_iter": 5},
}

DETECTORS = available_detectors()


def _build(name: str, seed: int | None = None) -> Detector:
    cls = get_detector_class(name)
    params = {**cls.presets["quick"].params, **TINY.get(name, {})}
    params = {k: v for k, v in params.items() if k in cls.param_names()}
    if seed is not None and "seed" in cls.param_names():
        params["seed"] = seed
    return cls(**params)


@pytest.fixture(scope="module")
def data():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import episodes_factory

    train = episodes_factory(16, 0, 48, 6, seed=1)
    test = episodes_factory(8, 8, 48, 6, seed=2, n_categories=2, magnitude=8.0)
    return train, test


def test_registry_lists_mvt_flow() -> None:
    assert "mvt-flow" in DETECTORS


@pytest.mark.parametrize("name", DETECTORS)
def test_detector_contract(name: str, data, tmp_path) -> None:
    torch.set_num_threads(1)
    train, test = data
    cls = get_detector_class(name)
    assert cls.name == name
    assert {"quick", "paper"} <= set(cls.presets)  # type: ignore[attr-defined]
    assert type(cls.from_preset("paper")) is cls
    det = _build(name, seed=5)
    assert det.fit(train) is det
    scores = det.score(test)
    assert scores.shape == (len(test),) and np.all(np.isfinite(scores))
    assert roc_auc(test.anomaly, scores) >= 0.9, f"{name}: spike/offset anomalies not ranked above normals"
    if cls.has_timestep_scores:
        steps = det.score_timesteps(test)
        assert steps.shape[0] == len(test) and np.all(np.isfinite(steps))
    det.save(tmp_path / name)
    back = Detector.load(tmp_path / name)
    assert type(back) is cls
    assert np.array_equal(back.score(test), scores)
    again = _build(name, seed=5).fit(train)
    assert np.array_equal(again.score(test), scores), f"{name}: not deterministic for a seed"


@pytest.mark.parametrize("name", DETECTORS)
def test_non_numeric_params_are_config_errors(name: str) -> None:
    """``--param KEY=abc`` on a numeric hyperparameter is a one-line ConfigError, not a traceback."""
    import inspect

    from vorausad.benchmark.single import build_detector
    from vorausad.errors import ConfigError

    cls = get_detector_class(name)
    numeric = [
        n for n, p in inspect.signature(cls.__init__).parameters.items()
        if isinstance(p.default, (int, float)) and not isinstance(p.default, bool)
    ]
    assert numeric
    for key in numeric:
        with pytest.raises(ConfigError, match=f"{key} must be (an integer|a finite number|a positive odd integer).*, got 'abc'"):
            build_detector(name, params={key: "abc"})
        with pytest.raises(ConfigError, match=f"{key} must be (an integer|a finite number|a positive odd integer).*, got True"):
            build_detector(name, params={key: True})
    build_detector(name, params={numeric[0]: cls().get_params()[numeric[0]]})
    for preset in cls.presets:  # every preset passes the check (e.g. cae quick: lr_decay_epoch None)
        det, _ = build_detector(name, preset=preset)
        assert isinstance(det, cls)


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("cae", {"hidden_channels": "abc"}, "cae: hidden_channels must be an integer >= 1, got 'abc'"),
        ("cae", {"kernel_size": 4}, "cae: kernel_size must be a positive odd integer, got 4"),
        ("cae", {"lr": None}, "cae: lr must be a finite number > 0, got None"),
        ("cae", {"epochs": 1.5}, "cae: epochs must be an integer >= 1, got 1.5"),
        ("lstm-vae", {"std_floor": "x"}, "lstm-vae: std_floor must be a finite number > 0, got 'x'"),
        ("lstm-vae", {"lr": float("nan")}, "lstm-vae: lr must be a finite number > 0, got nan (not finite)"),
        ("ganf", {"max_outer": -1}, "ganf: max_outer must be an integer >= 0, got -1"),
        ("ganf", {"patch_len": True}, "ganf: patch_len must be an integer >= 1, got True"),
        ("hmm", {"window": None}, "hmm: window must be an integer >= 1, got None"),
        ("hmm", {"n_states": "aic"}, "hmm: n_states must be an integer >= 1 or one of bic, got 'aic'"),
        ("1nn", {"chunk_size": 0}, "1nn: chunk_size must be an integer >= 1, got 0"),
        ("pca", {"batch_size": "abc"}, "pca: batch_size must be an integer >= 1, got 'abc'"),
        ("pca", {"n_components": 1.0}, "pca: n_components must be an integer >= 1 or a finite number > 0 and < 1, got 1.0"),
        ("mvt-flow", {"kernels": (13, 1)}, "mvt-flow: kernels must be a list of 3 integers >= 1, got (13, 1)"),
        ("mvt-flow", {"device": "gpu"}, "mvt-flow: device must be auto, cpu, cuda, cuda:N or mps, got 'gpu'"),
        ("mvt-flow", {"seed": -1}, "mvt-flow: seed must be an integer >= 0 and <= 4294967295, got -1"),
        ("cae", {"seed": 2**32}, "cae: seed must be an integer >= 0 and <= 4294967295, got 4294967296"),
    ],
)
def test_bad_params_are_refused_when_the_detector_is_made(name: str, params: dict[str, Any], message: str) -> None:
    """Every constructor argument goes through the detector's spec table once (``models.params``)."""
    from vorausad.errors import ConfigError

    with pytest.raises(ConfigError) as info:
        get_detector_class(name)(**params)
    assert str(info.value) == message


@pytest.mark.parametrize("name", DETECTORS)
def test_params_are_converted_once(name: str) -> None:
    """JSON forms (lists, integral floats) become the declared types; ``get_params`` round-trips."""
    cls = get_detector_class(name)
    det = cls()
    params = det.get_params()
    again = cls(**json.loads(json.dumps(params)))
    assert again.get_params() == params
    for key, value in params.items():
        assert type(getattr(again, key)) is type(value), key


@pytest.mark.parametrize("name", DETECTORS)
def test_conventions_written_in_models_base(name: str) -> None:
    """The conventions of ``vorausad.models.base``'s docstring hold for every registered detector."""
    import inspect

    cls = get_detector_class(name)
    assert set(cls.presets) >= {"quick", "paper"}
    paper = dict(cls.presets["paper"].params)
    defaults = cls().get_params()
    assert all(defaults[k] == v for k, v in paper.items()), f"{name}: the paper preset is not the defaults"
    assert set(cls.hyperparameters) == set(cls.param_names()), f"{name}: one spec per constructor argument"
    for preset in cls.presets.values():
        assert set(preset.params) <= set(cls.param_names())
        assert preset.frequency_divider >= 1
    assert cls.deterministic == ("seed" not in cls.param_names())
    fit = inspect.signature(cls.fit).parameters
    if "progress" in fit:
        assert fit["progress"].kind is inspect.Parameter.KEYWORD_ONLY and fit["progress"].default is None
    assert cls.has_timestep_scores == (cls.score_timesteps is not Detector.score_timesteps)


def _stationary(n: int, n_steps: int, n_signals: int, seed: int) -> Any:
    """Cycles of stationary AR(1) noise whose real lengths spread over 80-100 % of ``n_steps``
    (the real file's cycles: 986-1164 rows, 85-100 %)."""
    from vorausad import schema
    from vorausad.data.episodes import Episodes

    rng = np.random.default_rng(seed)
    e = rng.standard_normal((n, n_steps, n_signals))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0]
    for t in range(1, n_steps):
        x[:, t] = 0.6 * x[:, t - 1] + 0.8 * e[:, t]
    lengths = rng.integers(int(0.8 * n_steps), n_steps + 1, size=n)
    mask = np.arange(n_steps)[None, :] < lengths[:, None]
    x = np.where(mask[..., None], x, 0.0).astype(np.float32)
    return Episodes(
        x=x, mask=mask, anomaly=np.zeros(n, bool), category=np.full(n, schema.NORMAL_CATEGORY), variant=np.full(n, 72),
        sample_id=np.arange(n), signal_names=tuple(f"s{i}" for i in range(n_signals)), hz=10.0,  # MVT-Flow window: 20 steps
    )


def _length_free_variants(name: str) -> list[dict[str, Any]]:
    """The default setting, plus every length-free option a detector offers."""
    return [{}, {"steps": "common", "score_reduce": "mean"}, {"score_reduce": "window_max"}] if name == "1nn" else [{}]


@pytest.mark.parametrize("name", DETECTORS)
def test_scores_do_not_follow_the_cycle_length(name: str) -> None:
    """Label-free: on held-out stationary normal cycles, |Spearman(score, length)| <= 0.2 for the
    default score (1-NN: the paper's summed distance is allowed to follow the length; its
    length-free option must not), and the summed variant of the others shows why it matters."""
    from vorausad.evaluate.length import LENGTH_BIAS_LIMIT, length_correlation

    torch.set_num_threads(1)
    train = _stationary(32, 48, 4, seed=11)
    held_out = _stationary(80, 48, 4, seed=12)
    lengths = held_out.mask.sum(1)
    for extra in _length_free_variants(name):
        det = _build(name, seed=3)
        for k, v in extra.items():
            setattr(det, k, v)
        det.fit(train)
        rho = length_correlation(det.score(held_out), lengths)
        if name == "1nn" and not extra:
            continue  # the paper's distance: measured, not bounded (README: length bias)
        assert abs(rho) <= LENGTH_BIAS_LIMIT, f"{name} {extra or 'default'}: rho(score, length) = {rho:+.2f}"


WINDOWED = [n for n in DETECTORS if "score_window_s" in get_detector_class(n).param_names()]


def test_every_detector_with_per_step_scores_has_a_window() -> None:
    """``score_reduce="window_max"`` is the worst ``score_window_s`` of a cycle wherever it is
    offered (not a silent one-step maximum)."""
    from vorausad.models.base import SCORE_REDUCTIONS

    for name in DETECTORS:
        cls = get_detector_class(name)
        spec = cls.hyperparameters.get("score_reduce")
        if spec is not None and "window_max" in getattr(spec, "options", SCORE_REDUCTIONS):
            assert name in WINDOWED, f"{name} offers window_max without score_window_s"
    assert {"mvt-flow", "ganf", "pca", "cae", "lstm-vae", "1nn"} <= set(WINDOWED)


@pytest.mark.parametrize("name", [n for n in WINDOWED if n != "1nn"])
def test_window_max_is_the_worst_window_of_per_step_scores(name: str, data) -> None:
    torch.set_num_threads(1)
    train, test = data
    det = _build(name, seed=3).fit(train)
    steps = det.score_timesteps(test)
    w = 5
    det.score_reduce, det.score_window_s = "window_max", w / det.hz_
    scores = det.score(test)
    for i in range(len(test)):
        n = int(test.mask[i].sum())
        best = max(steps[i, a : a + w].mean() for a in range(n - w + 1))
        assert scores[i] == pytest.approx(best, rel=1e-6, abs=1e-9), name


def test_reduce_steps_by_hand() -> None:
    from vorausad.models.base import reduce_steps

    steps = np.array([[1.0, 2.0, 9.0, 3.0, 0.0], [4.0, 4.0, 0.0, 0.0, 0.0]])
    mask = np.array([[1, 1, 1, 1, 0], [1, 1, 0, 0, 0]], dtype=bool)
    np.testing.assert_allclose(reduce_steps(steps, mask, "sum"), [15.0, 8.0])
    np.testing.assert_allclose(reduce_steps(steps, mask, "mean"), [3.75, 4.0])
    np.testing.assert_allclose(reduce_steps(steps, mask, "window_max", 2), [6.0, 4.0])
    np.testing.assert_allclose(reduce_steps(steps, mask, "window_max", 3), [14 / 3, 4.0])  # too short: mean
    np.testing.assert_allclose(reduce_steps(steps, mask, "window_max", 9), [3.75, 4.0])
    np.testing.assert_allclose(reduce_steps(steps[:, :3], mask, "mean"), [4.0, 4.0])  # cut to 3 steps


@pytest.mark.parametrize("name", DETECTORS)
def test_python_api_and_cli_build_the_same_model_for_a_preset(name: str) -> None:
    """``Detector.from_preset`` (Python) and ``build_detector`` (``vorausad train``) agree."""
    from vorausad.benchmark.single import build_detector

    cls = get_detector_class(name)
    for preset, setting in cls.presets.items():
        det, divider = build_detector(name, preset=preset)
        assert det.get_params() == cls.from_preset(preset).get_params()
        assert divider == setting.frequency_divider
    fast, _ = build_detector(name, preset="fast")  # "fast" falls back to "paper" where a detector has none
    assert fast.get_params() == cls.from_preset("fast").get_params() == cls.from_preset("fast" if "fast" in cls.presets else "paper").get_params()
    with pytest.raises(ConfigError, match="has no preset 'huge'"):
        cls.from_preset("huge")
