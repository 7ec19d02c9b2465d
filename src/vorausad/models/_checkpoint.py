"""Resumable training: the whole training state, written atomically after every epoch.

A paper-preset MVT-Flow run takes hours on a CPU; a stopped process (a closed laptop, a
pre-empted job, a session limit) should not throw that work away. Detectors that support it
(``Detector.supports_checkpoint``) take ``fit(train, checkpoint=PATH)``:

* after every epoch the network, optimiser, learning-rate schedule, random-generator states,
  loss history and training seconds so far go to ``PATH`` (``torch.save`` to a temporary
  file, then one rename: an interruption leaves the previous epoch's checkpoint intact);
* a later ``fit`` with the same ``PATH``, the same parameters and the same training data
  continues after the last saved epoch and ends with the same weights, bit for bit, as an
  uninterrupted run (tests/test_checkpoint.py);
* a checkpoint written for other parameters or other data is refused (``ConfigError`` naming
  what differs), never silently continued or overwritten;
* the file is removed when training finishes (the fitted model is saved by ``save``).

Checkpoints hold tensors, numbers and strings only and are read with
``torch.load(weights_only=True)``: no pickled code is executed.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from vorausad._io import atomic_path
from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, ModelFileError

FORMAT = "vorausad-training-checkpoint"
FORMAT_VERSION = 1


def data_fingerprint(train: Episodes) -> str:
    """BLAKE2b digest of the training arrays (x, mask, ids, signal names, sample rate)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(repr((train.x.shape, str(train.x.dtype), tuple(train.signal_names), float(train.hz))).encode())
    h.update(np.ascontiguousarray(train.sample_id, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(train.mask).tobytes())
    h.update(np.ascontiguousarray(train.x).data)
    return h.hexdigest()


def _json(obj: Any) -> Any:
    """JSON-normalised copy (tuples become lists) so that keys compare after a round trip."""
    return json.loads(json.dumps(obj, sort_keys=True, default=list))


class TrainingCheckpoint:
    """The checkpoint file of one training run.

    Args:
        path: where the checkpoint lives (its folder is created on the first save).
        detector: registry name of the detector.
        params: the detector's constructor parameters (``get_params()``).
        train: the training data; its fingerprint is part of the key.
    """

    def __init__(self, path: str | os.PathLike[str], detector: str, params: dict[str, Any], train: Episodes) -> None:
        self.path = Path(path)
        self.key = _json({"detector": detector, "params": params, "data": data_fingerprint(train)})
        #: the training length (in the data's digest too): the networks built for one length
        #: (the CAE's vector code) are validated against the shapes of that length
        self.n_steps = int(train.n_steps)
        #: training seconds spent before the saved epoch (set by ``load``; 0 for a fresh run).
        self.prior_seconds = 0.0
        self._since = time.perf_counter()

    def load(self) -> dict[str, Any] | None:
        """The saved state, or None when there is no checkpoint yet.

        Raises ``ModelFileError`` for an unreadable or inconsistent file and ``ConfigError``
        for a checkpoint of another detector, other parameters or other training data. Nothing
        in the file is trusted: its plain fields go through ``formats.CheckpointHeader``; the
        network's (and, for MVT-Flow, the best epoch's) tensors must have the names, dtypes and
        shapes of the network this detector builds from its parameters, the optimiser's
        moments the shapes of its parameters, the random-generator states torch's byte
        layout, and the epoch must agree with the loss history and lie within the planned
        epochs (an ``epoch`` edited upwards would otherwise end the training early).
        """
        from vorausad.formats import CheckpointHeader, parse
        from vorausad.models._validate import check_checkpoint_state

        if not self.path.exists():
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=True)
        except OSError as exc:
            raise ModelFileError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        except Exception as exc:  # torch raises many kinds for a damaged / foreign file
            raise ModelFileError(f"{self.path}: not a readable training checkpoint ({type(exc).__name__}); delete it to start over") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise ModelFileError(f"{self.path}: not a vorausad training checkpoint")
        if state.get("format_version") != FORMAT_VERSION or type(state.get("format_version")) is not int:
            raise ModelFileError(f"{self.path}: checkpoint format version {state.get('format_version')}, this vorausad reads {FORMAT_VERSION}")
        source = f"{self.path} (training checkpoint; delete it to start over)"
        parse(CheckpointHeader, state, source=source, error=ModelFileError)
        try:
            saved = json.loads(state["key"])
        except (json.JSONDecodeError, TypeError, RecursionError):
            raise ModelFileError(f"{source}: field 'key': not JSON") from None
        if saved != self.key:
            raise ConfigError(f"{self.path}: this checkpoint was written for {_difference(saved, self.key)}; delete it to start over")
        check_checkpoint_state(state, self.key, source, n_steps=self.n_steps)
        self.prior_seconds = float(state.get("seconds", 0.0))
        self._since = time.perf_counter()
        return state

    def save(self, state: dict[str, Any]) -> None:
        """Write ``state`` (tensors, numbers, strings, lists, dicts) atomically, with the training seconds so far."""
        seconds = self.prior_seconds + time.perf_counter() - self._since
        payload = {**state, "seconds": seconds, "format": FORMAT, "format_version": FORMAT_VERSION, "key": json.dumps(self.key, sort_keys=True)}
        with atomic_path(self.path) as tmp:
            torch.save(payload, tmp)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _difference(saved: dict[str, Any], wanted: dict[str, Any]) -> str:
    if saved.get("detector") != wanted.get("detector"):
        return f"detector '{saved.get('detector')}', not '{wanted.get('detector')}'"
    if saved.get("data") != wanted.get("data"):
        return "other training data"
    a, b = saved.get("params", {}), wanted.get("params", {})
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return "other parameters (" + ", ".join(f"{k}: {a.get(k)!r} there, {b.get(k)!r} here" for k in keys) + ")"


def rng_state(generator: torch.Generator) -> dict[str, torch.Tensor]:
    """States of ``generator`` and of torch's global CPU generator."""
    return {"generator": generator.get_state(), "torch": torch.get_rng_state()}


def set_rng_state(generator: torch.Generator, state: dict[str, torch.Tensor]) -> None:
    generator.set_state(state["generator"])
    torch.set_rng_state(state["torch"])
