"""One model at a time: train on a file, save with its scaler, score another file, evaluate scores.

A model folder written here is the detector's folder (``model.json`` + ``weights.safetensors``)
plus ``scaler.json``: the training file's per-signal mean / std. Scoring another file
re-standardises that file's cycles with the model's statistics, so the numbers do not depend on
the other file's own train split.

Scores CSV columns: ``sample,split,anomaly,category,category_name,score``, and ``alarm``
(score above the calibrated threshold, ``vorausad calibrate``) where the model is calibrated.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vorausad import schema
from vorausad._io import atomic_path
from vorausad.data.episodes import Dataset, Episodes, Scaler
from vorausad.errors import ConfigError, DataError, ModelFileError
from vorausad.evaluate.auroc import CategoryAUROC, per_category_auroc
from vorausad.models.base import Detector

SCALER_FILE = "scaler.json"
#: Largest seed every detector takes (numpy's legacy RandomState, used by hmmlearn, takes 32 bits).
MAX_SEED = 2**32 - 1
SCORE_COLUMNS = ("sample", "split", "anomaly", "category", "category_name", "score")


def build_detector(method: str, *, preset: str = "paper", params: dict[str, Any] | None = None) -> tuple[Detector, int]:
    """(detector, frequency divider) for ``method`` with ``preset`` kwargs and ``params`` on top."""
    from vorausad.benchmark.runner import method_plan

    cls, kwargs, divider = method_plan(method, preset)
    kwargs.update(params or {})
    if "frequency_divider" in kwargs:  # the data rate, a field of the preset; may be changed with --param too
        value = kwargs.pop("frequency_divider")
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{method}: frequency_divider must be an integer >= 1, got {value!r}")
        divider = value
    unknown = sorted(set(kwargs) - set(cls.param_names()))
    if unknown:
        raise ConfigError(f"{method}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(cls.param_names())})")
    check_seed(method, kwargs.get("seed"))
    try:  # every value is checked and converted by the detector's hyperparameter table
        return cls(**kwargs), divider
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{method}: {exc}") from None


def check_seed(method: str, seed: Any) -> None:
    """``ConfigError`` unless ``seed`` is None or an integer from 0 to ``MAX_SEED``.

    The hyperparameter tables take any integer as a seed, but torch refuses seeds beyond 64 bits
    and hmmlearn's numpy ``RandomState`` negative ones or beyond 32 bits, deep inside ``fit``;
    one range for every method keeps seeds portable between them.
    """
    if seed is None:
        return
    if isinstance(seed, float) and seed.is_integer():
        seed = int(seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"{method}: seed must be an integer from 0 to {MAX_SEED}, got {seed!r}")


def device_params(cls: type[Detector], device: str | None, *, strict: bool = True) -> dict[str, Any]:
    """``{"device": ...}`` for a detector class with a ``device`` parameter (``--device``).

    The device is checked here, before any data is loaded or a model trained: an unknown name or
    a device this machine lacks is a ``ConfigError``. Detectors without a device parameter run on
    the CPU; asking one of them for another device is an error when ``strict`` (``train``), and
    ignored otherwise (``benchmark`` runs the torch methods on the device, the others on the CPU).
    """
    if device is None:
        return {}
    from vorausad.models._torch import resolve_device
    from vorausad.models.params import Device

    name = Device()("--device", "the value", device)
    resolve_device(name)
    if "device" in cls.param_names():
        return {"device": name}
    if strict and name not in ("auto", "cpu"):
        raise ConfigError(f"{cls.name} runs on the CPU only; --device {device} applies to mvt-flow, cae, lstm-vae and ganf")
    return {}


def compile_params(cls: type[Detector], mode: str | None) -> dict[str, Any]:
    """``{"compile_mode": mode}`` for a detector class that has it (the torch detectors;
    ``--compile``), ``{}`` for the others and for ``mode`` None."""
    if mode is None or "compile_mode" not in cls.param_names():
        return {}
    return {"compile_mode": mode}


def set_device(detector: Detector, device: str | None) -> Detector:
    """``detector`` set to run on ``device`` (for scoring a loaded model elsewhere than it was trained)."""
    for key, value in device_params(type(detector), device).items():
        setattr(detector, key, value)
    return detector


def set_compile(detector: Detector, mode: str | None) -> Detector:
    """``detector`` set to compile its scores in ``mode`` (a loaded model: ``compile_mode`` is a
    runtime parameter, not saved); detectors without it and ``mode`` None are left as they are."""
    for key, value in compile_params(type(detector), mode).items():
        setattr(detector, key, value)
    return detector


def save_model(detector: Detector, folder: str | os.PathLike[str], scaler: Scaler, info: dict[str, Any] | None = None) -> Path:
    """Save ``detector`` and the training scaler (and what it was trained on) into ``folder``."""
    payload = {"scaler": scaler.to_json(), "trained_on": info or {}}
    return detector.save(folder, extra_files={SCALER_FILE: json.dumps(payload, indent=2, default=str)})


def load_model(folder: str | os.PathLike[str]) -> tuple[Detector, Scaler | None, dict[str, Any]]:
    """(detector, scaler or None when the folder has none, training info).

    ``scaler.json`` is read through ``formats.ScalerFile`` (finite means, stds > 0, one value
    per signal, ``frequency_divider`` an integer >= 1) and must describe the model's signals.
    """
    from vorausad.formats import ScalerFile, parse

    det = Detector.load(folder)
    path = Path(folder) / SCALER_FILE
    if not path.is_file():
        return det, None, {}
    payload = _read_scaler_json(path)
    checked = parse(ScalerFile, payload, source=str(path), error=ModelFileError)
    stats = checked.scaler
    if tuple(stats.signal_names) != det.signal_names_:
        raise ModelFileError(f"{path}: field 'scaler.signal_names': does not match the model's {len(det.signal_names_)} signals")
    scaler = Scaler(mean=np.asarray(stats.mean, dtype=np.float64), std=np.asarray(stats.std, dtype=np.float64),
                    signal_names=tuple(stats.signal_names))
    return det, scaler, dict(payload.get("trained_on") or {})


def _read_scaler_json(path: Path) -> Any:
    """The JSON of a model folder's ``scaler.json``; ``ModelFileError`` when unreadable or not JSON."""
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ModelFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{path} is corrupt: {exc}") from None


def update_scaler(folder: str | os.PathLike[str], scaler: Scaler) -> Path:
    """Replace the scaler in a model folder's ``scaler.json`` (atomically), keeping the training info
    and the previous scaler (``previous_scaler``), e.g. after a session recalibration."""
    path = Path(folder) / SCALER_FILE
    if not path.is_file():
        raise ModelFileError(f"{folder} has no {SCALER_FILE}")
    from vorausad.formats import ScalerFile, parse

    payload = _read_scaler_json(path)
    parse(ScalerFile, payload, source=str(path), error=ModelFileError)  # a dict of the right form
    payload.setdefault("previous_scaler", payload.get("scaler"))
    payload["scaler"] = scaler.to_json()
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=2, default=str))
    return path


def restandardise(episodes: Episodes, current: Scaler, target: Scaler) -> Episodes:
    """Undo ``current``'s standardisation and apply ``target``'s (padding stays 0)."""
    if current.signal_names != episodes.signal_names:
        raise DataError("the data's scaler does not describe its signals")
    pos = {n: i for i, n in enumerate(current.signal_names)}
    if set(target.signal_names) != set(pos):
        return episodes  # signal sets differ: check_compatible will name the difference
    order = [pos[n] for n in target.signal_names]
    raw = episodes.x.astype(np.float64) * current.std + current.mean
    raw = raw[:, :, order]
    x = ((raw - target.mean) / target.std).astype(np.float32)
    x[~episodes.mask] = 0.0
    return replace(episodes, x=x, signal_names=target.signal_names)


def prepare_for_model(detector: Detector, dataset: Dataset, scaler: Scaler | None) -> Dataset:
    """``dataset`` standardised with the model's scaler (when known) and checked against the model."""
    if scaler is not None:
        dataset = replace(
            dataset,
            train=restandardise(dataset.train, dataset.scaler, scaler),
            test=restandardise(dataset.test, dataset.scaler, scaler),
            scaler=scaler,
        )
    detector.check_compatible(dataset.test)
    return dataset


def score_rows(detector: Detector, dataset: Dataset) -> list[dict[str, Any]]:
    """Per-cycle scores of both splits, as rows of the scores CSV."""
    rows: list[dict[str, Any]] = []
    threshold = getattr(detector, "threshold_", None)
    for split, ep in (("train", dataset.train), ("test", dataset.test)):
        if len(ep) == 0:
            continue
        scores = np.asarray(detector.score(ep), dtype=np.float64)
        for i in range(len(ep)):
            alarm = {} if threshold is None else {"alarm": bool(scores[i] > threshold)}
            rows.append({**alarm,
                "sample": int(ep.sample_id[i]),
                "split": split,
                "anomaly": bool(ep.anomaly[i]),
                "category": int(ep.category[i]),
                "category_name": ep.category_name(int(ep.category[i])),
                "score": float(scores[i]),
            })
    return rows


def write_scores(rows: list[dict[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write the scores CSV atomically (an interrupted run leaves no half-written file)."""
    out = Path(path)
    fields = list(SCORE_COLUMNS) + (["alarm"] if rows and "alarm" in rows[0] else [])  # calibrated models
    with atomic_path(out) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({**r, "score": repr(r["score"])})
    return out


def read_scores(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[int, str]]:
    """(scores, anomaly, category, sample) of the *test* rows of a scores CSV, and category names.

    A CSV without a ``split`` column is taken as all test rows.
    """
    src = Path(path)
    if not src.is_file():
        raise DataError(f"scores file not found: {src}")
    try:
        with src.open(newline="") as fh:
            reader = csv.DictReader(fh)
            fields = reader.fieldnames or []
            missing = [c for c in ("anomaly", "category", "score") if c not in fields]
            if missing:
                raise DataError(f"{src} lacks the column(s) {', '.join(missing)} (expected {', '.join(SCORE_COLUMNS)})")
            rows = [r for r in reader if r.get("split", "test") == "test"]
    except UnicodeDecodeError:
        raise DataError(f"{src} is not a text CSV file") from None
    names: dict[int, str] = {}
    scores, anomaly, category, sample = [], [], [], []
    for line, r in enumerate(rows, start=2):
        try:
            scores.append(float(r["score"]))
            anomaly.append(_parse_bool(r["anomaly"]))
            category.append(int(r["category"]))
            sample.append(int(r["sample"]) if r.get("sample") not in (None, "") else line)
        except (TypeError, ValueError):
            raise DataError(f"{src}: unreadable row {line}: {dict(r)}") from None
        if r.get("category_name"):
            names[int(r["category"])] = r["category_name"]
    if not rows:
        raise DataError(f"{src} has no test rows")
    return np.array(scores), np.array(anomaly, bool), np.array(category, np.int64), np.array(sample, np.int64), names


def _parse_bool(text: str) -> bool:
    t = str(text).strip().lower()
    if t in ("true", "1", "yes"):
        return True
    if t in ("false", "0", "no"):
        return False
    raise ValueError(text)


def evaluate_scores(scores: np.ndarray, anomaly: np.ndarray, category: np.ndarray, sample: np.ndarray,
                    names: dict[int, str] | None = None) -> CategoryAUROC:
    """Per-category AUROC of scored test cycles (skips categories without anomalies)."""
    expected: list[int] | None = None
    if names and all(schema.CATEGORIES.get(c) == n for c, n in names.items()):
        expected = list(schema.ANOMALY_CATEGORIES)  # official ids: report every missing category
    elif names:
        normal_ids = set(int(c) for c in np.unique(category[~anomaly]))
        expected = [c for c in names if c not in normal_ids]
    return per_category_auroc(scores, anomaly, category, expected=expected, sample_id=sample)



#: ``scores.parquet`` of a benchmark folder: one row per (run, test cycle).
CYCLE_SCORES_FILE = "scores.parquet"
CYCLE_SCORE_COLUMNS = ("method", "seed", "sample", "category", "anomaly", "score")


def cycle_score_table(method: str, seed: int | None, test: Episodes, scores: np.ndarray) -> Any:
    """A pyarrow table of one run's test scores: method, seed (null for deterministic methods), sample, category, anomaly, score."""
    import pyarrow as pa

    n = len(test)
    return pa.table({
        "method": pa.array([method] * n, pa.string()),
        "seed": pa.array([seed] * n, pa.int64()),
        "sample": pa.array(test.sample_id.astype(np.int64)),
        "category": pa.array(test.category.astype(np.int64)),
        "anomaly": pa.array(test.anomaly.astype(bool)),
        "score": pa.array(np.asarray(scores, dtype=np.float64)),
    })


def write_cycle_scores(table: Any, path: str | os.PathLike[str]) -> Path:
    """Write a table of ``CYCLE_SCORE_COLUMNS`` to ``path`` atomically (parquet)."""
    import pyarrow.parquet as pq

    with atomic_path(path, suffix=".tmp.parquet") as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def read_cycle_scores(path: str | os.PathLike[str]) -> Any:
    """The pyarrow table of a ``scores.parquet``; ``DataError`` naming the file when it is not one."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    src = Path(path)
    try:
        table = pq.read_table(src)
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{src} is not a per-cycle scores file ({' '.join(str(exc).split())})") from None
    missing = [c for c in CYCLE_SCORE_COLUMNS if c not in table.column_names]
    if missing:
        raise DataError(f"{src} lacks the column(s) {', '.join(missing)} (expected {', '.join(CYCLE_SCORE_COLUMNS)})")
    return table.select(list(CYCLE_SCORE_COLUMNS))


def keep_cycle_scores(table: Any, runs: set[tuple[str, int | None]]) -> Any:
    """The rows of ``table`` whose (method, seed) is in ``runs``."""
    import pyarrow as pa

    methods = table.column("method").to_pylist()
    seeds = table.column("seed").to_pylist()
    keep = [(m, s) in runs for m, s in zip(methods, seeds, strict=True)]
    return table.filter(pa.array(keep, pa.bool_()))
