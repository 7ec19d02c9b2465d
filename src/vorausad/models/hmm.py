"""HMM baseline: Azzalini et al. (AAMAS 2020), online variant, on ``hmmlearn``.

Fit: a Gaussian HMM (``hmmlearn.hmm.GaussianHMM``, diagonal covariance by default) on the
normal training cycles, each cycle one sequence of its real steps (S-dimensional
observations). The number of states is either given or chosen by the lowest BIC over
``bic_range`` (the voraus-AD paper ran k = 1..12 with spherical / diagonal covariances and
found k = 7, diagonal).

Score (online): the state of each step is decoded online, as the argmax of the *filtered*
posterior ``p(state_t | x_1..t)`` (forward recursion; no future observation is used). A
sliding window of ``window`` steps moves over the cycle with ``stride``; the last window ends
at the cycle's last real step, a cycle shorter than ``window`` is one window. In each window,
for each decoded state ``k`` with ``n_k`` steps, a diagonal Gaussian is fitted to those
steps' observations (mean; variance shrunk towards the state's emission variance:
``v = (sum (x - m)^2 + shrinkage * var_k) / (n_k + shrinkage)``, floored at ``min_covar``) and
compared with the state's emission Gaussian by the Hellinger distance ``H_k``.

Calibration (fit): ``calibration_cycles`` training normals *not* used for the HMM fit (seeded;
the fit cycles themselves when the training set has no others) are scored window by window;
their distances give every (state, signal) a normal mean ``mu`` and std ``sd`` (weighted by
the steps spent in the state; a state seen in fewer than ``window`` steps takes the statistics
pooled over states). A distance is then read as ``z = (H - mu) / sd``: "how unusual is this
window for this state and this signal". ``calibration_cycles=0`` keeps raw distances.

Exact aggregation:

* per state: ``signal_reduce`` (default "max") of ``z`` over signals;
* window score = count-weighted mean over the states decoded in the window,
  ``sum_k (n_k / n) z_k`` (n = window length);
* ``score`` (per cycle) = ``window_reduce`` (default "mean") of the window scores;
* ``score_timesteps`` = for each real step the maximum score of the windows that contain it
  (0 on padding).

Why these defaults (chosen on a development set, never on a benchmark's test split): raw
per-signal distances averaged over 130 signals and maximised over windows (this module's
first version; ``calibration_cycles=0, signal_reduce="mean", window_reduce="max"``) gave
69.9 % on the full-scale simulated benchmark against the paper's 87.4 %. Normal windows of
some states are far from their emission Gaussian at every cycle (a state spans a whole motion
segment), and the per-cycle maximum then mostly measures those segments. On a separate
simulated development set (simulator seed 1, scale 0.2: 190 training and 237 test cycles; the
benchmark uses seed 0), k = 7, ``python benchmarks/hmm_aggregation.py`` gives mean AUROC
(signal_reduce / window_reduce): raw distances mean/max 67.7, mean/mean 71.2, max/max 78.0,
max/mean 76.5; calibrated mean/max 71.6, mean/mean 85.0, max/max 92.1, max/mean 93.5. The
last one is the default.

Hellinger distance (``hellinger``): ``"per_signal"`` (default) gives a 1-D Hellinger distance
per signal (combined by ``signal_reduce``); ``"joint"`` is the distance of the S-dimensional diagonal Gaussians,
``sqrt(1 - prod_d BC_d)``. Both are the paper's distance; they differ in how signals combine.
With 130 signals and HMM states that span long segments of a motion, the joint product of
Bhattacharyya coefficients underflows: the joint distance is 1.0 to float64 precision for
normal windows as well, and all cycles tie. Hence per-signal distances as the default.

Fit cost: hmmlearn's EM over 948 cycles × 1100 steps × 130 signals for each of 12 values of k
takes long on a 2-core CPU, so the fit uses at most ``max_fit_cycles`` training cycles (a
seeded random subset; default 100 ≈ 110 000 observations, against about 1 800 emission
parameters for k = 7) at the full sample rate (keeping the time scale of the transition
matrix; steps are never decimated). Fit and score run with one BLAS thread (on this shared
2-core CPU one thread was 3× faster than two for the fit, 9× for scoring). ``n_iter`` EM
iterations (default 20). Means start from one seeded k-means run on at most 20 000 of the fit
observations (hmmlearn's own initialisation runs k-means 10 times on all of them, which
dominated the fit time); start, transition and covariance initialisation are hmmlearn's.
Everything is seeded by ``seed``. BIC = ``-2 log L + p log n`` with ``p`` the free
parameters (start, transitions, means, variances) and ``n`` the number of fit observations.

Cost on this CPU (1 thread, 1100 steps × 130 signals, ``benchmarks/bench_ganf_hmm.py``):
scoring about 18 ms per cycle with k = 7 (about 20 ms with k = 12), mostly the online
forward filter; the quick fit (k = 7, 30 cycles, 10 EM iterations) about 5 s; 5 EM
iterations on 95 cycles (k = 7) took 12 s, so the paper preset's BIC search (12 fits on 100
cycles, up to 20 iterations each) is estimated at roughly 6-10 minutes (extrapolated).

Window defaults: ``window = 100`` steps (1 s at 100 Hz), ``stride = 20`` (the score is updated
every 0.2 s while a cycle runs); Azzalini et al. use a sliding window of recent observations,
its length is not reported in the voraus-AD paper, so these are our choice.
"""

from __future__ import annotations

import logging
from typing import Any, ClassVar

import numpy as np

from vorausad.data.episodes import Episodes
from vorausad.errors import ConfigError, DataError, TrainingError
from vorausad.models.base import Detector
from vorausad.models.params import SEED, AnyOf, Choice, Float, Int, IntTuple, Preset, Spec

_COVARIANCE_TYPES = ("diag", "spherical")
_HELLINGER = ("per_signal", "joint")
_REDUCE = ("max", "mean")
_STD_FLOOR = 1e-3  # distances lie in [0, 1]: keeps a constant (state, signal) from dividing by 0


def _log_bhattacharyya(mean1: np.ndarray, var1: np.ndarray, mean2: np.ndarray, var2: np.ndarray) -> np.ndarray:
    """Per-signal ``log BC_d`` of two diagonal Gaussians (arrays broadcast)."""
    v_sum = var1 + var2
    return 0.5 * (np.log(2.0) + 0.5 * (np.log(var1) + np.log(var2)) - np.log(v_sum)) - (mean1 - mean2) ** 2 / (4.0 * v_sum)


def hellinger_diag(
    mean1: np.ndarray, var1: np.ndarray, mean2: np.ndarray, var2: np.ndarray, *, per_signal: bool = True
) -> np.ndarray:
    """Hellinger distance between diagonal Gaussians (arrays broadcast; last axis = signals).

    ``per_signal=True``: the mean over the last axis of the 1-D distances
    ``sqrt(1 - BC_d)`` with ``BC_d = sqrt(2 s1 s2 / (s1^2 + s2^2)) exp(-(m1 - m2)^2 / (4 (s1^2 + s2^2)))``;
    ``per_signal=False``: the joint distance ``sqrt(1 - prod_d BC_d)``. Returns shape ``(...)``.
    """
    if per_signal:
        return hellinger_distances(mean1, var1, mean2, var2).mean(axis=-1)
    return np.sqrt(np.clip(-np.expm1(_log_bhattacharyya(mean1, var1, mean2, var2).sum(axis=-1)), 0.0, 1.0))


def hellinger_distances(mean1: np.ndarray, var1: np.ndarray, mean2: np.ndarray, var2: np.ndarray) -> np.ndarray:
    """1-D Hellinger distances per signal between diagonal Gaussians: shape of the broadcast inputs."""
    return np.sqrt(np.clip(-np.expm1(_log_bhattacharyya(mean1, var1, mean2, var2)), 0.0, 1.0))


def n_hmm_parameters(n_states: int, n_features: int, covariance_type: str) -> int:
    """Free parameters of a Gaussian HMM (start, transitions, means, covariances), for BIC."""
    cov = n_states * n_features if covariance_type == "diag" else n_states
    return (n_states - 1) + n_states * (n_states - 1) + n_states * n_features + cov


class HMMDetector(Detector):
    """Gaussian HMM with the online Hellinger-distance score of Azzalini et al.

    Args:
        n_states: number of hidden states, or ``"bic"`` to choose it by BIC over ``bic_range``.
        bic_range: (lowest, highest) number of states tried when ``n_states="bic"``.
        covariance_type: ``"diag"`` (paper) or ``"spherical"`` emission covariance.
        n_iter: EM iterations per fit.
        tol: EM convergence threshold on the log-likelihood gain.
        min_covar: floor on emission and window variances.
        window: window length in steps.
        stride: step between window starts.
        shrinkage: pseudo-count pulling a window's variance towards the emission variance.
        hellinger: ``"per_signal"`` (mean of 1-D distances) or ``"joint"`` (S-dimensional).
        max_fit_cycles: at most this many training cycles (seeded subset) for the fit (None = all).
        calibration_cycles: at most this many other training cycles whose window distances
            give each (state, signal) its normal mean and std; 0 = raw distances.
        signal_reduce: "max" or "mean" over signals of the (standardised) distances.
        window_reduce: "mean" or "max" over a cycle's window scores (the cycle score).
        seed: seeds the subsets and hmmlearn's ``random_state``.

    Learned state: ``n_states_``, ``startprob_`` (k,), ``transmat_`` (k, k), ``means_`` (k, S),
    ``variances_`` (k, S), ``hmm_`` (the rebuilt ``GaussianHMM``), ``bic_`` ({k: BIC}),
    ``dist_mean_`` / ``dist_std_`` (k, S) (or (k, 1) for the joint distance) normal distance
    statistics from the calibration cycles (0 / 1 without calibration).
    """

    name: ClassVar[str] = "hmm"
    has_timestep_scores: ClassVar[bool] = True
    deterministic: ClassVar[bool] = False
    presets: ClassVar[dict[str, Preset]] = {
        # the paper's BIC search is 12 fits; quick uses the paper's k = 7 and a small fit set
        "quick": Preset({"n_states": 7, "max_fit_cycles": 30, "n_iter": 10}, note="laptop / CI setting"),
        "paper": Preset(note="the paper's setting (the constructor defaults)"),
    }
    hyperparameters: ClassVar[dict[str, Spec]] = {
        "n_states": AnyOf((Int(low=1), Choice(("bic",)))), "bic_range": IntTuple(low=1, length=2),
        "covariance_type": Choice(_COVARIANCE_TYPES), "n_iter": Int(low=1), "tol": Float(gt=0),
        "min_covar": Float(gt=0), "window": Int(low=1), "stride": Int(low=1), "shrinkage": Float(ge=0),
        "hellinger": Choice(_HELLINGER), "max_fit_cycles": Int(low=1, optional=True),
        "calibration_cycles": Int(low=0), "signal_reduce": Choice(_REDUCE), "window_reduce": Choice(_REDUCE),
        "seed": SEED,
    }

    # hyperparameters (set and checked by ``_init_params`` from the table above)
    n_states: int | str
    bic_range: tuple[int, int]
    covariance_type: str
    n_iter: int
    tol: float
    min_covar: float
    window: int
    stride: int
    shrinkage: float
    hellinger: str
    max_fit_cycles: int | None
    calibration_cycles: int
    signal_reduce: str
    window_reduce: str
    seed: int

    def __init__(
        self,
        *,
        n_states: int | str = "bic",
        bic_range: tuple[int, int] | list[int] = (1, 12),
        covariance_type: str = "diag",
        n_iter: int = 20,
        tol: float = 1e-2,
        min_covar: float = 1e-3,
        window: int = 100,
        stride: int = 20,
        shrinkage: float = 1.0,
        hellinger: str = "per_signal",
        max_fit_cycles: int | None = 100,
        calibration_cycles: int = 50,
        signal_reduce: str = "max",
        window_reduce: str = "mean",
        seed: int = 0,
    ) -> None:
        self._init_params(locals())
        self._check_params()

    def _check_params(self) -> None:
        """What the specs cannot say alone: the BIC range is ordered."""
        if not self.bic_range[0] <= self.bic_range[1]:
            raise ConfigError(f"hmm: bic_range must be (lo, hi) with 1 <= lo <= hi, got {self.bic_range}")

    # -- fit ------------------------------------------------------------------------------------
    def _new_hmm(self, k: int, means_init: np.ndarray | None = None) -> Any:
        from hmmlearn.hmm import GaussianHMM

        model = GaussianHMM(
            n_components=int(k),
            covariance_type=self.covariance_type,
            min_covar=float(self.min_covar),
            n_iter=int(self.n_iter),
            tol=float(self.tol),
            random_state=int(self.seed),
            init_params="stc" if means_init is not None else "stmc",
        )
        if means_init is not None:
            model.means_ = means_init
        return model

    def _init_means(self, obs: np.ndarray, k: int) -> np.ndarray:
        """(k, S) k-means centres (one seeded run on at most 20 000 observations)."""
        from sklearn.cluster import KMeans

        rng = np.random.default_rng(int(self.seed) + k)
        sub = obs if len(obs) <= 20_000 else obs[np.sort(rng.choice(len(obs), size=20_000, replace=False))]
        return KMeans(n_clusters=k, n_init=1, random_state=int(self.seed)).fit(sub).cluster_centers_.astype(np.float64)

    def fit(self, train: Episodes) -> HMMDetector:
        """Fit the HMM (choosing the number of states by BIC where asked) on normal cycles."""
        self._check_params()
        self._remember_data(train)
        rng = np.random.default_rng(int(self.seed))
        idx = np.arange(len(train))
        if self.max_fit_cycles is not None and len(idx) > int(self.max_fit_cycles):
            idx = np.sort(rng.choice(idx, size=int(self.max_fit_cycles), replace=False))
        rest = np.setdiff1d(np.arange(len(train)), idx)
        n_cal = int(self.calibration_cycles)
        cal_idx = rest if len(rest) <= n_cal else np.sort(rng.choice(rest, size=n_cal, replace=False))
        if n_cal and not len(cal_idx):  # every training cycle went into the fit: calibrate on those
            cal_idx = idx[:n_cal]
        seqs = [train.x[i][train.mask[i]].astype(np.float64) for i in idx]
        seqs = [q for q in seqs if len(q)]
        if not seqs:
            raise DataError("hmm: the training cycles have no real time steps")
        obs = np.concatenate(seqs)
        lengths = [len(q) for q in seqs]
        candidates = range(self.bic_range[0], self.bic_range[1] + 1) if self.n_states == "bic" else [int(self.n_states)]
        self.bic_: dict[int, float] = {}
        best, best_bic = None, np.inf
        hmm_log = logging.getLogger("hmmlearn")
        level = hmm_log.level
        hmm_log.setLevel(logging.ERROR)  # hmmlearn warns on every tiny non-monotone EM step
        from threadpoolctl import threadpool_limits

        limits = threadpool_limits(limits=1, user_api="blas")  # 3x faster than 2 threads on this loaded CPU
        try:
            for k in candidates:
                if k > len(obs):
                    break
                model = self._new_hmm(k, self._init_means(obs, k))
                try:
                    model.fit(obs, lengths)
                    log_l = float(model.score(obs, lengths))
                except ValueError as exc:  # EM degenerates (NaN start / transition probabilities) on too little data
                    raise TrainingError(f"hmm: the fit with {k} states failed on {len(obs)} training observations "
                                        f"({' '.join(str(exc).split())})") from None
                bic = -2.0 * log_l + n_hmm_parameters(k, obs.shape[1], self.covariance_type) * np.log(len(obs))
                if not np.isfinite(bic):
                    raise TrainingError(f"hmm: the fit with {k} states gave a non-finite log-likelihood")
                self.bic_[k] = float(bic)
                if bic < best_bic:
                    best, best_bic = model, bic
        finally:
            hmm_log.setLevel(level)
            limits.restore_original_limits()
        if best is None:
            raise DataError(f"hmm: {len(obs)} training observations are too few for {candidates[0]} states")
        variances = np.stack([np.diag(c) for c in best.covars_])
        self._set_params(best.startprob_, best.transmat_, best.means_, variances)
        self._calibrate(train, cal_idx)
        return self

    def _distance_width(self) -> int:
        """Distances per state: one per signal, or one for the joint distance."""
        return 1 if self.hellinger == "joint" else len(self.signal_names_)

    def _calibrate(self, train: Episodes, idx: np.ndarray) -> None:
        """Normal mean / std of each (state, signal) distance over the windows of cycles ``idx``.

        Windows are weighted by the steps they spend in the state. A state seen in fewer than
        ``window`` steps of the calibration windows takes the statistics pooled over all states.
        """
        width = self._distance_width()
        self.dist_mean_ = np.zeros((self.n_states_, width))
        self.dist_std_ = np.ones((self.n_states_, width))
        if not len(idx):
            return
        w_sum = np.zeros((self.n_states_, 1))
        s1 = np.zeros((self.n_states_, width))
        s2 = np.zeros_like(s1)
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            for i in idx:
                _, _, n, dist = self._window_distances(train.x[i][train.mask[i]].astype(np.float64))
                w_sum[:, 0] += n.sum(axis=0)
                s1 += np.einsum("wk,wks->ks", n, dist)
                s2 += np.einsum("wk,wks->ks", n, dist**2)
        pooled_mean = s1.sum(axis=0) / max(float(w_sum.sum()), 1.0)
        pooled_var = s2.sum(axis=0) / max(float(w_sum.sum()), 1.0) - pooled_mean**2
        mean = s1 / np.maximum(w_sum, 1.0)
        var = s2 / np.maximum(w_sum, 1.0) - mean**2
        rare = w_sum[:, 0] < int(self.window)
        mean[rare], var[rare] = pooled_mean, pooled_var
        self.dist_mean_ = mean
        self.dist_std_ = np.sqrt(np.maximum(var, 0.0)) + _STD_FLOOR

    def _set_params(self, startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray, variances: np.ndarray) -> None:
        """Store the learned arrays and rebuild the hmmlearn model from them."""
        self.startprob_ = np.asarray(startprob, dtype=np.float64)
        self.transmat_ = np.asarray(transmat, dtype=np.float64)
        self.means_ = np.asarray(means, dtype=np.float64)
        self.variances_ = np.asarray(variances, dtype=np.float64)
        self.n_states_ = int(len(self.startprob_))
        model = self._new_hmm(self.n_states_)
        model.n_features = self.means_.shape[1]
        model.startprob_ = self.startprob_
        model.transmat_ = self.transmat_
        model.means_ = self.means_
        model.covars_ = self.variances_ if self.covariance_type == "diag" else self.variances_[:, 0]
        self.hmm_ = model

    # -- score ----------------------------------------------------------------------------------
    def _frame_log_likelihood(self, obs: np.ndarray) -> np.ndarray:
        """obs: (L, S) -> (L, k) emission log-densities."""
        var = self.variances_
        const = -0.5 * (np.log(2 * np.pi * var).sum(axis=1))  # (k,)
        prec = 1.0 / var
        quad = (obs**2) @ prec.T - 2.0 * obs @ (self.means_ * prec).T + ((self.means_**2) * prec).sum(axis=1)
        return const[None, :] - 0.5 * quad

    def decode_online(self, obs: np.ndarray) -> np.ndarray:
        """obs: (L, S) -> (L,) argmax of the filtered state posterior ``p(s_t | x_1..t)``."""
        ll = self._frame_log_likelihood(obs)
        ll = np.exp(ll - ll.max(axis=1, keepdims=True))  # each row's best state has 1
        trans = self.transmat_
        post = np.empty_like(ll)
        alpha = self.startprob_ * ll[0]
        for t in range(len(obs)):
            if t:
                alpha = (alpha @ trans) * ll[t]
            total = float(alpha.sum())
            if not total > 1e-280:  # the filter lost every state (underflow): restart from the emissions
                alpha = ll[t].copy()
                total = float(alpha.sum())
            alpha /= total
            post[t] = alpha
        return post.argmax(axis=1)

    def _windows(self, length: int) -> np.ndarray:
        w, st = int(self.window), int(self.stride)
        if length <= w:
            return np.array([0])
        starts = list(range(0, length - w + 1, st))
        if starts[-1] != length - w:
            starts.append(length - w)
        return np.array(starts)

    def _window_distances(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """obs: (L, S) real steps of one cycle -> window starts (W,), stops (W,), steps per
        decoded state n: (W, k) and Hellinger distances (W, k, S) per signal ((W, k, 1) joint)."""
        n_len, _ = obs.shape
        k = self.n_states_
        states = self.decode_online(obs)
        starts = self._windows(n_len)
        stops = np.minimum(starts + int(self.window), n_len)
        steps = np.arange(n_len)
        cover = ((steps[None, :] >= starts[:, None]) & (steps[None, :] < stops[:, None])).astype(np.float64)  # (W, L)
        n = np.zeros((len(starts), k))
        s1 = np.zeros((len(starts), k, obs.shape[1]))
        s2 = np.zeros_like(s1)
        for state in np.unique(states):
            sel = states == state
            part = cover[:, sel]
            n[:, state] = part.sum(axis=1)
            s1[:, state] = part @ obs[sel]
            s2[:, state] = part @ (obs[sel] ** 2)
        n_safe = np.maximum(n, 1.0)[..., None]
        m = s1 / n_safe
        ss = np.maximum(s2 - s1 * m, 0.0)  # sum of squared deviations
        kappa = float(self.shrinkage)
        v = (ss + kappa * self.variances_[None]) / (n[..., None] + kappa) if kappa > 0 else ss / n_safe
        v = np.maximum(v, float(self.min_covar))
        if self.hellinger == "joint":
            dist = hellinger_diag(self.means_[None], self.variances_[None], m, v, per_signal=False)[..., None]
        else:
            dist = hellinger_distances(self.means_[None], self.variances_[None], m, v)
        return starts, stops, n, dist

    def _window_scores(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """obs: (L, S) -> starts (W,), stops (W,), window scores (W,) (see the module docstring)."""
        starts, stops, n, dist = self._window_distances(obs)
        z = (dist - self.dist_mean_[None]) / self.dist_std_[None]
        per_state = z.max(axis=2) if self.signal_reduce == "max" else z.mean(axis=2)  # (W, k)
        win = (n * per_state).sum(axis=1) / n.sum(axis=1)  # count-weighted mean over visited states
        return starts, stops, win

    def _cycle_scores(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        """obs: (L, S) -> (L,) step scores (max over covering windows) and the cycle score."""
        starts, stops, win = self._window_scores(obs)
        out = np.full(len(obs), -np.inf)
        for a, b, value in zip(starts, stops, win):
            np.maximum(out[a:b], value, out=out[a:b])
        return out, float(win.max() if self.window_reduce == "max" else win.mean())

    def _score_all(self, episodes: Episodes) -> tuple[np.ndarray, np.ndarray]:
        """(N, T) step scores (0 on padding) and (N,) cycle scores.

        Runs with one BLAS thread: the per-cycle products are tiny, and threaded BLAS made
        scoring up to 9× slower on a loaded 2-core machine.
        """
        from threadpoolctl import threadpool_limits

        self.check_compatible(episodes)
        episodes = self._fit_length(episodes)
        steps = np.zeros(episodes.mask.shape, dtype=np.float64)
        cycles = np.zeros(len(episodes), dtype=np.float64)
        with threadpool_limits(limits=1, user_api="blas"):
            for i in range(len(episodes)):
                real = episodes.mask[i]
                if not real.any():
                    raise DataError(f"hmm: cycle {int(episodes.sample_id[i])} has no real time steps")
                steps[i, real], cycles[i] = self._cycle_scores(episodes.x[i][real].astype(np.float64))
        return steps, cycles

    def score_timesteps(self, episodes: Episodes) -> np.ndarray:
        """(N, T) for each real step the highest score of the windows covering it (0 on padding)."""
        return self._score_all(episodes)[0]

    def score(self, episodes: Episodes) -> np.ndarray:
        """(N,) per cycle the mean (``window_reduce="mean"``) or maximum of its window scores."""
        return self._score_all(episodes)[1]

    # -- state ----------------------------------------------------------------------------------
    def _get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = {"startprob": self.startprob_, "transmat": self.transmat_, "means": self.means_, "variances": self.variances_,
                  "dist_mean": self.dist_mean_, "dist_std": self.dist_std_}
        return arrays, {"n_states": self.n_states_, "bic": {str(k): v for k, v in self.bic_.items()}}

    def _set_state(self, arrays: dict[str, np.ndarray], extra: dict[str, Any]) -> None:
        self._set_params(arrays["startprob"], arrays["transmat"], arrays["means"], arrays["variances"])
        if self.means_.shape != (self.n_states_, len(self.signal_names_)):
            raise ValueError(f"means have shape {self.means_.shape}, expected ({self.n_states_}, {len(self.signal_names_)})")
        self.bic_ = {int(k): float(v) for k, v in extra.get("bic", {}).items()}
        self.dist_mean_ = np.asarray(arrays["dist_mean"], dtype=np.float64)
        self.dist_std_ = np.asarray(arrays["dist_std"], dtype=np.float64)
        width = self._distance_width()
        if self.dist_mean_.shape != (self.n_states_, width) or self.dist_std_.shape != self.dist_mean_.shape:
            raise ValueError(f"distance statistics have shape {self.dist_mean_.shape}, expected ({self.n_states_}, {width})")
