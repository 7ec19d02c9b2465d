"""PCA reconstruction error (Hornung et al., IROS 2014).

Paper setting (voraus-AD, section "PCA"): a PCA is fitted on the flattened normal training
cycles (T·S features, standardised signals, all cycles zero-padded to one length) and the
anomaly score is the reconstruction error; the authors' tuning found 90 principal components
(81.1 % of the variance on the real data) best. ``n_components`` is either that number (an
``int``) or a variance fraction (a ``float`` in (0, 1), e.g. ``0.811``: the fewest components
whose cumulative explained variance reaches it).

Choices made here:

* Score = sum of squared reconstruction errors over the test cycle's real steps and all
  signals (padding excluded); ``score_timesteps`` = that error per step, summed over signals
  (so it sums to ``score``). The projection itself sees the zero-padded cycle, as in training.
* Fitting: exact eigendecomposition in float64 of the smaller Gram matrix (N×N cycles or
  D×D features, D = T·S), built in feature chunks so memory stays at the float32 data plus
  one chunk. Component signs are fixed (largest-magnitude loading positive) so refits agree.
* An ``int`` larger than the rank of the centred training data (at most N - 1) is clamped to
  that rank with a warning: directions without variance carry no information.
* Components (k, D) float32 and the mean (D,) are stored in the safetensors file.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.errors import DataError
from vorausad.models._torch import masked_step_scores
from vorausad.models.base import SCORE_REDUCTIONS, Detector, reduce_steps
from vorausad.models.params import AnyOf, Choice, Float, Int, Preset, Spec

_FEATURE_CHUNK = 16384


class PCADetector(Detector):
    """Reconstruction error of a PCA fitted on flattened normal cycles.

    Args:
        n_components: number of principal components (``int`` >= 1) or the fraction of the
            training variance to keep (``float`` in (0, 1)).
        batch_size: test cycles projected at a time (memory only).
        score_reduce: "mean" (default) = the per-step score averaged over the cycle's real
            steps (length-free), "sum" = summed over them, "window_max" = the largest mean over
            ``score_window_s`` seconds of consecutive real steps (``models.base.reduce_steps``).
        score_window_s: window of ``"window_max"`` in seconds (2.0; ``round(seconds * hz)`` steps
            at the training rate).

    Learned state: ``mean_`` (T·S,), ``components_`` (k, T·S) orthonormal rows,
    ``explained_variance_`` (k,), ``explained_variance_ratio_`` (k,), ``n_components_``.
    """

    name: ClassVar[str] = "pca"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = True
    #: "quick" keeps the paper's variance fraction so that it also suits small training sets.
    #: model files and runs from before ``score_reduce`` existed were scored by the sum over the steps
    file_defaults: ClassVar[dict[str, Any]] = {"score_reduce": "sum"}
    presets: ClassVar[dict[str, Preset]] = {
        "quick": Preset({"n_components": 0.811}, note="a share of the variance for the small quick data"),
        "paper": Preset(note="the paper's 90 components (the constructor defaults)"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "n_components": AnyOf((Int(low=1, strict=True), Float(gt=0, lt=1))),
        "batch_size": Int(low=1),
        "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    n_components: float
    batch_size: int
    score_reduce: str
    score_window_s: float

    def __init__(self, *, n_components: int | float = 90, batch_size: int = 256, score_reduce: str = "mean", score_window_s: float = 2.0) -> None:
        self._init_params(locals())

    # -- fit ------------------------------------------------------------------------------------
    def fit(self, train: Episodes) -> PCADetector:
        """Fit the principal components of the flattened training cycles."""
        self._remember_data(train)
        n = len(train)
        if n < 2:
            raise DataError(f"pca: needs at least 2 training cycles, got {n}")
        x = np.where(train.mask[..., None], train.x, np.float32(0.0)).astype(np.float32, copy=False).reshape(n, -1)
        d = x.shape[1]
        mean = x.mean(axis=0, dtype=np.float64).astype(np.float32)
        x -= mean
        xc = torch.from_numpy(x)

        if n <= d:  # Gram matrix over cycles: G = Xc Xcᵀ, eigvecs U, components = Uᵀ Xc / σ
            gram = torch.zeros((n, n), dtype=torch.float64)
            for a in range(0, d, _FEATURE_CHUNK):
                blk = xc[:, a : a + _FEATURE_CHUNK].to(torch.float64)
                gram += blk @ blk.T
            evals, evecs = torch.linalg.eigh(gram)
        else:  # covariance over features: C = Xcᵀ Xc, eigvecs are the components
            xd = xc.to(torch.float64)
            evals, evecs = torch.linalg.eigh(xd.T @ xd)
        evals, evecs = evals.flip(0), evecs.flip(1)  # descending
        total = float(evals.clamp_min(0).sum())
        if total <= 0.0:
            raise DataError("pca: the training cycles have no variance")
        rank = int((evals > evals[0] * max(n, d) * 1e-12).sum())
        rank = max(1, min(rank, n - 1))
        ratio = (evals[:rank].clamp_min(0) / total).numpy()
        k = self._choose_k(ratio, rank)

        if n <= d:
            sigma = evals[:k].sqrt()
            comps = torch.zeros((k, d), dtype=torch.float64)
            u = evecs[:, :k]  # (n, k)
            for a in range(0, d, _FEATURE_CHUNK):
                comps[:, a : a + _FEATURE_CHUNK] = (u.T @ xc[:, a : a + _FEATURE_CHUNK].to(torch.float64)) / sigma[:, None]
        else:
            comps = evecs[:, :k].T.contiguous()
        # sign convention: the loading with the largest magnitude is positive
        pivot = comps.abs().argmax(dim=1)
        signs = torch.sign(comps[torch.arange(k), pivot])
        comps = comps * torch.where(signs == 0, 1.0, signs)[:, None]

        self.mean_ = mean
        self.components_ = comps.to(torch.float32).numpy()
        self.explained_variance_ = (evals[:k] / (n - 1)).numpy()
        self.explained_variance_ratio_ = ratio[:k].astype(np.float64)
        self.n_components_ = k
        return self

    def _choose_k(self, ratio: np.ndarray, rank: int) -> int:
        k_req = self.n_components
        if isinstance(k_req, float):
            cum = np.cumsum(ratio)
            return min(rank, int(np.searchsorted(cum, k_req - 1e-12)) + 1)
        k = int(k_req)
        if k > rank:
            warnings.warn(
                f"pca: n_components={k} exceeds the rank {rank} of the training cycles; using {rank}",
                stacklevel=3,
            )
            k = rank
        return k

    # -- score ----------------------------------------------------------------------------------
    def _errors(self, episodes: Episodes) -> np.ndarray:
        """(N, T) squared reconstruction error per step, summed over signals; 0 on padding."""
        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        _, t, s = episodes.x.shape
        mean = torch.from_numpy(self.mean_)
        comps = torch.from_numpy(self.components_)

        def step_error(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
            xc = x.reshape(x.shape[0], -1) - mean
            resid = xc - (xc @ comps.T) @ comps
            return resid.reshape(-1, t, s).to(torch.float64).square().sum(-1) * m

        return masked_step_scores(episodes, int(self.batch_size), step_error)

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) squared reconstruction error per real step (or summed: ``score_reduce``)."""
        return reduce_steps(self._errors(episodes), episodes.mask, str(self.score_reduce), self.score_window_steps())

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) squared reconstruction error per step (summed over signals); 0 on padding."""
        return self._errors(episodes)

    # -- persistence ----------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = {
            "mean": self.mean_,
            "components": self.components_,
            "explained_variance": self.explained_variance_,
            "explained_variance_ratio": self.explained_variance_ratio_,
        }
        return arrays, {"n_components": int(self.n_components_)}

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        d = self.n_steps_ * len(self.signal_names_)
        mean = np.ascontiguousarray(arrays["mean"], dtype=np.float32)
        comps = np.ascontiguousarray(arrays["components"], dtype=np.float32)
        k = int(extra["n_components"])
        if mean.shape != (d,) or comps.shape != (k, d):
            raise ValueError(f"mean {mean.shape} / components {comps.shape} do not fit {k} components of {d} features")
        variance = np.asarray(arrays["explained_variance"], dtype=np.float64)
        ratio = np.asarray(arrays["explained_variance_ratio"], dtype=np.float64)
        if variance.shape != (k,) or ratio.shape != (k,):
            raise ValueError(f"explained_variance {variance.shape} / explained_variance_ratio {ratio.shape} do not fit {k} components")
        self.mean_ = mean
        self.components_ = comps
        self.explained_variance_ = variance
        self.explained_variance_ratio_ = ratio
        self.n_components_ = k
