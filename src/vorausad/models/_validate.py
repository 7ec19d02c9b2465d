"""Checks of what a model folder or a training checkpoint holds, against the model it is loaded into.

``Detector.load`` (``models.base``) and ``TrainingCheckpoint.load`` (``models._checkpoint``) call
them after the files' plain fields passed their schemas (``vorausad.formats``): arrays and
tensors must have the names, dtypes and shapes of the model (or of the network the detector
builds from the saved parameters), checkpoint fields must be what the training engine wrote,
and the saved epoch must agree with the loss history. Every failure is a ``ModelFileError``
naming the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vorausad.errors import ModelFileError

if TYPE_CHECKING:  # torch is imported where a checkpoint is checked: loading a PCA model needs none
    import torch


def _few(names: list[str], n: int = 4) -> str:
    head = ", ".join(names[:n])
    return head + (f" and {len(names) - n} more" if len(names) > n else "")


def json_default(obj: Any) -> Any:
    """numpy scalars and tuples in parameters / state, as JSON."""
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, (tuple, set)):
        return list(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def check_arrays(source: Path, found: dict[str, np.ndarray], model: dict[str, np.ndarray]) -> None:
    """``ModelFileError`` naming the first array whose name, dtype or shape differs from the model's,
    or that holds NaN."""
    missing = sorted(set(model) - set(found))
    extra = sorted(set(found) - set(model))
    if missing or extra:
        parts = ([f"missing {_few(missing)}"] if missing else []) + ([f"unexpected {_few(extra)}"] if extra else [])
        raise ModelFileError(f"{source}: the arrays differ from a {len(model)}-array model: " + "; ".join(parts))
    for name, want in model.items():
        got = found[name]
        want = np.asarray(want)
        if got.dtype != want.dtype:
            raise ModelFileError(f"{source}: array '{name}' is {got.dtype} in the file, {want.dtype} in the model")
        if got.shape != want.shape:
            raise ModelFileError(f"{source}: array '{name}' has shape {got.shape} in the file, {want.shape} in the model")
        if got.dtype.kind == "f" and np.isnan(got).any():
            raise ModelFileError(f"{source}: array '{name}' holds NaN")


def _reference_network(
    detector: str, params: dict[str, Any], tensors: dict[str, torch.Tensor], n_steps: int | None, source: str
) -> tuple[Any, torch.nn.Module] | None:
    """(detector, network): the network ``detector`` builds with ``params`` whose shapes best fit ``tensors``.

    The network depends on the number of signals, which the checkpoint key holds only inside
    the data digest; the candidates are the sizes that occur in the saved tensors (one of them
    is the signal count), and the network that matches the saved tensors on the most entries
    is the reference. Networks built for one cycle length (the CAE's vector code) take
    ``n_steps``, the training length. None where the detector builds no network (no ``_build``); a
    ``ModelFileError`` where it builds none for these tensors.
    """
    import torch

    from vorausad.models.registry import get_detector_class

    try:
        det = get_detector_class(detector)(**params)
    except Exception:  # the key matched this run's own parameters: this does not happen
        return None
    build = getattr(det, "_build", None)
    if not callable(build):
        return None
    if n_steps is not None:
        det.n_steps_ = int(n_steps)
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
    if best is None:
        raise ModelFileError(f"{source}: field 'network': fits no {detector} network of these parameters")
    return det, best


def _check_tensors(found: Any, ref: dict[str, torch.Tensor], field: str, source: str) -> None:
    import torch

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
    import torch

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


def check_checkpoint_state(state: dict[str, Any], key: dict[str, Any], source: str, *, n_steps: int | None = None) -> None:
    """``ModelFileError`` naming the first field of a checkpoint that does not fit the run of ``key``
    on training cycles of ``n_steps`` steps (networks built for one length need it)."""
    import torch

    params = key.get("params", {})
    for field, kind in _FIELDS.items():
        if field not in state:
            raise ModelFileError(f"{source}: field '{field}': missing")
        if not _is(state[field], kind):
            raise ModelFileError(f"{source}: field '{field}': must be a {kind}, got {type(state[field]).__name__}")
    found = _reference_network(str(key.get("detector")), params, state["network"], n_steps, source)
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
