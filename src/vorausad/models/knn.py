"""1-NN: the L1 distance of a cycle to its nearest training cycle (Amer & Goldstein 2012).

Paper setting (voraus-AD, section "1-NN"): the anomaly score of a test cycle is the
:math:`\\ell_1` distance to its nearest neighbour among the normal training cycles (L1 worked
better than L2 there), computed on the standardised signals at 100 Hz, all cycles padded to
one length. There is no hyperparameter; the cost grows with the size of the training set.

How cycles with different lengths compare (``steps``):

* ``"union"`` (default, the paper's behaviour): the L1 distance between the two zero-padded
  cycles, i.e. over every step where *either* cycle is real; where only one of them is real
  it is compared with 0 (the training mean after standardisation). A length mismatch thus
  counts as a difference. Padding beyond both cycles adds nothing, so extra padding never
  changes a score.
* ``"test"``: only over the steps where the *test* cycle is real; the neighbour's values
  past the end of the test cycle are ignored.
* ``"common"``: only over the steps where *both* cycles are real.

``score_reduce``: ``"sum"`` (default, the paper's) takes the distance as it is, so a length
mismatch adds to it and longer cycles tend to lie farther from their neighbours; ``"mean"``
divides each pair's distance by the number of steps it compares and takes the neighbour with
the smallest mean distance (with ``steps="common"``: over the steps both cycles have);
``"window_max"`` keeps the paper's neighbour (smallest summed distance) and scores the worst
``score_window_s`` seconds of the per-step distance to it. On a simulated development set
(``benchmarks/length_bias.py``) the summed distance's correlation with the length is small
(+0.12), the common-steps mean's is -0.25 (longer cycles hold more rest, which is easy to match)
and the window maximum's is listed there too.

``score_timesteps`` is the per-step L1 distance (summed over signals) to that nearest
neighbour on the test cycle's real steps (0 on its padding). With ``steps="test"`` it sums to
``score``; with ``"union"`` the score also holds the neighbour's steps past the test cycle's end.

Computation: exact (no approximate search), with ``torch.cdist(p=1)`` over test chunks of
``chunk_size`` cycles against training chunks of ``train_chunk_size`` cycles, so memory is
bounded by one (chunk × train chunk) distance block plus the data; no N×M×T×S tensor is ever
formed. The ``"test"`` variant uses ``d_test(a, b) = d_union(a, b) - Σ_{t: a padded} |x_b[t]|₁``
(exact because padding is 0). The training cycles are stored in the model file (float32).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch

from vorausad.data.episodes import Episodes
from vorausad.models._torch import as_tensors
from vorausad.models.base import SCORE_REDUCTIONS, Detector, reduce_steps
from vorausad.models.params import Choice, Float, Int, Preset, Spec

_STEPS = ("union", "test", "common")


class NearestNeighborDetector(Detector):
    """Exact 1-nearest-neighbour L1 distance to the normal training cycles.

    Args:
        steps: which steps two cycles are compared on: ``"union"`` (either is real; the
            paper's zero-padded comparison), ``"test"`` (the test cycle's real steps) or
            ``"common"`` (both are real).
        chunk_size: test cycles per distance block (memory / speed trade-off only).
        train_chunk_size: training cycles per distance block.
        score_reduce: "sum" (default, the paper's distance), "mean" (the distance per
            compared step) or "window_max" (the worst window of the per-step distance to the
            paper's neighbour; see the module docstring).
        score_window_s: the window of ``"window_max"`` in seconds (2.0).

    Learned state: ``x_train_`` (M, T, S) float32 with 0 on padding, ``mask_train_`` (M, T).
    """

    name: ClassVar[str] = "1nn"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = True
    presets: ClassVar[dict[str, Preset]] = {
        "quick": Preset(note="1-NN has nothing to make smaller: the paper's setting"),
        "paper": Preset(note="the paper's setting (the constructor defaults)"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "steps": Choice(_STEPS), "chunk_size": Int(low=1), "train_chunk_size": Int(low=1),
        "score_reduce": Choice(SCORE_REDUCTIONS), "score_window_s": Float(gt=0),
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    steps: str
    chunk_size: int
    train_chunk_size: int
    score_reduce: str
    score_window_s: float

    def __init__(
        self, *, steps: str = "union", chunk_size: int = 64, train_chunk_size: int = 1024, score_reduce: str = "sum", score_window_s: float = 2.0
    ) -> None:
        self._init_params(locals())

    # -- fit / score ----------------------------------------------------------------------------
    def fit(self, train: Episodes) -> NearestNeighborDetector:
        """Store the training cycles (x zeroed on padding)."""
        self._remember_data(train)
        x = np.array(train.x, dtype=np.float32, copy=True)
        x[~train.mask] = 0.0
        self.x_train_ = x
        self.mask_train_ = np.array(train.mask, dtype=bool, copy=True)
        return self

    def _prepare(self, episodes: Episodes) -> tuple[torch.Tensor, torch.Tensor]:
        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        x, mask = as_tensors(episodes)
        x = x * mask.unsqueeze(-1)  # padding is 0 by contract; enforce it
        return x, mask

    def neighbors(self, episodes: Episodes) -> tuple[np.ndarray, np.ndarray]:
        """(index of the nearest training cycle (N,) int64, its L1 distance (N,) float64)."""
        x, mask = self._prepare(episodes)
        return self._neighbors(x, mask)

    def _neighbors(self, x: torch.Tensor, mask: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        n = x.shape[0]
        xt = torch.from_numpy(self.x_train_)
        m_train = xt.shape[0]
        flat_train = xt.reshape(m_train, -1)
        # per training cycle and step: sum_s |x_b[t, s]|, for the "test" correction
        abs_steps = xt.abs().sum(-1, dtype=torch.float64) if self.steps != "union" else None
        per_step = self.score_reduce == "mean"  # window_max: the paper's neighbour, scored below
        m_train_f = torch.from_numpy(self.mask_train_).to(torch.float64)
        q_abs = x.abs().sum(-1, dtype=torch.float64) if self.steps == "common" else None
        best_d = torch.full((n,), float("inf"), dtype=torch.float64)
        best_i = torch.zeros(n, dtype=torch.int64)
        cs, tcs = int(self.chunk_size), int(self.train_chunk_size)
        with torch.no_grad():
            for a in range(0, n, cs):
                q = x[a : a + cs].reshape(min(cs, n - a), -1)
                for b in range(0, m_train, tcs):
                    d = torch.cdist(q, flat_train[b : b + tcs], p=1.0).to(torch.float64)
                    mq = mask[a : a + cs].to(torch.float64)
                    mt = m_train_f[b : b + tcs]
                    if abs_steps is not None:  # drop the training cycle's steps where the test cycle is padded
                        d = d - (1.0 - mq) @ abs_steps[b : b + tcs].T
                    if q_abs is not None:  # "common": and the test cycle's steps where the training one is
                        d = d - q_abs[a : a + cs] @ (1.0 - mt).T
                    if per_step:  # divide by the number of compared steps of each pair
                        if self.steps == "test":
                            count = mq.sum(1, keepdim=True).expand(-1, d.shape[1])
                        elif self.steps == "common":
                            count = mq @ mt.T
                        else:
                            count = mq.sum(1, keepdim=True) + mt.sum(1)[None, :] - mq @ mt.T
                        d = d / count.clamp_min(1.0)
                    dmin, imin = d.min(dim=1)
                    better = dmin < best_d[a : a + cs]
                    best_d[a : a + cs] = torch.where(better, dmin, best_d[a : a + cs])
                    best_i[a : a + cs] = torch.where(better, imin + b, best_i[a : a + cs])
        return best_i.numpy(), best_d.clamp_min(0.0).numpy()

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) L1 distance to the nearest training cycle (``score_reduce``: summed, per compared
        step, or its worst window)."""
        if self.score_reduce == "window_max":
            steps = self.score_timesteps(episodes)
            return reduce_steps(steps, episodes.mask, "window_max", self.score_window_steps())
        return self.neighbors(episodes)[1]

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) per-step L1 distance to the nearest training cycle; 0 on padding."""
        x, mask = self._prepare(episodes)
        idx, _ = self._neighbors(x, mask)
        nn = torch.from_numpy(self.x_train_[idx])
        per_step = (x - nn).abs().sum(-1, dtype=torch.float64) * mask
        return per_step.numpy()

    # -- persistence ----------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        return {"x_train": self.x_train_, "mask_train": self.mask_train_.astype(np.uint8)}, {}

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        x = np.ascontiguousarray(arrays["x_train"], dtype=np.float32)
        mask = np.ascontiguousarray(arrays["mask_train"]).astype(bool)
        if x.ndim != 3 or mask.shape != x.shape[:2]:
            raise ValueError(f"x_train {x.shape} and mask_train {mask.shape} do not fit")
        if x.shape[1] != self.n_steps_ or x.shape[2] != len(self.signal_names_):
            raise ValueError(f"x_train has shape {x.shape}, expected (M, {self.n_steps_}, {len(self.signal_names_)})")
        self.x_train_ = x
        self.mask_train_ = mask
