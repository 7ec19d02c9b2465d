"""The detector API every method shares, and its safe on-disk format.

A detector is a small estimator in the scikit-learn style: the constructor takes only
hyperparameters (explicit, documented keyword arguments), ``fit(train)`` learns from normal
cycles and returns ``self``, learned state ends with ``_``.

Conventions every detector follows (the benchmark runner, ``vorausad train`` and the tests rely
on them):

- ``name``: the registry key (``models.registry``), also stored in the model file.
- ``hyperparameters: ClassVar[dict[str, params.Spec]]``: one spec per constructor argument;
  the constructor hands its arguments to ``_init_params``, which checks and converts each once
  (``ConfigError`` naming the parameter otherwise), so Python, presets, ``--param`` and saved
  model files all go through the same table.
- ``presets: ClassVar[dict[str, params.Preset]]`` with the keys ``"quick"`` and ``"paper"``:
  constructor arguments plus the data rate (``frequency_divider``, LSTM-VAE: 10 as in the
  paper). ``"paper"`` is the paper's setting and equals the constructor defaults; ``"quick"`` is
  a small setting for laptops / CI. An optional ``"fast"`` entry is a cheaper setting under the
  paper's protocol; without one, ``"fast"`` means ``"paper"`` (``params.preset_setting``).
  ``Detector.from_preset`` builds the detector of a preset,
  the same one ``vorausad train`` and ``vorausad benchmark`` build.
- Seeded detectors take ``seed: int``; the runner runs seeds ``default + i`` for i < n_seeds
  (MVT-Flow: 177, 178, ...). ``deterministic = True`` detectors (no seed) run once and report a
  standard deviation of 0.
- ``fit(train, *, progress=None)`` may take a ``progress(done, total, info)`` callback, called
  once per epoch with ``info["loss"]`` (and e.g. ``"val_loss"``); callers pass it only when
  ``fit``'s signature has it.
- ``supports_checkpoint = True`` detectors also take ``fit(train, *, checkpoint=PATH)``: the
  training state is saved there after every epoch and an interrupted fit continues from it
  (``models._checkpoint``; MVT-Flow, CAE, LSTM-VAE, GANF).
- ``has_timestep_scores = True`` where ``score_timesteps`` gives (N, T) per-step scores, 0 on
  padding (for most methods their sum over time is ``score``; HMM: the worst window covering
  the step); otherwise it raises ``NotImplementedError``.
- Errors caused by the user are ``vorausad.errors`` types with a one-line message
  (``ConfigError`` for bad hyperparameters, ``DataError`` for unusable data, ``TrainingError``
  when training diverges, ``ModelFileError`` for model files / incompatible data).
- Padding (``mask`` False) never changes a score; cycles are padded or cut to the training
  length (``_fit_length``) unless the method is exact for any length.
- Detectors whose cycle score aggregates per-step scores take ``score_reduce`` (``"mean"``,
  ``"sum"`` or ``"window_max"``, the worst ``score_window_s`` seconds; ``reduce_steps``; every
  one that offers the window has that parameter), with a default under which a cycle's length
  alone does not move its score (label-free check: ``evaluate.length.length_correlation`` on
  held-out training normals, |rho| <= 0.2): the mean for PCA, the CAE and the LSTM-VAE, the
  2-second window maximum for the two flows (MVT-Flow, GANF), whose per-step NLL at rest lies far
  below their NLL in motion. 1-NN keeps the paper's sum as its default and offers the others.

Model folder layout (no pickle anywhere, safe to load from strangers)::

    model.json            {"format": "vorausad-model", "format_version": 1, "detector": name,
                           "params": {...}, "signal_names": [...], "hz": float, "n_steps": int,
                           "state": {...JSON state...}, "vorausad_version": "..."}
    weights.safetensors   named float/int arrays (network weights, PCA components, ...)
    calibration.json      optional, written by ``vorausad.deploy`` (``vorausad calibrate``): the
                          alarm threshold (``threshold``, ``alpha``, ...); ``load`` sets
                          ``threshold_`` / ``alpha_`` from it and ``predict`` uses them
"""

from __future__ import annotations

import inspect
import json
import os
import shutil
import stat
from abc import ABC, abstractmethod
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError, ModelFileError
from vorausad.models.params import Preset, Spec, check_params, preset_setting

if TYPE_CHECKING:
    from vorausad.models._checkpoint import TrainingCheckpoint

MODEL_FORMAT = "vorausad-model"
MODEL_FORMAT_VERSION = 1
_CONFIG_FILE = "model.json"
_WEIGHTS_FILE = "weights.safetensors"
#: Written by ``vorausad.deploy.conformal`` next to the model; read here for ``predict``.
CALIBRATION_FILE = "calibration.json"

D = TypeVar("D", bound="Detector")


class Detector(ABC):
    """Base class of all anomaly detectors.

    Subclasses set ``name`` (the registry key), implement ``fit`` / ``score`` and the two
    state hooks ``_get_state`` / ``_set_state``; those with a per-time-step score set
    ``has_timestep_scores = True`` and implement ``score_timesteps``.
    """

    name: ClassVar[str] = ""
    has_timestep_scores: ClassVar[bool] = False
    deterministic: ClassVar[bool] = False
    #: True where ``fit`` takes ``checkpoint=PATH`` (resumable training, see the module docstring).
    supports_checkpoint: ClassVar[bool] = False
    #: the presets ("quick" / "paper"); see the module docstring.
    presets: ClassVar[dict[str, Preset]] = {"quick": Preset(), "paper": Preset()}
    #: one spec per constructor argument (``params``); see the module docstring.
    hyperparameters: ClassVar[dict[str, Spec]] = {}
    #: values of parameters added after model files were written: a file that lacks one was
    #: trained with this value (not with today's constructor default), and loads with it
    file_defaults: ClassVar[dict[str, Any]] = {}

    # Set by fit() through _remember_data().
    signal_names_: tuple[str, ...]
    hz_: float
    n_steps_: int
    #: set by a calibration (``vorausad.deploy.conformal``) or read from ``calibration.json``
    threshold_: float | None
    alpha_: float | None

    # -- the API ------------------------------------------------------------------------------
    @abstractmethod
    def fit(self: D, train: Episodes) -> D:
        """Learn the normal behaviour from ``train`` (normal cycles only); returns self."""

    @abstractmethod
    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) float64 anomaly score per cycle; higher = more anomalous."""

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) float64 anomaly score per time step (0 on padding)."""
        raise NotImplementedError(f"{self.name} has no per-time-step score")

    def predict(self, episodes: Episodes) -> np.ndarray:
        """(N,) bool alarm per cycle: ``score > threshold_``.

        ``threshold_`` comes from a calibration (``vorausad.deploy.conformal``; a loaded model
        folder's ``calibration.json``); without one this is a ``ModelFileError``.
        """
        threshold = getattr(self, "threshold_", None)
        if threshold is None:
            raise ModelFileError(f"{self.name}: the model has no calibrated threshold; run `vorausad calibrate` first")
        return np.asarray(self.score(episodes), dtype=np.float64) > float(threshold)

    # -- parameters -----------------------------------------------------------------------------
    @classmethod
    def param_names(cls) -> list[str]:
        """Names of the constructor's hyperparameters (keyword arguments)."""
        params = inspect.signature(cls.__init__).parameters.values()
        return [p.name for p in params if p.name != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]

    def _init_params(self, values: dict[str, Any]) -> None:
        """Check and convert the constructor's arguments (``locals()``) through ``hyperparameters`` and store them."""
        names = self.param_names()
        missing = sorted(set(names) - set(self.hyperparameters))
        if missing:  # a programming error: every argument needs its spec
            raise TypeError(f"{type(self).__name__}: no spec for {', '.join(missing)}")
        checked = check_params(self.name, self.hyperparameters, {k: values[k] for k in names})
        for key, value in checked.items():
            setattr(self, key, value)

    @classmethod
    def from_preset(cls: type[D], preset: str = "paper", **params: Any) -> D:
        """The detector of ``preset`` with ``params`` on top (``ConfigError`` for an unknown preset)."""
        return cls(**{**preset_setting(cls.name, cls.presets, preset).params, **params})

    def get_params(self) -> dict[str, Any]:
        """The constructor arguments of this detector (JSON-compatible)."""
        return {p: getattr(self, p) for p in self.param_names()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def _training_checkpoint(self, path: str | os.PathLike[str] | None, train: Episodes) -> TrainingCheckpoint | None:
        """The checkpoint of this detector's training on ``train`` at ``path`` (None without a path)."""
        from vorausad.models._checkpoint import TrainingCheckpoint  # torch: only for the neural detectors

        if path is None:
            return None
        params = {k: v for k, v in self.get_params().items() if k not in SCORING_PARAMS + RUNTIME_PARAMS}
        return TrainingCheckpoint(path, self.name, params, train)

    # -- fitted-data bookkeeping ----------------------------------------------------------------
    def _remember_data(self, train: Episodes) -> None:
        if len(train) == 0:
            raise DataError("the training split is empty: nothing to fit")
        if train.anomaly.any():
            raise DataError(f"the training split holds {int(train.anomaly.sum())} anomalous cycles; fit on normal cycles only")
        self.signal_names_ = tuple(train.signal_names)
        self.hz_ = float(train.hz)
        self.n_steps_ = int(train.n_steps)

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "signal_names_")

    def score_window_steps(self) -> int:
        """Steps of the ``"window_max"`` reduction: ``score_window_s`` seconds at the training rate
        ``hz_`` (at least 1); 1 for a detector without that parameter."""
        seconds = getattr(self, "score_window_s", None)
        if seconds is None:
            return 1
        return max(1, int(round(float(seconds) * float(self.hz_))))

    def check_compatible(self, episodes: Episodes) -> None:
        """Raise ``ModelFileError`` naming what differs between the model and ``episodes``."""
        if not self.is_fitted:
            raise ModelFileError(f"{self.name}: the detector is not fitted yet")
        if tuple(episodes.signal_names) != self.signal_names_:
            mine, theirs = set(self.signal_names_), set(episodes.signal_names)
            parts = []
            if mine - theirs:
                parts.append(f"missing {_few(sorted(mine - theirs))}")
            if theirs - mine:
                parts.append(f"unexpected {_few(sorted(theirs - mine))}")
            if not parts:
                parts.append("same signals in a different order")
            raise ModelFileError(
                f"the data's signals differ from the model's ({len(theirs)} vs {len(mine)}): " + "; ".join(parts)
            )
        if abs(float(episodes.hz) - self.hz_) > 1e-6 * max(1.0, self.hz_):
            raise ModelFileError(f"the data's sample rate is {episodes.hz:g} Hz but the model was trained at {self.hz_:g} Hz")

    def _fit_length(self, episodes: Episodes) -> Episodes:
        """Pad or truncate ``episodes`` in time to the training length ``n_steps_``."""
        return fit_length(episodes, self.n_steps_)

    # -- persistence ----------------------------------------------------------------------------
    @abstractmethod
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Learned state as (named arrays for safetensors, JSON-compatible extras)."""

    @abstractmethod
    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        """Restore what ``_get_state`` returned."""

    def save(self, path: str | os.PathLike[str], *, extra_files: dict[str, str] | None = None) -> Path:
        """Write the fitted model to folder ``path`` atomically (temp folder + rename).

        ``extra_files`` (file name -> text) are written into the same folder before the rename,
        so they appear together with the model. An existing model folder at ``path`` is
        replaced; any other non-empty folder is refused (``ModelFileError``), never deleted.
        """
        import fcntl

        from safetensors import SafetensorError
        from safetensors.numpy import save_file

        from vorausad import __version__
        from vorausad._io import locked_temp, remove_stale_temps
        from vorausad.models._validate import json_default

        if not self.is_fitted:
            raise ModelFileError(f"{self.name}: cannot save a detector that is not fitted")
        target = check_save_target(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        arrays, extra = self._get_state()
        meta = {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "detector": self.name,
            "vorausad_version": __version__,
            "params": self.get_params(),
            "signal_names": list(self.signal_names_),
            "hz": self.hz_,
            "n_steps": self.n_steps_,
            "state": extra,
        }
        # Saves into one parent folder take its flock around the cleanup of stray temp folders
        # (of a save that was killed) and around the final swap: two processes (or threads)
        # saving to one folder at once then each replace it whole, one after the other.
        parent_fd = os.open(target.parent, os.O_RDONLY)
        tmp_fd: int | None = None
        tmp: Path | None = None
        try:
            fcntl.flock(parent_fd, fcntl.LOCK_EX)
            remove_stale_temps(target, folders=True)
            tmp_fd, tmp = locked_temp(target.parent, f".{target.name}.", directory=True)
            fcntl.flock(parent_fd, fcntl.LOCK_UN)
            umask = os.umask(0)
            os.umask(umask)
            tmp.chmod(0o777 & ~umask)  # the usual folder mode, not mkdtemp's 0700
            try:
                save_file({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(tmp / _WEIGHTS_FILE))
            except SafetensorError as exc:  # safetensors reports a full disk / I/O error as its own type
                raise ModelFileError(f"cannot write {tmp / _WEIGHTS_FILE}: {' '.join(str(exc).split())}") from None
            (tmp / _CONFIG_FILE).write_text(json.dumps(meta, indent=2, default=json_default))
            for name, text in (extra_files or {}).items():
                if Path(name).name != name or name in (_CONFIG_FILE, _WEIGHTS_FILE):
                    raise ModelFileError(f"cannot store an extra file named '{name}' in a model folder")
                (tmp / name).write_text(text)
            for file in tmp.iterdir():  # safetensors writes 0600; the usual file mode instead
                file.chmod(0o666 & ~umask)
            fcntl.flock(parent_fd, fcntl.LOCK_EX)
            check_save_target(target, probe=False)  # again: the folder may have changed meanwhile
            if target.exists():
                old = target.with_name(f".{target.name}.old")
                shutil.rmtree(old, ignore_errors=True)
                target.rename(old)
                tmp.rename(target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                tmp.rename(target)
        except BaseException:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            if tmp_fd is not None:
                os.close(tmp_fd)
            os.close(parent_fd)
        return target

    @classmethod
    def load(cls: type[D], path: str | os.PathLike[str]) -> D:
        """Load a model folder written by ``save``. On ``Detector`` it picks the class from the file.

        Nothing in the folder is trusted: ``model.json`` is validated (``formats.ModelFile``),
        the parameters must be the class's, of the right types and within the detector's own
        ranges, and after the weights are restored the model's state must have exactly the
        file's arrays with the same dtypes and shapes (an array re-saved as int32 / float16 or
        cut short is refused, not converted); every failure is a ``ModelFileError`` naming the
        field or array.
        """
        from vorausad.models._validate import check_arrays
        from vorausad.models.registry import get_detector_class

        meta, arrays = read_model_folder(path)
        cfg = Path(path) / _CONFIG_FILE
        try:
            klass = get_detector_class(meta["detector"]) if cls is Detector else cls
        except ConfigError as exc:
            raise ModelFileError(f"{cfg}: field 'detector': {exc}") from None
        if klass.name != meta["detector"]:
            raise ModelFileError(f"{path} holds a {meta['detector']} model, not {klass.name}")
        params = {**klass.file_defaults, **meta["params"]}
        unknown = sorted(set(params) - set(klass.param_names()))
        if unknown:
            raise ModelFileError(f"{cfg}: field 'params': unknown parameter(s) of {klass.name}: {', '.join(unknown)}")
        try:  # the detector's hyperparameter table checks every value (models.params)
            det = klass(**params)
            check = getattr(det, "_check_params", None)
            if callable(check):
                check()
        except (ConfigError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{cfg}: field 'params': {exc}") from None
        det.signal_names_ = tuple(meta["signal_names"])
        det.hz_ = float(meta["hz"])
        det.n_steps_ = int(meta["n_steps"])
        try:
            det._set_state(arrays, meta.get("state", {}))
            restored, _ = det._get_state()
        except (KeyError, ValueError, RuntimeError, TypeError, IndexError) as exc:
            raise ModelFileError(f"{path}: weights do not fit a {klass.name} model: {exc}") from None
        check_arrays(Path(path) / _WEIGHTS_FILE, arrays, restored)
        det.threshold_, det.alpha_ = _read_threshold(Path(path) / CALIBRATION_FILE)
        return det  # type: ignore[return-value]


def _read_threshold(path: Path) -> tuple[float | None, float | None]:
    """(threshold, alpha) of a ``calibration.json`` (None, None where there is none)."""
    if not path.is_file():
        return None, None
    try:
        cal = json.loads(path.read_text())
        return float(cal["threshold"]), float(cal["alpha"])
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path} is corrupt: {exc}") from None


def check_save_target(path: str | os.PathLike[str], *, probe: bool = True) -> Path:
    """``path`` as a Path if a model may be saved there (new, empty, or a model folder), else ``ModelFileError``.

    Also probes that its folder can really be written (``_io.check_writable``), so that
    ``vorausad train`` fails before the training, not after it.
    """
    target = Path(path)
    # The checks look at one opened folder (its fd), not at the path again and again: a
    # concurrent save may swap the folder at ``path`` between two separate looks.
    try:
        fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    except FileNotFoundError:
        fd = None
    except PermissionError:  # cannot look inside, so cannot know it may be replaced
        raise ModelFileError(f"cannot read folder {target}: permission denied") from None
    except NotADirectoryError:
        raise ModelFileError(f"{target} exists and is not a folder") from None
    foreign = False
    if fd is not None:
        try:
            try:
                has_config = stat.S_ISREG(os.stat(_CONFIG_FILE, dir_fd=fd).st_mode)
            except FileNotFoundError:
                has_config = False
            foreign = not has_config and bool(os.listdir(fd))
        finally:
            os.close(fd)
    if foreign:
        raise ModelFileError(f"{target} is a folder that holds no vorausad model; refusing to replace it (choose a new or empty folder)")
    if not probe:
        return target
    from vorausad._io import check_writable

    try:
        check_writable(target.parent, kind="folder")  # the new folder is made next to the target
    except DataError as exc:
        raise ModelFileError(str(exc)) from None
    return target


def read_model_folder(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, arrays) of a model folder, with every failure turned into ``ModelFileError``.

    ``model.json`` is read through ``formats.ModelFile`` (types, ranges, finite numbers); a file
    that cannot be read (permission, I/O) is named as such, not as corrupt.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    from vorausad.formats import ModelFile, parse

    folder = Path(path)
    if not folder.is_dir():
        raise ModelFileError(f"model folder not found: {folder}")
    cfg = folder / _CONFIG_FILE
    if not cfg.is_file():
        raise ModelFileError(f"{folder} is not a vorausad model folder (no {_CONFIG_FILE})")
    try:
        text = cfg.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ModelFileError(f"cannot read {cfg}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ModelFileError(f"{cfg} is corrupt: not UTF-8 text") from None
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ModelFileError(f"{cfg} is corrupt: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        raise ModelFileError(f"{cfg} is not a vorausad model file")
    if meta.get("format_version") != MODEL_FORMAT_VERSION or type(meta.get("format_version")) is not int:
        raise ModelFileError(
            f"{cfg} has model format version {meta.get('format_version')}; this vorausad reads version {MODEL_FORMAT_VERSION}"
        )
    for key in ("detector", "params", "signal_names", "hz", "n_steps"):
        if key not in meta:
            raise ModelFileError(f"{cfg} lacks the field '{key}'")
    checked = parse(ModelFile, meta, source=str(cfg), error=ModelFileError)
    meta = {**meta, **checked.model_dump()}
    weights = folder / _WEIGHTS_FILE
    if not weights.is_file():
        raise ModelFileError(f"{folder} has no {_WEIGHTS_FILE}")
    try:
        arrays = load_file(str(weights))
    except OSError as exc:
        raise ModelFileError(f"cannot read {weights}: {exc.strerror or exc}") from None
    except (SafetensorError, ValueError) as exc:
        raise ModelFileError(f"{weights} is corrupt: {' '.join(str(exc).split())}") from None
    return meta, arrays


#: Parameters that change only how a trained model scores, not its training: a training
#: checkpoint stays valid when they change.
SCORING_PARAMS = ("score_reduce", "score_window_s")

#: Parameters that choose where and how a model runs, not what it computes (up to float
#: rounding): a checkpoint continues on another device or compiled, and a benchmark resumes with
#: another ``--device`` / ``--compile``.
RUNTIME_PARAMS = ("device", "compile_mode")

#: How per-step scores become a cycle's score (``score_reduce``): ``"mean"`` over the cycle's real
#: steps (length-free where every part of a cycle scores alike), their ``"sum"`` (grows or
#: shrinks with the length wherever the per-step score is not centred at 0), or
#: ``"window_max"``: the largest mean over a window of consecutive real steps (the least normal
#: stretch of the cycle; length-free also where rest and motion score differently, as the flow's
#: NLL does, because more rest adds windows that are not the worst).
SCORE_REDUCTIONS = ("mean", "sum", "window_max")


def reduce_steps(steps: np.ndarray, mask: np.ndarray, how: str, window: int = 1) -> np.ndarray:
    """(N,) cycle scores from per-step scores ``steps`` (N, T') that are 0 on padding.

    ``mask`` (N, T) marks the real steps of the scored episodes (cut or padded to T' as the
    detector did); ``how`` is ``"sum"``, ``"mean"`` (over the real steps; a cycle without real
    steps gets 0) or ``"window_max"`` (the largest mean over ``window`` consecutive steps that
    are all real; a cycle shorter than ``window`` gets its mean).
    """
    total = steps.sum(axis=1)
    if how == "sum":
        return total
    t = steps.shape[1]
    m = np.zeros(steps.shape, dtype=bool)
    m[:, : min(t, mask.shape[1])] = mask[:, :t]
    count = m.sum(axis=1)
    mean = total / np.maximum(count, 1)
    if how == "mean":
        return mean
    w = int(window)
    if w < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if w >= t:
        return mean
    c = np.concatenate([np.zeros((len(steps), 1)), np.cumsum(steps, axis=1)], axis=1)
    cm = np.concatenate([np.zeros((len(steps), 1)), np.cumsum(m, axis=1)], axis=1)
    full = (cm[:, w:] - cm[:, :-w]) == w
    win = np.where(full, (c[:, w:] - c[:, :-w]) / w, -np.inf).max(axis=1)
    return np.where(np.isfinite(win), win, mean)


def fit_length(episodes: Episodes, n_steps: int) -> Episodes:
    """Pad (zeros, mask False) or truncate ``episodes`` in time to ``n_steps``."""
    from dataclasses import replace

    t = episodes.n_steps
    if t == n_steps:
        return episodes
    if t > n_steps:
        return replace(episodes, x=np.ascontiguousarray(episodes.x[:, :n_steps]), mask=np.ascontiguousarray(episodes.mask[:, :n_steps]))
    n, _, s = episodes.x.shape
    x = np.zeros((n, n_steps, s), dtype=np.float32)
    mask = np.zeros((n, n_steps), dtype=bool)
    x[:, :t] = episodes.x
    mask[:, :t] = episodes.mask
    return replace(episodes, x=x, mask=mask)


def _few(names: list[str], n: int = 4) -> str:
    head = ", ".join(names[:n])
    return head + (f" and {len(names) - n} more" if len(names) > n else "")
