"""Schemas of the files vorausad reads back: ``model.json``, ``scaler.json``, ``results.json`` and
training checkpoints.

A file written by vorausad always passes; a file edited by hand, damaged, or written by
something else is refused with one message naming the file and the first field that is wrong
(``ModelFileError`` / ``DataError``), never half-used. The checks are pydantic models in strict
mode: a number must be a JSON number (``"5"`` is not 5, ``true`` is not 1), integers must be
integers (``1.5`` is not truncated), floats must be finite (JSON ``NaN`` / ``Infinity`` are
refused), and ranges (``hz > 0``, ``n_steps >= 1``, ``std > 0``, AUROC in [0, 1]) and
cross-field facts (as many means as signals, one entry per signal) are checked.

Array contents (safetensors weights, checkpoint tensors) are checked where they are used,
against the model they are loaded into: see ``models.base.Detector.load`` and
``models._checkpoint.TrainingCheckpoint.load``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator, model_validator

from vorausad.errors import VorausadError

#: A finite JSON number (an int is accepted; bool, strings, NaN and infinities are not).
Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
#: A finite number > 0.
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
StrictInt = Annotated[int, Field(strict=True)]
Name = Annotated[str, Field(strict=True, min_length=1)]


def _exactly_one(v: Any) -> Any:
    if type(v) is not int or v != 1:  # Literal[1] alone takes True and 1.0 (they compare equal to 1)
        raise ValueError(f"must be the integer 1, got {v!r}")
    return v


#: ``format_version: 1``, as the integer 1 only.
Version1 = Annotated[Literal[1], BeforeValidator(_exactly_one)]


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)


def _unique(names: list[str], what: str) -> list[str]:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ValueError(f"{what} lists '{n}' twice")
        seen.add(n)
    return names


class ModelFile(_Strict):
    """``model.json`` of a model folder (``models.base``)."""

    format: Literal["vorausad-model"]
    format_version: Version1
    detector: Name
    params: dict[str, Any]
    signal_names: Annotated[list[Name], Field(min_length=1)]
    hz: Positive
    n_steps: Annotated[int, Field(strict=True, ge=1)]
    state: dict[str, Any] = Field(default_factory=dict)
    vorausad_version: str | None = None

    @field_validator("signal_names")
    @classmethod
    def _names_unique(cls, v: list[str]) -> list[str]:
        return _unique(v, "signal_names")

    @field_validator("params", "state")
    @classmethod
    def _finite_numbers(cls, v: dict[str, Any]) -> dict[str, Any]:
        _require_finite(v)
        return v


def _require_finite(obj: Any, path: str = "") -> None:
    """ValueError naming the first NaN / infinite number inside a JSON value."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"{path or 'value'} is {obj}, not a finite number")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _require_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _require_finite(v, f"{path}[{i}]")


class ScalerStats(_Strict):
    signal_names: Annotated[list[Name], Field(min_length=1)]
    mean: list[Finite]
    std: list[Positive]

    @model_validator(mode="after")
    def _same_lengths(self) -> ScalerStats:
        _unique(self.signal_names, "signal_names")
        n = len(self.signal_names)
        for name in ("mean", "std"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} values for {n} signals")
        return self


class TrainedOn(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow", frozen=True)

    frequency_divider: Annotated[int, Field(strict=True, ge=1)] = 1


class ScalerFile(_Strict):
    """``scaler.json`` of a model folder written by ``vorausad train`` (``benchmark.single``)."""

    scaler: ScalerStats
    trained_on: TrainedOn = Field(default_factory=TrainedOn)


class AurocRecord(_Strict):
    auroc: Annotated[dict[str, Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1)]], Field(min_length=1)]
    n_anomalous: dict[str, Annotated[int, Field(strict=True, ge=1)]]
    n_normal: Annotated[int, Field(strict=True, ge=1)]
    skipped: dict[str, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _category_ids(self) -> AurocRecord:
        for field in ("auroc", "n_anomalous", "skipped"):
            for key in getattr(self, field):
                try:
                    int(key)
                except ValueError:
                    raise ValueError(f"{field} has the key '{key}', not a category id") from None
        if set(self.auroc) != set(self.n_anomalous):
            raise ValueError("auroc and n_anomalous name different categories")
        return self


class RunFile(_Strict):
    method: Name
    seed: StrictInt | None = None
    auroc: AurocRecord
    train_seconds: NonNegative
    infer_ms_per_cycle: NonNegative
    params: dict[str, Any] = Field(default_factory=dict)
    #: per-epoch training curves of a deep detector ("loss", "val_loss", ...; null where an
    #: epoch's value was not finite); absent for the others
    history: dict[str, list[Finite | None]] = Field(default_factory=dict)


class ResultsFile(_Strict):
    """``results.json`` of a benchmark folder (``evaluate.results``)."""

    format: Literal["vorausad-results"]
    format_version: Version1
    config: dict[str, Any] = Field(default_factory=dict)
    environment: dict[str, Any] = Field(default_factory=dict)
    data: dict[str, Any] = Field(default_factory=dict)
    category_names: dict[str, str] = Field(default_factory=dict)
    runs: list[RunFile]

    @field_validator("category_names")
    @classmethod
    def _ids(cls, v: dict[str, str]) -> dict[str, str]:
        for key in v:
            try:
                int(key)
            except ValueError:
                raise ValueError(f"'{key}' is not a category id") from None
        return v

    @model_validator(mode="after")
    def _unique_runs(self) -> ResultsFile:
        seen: set[tuple[str, int | None]] = set()
        for r in self.runs:
            if (r.method, r.seed) in seen:
                raise ValueError(f"the run {r.method} seed {r.seed} is listed twice")
            seen.add((r.method, r.seed))
        return self


class CheckpointHeader(BaseModel):
    """The plain (non-tensor) part of a training checkpoint (``models._checkpoint``)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True, arbitrary_types_allowed=True)

    format: Literal["vorausad-training-checkpoint"]
    format_version: Version1
    key: Name
    epoch: Annotated[int, Field(strict=True, ge=0)]
    seconds: NonNegative = 0.0
    network: dict[str, Any]
    rng: dict[str, Any]


M = TypeVar("M", bound=BaseModel)


def describe_validation_error(exc: ValidationError) -> str:
    """The first problem of a pydantic error as ``field 'a.b': message (got ...)``."""
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err.get("loc", ()))
    msg = str(err.get("msg", "invalid"))
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if err.get("type") == "missing":
        msg = "missing"
    msg = msg[:1].lower() + msg[1:]
    got = ""
    if err.get("type") not in ("missing", "value_error") and "input" in err:
        text = repr(err["input"])
        got = f" (got {text[:60]}{'...' if len(text) > 60 else ''})"
    where = f"field '{loc}'" if loc else "the file"
    more = f"; {len(exc.errors()) - 1} more problem(s)" if len(exc.errors()) > 1 else ""
    return f"{where}: {msg}{got}{more}"


def parse(schema: type[M], obj: Any, *, source: str, error: type[VorausadError]) -> M:
    """``obj`` validated as ``schema``; ``error`` naming ``source`` and the first bad field otherwise."""
    try:
        return schema.model_validate(obj)
    except ValidationError as exc:
        raise error(f"{source}: {describe_validation_error(exc)}") from None
