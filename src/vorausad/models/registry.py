"""Detector names -> classes. Unknown names raise ``ConfigError`` with close matches."""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from vorausad.errors import ConfigError
from vorausad.schema import close_matches

if TYPE_CHECKING:
    from vorausad.models.base import Detector

#: name -> "module:Class". Imported on first use so that `vorausad --help` stays fast.
_DETECTORS: dict[str, str] = {
    "mvt-flow": "vorausad.models.mvt_flow.detector:MVTFlowDetector",
    "1nn": "vorausad.models.knn:NearestNeighborDetector",
    "pca": "vorausad.models.pca:PCADetector",
    "cae": "vorausad.models.cae.detector:CAEDetector",
    "lstm-vae": "vorausad.models.lstm_vae.detector:LSTMVAEDetector",
    "ganf": "vorausad.models.ganf.detector:GANFDetector",
    "hmm": "vorausad.models.hmm:HMMDetector",
}


def available_detectors() -> list[str]:
    """Names of the detectors whose module is importable, in the paper's column order."""
    names = []
    for name, target in _DETECTORS.items():
        if importlib.util.find_spec(target.split(":")[0]) is not None:
            names.append(name)
    return names


def get_detector_class(name: str) -> type[Detector]:
    """The class registered as ``name``."""
    if name not in _DETECTORS:
        hint = close_matches(name, list(_DETECTORS))
        extra = f" (did you mean {', '.join(hint)}?)" if hint else f" (known: {', '.join(_DETECTORS)})"
        raise ConfigError(f"unknown detector '{name}'{extra}")
    module_name, cls_name = _DETECTORS[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("vorausad"):
            raise ConfigError(f"detector '{name}' is not implemented in this version") from None
        raise
    return getattr(module, cls_name)


def make_detector(name: str, **params: object) -> Detector:
    """Instantiate detector ``name`` with ``params``; unknown parameters raise ``ConfigError``."""
    cls = get_detector_class(name)
    unknown = sorted(set(params) - set(cls.param_names()))
    if unknown:
        raise ConfigError(f"{name}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(cls.param_names())})")
    return cls(**params)
