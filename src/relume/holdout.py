"""Held-out estimates from the samples themselves: the expected error of a capture without ground
truth, and the choice of γ and of the pseudoinverse cutoff that minimise it.

The samples are split into folds. Holding out a fold of sampled pixels, the remaining samples
predict those pixels' rows at the unsampled lights; holding out a fold of sampled lights, they
predict those columns at the unsampled pixels. Both predictions are entries of the block ``B`` of
eq 15, so the pooled relative error of the predictions estimates eq 15's error. It is slightly
pessimistic: each prediction uses one fold fewer samples than the full reconstruction.

One SVD of each fold's ``f(A)`` serves every candidate cutoff, so choosing the cutoff costs little
more than scoring one.

References
----------
Wang et al. 2009, equation 15 (the error estimated) and section 3.3 (the paper's own estimator,
:func:`relume.kernel.estimate_gamma_paper`, which this replaces as the default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernel import GammaEstimate, golden_minimum, inverse_kernel_map, kernel_map, rank_factor, sample_scale
from .linalg import FLOAT64_FLOOR, HOLDOUT_CUTOFFS, Truncation
from .metrics import ratio_error
from .samples import Samples

#: Default folds. Ten folds hold out a tenth of the samples, so predictions use 90 % of them and
#: the estimate's pessimism stays small.
HOLDOUT_FOLDS = 10

#: Unsampled rows used to score held-out columns: a uniform random subset keeps the estimate's
#: cost independent of the image size (the error is a mean over rows; 20000 rows give it to ~1 %).
HOLDOUT_MAX_ROWS = 20000

#: The interval searched by the held-out γ estimator. Beyond it, f⁻¹ = x^{1/γ} turns float32
#: round-off into visible error (γ = 0.01 raises to the 100th power) or flattens the kernel.
AUTO_GAMMA_BOUNDS = (0.01, 10.0)

#: Grid points over log γ before the golden-section refinement, and its tolerance in log γ
#: (0.03: γ to 3 %, finer than the error curve's flat bottom).
AUTO_GAMMA_GRID = 9
AUTO_GAMMA_XTOL = 0.03


@dataclass(frozen=True)
class HoldoutScore:
    """Pooled held-out prediction errors for one (γ, cutoff).

    Attributes
    ----------
    cutoff : float
        The relative pseudoinverse cutoff.
    squared_error, squared_truth : float
        Sums over every predicted entry.
    entries : int
    """

    cutoff: float
    squared_error: float
    squared_truth: float
    entries: int

    @property
    def relative_error(self) -> float:
        return ratio_error(self.squared_error, self.squared_truth)


def _folds(count: int, folds: int, rng: np.random.Generator) -> list[np.ndarray]:
    k = max(2, min(folds, count))
    return [f for f in np.array_split(rng.permutation(count), k) if f.size]


class _Accumulator:
    """Sums of squared error and truth per cutoff over the folds."""

    def __init__(self, cutoffs, gamma, scale):
        self.cutoffs = np.asarray(cutoffs, dtype=np.float64)
        self.gamma, self.scale = gamma, scale
        self.se = np.zeros(len(cutoffs))
        self.st = 0.0
        self.entries = 0

    def add(self, fA: np.ndarray, f_left: np.ndarray, f_right: np.ndarray, truth: np.ndarray) -> None:
        """Score ``f⁻¹(f_left · f(A)⁺_k · f_right)`` against ``truth`` for every cutoff's rank k."""
        U, s, Vt = np.linalg.svd(fA, full_matrices=False)
        if s.size == 0 or s[0] <= 0:
            ks = np.zeros(len(self.cutoffs), int)
        else:
            ks = np.array([np.count_nonzero(s > max(c, FLOAT64_FLOOR) * s[0]) for c in self.cutoffs])
        kmax = int(ks.max()) if ks.size else 0
        P = f_left @ Vt[:kmax].T  # (h, kmax)
        Z = (U[:, :kmax].T @ f_right) / s[:kmax, None] if kmax else np.zeros((0, f_right.shape[1]))
        t = np.asarray(truth, dtype=np.float64)
        self.st += float(np.sum(t**2))
        self.entries += t.size
        done: dict[int, float] = {}
        for i, k in enumerate(ks):
            if k not in done:
                pred = inverse_kernel_map(P[:, :k] @ Z[:k], self.gamma, self.scale)
                done[k] = float(np.sum((pred - t) ** 2))
            self.se[i] += done[k]

    def scores(self) -> list[HoldoutScore]:
        return [HoldoutScore(float(c), float(e), self.st, self.entries) for c, e in zip(self.cutoffs, self.se)]


def holdout_scores(samples: Samples, gamma: float, *, cutoffs=HOLDOUT_CUTOFFS, folds: int = HOLDOUT_FOLDS,
                   seed: int = 0, scale: float | None = None) -> list[HoldoutScore]:
    """Predict held-out sampled rows and columns from the rest, for each relative cutoff.

    Parameters
    ----------
    samples : Samples
    gamma : float
    cutoffs : sequence of float, keyword-only
        Relative pseudoinverse cutoffs to score.
    folds : int, keyword-only
    seed : int, keyword-only
        Seeds the fold split and the subset of rows scored.
    scale : float, keyword-only, optional
        The kernel's normalisation (default: the largest sample).

    Returns
    -------
    list of HoldoutScore, one per cutoff
    """
    rng = np.random.default_rng(seed)
    R = samples.measured_rows()
    scale = sample_scale(samples.columns, R) if scale is None else scale
    Cn = samples.n_channels
    f = lambda x: kernel_map(x, gamma, scale, dtype=np.float64)  # noqa: E731
    acc = _Accumulator(cutoffs, gamma, scale)

    def unsampled_subset(mask: np.ndarray, limit: int) -> np.ndarray:
        idx = np.flatnonzero(mask)
        return np.sort(rng.choice(idx, limit, replace=False)) if idx.size > limit else idx

    if samples.symmetric:
        # Holding out a point removes both its column and (by symmetry) its row.
        pts = samples.pixels
        c = len(pts)
        HW = samples.m // Cn
        mask = np.ones(HW, bool)
        mask[pts] = False
        targets = unsampled_subset(mask, max(1, HOLDOUT_MAX_ROWS // Cn))
        for held in _folds(c, folds, rng):
            rest = np.setdiff1d(np.arange(c), held)
            for ch in range(Cn):
                C_ch = samples.columns[ch::Cn]  # (HW, c)
                A = C_ch[pts[rest]][:, rest]
                acc.add(f(0.5 * (A + A.T)), f(C_ch[targets][:, rest]), f(C_ch[pts[rest]][:, held]), C_ch[targets][:, held])
        return acc.scores()

    A = samples.columns[samples.row_index]  # (rC, c)
    light_mask = np.ones(samples.n, bool)
    light_mask[samples.lights] = False
    unsampled_lights = np.flatnonzero(light_mask)
    row_mask = np.ones(samples.m, bool)
    row_mask[samples.row_index] = False
    unsampled_rows = unsampled_subset(row_mask, HOLDOUT_MAX_ROWS)
    r, c = len(samples.pixels), len(samples.lights)
    if unsampled_lights.size:  # held-out pixels: their rows at unsampled lights
        fR_unsampled = f(R[:, unsampled_lights])
        fA_all = f(A)
        for held in _folds(r, folds, rng):
            keep = np.setdiff1d(np.arange(r), held)
            keep_rows = (keep[:, None] * Cn + np.arange(Cn)).ravel()
            held_rows = (held[:, None] * Cn + np.arange(Cn)).ravel()
            acc.add(fA_all[keep_rows], fA_all[held_rows], fR_unsampled[keep_rows], R[held_rows][:, unsampled_lights])
    if unsampled_rows.size:  # held-out lights: their columns at unsampled pixels
        C_unsampled = samples.columns[unsampled_rows]
        fC_unsampled = f(C_unsampled)
        fA_all = f(A)
        fR_sampled_lights = f(R[:, samples.lights])
        for held in _folds(c, folds, rng):
            keep = np.setdiff1d(np.arange(c), held)
            acc.add(fA_all[:, keep], fC_unsampled[:, keep], fR_sampled_lights[:, held], C_unsampled[:, held])
    return acc.scores()


def select_truncation(samples: Samples, gamma: float, *, folds: int = HOLDOUT_FOLDS, seed: int = 0) -> HoldoutScore:
    """The relative cutoff (among :data:`~relume.linalg.HOLDOUT_CUTOFFS`) with the least held-out error."""
    scores = holdout_scores(samples, gamma, folds=folds, seed=seed)
    return min(scores, key=lambda s: (s.relative_error, -s.cutoff))


def estimate_gamma_holdout(samples: Samples, *, folds: int = HOLDOUT_FOLDS, bounds: tuple[float, float] = AUTO_GAMMA_BOUNDS,
                           seed: int = 0) -> GammaEstimate:
    """Choose γ and the pseudoinverse cutoff minimising the held-out error (the ``auto`` estimator).

    A coarse grid over ``log γ`` and scipy's golden-section refinement, as for the paper's
    estimator; at each γ the best cutoff is taken. γ = 1 (plain Nyström) is always a candidate.

    Returns
    -------
    GammaEstimate
        ``objective`` is the held-out relative error at ``gamma`` (an estimate of eq 15),
        ``truncation`` the chosen rule, ``rank_factor`` eq 12's ``e_r`` of ``f(A)``.
    """
    scale = sample_scale(samples.columns, samples.measured_rows())
    cache: dict[float, HoldoutScore] = {}

    def best(t: float) -> HoldoutScore:
        if t not in cache:
            scores = holdout_scores(samples, float(np.exp(t)), folds=folds, seed=seed, scale=scale)
            cache[t] = min(scores, key=lambda s: (s.relative_error, -s.cutoff))
        return cache[t]

    t = golden_minimum(lambda t: best(t).relative_error, np.log(bounds[0]), np.log(bounds[1]),
                       grid_points=AUTO_GAMMA_GRID, xtol=AUTO_GAMMA_XTOL)
    if best(0.0).relative_error <= best(t).relative_error:
        t = 0.0
    gamma = float(np.exp(t))
    fA = kernel_map(samples.columns[samples.row_index], gamma, scale, dtype=np.float64)
    chosen = best(t)
    return GammaEstimate(gamma, chosen.relative_error, rank_factor(fA), float("nan"), len(cache), "holdout",
                         truncation=str(Truncation("relative", chosen.cutoff)))
