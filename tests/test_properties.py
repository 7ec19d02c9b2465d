"""Property-based tests (hypothesis): generated bad inputs and faults never end in a traceback or a
silently different result.

Every case ends in one of two ways, and the test knows which one it must be where the input
decides it:

* refused: exit code 2 (or a ``VorausadError`` from the library) with exactly one ``error:``
  line that names the problem;
* accepted: the correct result, checked against a reference (the untouched model's scores, the
  table's own cycles, the results file's own numbers).

Families: CLI argument values (``simulate``, ``train --param``), model folders (``model.json``,
``scaler.json``, weights), training checkpoints, generic long tables (CSV / parquet, columns,
encodings, labels, time, rates, values), official-layout files and ``results.json``. Runs are
derandomised (the same cases every run) and need no database; ``test_zz_enough_cases`` checks
that together they tried at least 500 distinct cases. ``VORAUSAD_PROPERTY_SCALE=10`` runs ten
times as many, randomised.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from conftest import write_official_parquet
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vorausad.cli.main import cli
from vorausad.errors import VorausadError

#: ``VORAUSAD_PROPERTY_SCALE=k`` (k > 1) runs k times the cases, randomised (a deeper search than
#: ``make test``'s fixed, derandomised set).
SCALE = max(1, int(os.environ.get("VORAUSAD_PROPERTY_SCALE", "1")))
PROFILE = {"deadline": None, "derandomize": SCALE == 1, "database": None, "print_blob": False,
           "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]}


def cases(n: int) -> int:
    """``n`` generated cases per test, times ``SCALE``."""
    return n * SCALE

#: test name -> distinct cases tried (``repr`` of the generated input).
SEEN: dict[str, set[str]] = {}


def seen(name: str, case: Any) -> None:
    SEEN.setdefault(name, set()).add(repr(case))


def invoke(args: list[Any]):
    """The CLI in-process; an uncaught exception (a traceback for a user) fails the test."""
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def refused(res) -> str:
    """The one ``error:`` line of a refusal (exit code 2, no traceback)."""
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert res.exit_code == 2, res.output
    assert len(lines) == 1, res.output
    assert "Traceback" not in res.output
    return lines[0]


# -- JSON values ----------------------------------------------------------------------------------

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet="abc09.-e ", max_size=6),
)
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text("abk", max_size=3), inner, max_size=2),
                           max_leaves=4)


def number_text(x: float) -> str:
    return json.dumps(x)  # NaN / Infinity / -Infinity as JSON writes them


# -- 1. CLI arguments -----------------------------------------------------------------------------

seed_arg = st.one_of(st.integers(-(2**64), 2**64).map(lambda v: (v, str(v))),
                     st.sampled_from([(None, "abc"), (None, "1.5"), (None, ""), (None, "0x10"), (None, "1e3")]))
scale_arg = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64).map(lambda v: (v, repr(v))),
                      st.sampled_from([(None, "x"), (None, "")]))
hz_arg = st.one_of(st.sampled_from([100, 500, 0, -100, 250, 1000]).map(lambda v: (v, str(v))), st.just((None, "fast")))
workers_arg = st.integers(-3, 3).map(lambda v: (v, str(v)))


@pytest.fixture(scope="module")
def existing(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sim") / "there.parquet"
    path.write_bytes(b"PAR1 not really PAR1")
    return path


@settings(max_examples=cases(120), **PROFILE)
@given(seed=seed_arg, scale=scale_arg, hz=hz_arg, workers=workers_arg)
def test_simulate_arguments(existing, seed, scale, hz, workers):
    """Any values of simulate's options: refused naming the bad one, or (all valid) the existing --out is."""
    seen("simulate", (seed, scale, hz, workers))
    before = existing.read_bytes()
    res = invoke(["simulate", "--out", existing, "--seed", seed[1], "--scale", scale[1], "--hz", hz[1], "--workers", workers[1]])
    line = refused(res)
    valid = (seed[0] is not None and 0 <= seed[0] < 2**63 and scale[0] is not None and math.isfinite(scale[0])
             and 0 < scale[0] <= 100 and hz[0] in (100, 500) and workers[0] >= 1)
    assert ("already exists" in line) == valid, line
    assert existing.read_bytes() == before


METHODS = ("pca", "1nn", "cae", "lstm-vae", "ganf", "hmm", "mvt-flow")


def _hint_kind(method: str, key: str) -> str:
    """'int' (an integer only), 'number' (int or float, maybe None) or 'other' for a parameter."""
    import types
    import typing

    from vorausad.models.registry import get_detector_class

    hint = typing.get_type_hints(get_detector_class(method).__init__).get(key)
    allowed = set(typing.get_args(hint)) if typing.get_origin(hint) in (typing.Union, types.UnionType) else {hint}
    if int in allowed and float not in allowed:
        return "int"
    if allowed & {int, float} and not allowed - {int, float, type(None)}:
        return "number"
    return "other"


@st.composite
def param_sets(draw):
    from vorausad.models.registry import get_detector_class

    method = draw(st.sampled_from(METHODS))
    names = get_detector_class(method).param_names()
    keys = draw(st.lists(st.sampled_from([*names, "bogus_param"]), min_size=1, max_size=3, unique=True))
    values = {}
    for k in keys:
        values[k] = draw(st.one_of(
            st.integers(-5, 5), st.floats(-1e3, 1e3, allow_nan=False), st.sampled_from([1.5, 2.0, 1e308, -0.0]),
            st.sampled_from([float("nan"), float("inf")]), st.booleans(), st.none(), st.text("ab1", max_size=3),
            st.lists(st.integers(-2, 9) | st.floats(0, 9), max_size=3),
        ))
    return method, values


@settings(max_examples=cases(120), **PROFILE)
@given(case=param_sets())
def test_train_params(tmp_path_factory, case):
    """``--param`` values of the wrong type are refused before any data is read; nothing is truncated."""
    method, values = case
    seen("train-params", case)
    root = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    args = ["train", "--data", root / "missing.parquet", "--method", method, "--out", root / "model"]
    for k, v in values.items():
        args += ["--param", f"{k}={json.dumps(v)}"]
    line = refused(invoke(args))
    bad_type = False
    for k, v in values.items():
        if k == "bogus_param" or k == "frequency_divider":
            bad_type |= k == "bogus_param"
            continue
        kind = _hint_kind(method, k)
        if kind == "int" and isinstance(v, float) and not (math.isfinite(v) and v.is_integer()):
            bad_type = True  # 1.5, NaN, 1e308 for an integer: never truncated
        if kind == "number" and (isinstance(v, (bool, str, list)) or (isinstance(v, float) and not math.isfinite(v))):
            bad_type = True
    if bad_type:
        assert "file not found" not in line, line
    if "file not found" not in line:
        assert any(k in line for k in values) or method in line, line
    assert not (root / "model").exists()


TOKENS = ["pca", "1nn", "cae", "hmm", "mvt-flow", "PCA", "knn", "", " ", "all", "pca"]


@st.composite
def benchmark_args(draw):
    methods = ",".join(draw(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=3)))
    seeds = draw(st.one_of(st.integers(-2, 4).map(str), st.sampled_from(["x", "1.5", ""])))
    scale = draw(st.sampled_from(["0.1", "nan", "-1", "1e308", "inf"]))
    preset = draw(st.sampled_from(["quick", "paper", "fast"]))
    resume = draw(st.booleans())
    rerun = draw(st.one_of(st.none(), st.sampled_from(["pca", "knn", "1nn,pca"])))
    return methods, seeds, scale, preset, resume, rerun


def _methods_valid(spec: str) -> list[str] | None:
    from vorausad.models.registry import available_detectors

    if spec == "all":
        return available_detectors()
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if not names or len(set(names)) != len(names) or any(n not in available_detectors() for n in names):
        return None
    return names


@settings(max_examples=cases(80), **PROFILE)
@given(case=benchmark_args())
def test_benchmark_arguments(tmp_path_factory, case):
    """benchmark's options: refused naming the bad one before any work, or (all valid) the missing data file is."""
    methods, seeds, scale, preset, resume, rerun = case
    seen("benchmark", case)
    root = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    args = ["benchmark", "--data", root / "missing.parquet", "--methods", methods, "--seeds", seeds, "--scale", scale,
            "--preset", preset, "--out", root / "out"]
    if resume:
        args.append("--resume")
    if rerun is not None:
        args += ["--rerun", rerun]
    line = refused(invoke(args))
    names = _methods_valid(methods)
    scale_ok = math.isfinite(float(scale)) and 0 < float(scale) <= 100
    seeds_ok = seeds.lstrip("-").isdigit() and int(seeds) >= 1
    rerun_ok = rerun is None or (resume and _methods_valid(rerun) is not None and set(_methods_valid(rerun) or []) <= set(names or []))
    valid = names is not None and seeds_ok and scale_ok and preset in ("quick", "paper") and rerun_ok
    assert ("file not found" in line) == valid, (case, line)
    assert not (root / "out").exists()  # a refused fresh run leaves no folder behind


#: Small networks / few epochs, so that a generated case trains in a fraction of a second.
SMALL = {"cae": {"hidden_channels": 4, "latent_channels": 2, "epochs": 1}, "lstm-vae": {"hidden_size": 4, "latent_size": 2, "epochs": 1},
         "ganf": {"hidden_size": 4, "max_outer": 1, "final_epochs": 1}, "mvt-flow": {"epochs": 1, "n_blocks": 1, "decay_epochs": []},
         "hmm": {"n_states": 2, "n_iter": 2, "max_fit_cycles": 6, "calibration_cycles": 2, "window": 5, "stride": 5}, "pca": {}, "1nn": {}}


@st.composite
def fit_params(draw):
    from vorausad.models.registry import get_detector_class

    method = draw(st.sampled_from(sorted(SMALL)))
    key = draw(st.sampled_from(get_detector_class(method).param_names()))
    value = draw(st.one_of(st.integers(-3, 12), st.floats(-2, 3, allow_nan=False), st.none(),
                           st.sampled_from(["mean", "sum", "x", "window_max", "bic"]), st.lists(st.integers(-1, 5), max_size=3)))
    return method, key, value


@settings(max_examples=cases(30), **PROFILE)
@given(case=fit_params())
def test_training_with_generated_parameters(model_cell, case):
    """Training with any (well-typed or not) value of one parameter: a model that scores every cycle, or one error line."""
    root, data, _ = model_cell
    method, key, value = case
    seen("fit-params", case)
    work = Path(tempfile.mkdtemp(dir=root))
    args = ["train", "--data", data, "--method", method, "--out", work / "m", "--preset", "quick", "--threads", "1"]
    for k, v in {**SMALL[method], key: value}.items():
        args += ["--param", f"{k}={json.dumps(v)}"]
    res = invoke(args)
    if res.exit_code == 0:
        scored = invoke(["score", "--model", work / "m", "--data", data, "--out", work / "s.csv"])
        assert scored.exit_code == 0, scored.output
        scores = _scores(work / "s.csv")
        assert scores.shape == (11,) and np.isfinite(scores).all()
    else:
        refused(res)
        assert not (work / "m").exists()
    shutil.rmtree(work)


# -- 2. model folders -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def model_cell(tmp_path_factory):
    root = tmp_path_factory.mktemp("props-model")
    data = write_official_parquet(root / "d.parquet", n_train=6, n_test_normal=3, anomalies_per_category=1, categories=(0, 1), n_steps=20)
    assert invoke(["train", "--data", data, "--method", "pca", "--out", root / "model", "--preset", "quick"]).exit_code == 0
    assert invoke(["score", "--model", root / "model", "--data", data, "--out", root / "base.csv"]).exit_code == 0
    return root, data, _scores(root / "base.csv")


def _scores(path: Path) -> np.ndarray:
    return np.array([float(r["score"]) for r in csv.DictReader(path.open())])


#: model.json fields whose (valid) values do not change a PCA model's scores.
INERT = {("vorausad_version",), ("params", "batch_size"), ("params", "n_components")}


@st.composite
def model_mutations(draw):
    target = draw(st.sampled_from(["model.json", "scaler.json", "weights"]))
    if target == "weights":
        how = draw(st.sampled_from(["dtype", "drop", "add", "cut", "nan"]))
        name = draw(st.sampled_from(["mean", "components", "explained_variance", "explained_variance_ratio"]))
        dtype = draw(st.sampled_from(["float16", "float64", "int32", "int64", "float32"]))
        return target, (how, name, dtype), None
    if target == "model.json":
        path = draw(st.sampled_from([("detector",), ("hz",), ("n_steps",), ("format_version",), ("format",), ("vorausad_version",),
                                     ("params",), ("params", "batch_size"), ("params", "n_components"), ("params", "score_reduce"),
                                     ("params", "extra"), ("signal_names",), ("signal_names", 0), ("state",),
                                     ("state", "n_components"), ("extra_field",)]))
    else:
        path = draw(st.sampled_from([("scaler",), ("scaler", "mean"), ("scaler", "std"), ("scaler", "mean", 0), ("scaler", "std", 5),
                                     ("scaler", "signal_names", 1), ("trained_on", "frequency_divider"), ("trained_on",)]))
    value = draw(st.one_of(json_values, st.just("<delete>"), st.just("<same>")))
    return target, path, value


NUMERIC_FIELDS = {("hz",), ("n_steps",), ("params", "batch_size"), ("state", "n_components"), ("scaler", "mean", 0),
                  ("scaler", "std", 5), ("trained_on", "frequency_divider")}


def _other_valid_statistics(target: str, path: Any, value: Any) -> bool:
    """A scaler whose mean / std entry was set to another valid number (a valid file, not damage)."""
    if target != "scaler.json" or path not in {("scaler", "mean", 0), ("scaler", "std", 5)}:
        return False
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return ok and (path[1] == "mean" or value > 0)


def _must_refuse(target: str, path: Any, value: Any, changed: bool) -> bool:
    """Mutations no valid model folder can hold: tampered arrays, NaN / infinity, a non-number for a number."""
    if not changed:
        return False
    if target == "weights":
        return True
    if isinstance(value, float) and not math.isfinite(value):
        return True
    if path in NUMERIC_FIELDS and value != "<delete>" and (isinstance(value, (bool, str, list, dict)) or value is None):
        return True
    return path in {("detector",), ("format",), ("format_version",), ("signal_names",), ("scaler",)} and value != "<same>"


def _apply(obj: Any, path: tuple, value: Any) -> bool:
    """Set (or delete) ``path`` in ``obj``; False when nothing changed."""
    *head, last = path
    for p in head:
        obj = obj[p]
    if value == "<same>":
        return False
    if value == "<delete>":
        if isinstance(obj, dict) and last in obj:
            del obj[last]
            return True
        if isinstance(obj, list) and isinstance(last, int) and last < len(obj):
            del obj[last]
            return True
        return False
    old = obj[last] if (isinstance(obj, dict) and last in obj) or (isinstance(obj, list) and last < len(obj)) else "<absent>"
    obj[last] = value
    return json.dumps(old) != json.dumps(value) or type(old) is not type(value)


@settings(max_examples=cases(130), **PROFILE)
@given(mutation=model_mutations())
def test_tampered_model_folders(model_cell, mutation):
    """A model folder changed in any field or array: refused naming it, or the very same scores."""
    from safetensors.numpy import load_file, save_file

    root, data, base = model_cell
    seen("model-folder", mutation)
    work = Path(tempfile.mkdtemp(dir=root))
    model = work / "m"
    shutil.copytree(root / "model", model)
    target, path, value = mutation
    changed = True
    if target == "weights":
        how, name, dtype = path
        arrays = load_file(str(model / "weights.safetensors"))
        if how == "dtype":
            changed = arrays[name].dtype != np.dtype(dtype)
            arrays[name] = arrays[name].astype(dtype)
        elif how == "drop":
            del arrays[name]
        elif how == "add":
            arrays[f"{name}_copy"] = arrays[name]
        elif how == "cut":
            arrays[name] = np.ascontiguousarray(arrays[name][..., :-1])
        else:
            arrays[name] = arrays[name].copy()
            arrays[name].flat[0] = np.nan
        save_file(arrays, str(model / "weights.safetensors"))
    else:
        file = model / target
        obj = json.loads(file.read_text())
        try:
            changed = _apply(obj, path, value)
        except (KeyError, IndexError, TypeError):
            changed = False
        file.write_text(json.dumps(obj))
    res = invoke(["score", "--model", model, "--data", data, "--out", work / "s.csv"])
    if res.exit_code == 0 and _other_valid_statistics(target, path, value):
        pass  # another finite mean / positive std is another valid scaler: its scores differ, rightly
    elif res.exit_code == 0:  # accepted: then exactly the untouched model's scores (float rounding aside)
        np.testing.assert_allclose(_scores(work / "s.csv"), base, rtol=1e-5, atol=1e-9)
        assert not _must_refuse(target, path, value, changed), f"accepted {mutation}"
    else:
        refused(res)
        assert changed, f"an untouched model folder was refused: {res.output}"
    shutil.rmtree(work)


# -- 3. training checkpoints ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    import torch
    from conftest import dataset_factory

    from vorausad.models.cae import CAEDetector

    class Stop(Exception):
        pass

    torch.set_num_threads(1)
    ds = dataset_factory(n_train=6, n_test_normal=2, n_anomalous=2, n_steps=16, n_signals=3, seed=0)
    det = CAEDetector(hidden_channels=4, latent_channels=2, epochs=3, batch_size=4)
    path = tmp_path_factory.mktemp("ckpt") / "ck.pt"

    def stop(done, total, info):
        raise Stop

    with pytest.raises(Stop):
        det.fit(ds.train, checkpoint=path, progress=stop)
    return det, ds, path, torch.load(path, weights_only=True)


@st.composite
def checkpoint_mutations(draw):
    field = draw(st.sampled_from(["epoch", "network", "rng", "history", "optimizer", "key", "format_version", "seconds", "delete"]))
    if field == "network" or field == "optimizer":
        how = draw(st.sampled_from(["shape", "dtype", "nan", "drop", "add", "same"]))
        index = draw(st.integers(0, 7))
        return field, (how, index)
    if field == "rng":
        return field, (draw(st.sampled_from(["generator", "torch"])), draw(st.sampled_from(["dtype", "short", "float", "same"])))
    if field == "delete":
        return field, draw(st.sampled_from(["epoch", "network", "rng", "history", "optimizer", "key"]))
    return field, draw(st.one_of(json_values, st.integers(-3, 10), st.just("<same>")))


@settings(max_examples=cases(100), **PROFILE)
@given(mutation=checkpoint_mutations())
def test_tampered_checkpoints(checkpoint, mutation):
    """A checkpoint changed anywhere: a ``VorausadError`` naming the field, or (untouched) the saved state."""
    import copy

    import torch

    det, ds, path, good = checkpoint
    seen("checkpoint", mutation)
    state = copy.deepcopy(good)
    field, what = mutation
    changed = True
    if field in ("network", "optimizer"):
        how, index = what
        tensors = state["network"] if field == "network" else state["optimizer"]["state"].get(index % max(1, len(state["optimizer"]["state"])), {})
        keys = [k for k, v in tensors.items() if isinstance(v, torch.Tensor) and v.dim() > 0]
        key = keys[index % len(keys)] if keys else None
        if key is None or how == "same":
            changed = False
        elif how == "shape":
            tensors[key] = torch.cat([tensors[key], tensors[key][:1]])
        elif how == "dtype":
            tensors[key] = tensors[key].double()
        elif how == "nan":
            tensors[key] = tensors[key].clone()
            tensors[key].view(-1)[0] = float("nan")
        elif how == "drop":
            del tensors[key]
        else:
            tensors[f"{key}.copy"] = tensors[key]
    elif field == "rng":
        name, how = what
        t = state["rng"][name]
        state["rng"][name] = {"dtype": t.to(torch.int32), "short": t[:-1], "float": t.float(), "same": t}[how]
        changed = how != "same"
    elif field == "delete":
        del state[what]
    elif what == "<same>":
        changed = False
    else:
        changed = json.dumps(state.get(field), default=str) != json.dumps(what) or type(state.get(field)) is not type(what)
        if field == "seconds" and isinstance(what, (int, float)) and not isinstance(what, bool) and math.isfinite(what) and what >= 0:
            changed = False  # another training time so far is a valid checkpoint
        losses = what.get("loss") if isinstance(what, dict) else None
        if field == "history" and isinstance(losses, list) and len(losses) == good["epoch"] and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in losses):
            changed = False  # other loss values: only the report of the epochs so far differs
        state[field] = what
    bad = Path(tempfile.mkdtemp(dir=path.parent)) / "ck.pt"
    torch.save(state, bad)
    ckpt = det._training_checkpoint(bad, ds.train)
    if changed:
        with pytest.raises(VorausadError) as info:
            ckpt.load()
        assert "\n" not in str(info.value)
    else:
        loaded = ckpt.load()
        assert loaded is not None and loaded["epoch"] == good["epoch"]


# -- 4. generic long tables -----------------------------------------------------------------------

@st.composite
def tables(draw):
    """A small long table with optional faults, and the faults it holds."""
    n = draw(st.integers(2, 6))
    rows = [draw(st.integers(14, 22)) for _ in range(n)]
    anomalous = [draw(st.booleans()) for _ in range(n)]
    categories = [draw(st.sampled_from(["ok", "hit", "wear", "normal", "NORMAL"])) for _ in range(n)]
    mixed = draw(st.booleans()) and draw(st.booleans())
    dts = [0.01 if not mixed or i % 2 == 0 else 0.002 for i in range(n)]
    swap = draw(st.sampled_from([None, None, None, 0, n - 1]))
    bad_value = draw(st.sampled_from([None, None, None, float("nan"), float("inf"), 1e308]))
    names = draw(st.lists(st.sampled_from(["a", "b", "torque_1", "strom_ä", "time", "x"]), min_size=1, max_size=3))
    fmt = draw(st.sampled_from(["csv", "csv-latin1", "parquet"]))
    with_category = draw(st.booleans())
    seed = draw(st.integers(0, 3))
    return {"n": n, "rows": rows, "anomalous": anomalous, "categories": categories, "dts": dts, "swap": swap,
            "bad_value": bad_value, "names": names, "fmt": fmt, "with_category": with_category, "seed": seed}


def _write_table(spec: dict[str, Any], folder: Path) -> Path:
    rng = np.random.default_rng(spec["seed"])
    cols: list[tuple[str, list[Any]]] = [("sample", []), ("time", []), ("anomaly", [])]
    if spec["with_category"]:
        cols.append(("category", []))
    signal_names = [n for n in spec["names"]]
    sig: list[list[float]] = [[] for _ in signal_names]
    for c in range(spec["n"]):
        r = spec["rows"][c]
        cols[0][1].extend([c] * r)
        t = list(np.arange(r) * spec["dts"][c])
        if spec["swap"] == c:
            t[3], t[4] = t[4], t[3]
        cols[1][1].extend(t)
        cols[2][1].extend([int(spec["anomalous"][c])] * r)
        if spec["with_category"]:
            cols[3][1].extend([spec["categories"][c]] * r)
        for s in sig:
            s.extend(rng.normal(size=r).tolist())
    if spec["bad_value"] is not None and sig:
        sig[0][2] = spec["bad_value"]
    names = [c for c, _ in cols] + signal_names
    arrays = [v for _, v in cols] + sig
    if spec["fmt"] == "parquet":
        path = folder / "t.parquet"
        pq.write_table(pa.Table.from_arrays([pa.array(a) for a in arrays], names=names), path)
        return path
    path = folder / "t.csv"
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(names)
    for row in zip(*arrays):
        w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    path.write_bytes(buf.getvalue().encode("latin-1" if spec["fmt"] == "csv-latin1" else "utf-8"))
    return path


def _expected_faults(spec: dict[str, Any]) -> list[str]:
    """Every reason the table must be refused for (empty: it must load); the loader names one of them."""
    faults = []
    names = ["sample", "time", "anomaly"] + (["category"] if spec["with_category"] else []) + spec["names"]
    if spec["fmt"] == "csv-latin1" and any(not n.isascii() for n in names):
        return ["encoding"]  # nothing else can be read from such a file
    if len(set(names)) != len(names):
        return ["duplicate"]
    if min(spec["rows"]) < 16:  # load_episodes' min_rows
        faults.append("rows")
    anomalous = np.array(spec["anomalous"])
    if spec["with_category"]:
        cats = np.array([c.lower() for c in spec["categories"]])
        if (anomalous & (cats == "normal")).any() or set(cats[anomalous]) & set(cats[~anomalous]):
            faults.append("labels")
    if spec["swap"] is not None:
        faults.append("time")
    if len(set(spec["dts"])) > 1:
        faults.append("rate")
    if int(np.floor(0.7 * (~anomalous).sum())) == 0:
        faults.append("train")
    if spec["bad_value"] is not None:
        faults.append("value")
    return faults


@settings(max_examples=cases(150), **PROFILE)
@given(spec=tables())
def test_generic_tables(tmp_path_factory, spec):
    """A generated table loads to exactly its own cycles, or is refused for the fault it holds."""
    from vorausad.data import load_episodes

    seen("generic", spec)
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    path = _write_table(spec, folder)
    faults = _expected_faults(spec)
    words = {"encoding": "UTF-8", "duplicate": "duplicate", "labels": "categor", "time": "backwards", "rate": "sample rates",
             "train": "train split is empty", "value": "cycle", "rows": "fewer than the minimum"}
    try:
        ds = load_episodes(path)
    except VorausadError as exc:
        assert faults, f"refused a good table: {exc}"
        assert "\n" not in str(exc)
        assert any(words[f] in str(exc) for f in faults), (faults, str(exc))
        return
    finally:
        shutil.rmtree(folder)
    assert not faults, f"accepted a table with faults {faults}"
    anomalous = np.array(spec["anomalous"])
    n_normal = int((~anomalous).sum())
    n_train = int(np.floor(0.7 * n_normal))
    assert len(ds.train) == n_train and len(ds.test) == spec["n"] - n_train
    assert not ds.train.anomaly.any() and int(ds.test.anomaly.sum()) == int(anomalous.sum())
    assert ds.hz == 100.0
    assert ds.signal_names == tuple(spec["names"])
    lengths = dict(zip(ds.test.sample_id.tolist(), ds.test.lengths.tolist()))
    lengths.update(zip(ds.train.sample_id.tolist(), ds.train.lengths.tolist()))
    n_steps = ds.train.n_steps
    assert all(lengths[c] == min(spec["rows"][c], n_steps) for c in range(spec["n"]))


# -- 5. official-layout files ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def official(tmp_path_factory):
    from vorausad.data import load_voraus

    path = write_official_parquet(tmp_path_factory.mktemp("props-off") / "o.parquet", n_train=5, n_test_normal=3,
                                  anomalies_per_category=1, categories=(0, 1), n_steps=20)
    return pq.read_table(path), load_voraus(path)


@st.composite
def official_mutations(draw):
    kind = draw(st.sampled_from(["swap_time", "reverse_time", "nan_time", "anomaly_flag", "normal_category", "anomaly_category",
                                 "duplicate_column", "drop_column", "signal_nan", "signal_big", "same", "equal_time"]))
    return kind, draw(st.integers(0, 9)), draw(st.integers(1, 18))


@settings(max_examples=cases(70), **PROFILE)
@given(mutation=official_mutations())
def test_official_layout_files(official, tmp_path_factory, mutation):
    from vorausad.data import load_voraus

    table, base = official
    seen("official", mutation)
    kind, cycle, row = mutation
    cols = {n: table.column(n).to_numpy(zero_copy_only=False).copy() for n in table.column_names}
    sample = cols["sample"]
    rows = np.flatnonzero(sample == cycle)
    r = int(rows[min(row, len(rows) - 2)])
    names = list(table.column_names)
    must_fail = True
    if kind == "swap_time":
        cols["time"][[r, r + 1]] = cols["time"][[r + 1, r]]
    elif kind == "reverse_time":
        cols["time"] = cols["time"][::-1].copy()
    elif kind == "nan_time":
        cols["time"][r] = np.nan
    elif kind == "equal_time":
        cols["time"][r + 1] = cols["time"][r]  # a repeated stamp: allowed, same data otherwise
        must_fail = False
    elif kind == "anomaly_flag":
        cols["anomaly"][rows] = ~cols["anomaly"][rows]
    elif kind == "normal_category":
        cols["category"][rows] = 12 if cols["anomaly"][r] else 3
    elif kind == "anomaly_category":
        cols["anomaly"][rows] = True
        cols["category"][rows] = 12
    elif kind == "duplicate_column":
        names[names.index("motor_torque_1")] = "motor_torque_2"
    elif kind == "drop_column":
        del cols["setting"]
        names.remove("setting")
    elif kind == "signal_nan":
        cols["motor_iq_3"][r] = np.nan
    elif kind == "signal_big":
        cols["motor_iq_3"][r] = 1e308
    else:
        must_fail = False
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    arrays = [pa.array(cols[n]) for n in table.column_names if n in cols]
    path = folder / "o.parquet"
    pq.write_table(pa.Table.from_arrays(arrays, names=names), path)
    try:
        ds = load_voraus(path)
    except VorausadError as exc:
        assert must_fail, f"refused a good file ({kind}): {exc}"
        assert "\n" not in str(exc)
        return
    finally:
        shutil.rmtree(folder)
    assert not must_fail, f"accepted a file with {kind}"
    np.testing.assert_array_equal(ds.train.x, base.train.x)
    np.testing.assert_array_equal(ds.test.x, base.test.x)
    np.testing.assert_array_equal(ds.test.category, base.test.category)
    assert ds.hz == base.hz


@st.composite
def corruptions(draw):
    kind = draw(st.sampled_from(["parquet", "csv"]))
    op = draw(st.sampled_from(["flip", "truncate", "zero", "insert"]))
    edits = draw(st.lists(st.tuples(st.integers(0, 10**9), st.integers(1, 255), st.binary(min_size=1, max_size=8)), min_size=1, max_size=4))
    return kind, op, edits


@settings(max_examples=cases(80), **PROFILE)
@given(case=corruptions())
def test_corrupt_files(official, tmp_path_factory, case):
    """Bytes of a good parquet / CSV file flipped, zeroed, cut or inserted: ``data info`` reads it or says one line."""
    table, _ = official
    seen("corrupt", case)
    kind, op, edits = case
    if kind == "parquet":
        buf = pa.BufferOutputStream()
        pq.write_table(table, buf)
    else:
        import pyarrow.csv as pacsv

        buf = pa.BufferOutputStream()
        pacsv.write_csv(table.select(["sample", "time", "anomaly", "category", "motor_iq_1", "motor_iq_2"]), buf)
    data = bytearray(buf.getvalue().to_pybytes())
    for pos, byte, blob in edits:
        i = pos % len(data)
        if op == "flip":
            data[i] ^= byte
        elif op == "truncate":
            data = data[:i]
            break
        elif op == "zero":
            data[i : i + 64] = bytes(len(data[i : i + 64]))
        else:
            data[i:i] = blob
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    (folder / f"x.{kind}").write_bytes(bytes(data))
    res = invoke(["data", "info", folder / f"x.{kind}", "--json"])
    shutil.rmtree(folder)
    if res.exit_code != 0:
        refused(res)


option_values = st.one_of(st.integers(-3, 50), st.floats(allow_nan=True, allow_infinity=True), st.none(), st.booleans(),
                         st.text("ab*_1,", max_size=5), st.lists(st.sampled_from(["motor_iq_1", "x", "*"]), max_size=2))
LOADER_OPTIONS = ["signals", "frequency_divider", "train_fraction", "seed", "nan_policy", "min_rows", "train_share", "hz", "with_events"]


@settings(max_examples=cases(100), **PROFILE)
@given(which=st.sampled_from(["voraus", "generic"]), options=st.dictionaries(st.sampled_from(LOADER_OPTIONS), option_values, max_size=3))
def test_loader_options(official, tmp_path_factory, which, options):
    """Any values of the loaders' options: a ``VorausadError`` naming the option or the data, or a dataset that obeys them."""
    from vorausad.data import load_episodes, load_voraus

    table, _ = official
    if which == "voraus":
        options = {k: v for k, v in options.items() if k not in ("train_share", "hz")}
    else:
        options = {k: v for k, v in options.items() if k != "with_events"}
    seen("loader-options", (which, options))
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    path = folder / "o.parquet"
    pq.write_table(table if which == "voraus" else table.select(["sample", "time", "anomaly", "category", "motor_iq_1", "motor_iq_2"]), path)
    try:
        ds = load_voraus(path, **options) if which == "voraus" else load_episodes(path, **options)
    except VorausadError as exc:
        assert "\n" not in str(exc)
        return
    finally:
        shutil.rmtree(folder)
    divider = options.get("frequency_divider", 1)
    assert isinstance(divider, int) and divider >= 1
    assert ds.hz == pytest.approx((options.get("hz") or 100.0) / divider)
    assert not ds.train.anomaly.any() and len(ds.train) >= 1


# -- 6. results.json ------------------------------------------------------------------------------

def _results_obj() -> dict[str, Any]:
    run = {"method": "pca", "seed": None, "auroc": {"auroc": {"0": 0.75, "1": 0.5}, "n_anomalous": {"0": 2, "1": 3}, "n_normal": 4,
                                                    "skipped": {}}, "train_seconds": 1.5, "infer_ms_per_cycle": 0.25, "params": {"n_components": 3}}
    run2 = json.loads(json.dumps(run))
    run2.update(method="cae", seed=0)
    return {"format": "vorausad-results", "format_version": 1, "config": {"preset": "quick"}, "environment": {}, "data": {"path": "x"},
            "category_names": {"0": "A", "1": "B", "12": "NORMAL"}, "runs": [run, run2]}


RESULT_PATHS = [("format",), ("format_version",), ("runs",), ("runs", 0, "method"), ("runs", 0, "seed"), ("runs", 1, "seed"),
                ("runs", 0, "auroc", "auroc", "0"), ("runs", 0, "auroc", "n_anomalous", "1"), ("runs", 0, "auroc", "n_normal"),
                ("runs", 1, "train_seconds"), ("runs", 1, "infer_ms_per_cycle"), ("runs", 0, "params"), ("category_names", "0"),
                ("config",), ("data",), ("runs", 0, "auroc"), ("runs", 1, "method")]


@settings(max_examples=cases(110), **PROFILE)
@given(path=st.sampled_from(RESULT_PATHS), value=st.one_of(json_values, st.just("<delete>"), st.just("<same>")))
def test_results_files(tmp_path_factory, path, value):
    """A results.json changed anywhere: refused naming the field, or read back to exactly its own numbers."""
    from vorausad.cli._common import read_results

    seen("results", (path, value))
    obj = _results_obj()
    try:
        _apply(obj, path, value)
    except (KeyError, IndexError, TypeError):
        pass
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    (folder / "results.json").write_text(json.dumps(obj))
    try:
        res = read_results(folder / "results.json")
    except VorausadError as exc:
        assert "\n" not in str(exc) and "results.json" in str(exc)
        return
    finally:
        shutil.rmtree(folder)
    back = res.to_json()
    for got, want in zip(back["runs"], obj["runs"], strict=True):
        assert got["method"] == want["method"] and got["seed"] == want.get("seed")
        assert got["auroc"]["auroc"] == want["auroc"]["auroc"] and got["auroc"]["n_normal"] == want["auroc"]["n_normal"]
        assert got["train_seconds"] == want["train_seconds"] and got["infer_ms_per_cycle"] == want["infer_ms_per_cycle"]
        for v in got["auroc"]["auroc"].values():
            assert 0.0 <= v <= 1.0


run_records = st.builds(
    lambda m, seed, aurocs, na, nn, ts, ms: {"method": m, "seed": seed, "auroc": {"auroc": aurocs, "n_anomalous": {c: na for c in aurocs},
                                                                             "n_normal": nn}, "train_seconds": ts, "infer_ms_per_cycle": ms},
    st.sampled_from(["pca", "1nn", "mvt-flow", "zzz"]), st.one_of(st.none(), st.integers(0, 2)),
    st.dictionaries(st.sampled_from(["0", "1", "7", "99"]), st.floats(0, 1), max_size=2), st.integers(1, 5), st.integers(1, 5),
    st.one_of(st.just(0.0), st.floats(0, 1e6)), st.one_of(st.just(0.0), st.floats(0, 1e6)))


@settings(max_examples=cases(20), **PROFILE)
@given(parts=st.lists(st.lists(run_records, max_size=3), min_size=1, max_size=2), preset=st.sampled_from(["quick", "paper"]))
def test_report_on_generated_results(tmp_path_factory, parts, preset):
    """``report`` on generated (valid or not) results folders, merged or alone: the figure and comparison, or one error line."""
    seen("report", (parts, preset))
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    dirs = []
    for i, runs in enumerate(parts):
        obj = _results_obj()
        obj.update(runs=runs, config={"preset": preset if i else "quick"})
        (folder / f"p{i}").mkdir()
        (folder / f"p{i}" / "results.json").write_text(json.dumps(obj))
        dirs.append(folder / f"p{i}")
    target = dirs[0] if len(dirs) == 1 else folder / "merged"
    res = invoke(["report", *dirs, *(["--out", target] if len(dirs) > 1 else [])])
    if res.exit_code == 0:
        assert (target / "time_vs_auroc.png").is_file() and (target / "paper_comparison.md").is_file()
    else:
        refused(res)
    shutil.rmtree(folder)


# -- 7. scores CSVs for evaluate ------------------------------------------------------------------

@settings(max_examples=cases(60), **PROFILE)
@given(rows=st.lists(st.tuples(st.sampled_from(["1", "0", "true", "x", ""]), st.sampled_from(["0", "12", "1", "a", "1.5"]),
                               st.sampled_from(["0.5", "nan", "inf", "1e308", "x", "-2", ""])), max_size=8),
       header=st.sampled_from(["sample,split,anomaly,category,category_name,score", "anomaly,category,score", "anomaly,score", "a,b,c"]),
       encoding=st.sampled_from(["utf-8", "latin-1"]))
def test_scores_files(tmp_path_factory, rows, header, encoding):
    """``evaluate --scores`` on generated CSVs: an AUROC table, or one error line."""
    seen("scores", (rows, header, encoding))
    folder = Path(tempfile.mkdtemp(dir=tmp_path_factory.getbasetemp()))
    cols = header.split(",")
    lines = [header + ",note"]
    for i, (anom, cat, score) in enumerate(rows):
        values = {"sample": str(i), "split": "test", "anomaly": anom, "category": cat, "category_name": "Kategorie ä", "score": score}
        lines.append(",".join(values.get(c, "1") for c in cols) + ",é")
    path = folder / "s.csv"
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))
    res = invoke(["evaluate", "--scores", path, "--json"])
    shutil.rmtree(folder)
    if res.exit_code == 0:
        out = json.loads(res.output)
        assert all(0.0 <= v <= 1.0 for v in out["auroc"].values())
    else:
        refused(res)


# -- the count ------------------------------------------------------------------------------------

def test_zz_enough_cases():
    """Together the property tests above tried at least 500 distinct cases (when they all ran)."""
    expected = {"simulate", "train-params", "fit-params", "benchmark", "corrupt", "loader-options", "report", "model-folder", "checkpoint", "generic", "official", "results", "scores"}
    if set(SEEN) != expected:
        pytest.skip(f"only {sorted(SEEN)} of the property tests ran")
    total = sum(len(v) for v in SEEN.values())
    print(f"distinct generated cases: {total} ({', '.join(f'{k} {len(v)}' for k, v in sorted(SEEN.items()))})")
    assert total >= 500, SEEN.keys()
