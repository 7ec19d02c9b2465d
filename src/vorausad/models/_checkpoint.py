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
        _check_checkpoint_state(state, self.key, source)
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


def _reference_network(detector: str, params: dict[str, Any], tensors: dict[str, torch.Tensor]) -> tuple[Any, torch.nn.Module] | None:
    """(detector, network): the network ``detector`` builds with ``params`` whose shapes best fit ``tensors``.

    The network depends on the number of signals, which the checkpoint key holds only inside
    the data digest; the candidates are the sizes that occur in the saved tensors (one of them
    is the signal count), and the network that matches the saved tensors on the most entries
    is the reference. None where the detector builds no network (no ``_build``).
    """
    from vorausad.models.registry import get_detector_class

    try:
        det = get_detector_class(detector)(**params)
    except Exception:  # the key matched this run's own parameters: this does not happen
        return None
    build = getattr(det, "_build", None)
    if not callable(build):
        return None
    sizes: dict[int, int] = {}
    for t in tensors.values():
        if isinstance(t, torch.Tensor):
            for d in t.shape:
                if 1 <= int(d) <= 100_000:
                    sizes[int(d)] = sizes.get(int(d), 0) + 1
    best, best_score = None, -1
    for n in sorted(sizes, key=lambda d: (-sizes[d], d))[:12]:
        try:
            with torch.random.fork_rng(devices=[]):  # building initialises weights: leave the global RNG alone
                net = build(n)
        except Exception:
            continue
        ref = net.state_dict()
        score = sum(1 for k, v in ref.items() if isinstance(tensors.get(k), torch.Tensor)
                    and tuple(tensors[k].shape) == tuple(v.shape) and tensors[k].dtype == v.dtype)
        if score > best_score:
            best, best_score = net, score
        if score == len(ref) == len(tensors):
            break
    return None if best is None else (det, best)


def _check_tensors(found: Any, ref: dict[str, torch.Tensor], field: str, source: str) -> None:
    if not isinstance(found, dict):
        raise ModelFileError(f"{source}: field '{field}': not a dict of tensors")
    missing = [k for k in ref if k not in found]
    extra = [k for k in found if k not in ref]
    if missing or extra:
        what = f"missing '{missing[0]}'" if missing else f"unexpected '{extra[0]}'"
        raise ModelFileError(f"{source}: field '{field}': {what} ({len(missing)} missing, {len(extra)} unexpected)")
    for k, want in ref.items():
        got = found[k]
        if not isinstance(got, torch.Tensor):
            raise ModelFileError(f"{source}: field '{field}.{k}': not a tensor")
        if got.dtype != want.dtype:
            raise ModelFileError(f"{source}: field '{field}.{k}': dtype {got.dtype} in the file, {want.dtype} in the model")
        if tuple(got.shape) != tuple(want.shape):
            raise ModelFileError(f"{source}: field '{field}.{k}': shape {tuple(got.shape)} in the file, {tuple(want.shape)} in the model")
        if got.is_floating_point() and torch.isnan(got).any():
            raise ModelFileError(f"{source}: field '{field}.{k}': holds NaN")


#: Every detector trains with Adam: the per-parameter state it saves and reads.
_ADAM_REQUIRED = {"step", "exp_avg", "exp_avg_sq"}
_ADAM_KEYS = _ADAM_REQUIRED | {"max_exp_avg_sq"}


def _check_optimizer(opt: Any, params: list[torch.Tensor], source: str) -> None:
    if opt is None:
        return
    if not isinstance(opt, dict) or not isinstance(opt.get("state"), dict) or not isinstance(opt.get("param_groups"), list):
        raise ModelFileError(f"{source}: field 'optimizer': not an optimiser state")
    ids = [i for g in opt["param_groups"] if isinstance(g, dict) for i in g.get("params", [])]
    if sorted(ids) != list(range(len(params))):
        raise ModelFileError(f"{source}: field 'optimizer.param_groups': {len(ids)} parameters for a network of {len(params)}")
    for g in opt["param_groups"]:
        lr = g.get("lr")
        lr = float(lr) if isinstance(lr, (int, float, torch.Tensor)) and not isinstance(lr, bool) else float("nan")
        if not (np.isfinite(lr) and lr >= 0):
            raise ModelFileError(f"{source}: field 'optimizer.param_groups.lr': not a finite number >= 0")
    for i, entry in opt["state"].items():
        if not isinstance(i, int) or not 0 <= i < len(params) or not isinstance(entry, dict):
            raise ModelFileError(f"{source}: field 'optimizer.state.{i}': not the state of a parameter")
        keys = set(entry)
        if not _ADAM_REQUIRED <= keys <= _ADAM_KEYS:
            odd = sorted(keys - _ADAM_KEYS) or sorted(_ADAM_REQUIRED - keys)
            raise ModelFileError(f"{source}: field 'optimizer.state.{i}': not an Adam state (field '{odd[0]}')")
        for name, value in entry.items():
            if isinstance(value, torch.Tensor) and value.dim() > 0 and tuple(value.shape) != tuple(params[i].shape):
                raise ModelFileError(
                    f"{source}: field 'optimizer.state.{i}.{name}': shape {tuple(value.shape)}, the parameter's is {tuple(params[i].shape)}"
                )
            if isinstance(value, torch.Tensor) and value.dim() > 0 and value.dtype != params[i].dtype:
                raise ModelFileError(f"{source}: field 'optimizer.state.{i}.{name}': dtype {value.dtype}, the parameter's is {params[i].dtype}")
            if isinstance(value, torch.Tensor) and value.is_floating_point() and torch.isnan(value).any():
                raise ModelFileError(f"{source}: field 'optimizer.state.{i}.{name}': holds NaN")


#: Fields the training engine (``models._engine``) writes into every checkpoint and reads back,
#: beyond the common ones (network, rng, epoch): field -> what it must be.
_FIELDS: dict[str, str] = {
    "optimizer": "dict or None", "scheduler": "dict or None", "history": "dict", "best_state": "dict or None",
    "best_val": "number", "since_best": "int", "stopped": "bool", "regime": "dict",
}


def _is(value: Any, kind: str) -> bool:
    if kind.endswith(" or None") and value is None:
        return True
    kind = kind.removesuffix(" or None")
    if kind == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and not (isinstance(value, float) and np.isnan(value))
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool) and value >= 0
    return isinstance(value, {"dict": dict, "list": list, "bool": bool}[kind])


def _check_checkpoint_state(state: dict[str, Any], key: dict[str, Any], source: str) -> None:
    """``ModelFileError`` naming the first field of a checkpoint that does not fit the run of ``key``."""
    params = key.get("params", {})
    for field, kind in _FIELDS.items():
        if field not in state:
            raise ModelFileError(f"{source}: field '{field}': missing")
        if not _is(state[field], kind):
            raise ModelFileError(f"{source}: field '{field}': must be a {kind}, got {type(state[field]).__name__}")
    found = _reference_network(str(key.get("detector")), params, state["network"])
    if found is not None:
        det, net = found
        ref = net.state_dict()
        _check_tensors(state["network"], ref, "network", source)
        if state.get("best_state") is not None:
            _check_tensors(state["best_state"], ref, "best_state", source)
        make_optimizer = getattr(det, "_optimizer", None)  # GANF: its own parameter groups
        if callable(make_optimizer):
            order = [p for g in make_optimizer(net).param_groups for p in g["params"]]
        else:
            order = list(net.parameters())
        _check_optimizer(state.get("optimizer"), order, source)
    rng = state["rng"]
    wanted = torch.get_rng_state()
    for name in ("generator", "torch"):
        t = rng.get(name)
        if not isinstance(t, torch.Tensor) or t.dtype != wanted.dtype or tuple(t.shape) != tuple(wanted.shape):
            raise ModelFileError(f"{source}: field 'rng.{name}': not a torch generator state ({wanted.dtype}, {tuple(wanted.shape)})")
    epoch = int(state["epoch"])
    planned = params.get("epochs")
    regime = state.get("regime") or {}
    al = regime.get("al") if isinstance(regime, dict) else None
    if isinstance(al, dict) and "planned" in al:  # GANF: the augmented Lagrangian plans its epochs as it goes
        planned = al["planned"]
        if isinstance(planned, bool) or not isinstance(planned, int) or planned < 0:
            raise ModelFileError(f"{source}: field 'regime.al.planned': not an integer >= 0")
    if isinstance(planned, int) and not isinstance(planned, bool) and epoch > planned:
        raise ModelFileError(f"{source}: field 'epoch': {epoch}, more than the {planned} planned epochs")
    losses = state["history"].get("loss")
    if not isinstance(losses, list) or len(losses) != epoch:
        n = len(losses) if isinstance(losses, list) else "no"
        raise ModelFileError(f"{source}: field 'epoch': {epoch}, but the loss history holds {n} epoch(s)")
    for i, v in enumerate(losses):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ModelFileError(f"{source}: field 'history.loss[{i}]': not a finite loss")
