"""One integration test over every registered, importable detector (same contract for all).

Each detector is built from its "quick" preset (``frequency_divider`` ignored: the data is
already tiny) plus the tiny overrides below, fitted on small synthetic normal cycles, and must:
give finite (N,) scores, rank obvious spike / offset anomalies above normals, round-trip through
save/load with identical scores, and repeat its scores for the same seed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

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
    params = {**cls.presets.get("quick", {}), **TINY.get(name, {})}  # type: ignore[attr-defined]
    params.pop("frequency_divider", None)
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
    cls(**{k: v for k, v in cls.presets["paper"].items() if k != "frequency_divider"})  # type: ignore[attr-defined]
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
