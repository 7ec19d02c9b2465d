"""Resumable training: an interrupted fit continued from its checkpoint equals an uninterrupted one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from vorausad.errors import ConfigError, ModelFileError
from vorausad.models.base import Detector
from vorausad.models.registry import available_detectors, get_detector_class

#: Tiny settings with a learning-rate decay inside the 4 epochs, so the schedule state matters.
TINY: dict[str, dict[str, Any]] = {
    "mvt-flow": {"n_blocks": 2, "scale": 1, "kernels": (5, 1, 1), "n_hidden_layers": 0, "epochs": 4,
                 "batch_size": 4, "lr": 3e-3, "decay_epochs": (2,), "validation_fraction": 0.25, "patience": 10},
    "cae": {"hidden_channels": 16, "latent_channels": 8, "epochs": 4, "batch_size": 4, "lr_decay_epoch": 2},
    "lstm-vae": {"hidden_size": 16, "latent_size": 4, "epochs": 4, "batch_size": 4},
    # 2 outer iterations of 1 epoch (more where rho grows), then 2 final epochs: stops fall inside
    # the augmented-Lagrangian phase and between phases
    "ganf": {"hidden_size": 8, "patch_len": 4, "max_outer": 2, "final_epochs": 2, "batch_size": 4},
}

RESUMABLE = [n for n in available_detectors() if getattr(get_detector_class(n), "supports_checkpoint", False)]


class Interrupt(Exception):
    """Stands for a killed process: raised from the progress callback after some epochs."""


def _build(name: str, **extra: Any) -> Detector:
    return get_detector_class(name)(**{**TINY[name], **extra})


def _stop_after(epochs: int):  # noqa: ANN202
    def progress(done: int, total: int, info: dict[str, float]) -> None:
        if done >= epochs:
            raise Interrupt

    return progress


def test_every_resumable_detector_is_covered() -> None:
    assert set(RESUMABLE) == set(TINY)


@pytest.mark.parametrize("name", RESUMABLE)
def test_resumed_training_equals_uninterrupted(name: str, make_dataset: Any, tmp_path: Path) -> None:
    ds = make_dataset(n_train=12, n_test_normal=6, n_anomalous=6, n_steps=40, n_signals=5)
    whole_seen: list[int] = []
    whole = _build(name).fit(ds.train, progress=lambda d, t, i: whole_seen.append(d))

    ckpt = tmp_path / "run" / "state.pt"
    with pytest.raises(Interrupt):
        _build(name).fit(ds.train, checkpoint=ckpt, progress=_stop_after(2))
    assert ckpt.exists()
    assert torch.load(ckpt, weights_only=True)["epoch"] == 2

    seen: list[int] = []
    resumed = _build(name).fit(ds.train, checkpoint=ckpt, progress=lambda d, t, i: seen.append(d))
    assert seen == [2, *[d for d in whole_seen if d > 2]]  # where it continues from, then the remaining epochs
    assert len(whole_seen) >= 4
    assert not ckpt.exists()  # removed once training has finished
    arrays_whole, arrays_resumed = whole._get_state()[0], resumed._get_state()[0]  # the saved weights
    assert arrays_whole.keys() == arrays_resumed.keys()
    for key, value in arrays_whole.items():
        np.testing.assert_array_equal(value, arrays_resumed[key], err_msg=key)
    np.testing.assert_array_equal(whole.score(ds.test), resumed.score(ds.test))


@pytest.mark.parametrize("name", RESUMABLE)
def test_checkpoint_of_other_parameters_or_data_is_refused(name: str, make_dataset: Any, tmp_path: Path) -> None:
    ds = make_dataset(n_train=12, n_test_normal=6, n_anomalous=6, n_steps=40, n_signals=5)
    ckpt = tmp_path / "state.pt"
    with pytest.raises(Interrupt):
        _build(name).fit(ds.train, checkpoint=ckpt, progress=_stop_after(1))
    with pytest.raises(ConfigError, match=r"other parameters \(seed: 0 there, 5 here\)|other parameters \(seed: 177 there, 5 here\)"):
        _build(name, seed=5).fit(ds.train, checkpoint=ckpt)
    other = make_dataset(n_train=12, n_test_normal=6, n_anomalous=6, n_steps=40, n_signals=5, seed=3)
    with pytest.raises(ConfigError, match="other training data; delete it to start over"):
        _build(name).fit(other.train, checkpoint=ckpt)
    assert ckpt.exists()  # a refused checkpoint is left alone


def test_damaged_checkpoint_is_one_clear_error(make_dataset: Any, tmp_path: Path) -> None:
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=24, n_signals=4)
    ckpt = tmp_path / "state.pt"
    ckpt.write_bytes(b"not a checkpoint")
    with pytest.raises(ModelFileError, match="not a readable training checkpoint"):
        _build("cae").fit(ds.train, checkpoint=ckpt)
    torch.save({"weights": torch.zeros(3)}, ckpt)
    with pytest.raises(ModelFileError, match="not a vorausad training checkpoint"):
        _build("cae").fit(ds.train, checkpoint=ckpt)


@pytest.mark.parametrize("bottleneck", ["vector", "conv"])
def test_a_cae_checkpoint_is_checked_against_the_network_of_its_training_length(bottleneck: str, make_dataset: Any, tmp_path: Path) -> None:
    """The vector code's linear layers depend on the training length: a checkpoint whose code
    layer has another shape, or whose network fits no CAE at all, is refused by name."""
    ds = make_dataset(n_train=8, n_test_normal=4, n_anomalous=3, n_steps=24, n_signals=4)
    ckpt = tmp_path / "state.pt"
    with pytest.raises(Interrupt):
        _build("cae", bottleneck=bottleneck).fit(ds.train, checkpoint=ckpt, progress=_stop_after(1))
    good = torch.load(ckpt, weights_only=True)
    assert "n_steps" not in good["key"]  # the key is the one of earlier versions: their checkpoints still resume
    key = "to_code.weight" if bottleneck == "vector" else "encoder.0.weight"
    state = {**good, "network": {**good["network"], key: torch.cat([good["network"][key], good["network"][key][:, :1]], dim=1)}}
    torch.save(state, ckpt)
    with pytest.raises(ModelFileError, match=f"field 'network.{key}': shape"):
        _build("cae", bottleneck=bottleneck).fit(ds.train, checkpoint=ckpt)
    torch.save({**good, "network": {}}, ckpt)
    with pytest.raises(ModelFileError, match="fits no cae network of these parameters"):
        _build("cae", bottleneck=bottleneck).fit(ds.train, checkpoint=ckpt)
    torch.save(good, ckpt)
    resumed = _build("cae", bottleneck=bottleneck).fit(ds.train, checkpoint=ckpt)
    assert len(resumed.history_["loss"]) == TINY["cae"]["epochs"]
