"""Held-out estimates from the samples themselves: the expected error of a capture without ground
truth, and the choice of γ and of the pseudoinverse cutoff that minimise it.

The samples are split into ``K`` folds of sampled pixels and ``K`` folds of sampled lights, paired.
Holding out pixel fold ``i`` *and* light fold ``i`` leaves a smaller capture of the same shape
(``r' = r - r/K`` pixels, ``c' = c - c/K`` lights, the same aspect ``r/c``). Every measured entry
that this smaller capture did not see is an entry of its block ``B`` (eq 15): the held-out pixels'
rows at every light it did not sample, and the held-out lights' columns at every unsampled pixel.
Predicting them and pooling the squared errors over the folds estimates eq 15's error of a capture
of ``(1 - 1/K)`` the size. Keeping the aspect matters: Nyström's error peaks where ``r = c``
(the pseudoinverse is worst conditioned there), so a hold-out that drops only pixels or only lights
predicts from a better-conditioned ``A`` than the capture has, and is optimistic.

The held-out pixels and lights are the sampled ones, and eq 15 sums over the unsampled ones, so
each held-out pixel (light) is weighted by the share of the image (light plane) it stands for: the
size of its nearest-neighbour cell among the sampled pixels (lights), flattened to its square root
(:func:`cell_weights`). Without it, a draw that happened to sample several lights on the edge of
the light plane, where the transport is extrapolated and hardest to predict, scores them at their
count in the draw instead of their share of the plane, and overstates the error.

The estimate is of a smaller capture, so it is pessimistic. :func:`extrapolated_error` corrects it:
scoring with two fold counts gives the error at two capture sizes, and a power law through them
(errors of sampled reconstructions fall as a power of the sample count) is read at the full size.

One SVD of each fold's ``f(A')`` serves every candidate cutoff, so choosing the cutoff costs little
more than scoring one.

Nothing here reads eq 15's whole ``m x n`` block: the held-out predictions are scored at random
subsets of the unsampled lights and rows (:data:`HOLDOUT_LIGHTS`, :data:`HOLDOUT_ROWS`, drawn by
:func:`draw_units` in proportion to their energy in the samples), whose sizes are set by the
precision they need (:data:`SUBSET_PRECISION`, :func:`subset_size`) and whose standard errors each
score states (:func:`ratio_standard_error`); the blow-up check reconstructs only the pairs whose
norms allow a blow-up (:func:`blow_up_estimate`). ``exact=True`` scores every unsampled entry (the
reference computation, ``m x n`` work).

References
----------
Wang et al. 2009, equation 15 (the error estimated) and section 3.3 (the paper's own estimator,
:func:`relume.core.kernel.estimate_gamma_paper`, which this replaces as the default).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import kernel
from .kernel import GammaEstimate, inverse_kernel_map, kernel_map, power_inplace, rank_factor, sample_scale  # noqa: F401 (holdout.sample_scale: tests)
from .linalg import FLOAT64_FLOOR, HOLDOUT_CUTOFFS, Truncation
from .metrics import ratio_error
from .samples import Samples

#: Default folds. Ten folds hold out a tenth of the samples, so predictions use 90 % of them.
HOLDOUT_FOLDS = 10

#: The second fold count of the extrapolation (:func:`extrapolated_error`): predictions from 80 %
#: of the samples, far enough from 90 % for the ratio of the two errors to stand above the noise of
#: the split, near enough for a power law to hold between them and the full capture.
EXTRAPOLATION_FOLDS = 5

#: Bounds on the power-law exponent ``a`` of ``error ∝ S^-a`` fitted through two fold counts.
#: Errors of sampled reconstructions do not grow with more samples (a >= 0). On the rendered
#: scenes the swept error curves fall with a below 0.5 between 50 and 150 samples (docs/validation.md),
#: so a cap of 1 (a 10 % larger capture at most 10 % less error) leaves a factor 2 of margin while
#: keeping the noise of a small fold's error from being amplified (with a cap of 4, a noisy 5-fold
#: score cut one estimate on the spp-16 general render to 0.52 of its true error). Exactly low-rank
#: data, whose error falls off a cliff once S exceeds the rank, exceed it: there the estimate stays
#: pessimistic.
EXTRAPOLATION_EXPONENT_BOUNDS = (0.0, 1.0)

#: Held-out errors within this fraction of the least count as equal when choosing the cutoff
#: (:func:`best_score`): 2 %, about the spread of the held-out error between fold splits, and the
#: size of the gain that a smaller cutoff shows on held-out samples but loses, on rendered data, to
#: blow-ups at unsampled entries (measured: ``benchmarks/bench_estimators.py``).
CUTOFF_TOLERANCE = 0.02

#: Reconstructed values above this multiple of the largest measured value count as blow-ups
#: (:func:`blow_up_error`). The measured samples hold every pixel at the sampled lights and every
#: light at the sampled pixels, so an unsampled entry twice as bright as all of them is implausible:
#: the whole matrix's maximum is 1.5x the sampled one on general (32x32 lights, S = 60, seed 0),
#: while a kernel with small γ turned a small overshoot in kernel space into a value 14x the sampled
#: maximum there (``benchmarks/bench_estimators.py data/general.npz --diagnose 60:0:0.2896``).
PLAUSIBLE_FACTOR = 2.0

#: Target relative standard error of a held-out error estimated from a random subset of unsampled
#: entries (:func:`subset_size`, :func:`draw_units`): 3 %. The subset's noise is then well under
#: the estimator's own spread against the truth (estimate / true 0.70-1.41 on interreflection,
#: docs/validation.md) and of the order of the noise of the fold split (:data:`CUTOFF_TOLERANCE`).
#: Choices are steadier still: every candidate cutoff and γ is scored on the same entries (the
#: subsets depend on the seed only), so the subset's noise is common to them and mostly cancels.
SUBSET_PRECISION = 0.03

#: Coefficients of variation ``κ`` of the units drawn (:func:`ratio_standard_error`), measured
#: with the draws of :func:`draw_units` (``benchmarks/bench_fit_scale.py precision``, which
#: prints them): lights (rows side) up to 5.7 on the rendered test scene and a synthetic set,
#: rows (columns side) up to 3.4 on the rendered scene (16 on the synthetic set, whose values are
#: a fourth power of Gamma(0.7) draws: there the stated standard error is larger than the target).
#: Rounded up.
UNIT_SPREAD_LIGHTS = 6.0
UNIT_SPREAD_ROWS = 4.0


def subset_size(spread: float, precision: float = SUBSET_PRECISION) -> int:
    """Units to draw for a relative standard error ``precision`` on an error ``e = sqrt(ratio)``.

    A ratio of sums over ``N`` units drawn at random has relative standard error ``κ / sqrt(N)``,
    with ``κ`` the units' coefficient of variation (:func:`ratio_standard_error`), and its square
    root half that. So ``N = (κ / (2 δ))²``.

    Parameters
    ----------
    spread : float
        ``κ`` (:data:`UNIT_SPREAD_LIGHTS`, :data:`UNIT_SPREAD_ROWS`).
    precision : float
        ``δ``, the target relative standard error of ``e``.

    Returns
    -------
    int
    """
    return int(np.ceil((spread / (2.0 * precision)) ** 2))


#: Unsampled lights at which the held-out pixels' rows are scored (rows side): 10000.
HOLDOUT_LIGHTS = subset_size(UNIT_SPREAD_LIGHTS)

#: Unsampled rows at which the held-out lights' columns are scored (columns side): 4445. Also
#: bounds the points scored for symmetric samples (``HOLDOUT_ROWS // C`` of them, drawn uniformly).
HOLDOUT_ROWS = subset_size(UNIT_SPREAD_ROWS)


#: Rows and lights of the grid of unsampled entries whose energy :func:`blow_up_estimate` reads
#: (every drawn row at every drawn light, drawn by :func:`draw_units`): 1024 of each, a million
#: entries, one ``(1024 x c)(c x 1024)`` product. The grid gives only the denominator (the energy of
#: the pairs that cannot blow up, a sum of bounded terms); the excess is summed over every pair that
#: can. Sized by cost: the estimate's standard error is returned with it.
BLOW_UP_ROWS = 1024
BLOW_UP_LIGHTS = 1024

#: Exponent ``λ`` of the flattened cell weights ``w^λ`` (:func:`cell_weights`). The size of a
#: nearest-neighbour cell among r random points is a noisy measure of the share a point stands
#: for (in the plane its spread is about half its mean), so the full weight (λ = 1) trades the
#: bias of unequal sampling for that noise; importance-weighted cross-validation flattens its
#: weights in the same way (Sugiyama, Krauledat and Müller 2007, JMLR 8). Measured
#: (docs/validation.md, docs/ideas.md, ``bench_estimators.py``): on
#: interreflection (32x32 lights, 50:150:25, 2 trials) estimate / true 0.696-1.409 with λ = 1/2
#: against 0.749-1.601 unweighted.
CELL_WEIGHT_POWER = 0.5

#: Points placed in cells (:func:`cell_weights`): all of them up to this many, else a uniform
#: random subset. With 150 samples each cell then gets about 440 points, its size to 5 % (2.5 %
#: after flattening), for a few tens of milliseconds per scoring on a megapixel image.
CELL_WEIGHT_POINTS = 1 << 16

#: The interval searched by the held-out γ estimator. Beyond it, f⁻¹ = x^{1/γ} turns float32
#: round-off into visible error (γ = 0.01 raises to the 100th power) or flattens the kernel.
AUTO_GAMMA_BOUNDS = (0.01, 10.0)

#: Points of the coarse grid over log γ: half a decade apart over the bounds, so γ = 1 is one of
#: them. The held-out error is smooth in log γ, so a coarse grid brackets its minimum and Brent's
#: method (golden-section with parabolic steps) refines it.
AUTO_GAMMA_GRID = 7

#: Tolerance of the refinement in log γ: 0.05 is γ to 5 %, finer than the flat bottom of the
#: error curve (the error changes by well under 1 % across it).
AUTO_GAMMA_XTOL = 0.05

#: Brent iterations after the grid (each one held-out scoring; parabolic steps reach AUTO_GAMMA_XTOL
#: on a smooth curve in a few).
AUTO_GAMMA_STEPS = 4




@dataclass(frozen=True)
class HoldoutScore:
    """Held-out prediction errors for one (γ, cutoff).

    Attributes
    ----------
    cutoff : float
        The relative pseudoinverse cutoff.
    squared_error, squared_truth : tuple of float
        Sums over the predicted entries of each side, weighted by the held-out pixel's or light's
        cell weight (:func:`cell_weights`): held-out pixels' rows (at the lights the reduced
        capture did not sample), then held-out lights' columns (at the unsampled pixels).
        One side only for symmetric samples.
    entries : int
    extrapolated : float or None
        The error extrapolated to the full capture (:func:`extrapolated_error`), if computed.
    units : tuple of ndarray of shape (u, 2), or None
        Per side, each held-out unit's (weighted squared error, weighted squared truth): the
        held-out pixels on the rows side, the held-out lights on the columns side (and the
        held-out points of symmetric samples). Recorded by ``holdout_scores(..., units=True)``.
    standard_errors : tuple of float, or None
        Per side, the standard error of its relative error that scoring a random subset of the
        unsampled lights (rows side) or rows (columns side) leaves (:func:`ratio_standard_error`):
        0 where every one was scored.
    """

    cutoff: float
    squared_error: tuple
    squared_truth: tuple
    entries: int
    extrapolated: float | None = None
    units: tuple | None = None
    standard_errors: tuple | None = None

    @property
    def side_errors(self) -> tuple[float, ...]:
        """The relative error of each side's predictions."""
        return tuple(ratio_error(e, t) for e, t in zip(self.squared_error, self.squared_truth) if t > 0)

    @property
    def holdout_error(self) -> float:
        """The root mean square of the sides' relative errors (a capture of ``1 - 1/K`` the size).

        Eq 15's block pairs unsampled pixels with unsampled lights. The rows side sees exactly the
        unsampled lights, through the sampled pixels; the columns side exactly the unsampled
        pixels, through the sampled lights. Each stands in for the block with the sampling noise of
        the other, so they are weighted equally (pooling the sums would let the columns side, with
        far more entries, outweigh the rows side whatever its noise).
        """
        sides = self.side_errors
        if not sides:
            return 0.0
        return float(np.sqrt(np.mean(np.square(sides))))

    @property
    def standard_error(self) -> float:
        """The standard error of :attr:`holdout_error` from the subsets scored (0 if none).

        ``h = sqrt(mean_i e_i²)`` over ``S`` sides, so ``dh = Σ_i e_i de_i / (S h)``; the sides'
        subsets are drawn independently.
        """
        if self.standard_errors is None:
            return 0.0
        pairs = [(ratio_error(e, t), se) for e, t, se in zip(self.squared_error, self.squared_truth, self.standard_errors) if t > 0]
        h = self.holdout_error
        if not pairs or not np.isfinite(h):
            return float("inf") if pairs else 0.0
        if h == 0:
            return float(np.sqrt(np.mean([se**2 for _, se in pairs])))
        return float(np.sqrt(sum((e * se) ** 2 for e, se in pairs)) / (len(pairs) * h))

    @property
    def relative_error(self) -> float:
        """The estimate of eq 15: extrapolated to the full capture where computed, else :attr:`holdout_error`."""
        return self.holdout_error if self.extrapolated is None else self.extrapolated


def grid_coordinates(index: np.ndarray, shape) -> np.ndarray:
    """The grid coordinates of flat indices into an array of ``shape``, shape ``(len(index), len(shape))``."""
    return np.stack(np.unravel_index(np.asarray(index), tuple(shape)), axis=1).astype(np.float64)


def cell_weights(sampled: np.ndarray, shape, rng: np.random.Generator, *, power: float = CELL_WEIGHT_POWER,
                 limit: int = CELL_WEIGHT_POINTS) -> np.ndarray:
    """How much of a grid each sampled point stands for: its nearest-neighbour cell's size, flattened.

    Parameters
    ----------
    sampled : ndarray of int, shape (k,)
        Flat indices of the sampled points (pixels into ``(H, W)``, lights into ``light_shape``).
    shape : tuple of int
        The grid: ``(H, W)`` for pixels, the light shape for lights. Distances are in grid steps
        (pixels and light dots are square).
    rng : numpy.random.Generator
        Draws the subset of points placed when the grid has more than ``limit``.
    power : float, keyword-only
        ``λ``: the weight is ``size^λ`` (0: every point weighs 1).

    Returns
    -------
    ndarray of shape (k,)
        ``(1 + u_j)^λ`` where ``u_j`` is the number of unsampled grid points nearer to point ``j``
        than to any other sampled point (ties go to one of them), scaled up from the subset when
        one is used.
    """
    from scipy.spatial import cKDTree

    sampled = np.asarray(sampled)
    sizes = np.ones(sampled.size)
    if power == 0 or sampled.size == 0:
        return sizes
    free = np.ones(int(np.prod(shape)), bool)
    free[sampled] = False
    others = np.flatnonzero(free)
    total = others.size
    if total > limit:
        others = rng.choice(others, limit, replace=False)
    if others.size:
        _, nearest = cKDTree(grid_coordinates(sampled, shape)).query(grid_coordinates(others, shape))
        sizes += np.bincount(nearest, minlength=sampled.size) * (total / others.size)
    return sizes**power


def _split(count: int, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    return np.array_split(rng.permutation(count), k)


def fold_count(samples: Samples, folds: int) -> int:
    """The folds actually used: at least 2, at most the number of sampled pixels or lights."""
    r, c = len(samples.pixels), len(samples.lights)
    return int(max(2, min(folds, r, c)))


@dataclass(frozen=True)
class _Target:
    """One side of one fold, the same for every γ: the measured entries its predictions are scored against.

    Attributes
    ----------
    truth : ndarray of shape (h, w), float32, Fortran order
        The measured entries over the kernel's scale, ``t / scale``: the errors are summed in
        those units and multiplied by ``scale²`` (one pass fewer than scaling every prediction).
    row_weights, column_weights : ndarray of shape (h,), (w,), float64
        Each entry's squared error and truth count with ``row_weights[i] · column_weights[j]``.
    unit : int
        Held-out units: ``g > 0`` for ``g`` consecutive rows each (a pixel's channels), 0 for one
        column each. A side's error is summed per unit, then over units.
    drawn : (axis, count) or None
        The side's first ``count`` rows (axis 0) or columns (axis 1) are the units of its random
        subset, in the order drawn (the rest are scored whatever the draw). The drawn axis is the
        one the units are not on.
    squared_truth : float
        ``Σ_ij w_i v_j t_ij²`` in value units.
    drawn_truth : ndarray of shape (count,), or None
        Each drawn unit's share of ``squared_truth``.
    unit_truth : ndarray of shape (u,)
        Each held-out unit's share of ``squared_truth``.
    """

    truth: np.ndarray
    row_weights: np.ndarray
    column_weights: np.ndarray
    unit: int
    drawn: tuple | None
    squared_truth: float
    drawn_truth: np.ndarray | None
    unit_truth: np.ndarray


def _target(truth: np.ndarray, row_weights: np.ndarray, column_weights: np.ndarray, unit: int, drawn, scale: float) -> _Target:
    """A :class:`_Target` from measured entries ``truth`` ``(h, w)`` (value units) and their weights."""
    t = np.asarray(truth, dtype=np.float64)
    w = np.outer(row_weights, column_weights)
    truth2 = w * t**2
    drawn_truth = None
    if drawn is not None:
        axis, count = drawn
        drawn_truth = truth2[:count].sum(axis=1, dtype=np.float64) if axis == 0 else truth2[:, :count].sum(axis=0, dtype=np.float64)
    unit_truth = truth2.sum(1).reshape(-1, unit).sum(1) if unit else truth2.sum(0)
    return _Target(np.asfortranarray((t / scale).astype(np.float32)), np.asarray(row_weights, dtype=np.float64),
                   np.asarray(column_weights, dtype=np.float64), int(unit), drawn, float(np.sum(truth2)), drawn_truth,
                   unit_truth)


@dataclass(frozen=True)
class _Side:
    """One side of one fold at one γ: the factors of its predictions and the target they are scored against.

    The prediction of eq 8 from a reduced capture with kernel-space intersection ``f(A') = U Σ Vᵀ`` is
    ``left' · V_k Σ_k⁻¹ U_kᵀ · right'`` (``f(C) f(A')⁺ f(R)`` restricted to the entries scored), where
    ``left'`` holds the columns ``left_columns`` of ``left`` (the reduced capture's lights) and
    ``right'`` the rows ``right_rows`` of ``right`` (its pixels' rows). Selecting them by scattering
    ``V_k`` and ``U_k`` into zero-padded factors (:func:`_embedded`) instead of copying ``left`` and
    ``right`` costs ``c / c'`` more multiplications and no copy of the large unsampled blocks.

    Attributes
    ----------
    left : ndarray of shape (h, a), float64
        Kernel-mapped; None of ``left_columns`` means ``a = c'``, in ``f(A')``'s column order.
    left_columns : ndarray of int, shape (c',), or None
    right : tuple of ndarray of shape (b, w_i), float64
        Kernel-mapped blocks, side by side (``Σ w_i = w``).
    right_rows : ndarray of int, shape (r',), or None
    target : _Target
    """

    left: np.ndarray
    left_columns: np.ndarray | None
    right: tuple
    right_rows: np.ndarray | None
    target: _Target


def _embedded(factor: np.ndarray, index: np.ndarray | None, size: int) -> np.ndarray:
    """``factor`` ``(k, p)`` scattered into the columns ``index`` of a zero ``(k, size)`` array (``factor`` itself if ``index`` is None)."""
    if index is None:
        return factor
    out = np.zeros((factor.shape[0], size))
    out[:, index] = factor
    return out


#: How far above the Gram matrix's round-off the smallest cutoff must lie for :func:`reduced_svd` to
#: take ``Σ`` and ``V`` from the eigenvectors of ``f(A')ᵀ f(A')``: its eigenvalues carry an absolute
#: error of about ``q · ε · σ_1²`` (``q`` columns, ``ε`` float64's epsilon), so singular values are
#: resolved down to ``sqrt(q ε) σ_1`` (1.7e-7 at q = 135) and a cutoff four times that keeps the
#: count of every rank within a few per cent of its threshold. Below it (q > 284 at the smallest
#: cutoff, 1e-6), the SVD of a QR decomposition's triangle is taken instead.
GRAM_MARGIN = 4.0


def reduced_svd(fA: np.ndarray, smallest_cutoff: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The singular values and right singular vectors of ``f(A')`` ``(p, q)``: ``s`` ``(q',)``, ``Vᵀ`` ``(q', q)`` (eq 6).

    The held-out prediction needs ``Σ`` and ``V`` only (it gets ``U_k = f(A') V_k Σ_k⁻¹`` for the
    ranks it uses, :meth:`_Accumulator.score`), so for ``p >= q`` they come from the eigenvectors of
    the ``q x q`` Gram matrix ``f(A')ᵀ f(A') = V Σ² Vᵀ`` where the smallest relative cutoff scored,
    ``smallest_cutoff``, is resolved there (:data:`GRAM_MARGIN`), else from the SVD of the triangle
    of ``f(A') = Q R`` (``R = U_R Σ Vᵀ``). Measured at ``405 x 135`` (150 samples): the Gram path
    takes 14 % less time per held-out scoring than the QR path, which takes a third less than
    ``numpy.linalg.svd``; the held-out errors it gives agree with the full SVD's to 2.3e-5
    (relative, on the test scene and synthetic sets; the same γ and cutoff everywhere).
    """
    p, q = fA.shape
    if p >= q and q and smallest_cutoff >= GRAM_MARGIN * np.sqrt(q * np.finfo(np.float64).eps):
        w, v = np.linalg.eigh(fA.T @ fA)  # ascending
        return np.sqrt(np.maximum(w[::-1], 0.0)), np.ascontiguousarray(v[:, ::-1].T)
    if p > q:
        R = np.linalg.qr(fA, mode="r")
        return np.linalg.svd(R, compute_uv=True)[1:]
    return np.linalg.svd(fA, full_matrices=False)[1:]


def prediction_factors(side: _Side, Ut: np.ndarray, s: np.ndarray, Vt: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The rank-``k`` factors ``P`` ``(h, k)`` and ``Z`` ``(k, w)`` of a side's predictions, ``K_k = P Z``.

    Parameters
    ----------
    side : _Side
    Ut, s, Vt : ndarray
        From the SVD of the reduced capture's ``f(A') = U Σ Vᵀ`` (eq 6): ``U_kᵀ`` ``(k, r')``,
        ``s`` ``(>= k,)``, ``Vᵀ`` ``(>= k, c')``.
    k : int
        The largest rank scored.

    Returns
    -------
    P : ndarray of shape (h, k), Fortran order
        ``left' V_k`` (its leading columns are the factors of every smaller rank).
    Z : ndarray of shape (k, w)
        ``Σ_k⁻¹ U_kᵀ right'``.

    Notes
    -----
    .. math:: K_k = f(C') V_k \\Sigma_k^{-1} U_k^T f(R') = \\sum_{i \\le k} (f(C') v_i)(u_i^T f(R')) / \\sigma_i

    (eq 7 in eq 8), so ``K`` at each rank is ``K`` at the previous one plus the next columns of
    ``P`` times the next rows of ``Z``.
    """
    Vk = _embedded(Vt[:k], side.left_columns, side.left.shape[1])
    P = (Vk @ side.left.T).T  # (h, k), Fortran order: its column blocks feed dgemm without a copy
    Uk = _embedded(Ut[:k], side.right_rows, side.right[0].shape[0])
    Z = np.concatenate([Uk @ block for block in side.right], axis=1) if len(side.right) > 1 else Uk @ side.right[0]
    return P, Z / s[:k, None]


def retained_ranks(s: np.ndarray, cutoffs) -> np.ndarray:
    """The rank each relative cutoff keeps: ``#{σ_i > max(cutoff, FLOAT64_FLOOR) · σ_1}`` (eq 7's truncation), shape ``(len(cutoffs),)``."""
    if s.size == 0 or s[0] <= 0:
        return np.zeros(len(cutoffs), int)
    thresholds = np.maximum(np.asarray(cutoffs, dtype=np.float64), FLOAT64_FLOOR) * s[0]
    return np.count_nonzero(s[None, :] > thresholds[:, None], axis=1)


def score_ranks(P: np.ndarray, Z: np.ndarray, ks: np.ndarray, target: _Target, gamma: float, scale: float, *,
                units: bool = False):
    """Score a side's predictions at each rank of ``ks`` against its target (eq 15's sums, weighted).

    Parameters
    ----------
    P, Z : ndarray of shape (h, k), (k, w)
        :func:`prediction_factors` at ``k >= max(ks)``.
    ks : ndarray of int, shape (n,)
        The rank of each cutoff (:func:`retained_ranks`).
    target : _Target
    gamma, scale : float
        The kernel ``f(x) = (x / scale)^γ``.
    units : bool, keyword-only
        Also return each held-out unit's (weighted squared error, weighted squared truth).

    Returns
    -------
    error : ndarray of shape (n,)
        ``Σ_ij w_i v_j (f⁻¹(K_k)_ij - t_ij)²`` per cutoff (``inf`` where not finite).
    drawn : ndarray of shape (count, n), or None
        Each drawn unit's share of ``error`` (the target's ``drawn``).
    per_unit : list of ndarray of shape (u, 2), or None

    Notes
    -----
    ``K_k = P_{:, :k} Z_{:k}`` is accumulated in float64 rank block by rank block (its rank-one terms
    can cancel), one BLAS ``dgemm`` with ``β = 1`` each; the error of each distinct rank in float32
    (a few ulps relative, far below any error compared): ``X = (max(K, 0)^{1/γ} - t / scale)²``, then
    its weighted sums along each axis by two matrix-vector products, ``X v`` and ``wᵀ X``: the one
    along the units gives the error (so it is the sum of the units' shares), the other the drawn
    units' shares.
    """
    from scipy.linalg.blas import dgemm

    h, w = target.truth.shape
    n = len(ks)
    error = np.zeros(n)
    drawn = None if target.drawn is None else np.zeros((target.drawn[1], n))
    per_unit = [None] * n if units else None
    row_w32, col_w32 = target.row_weights.astype(np.float32), target.column_weights.astype(np.float32)
    scale2 = float(scale) ** 2
    K = np.zeros((h, w), order="F")
    X = np.empty((h, w), dtype=np.float32, order="F")
    k_done, scored = 0, -1
    e = d = u = None
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # blow-ups: inf, scored as such
        for i in np.argsort(ks, kind="stable"):
            k = int(ks[i])
            if k != scored:
                if k > k_done:
                    K = dgemm(1.0, P[:, k_done:k], Z[k_done:k], beta=1.0, c=K, overwrite_c=True)
                k_done = scored = k
                X[...] = K
                np.maximum(X, 0, out=X)
                power_inplace(X, 1.0 / gamma)
                X -= target.truth
                np.square(X, out=X)
                by_row = (X @ col_w32) * target.row_weights  # (h,): each row's weighted squared error
                by_col = (row_w32 @ X) * target.column_weights  # (w,)
                if target.unit:
                    shares = by_row.reshape(-1, target.unit).sum(1)
                    other = by_col
                else:
                    shares, other = by_col, by_row
                e = scale2 * float(np.sum(shares))
                if not (np.isfinite(e) and np.isfinite(other).all()):  # a float32 sum overflowed: a blow-up
                    e = float("inf")
                if drawn is not None:
                    d = scale2 * other[:target.drawn[1]]
                if units:
                    u = np.stack([scale2 * shares, target.unit_truth], axis=1)
            error[i] = e
            if drawn is not None:
                drawn[:, i] = d
            if units:
                per_unit[i] = u
    return error, drawn, per_unit


class _Accumulator:
    """Sums of squared error and truth per cutoff over the folds."""

    def __init__(self, cutoffs, gamma, scale, sides: int, units: bool = False, subsets=None):
        self.cutoffs = np.asarray(cutoffs, dtype=np.float64)
        self.gamma, self.scale = gamma, scale
        self.se = np.zeros((sides, len(cutoffs)))
        self.st = np.zeros(sides)
        self.entries = 0
        # Per side, (drawn, population) of the units drawn at random, and their per-unit sums
        # over the folds (error per cutoff, truth): what the standard error is computed from.
        self.subsets = list(subsets) if subsets is not None else [(0, 0)] * sides
        self.sub_e = [np.zeros((n, len(cutoffs))) for n, _ in self.subsets]
        self.sub_t = [np.zeros(n) for n, _ in self.subsets]
        # Per cutoff and side, the per-unit sums of each fold (lists of (u, 2) arrays).
        self.units = [[[] for _ in range(sides)] for _ in cutoffs] if units else None

    def score(self, fA: np.ndarray, sides) -> list:
        """One fold's scores: per side, :func:`score_ranks` of its predictions from ``f(A')`` ``(p, q)`` (one SVD for every cutoff)."""
        s, Vt = reduced_svd(fA, float(self.cutoffs.min()) if self.cutoffs.size else 0.0)
        ks = retained_ranks(s, self.cutoffs)
        kmax = int(ks.max()) if ks.size else 0
        Ut = (Vt[:kmax] @ fA.T) / s[:kmax, None]  # U_kᵀ = Σ_k⁻¹ V_kᵀ f(A')ᵀ
        out = []
        for side in sides:
            if side.target.truth.size == 0:
                out.append(None)
                continue
            P, Z = prediction_factors(side, Ut, s, Vt, kmax)
            out.append(score_ranks(P, Z, ks, side.target, self.gamma, self.scale, units=self.units is not None))
        return out

    def merge(self, sides, scored) -> None:
        """Add one fold's scores (:meth:`score`) to the sums, in fold order."""
        for i, (side, result) in enumerate(zip(sides, scored)):
            if result is None:
                continue
            error, drawn, per_unit = result
            target = side.target
            self.st[i] += target.squared_truth
            self.entries += target.truth.size
            self.se[i] += error
            if drawn is not None:
                count = target.drawn[1]
                self.sub_t[i][:count] += target.drawn_truth
                self.sub_e[i][:count] += drawn
            if self.units is not None:
                for j, u in enumerate(per_unit):
                    self.units[j][i].append(u)

    def add(self, fA: np.ndarray, sides) -> None:
        """Score ``f⁻¹(left' · f(A')⁺_k · right')`` against each side's target for every cutoff's rank k, and add it.

        Parameters
        ----------
        fA : ndarray of shape (p, q)
            The reduced capture's kernel-mapped intersection.
        sides : sequence of _Side
        """
        self.merge(sides, self.score(fA, sides))

    def scores(self) -> list[HoldoutScore]:
        st = tuple(float(x) for x in self.st)
        units = [None] * len(self.cutoffs) if self.units is None else [
            tuple(np.concatenate(side) if side else np.zeros((0, 2)) for side in per_cutoff) for per_cutoff in self.units]
        errors = [tuple(_side_standard_error(self.se[side, i], self.st[side], self.sub_e[side][:, i], self.sub_t[side], population)
                        for side, (_, population) in enumerate(self.subsets)) for i in range(len(self.cutoffs))]
        return [HoldoutScore(float(c), tuple(float(x) for x in self.se[:, i]), st, self.entries, units=units[i],
                             standard_errors=errors[i]) for i, c in enumerate(self.cutoffs)]


def ratio_standard_error(total_error: float, total_truth: float, error: np.ndarray, truth: np.ndarray,
                         population: int) -> float:
    """The standard error of a ratio of sums part of which is over a random subset of units.

    Parameters
    ----------
    total_error, total_truth : float
        ``E`` and ``T``: the sums over every entry scored (the drawn units' sums, each scaled by the
        inverse of its chance of being drawn, plus those of entries scored whatever the draw).
    error, truth : ndarray of shape (N,)
        ``a_j`` and ``b_j``: the drawn units' shares of ``E`` and ``T``.
    population : int or None
        ``M``: the units the ``N`` were drawn from uniformly without replacement, or None for a
        draw with replacement (:func:`draw_units`: no finite-population correction).

    Returns
    -------
    float
        The standard error of ``E / T`` (0 where ``N >= M`` or ``N < 2``), by the delta method:

        .. math:: \\operatorname{se}^2 = \\frac{N (1 - N/M)}{T^2}\\, s^2(a_j - \\tfrac{E}{T}\\, b_j)

        (Cochran, "Sampling Techniques", 3rd ed., 1977, section 6.4), with ``s²`` the sample variance.
        Its relative value is ``κ / sqrt(N)`` for ``κ`` the coefficient of variation of
        ``(a_j - (E/T) b_j) / mean(b)`` (:func:`subset_size`).

        ``s`` is computed as ``max|y| · s(y / max|y|)``, so a blow-up's errors (finite, up to the
        largest float64) never overflow in the squares of the variance; ``inf`` where the standard
        error itself exceeds the float64 range, or any ``y`` is not finite.
    """
    n = int(np.size(error))
    if n < 2 or (population is not None and n >= population) or total_truth <= 0:
        return 0.0
    if not np.isfinite(total_error):
        return float("inf")
    fpc = 1.0 if population is None else 1.0 - n / population
    with np.errstate(over="ignore", invalid="ignore"):
        y = np.asarray(error, dtype=np.float64) - (total_error / total_truth) * np.asarray(truth, dtype=np.float64)
        peak = float(np.max(np.abs(y)))
        if not np.isfinite(peak):
            return float("inf")
        if peak == 0:
            return 0.0
        return float(np.sqrt(n * fpc) * (peak * np.std(y / peak, ddof=1)) / total_truth)


def _side_standard_error(E: float, T: float, a: np.ndarray, b: np.ndarray, population: int) -> float:
    """The standard error of a side's relative error ``sqrt(E / T)``: half the ratio's relative one."""
    se_ratio = ratio_standard_error(E, T, a, b, population)
    if se_ratio == 0.0 or T <= 0:
        return 0.0
    ratio = E / T
    if not np.isfinite(se_ratio) or not np.isfinite(ratio):
        return float("inf")
    return float(se_ratio / (2.0 * np.sqrt(ratio))) if ratio > 0 else float(np.sqrt(se_ratio))


#: Streams of the random subsets (with the seed): their own, so the fold split is the same
#: whatever subsets are drawn, and a subset computation scores the folds of the full one.
_ROWS_STREAM, _LIGHTS_STREAM, _BLOW_UP_STREAM = 2, 3, 4


def draw_subset(candidates: np.ndarray, size: int | None, rng: np.random.Generator) -> np.ndarray:
    """``size`` of ``candidates`` drawn uniformly without replacement, sorted (all of them if fewer or ``size`` is None)."""
    candidates = np.asarray(candidates)
    if size is None or candidates.size <= size:
        return candidates
    return np.sort(rng.choice(candidates, int(size), replace=False))


#: The share of each draw's probability spread evenly over the candidates (:func:`draw_units`):
#: defensive importance sampling (Hesterberg, "Weighted average importance sampling and defensive
#: mixture distributions", Technometrics 37(2), 1995) bounds every weight by ``1 / (N · 0.1 / M)``,
#: ten times the uniform draw's, so units the energy calls dark still get drawn.
DEFENSIVE_SHARE = 0.1


def draw_units(candidates: np.ndarray, energy: np.ndarray, size: int | None,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, bool]:
    """Draw ``size`` units with probability rising with their known energy, and their weights.

    A ratio of sums over units (a side's squared error over its squared truth) is dominated by the
    bright units: light transport is heavy-tailed (measured on the rendered test scene: a uniform
    draw's coefficient of variation is 3 to 5 over lights and over rows, 20 on a synthetic set). A
    unit's squared truth and error scale, to first order, with its squared norm at the samples
    (:attr:`~relume.core.samples.Samples.row_energy`, ``light_energy``), which is known for every
    unit, so the draw is proportional to it (mixed with :data:`DEFENSIVE_SHARE` of a uniform draw)
    and each drawn unit weighs the inverse of its expected count, ``1 / (N p_j)`` (the
    Hansen-Hurwitz estimator of a total: unbiased, with replacement; Cochran 1977, section 9A.2).

    Parameters
    ----------
    candidates : ndarray of int, shape (M,)
    energy : ndarray of shape (>= max(candidates) + 1,)
        Indexed by unit.
    size : int or None
        ``N``; None (or ``N >= M``) takes every candidate once, each with weight 1.

    Returns
    -------
    units : ndarray of int, shape (N,)
        Sorted, with repeats.
    weights : ndarray of shape (N,)
    drawn : bool
        False where every candidate was taken (the sums are exact).
    """
    candidates = np.asarray(candidates)
    M = candidates.size
    if size is None or M <= size:
        return candidates, np.ones(M), False
    e = np.asarray(energy, dtype=np.float64)[candidates]
    total = float(e.sum())
    p = np.full(M, 1.0 / M)
    if total > 0 and np.isfinite(total):
        p = DEFENSIVE_SHARE * p + (1.0 - DEFENSIVE_SHARE) * (e / total)
    pick = np.sort(rng.choice(M, int(size), replace=True, p=p / p.sum()))
    return candidates[pick], 1.0 / (size * p[pick]), True


def holdout_scores(samples: Samples, gamma: float, *, cutoffs=HOLDOUT_CUTOFFS, folds: int = HOLDOUT_FOLDS,
                   seed: int = 0, scale: float | None = None, units: bool = False,
                   rows: int | None = HOLDOUT_ROWS, lights: int | None = HOLDOUT_LIGHTS, plan: "HoldoutPlan | None" = None) -> list[HoldoutScore]:
    """Predict held-out sampled rows and columns from the rest, for each relative cutoff.

    Parameters
    ----------
    samples : Samples
    gamma : float
    cutoffs : sequence of float, keyword-only
        Relative pseudoinverse cutoffs to score.
    folds : int, keyword-only
        ``K``: each fold holds out ``1/K`` of the sampled pixels and of the sampled lights.
    seed : int, keyword-only
        Seeds the fold split and, each from its own stream, the subsets of rows and lights scored.
    scale : float, keyword-only, optional
        The kernel's normalisation (default: the largest sample).
    units : bool, keyword-only
        Also record each held-out pixel's and light's sums (:attr:`HoldoutScore.units`).
    rows, lights : int or None, keyword-only
        How many unsampled rows score the held-out lights' columns, and how many unsampled lights
        the held-out pixels' rows (:data:`HOLDOUT_ROWS`, :data:`HOLDOUT_LIGHTS`, set by
        :data:`SUBSET_PRECISION`); None scores every one. The cost is then independent of ``m``
        and ``n``: about ``K · (r·C · lights + rows · c/K) · |cutoffs|`` entries.
    plan : HoldoutPlan, keyword-only, optional
        :func:`holdout_plan` of these samples with these ``folds``, ``seed``, ``scale``, ``rows``
        and ``lights`` (which it then overrides): a search over γ makes it once and scores every
        γ with it.

    Returns
    -------
    list of HoldoutScore, one per cutoff (``extrapolated`` unset), with the subsets' standard errors
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small products: threads only contend (and bits stay fixed)
        if plan is None:
            plan = holdout_plan(samples, folds=folds, seed=seed, scale=scale, rows=rows, lights=lights)
        return _holdout_scores(plan, gamma, cutoffs=cutoffs, units=units)


@dataclass(frozen=True)
class HoldoutPlan:
    """What :func:`holdout_scores` scores, the same for every γ: the fold split, the subsets and the targets.

    Attributes
    ----------
    scale : float
        The kernel's normalisation.
    symmetric : bool
    sources : dict of str to ndarray
        The measured blocks the kernel maps (float32, value units).
    folds : list of dict
        Per fold (and channel, for symmetric samples), the index arrays into ``sources`` and the
        :class:`_Target` of each side.
    subsets : list of (int, int or None)
        Per side, the units drawn and the population they were drawn from (:class:`_Accumulator`).
    """

    scale: float
    symmetric: bool
    sources: dict
    folds: list
    subsets: list


def holdout_plan(samples: Samples, *, folds: int = HOLDOUT_FOLDS, seed: int = 0, scale: float | None = None,
                 rows: int | None = HOLDOUT_ROWS, lights: int | None = HOLDOUT_LIGHTS) -> HoldoutPlan:
    """The γ-independent part of :func:`holdout_scores` (same parameters): fold split, subsets, targets."""
    rng = np.random.default_rng(seed)  # the fold split only
    row_rng = np.random.default_rng([seed, _ROWS_STREAM])
    light_rng = np.random.default_rng([seed, _LIGHTS_STREAM])
    scale = samples.scale if scale is None else scale
    Cn = samples.n_channels
    K = fold_count(samples, folds)

    if samples.symmetric:
        # Holding out a point removes both its column and (by symmetry) its row: the reduced
        # capture keeps the square shape of the full one.
        pts = samples.pixels
        c = len(pts)
        HW = samples.m // Cn
        mask = np.ones(HW, bool)
        mask[pts] = False
        free = np.flatnonzero(mask)
        targets = draw_subset(free, None if rows is None else max(1, rows // Cn), row_rng)
        point_w = cell_weights(pts, samples.image_shape[:2], np.random.default_rng([seed, 1]))
        entries = []
        for held in _split(c, K, rng):
            rest = np.setdiff1d(np.arange(c), held)
            drawn = (0, targets.size)
            for ch in range(Cn):
                C_ch = samples.columns[ch::Cn]  # (HW, c)
                A = C_ch[pts[rest]][:, rest]
                left = np.concatenate([C_ch[targets][:, rest], C_ch[pts[held]][:, rest]])
                truth = np.concatenate([C_ch[targets][:, held], C_ch[pts[held]][:, held]])
                entries.append({"A": 0.5 * (A + A.T), "left": left, "right": C_ch[pts[rest]][:, held],
                                "target": _target(truth, np.ones(len(left)), point_w[held], 0, drawn, scale)})
        return HoldoutPlan(scale, True, {}, entries, [(targets.size, free.size)])

    R = samples.measured_rows()
    r, c = len(samples.pixels), len(samples.lights)
    light_mask = np.ones(samples.n, bool)
    light_mask[samples.lights] = False
    free_lights = np.flatnonzero(light_mask)
    light_subset, light_weight, lights_drawn = draw_units(free_lights, samples.light_energy, lights, light_rng)
    row_mask = np.ones(samples.m, bool)
    row_mask[samples.row_index] = False
    free_rows = np.flatnonzero(row_mask)
    unsampled_rows, row_weight, rows_drawn = draw_units(free_rows, samples.row_energy, rows, row_rng)
    subsets = [(light_subset.size, None if lights_drawn else light_subset.size),
               (unsampled_rows.size, None if rows_drawn else unsampled_rows.size)]
    R_lit = R[:, samples.lights]  # (rC, c): A as the rows measured it; column j is light lights[j]
    R_sub = R[:, light_subset]  # (rC, N): the rows at the drawn unsampled lights
    C_unsampled = samples.columns[unsampled_rows]
    cell_rng = np.random.default_rng([seed, 1])  # its own stream: the fold split stays that of the seed
    pixel_w = np.repeat(cell_weights(samples.pixels, samples.image_shape[:2], cell_rng), Cn)  # (rC,)
    light_w = cell_weights(samples.lights, samples.light_shape, cell_rng)  # (c,)
    entries = []
    for held_px, held_l in zip(_split(r, K, rng), _split(c, K, rng)):
        keep_px = np.setdiff1d(np.arange(r), held_px)
        keep_l = np.setdiff1d(np.arange(c), held_l)
        keep_rows = (keep_px[:, None] * Cn + np.arange(Cn)).ravel()
        held_rows = (held_px[:, None] * Cn + np.arange(Cn)).ravel()
        # The lights the reduced capture did not sample: the drawn unsampled ones, then its held-out ones.
        unseen_weight = np.concatenate([light_weight, np.ones(held_l.size)])
        entries.append({
            "keep_rows": keep_rows, "held_rows": held_rows, "keep_l": keep_l, "held_l": held_l,
            # held-out pixels' rows at the unseen lights
            "rows_side": _target(np.concatenate([R_sub[held_rows], R_lit[held_rows][:, held_l]], axis=1),
                                 pixel_w[held_rows], unseen_weight, Cn, (1, light_subset.size), scale),
            # held-out lights' columns at the unsampled pixels
            "columns_side": _target(C_unsampled[:, held_l], row_weight, light_w[held_l], 0, (0, unsampled_rows.size), scale),
        })
    return HoldoutPlan(scale, False, {"R_lit": R_lit, "R_sub": R_sub, "C_unsampled": C_unsampled}, entries, subsets)


def _holdout_scores(plan: HoldoutPlan, gamma, *, cutoffs, units, ceiling: float | None = None):
    """:func:`holdout_scores` from a plan; with ``ceiling``, ``(scores, bound)``: ``(None, bound)`` as
    soon as the folds scored prove every cutoff's held-out error above ``ceiling``
    (:func:`holdout_error_bound`), else ``(scores, best error)`` after every fold."""
    f = lambda x: kernel_map(x, gamma, plan.scale, dtype=np.float64)  # noqa: E731
    if plan.symmetric:
        acc = _Accumulator(cutoffs, gamma, plan.scale, sides=1, units=units, subsets=plan.subsets)
        jobs = [(f(e["A"]), [_Side(f(e["left"]), None, (f(e["right"]),), None, e["target"])]) for e in plan.folds]
    else:
        acc = _Accumulator(cutoffs, gamma, plan.scale, sides=2, units=units, subsets=plan.subsets)
        fA = f(plan.sources["R_lit"])
        fR_sub = f(plan.sources["R_sub"])
        fC_unsampled = f(plan.sources["C_unsampled"])
        jobs = []
        for e in plan.folds:
            keep_rows, held_rows, keep_l, held_l = e["keep_rows"], e["held_rows"], e["keep_l"], e["held_l"]
            fA_held_l = fA[:, held_l]
            jobs.append((fA[keep_rows][:, keep_l], [
                # held-out pixels' rows at the unseen lights
                _Side(fA[held_rows][:, keep_l], None, (fR_sub, fA_held_l), keep_rows, e["rows_side"]),
                # held-out lights' columns at the unsampled pixels
                _Side(fC_unsampled, keep_l, (fA_held_l,), keep_rows, e["columns_side"]),
            ]))
    if ceiling is not None:
        truth = np.zeros(len(acc.st))  # each side's squared truth over every fold (known before any is scored)
        for _, sides in jobs:
            for i, side in enumerate(sides):
                if side.target.truth.size:
                    truth[i] += side.target.squared_truth
        for fA_reduced, sides in jobs:
            acc.merge(sides, acc.score(fA_reduced, sides))
            bound = holdout_error_bound(acc.se, truth)
            if bound > ceiling:
                return None, bound
        scores = acc.scores()
        return scores, best_score(scores).holdout_error
    scored = [acc.score(*job) for job in jobs]  # in fold order: the sums' order is fixed
    for (_, sides), result in zip(jobs, scored):  # in fold order, whatever the threads: the same sums
        acc.merge(sides, result)
    return acc.scores()


def holdout_error_bound(squared_error: np.ndarray, squared_truth: np.ndarray) -> float:
    """A lower bound on the held-out error of :func:`best_score` from the folds scored so far.

    Parameters
    ----------
    squared_error : ndarray of shape (sides, cutoffs)
        The sums of squared error over the folds scored so far (each fold only adds to them).
    squared_truth : ndarray of shape (sides,)
        The sums of squared truth over every fold (they do not depend on γ: known beforehand).

    Returns
    -------
    float
        ``min_c sqrt(mean_s E_sc / T_s)`` over the sides with ``T_s > 0``: each cutoff's
        :attr:`HoldoutScore.holdout_error` once every fold is scored is at least its term, and the
        error :func:`best_score` returns is at least the least of them.
    """
    keep = np.asarray(squared_truth) > 0
    if not keep.any():
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        ratios = np.asarray(squared_error)[keep] / np.asarray(squared_truth)[keep][:, None]
        return float(np.sqrt(np.min(np.mean(ratios, axis=0))))


def best_score(scores: list[HoldoutScore], *, tolerance: float = CUTOFF_TOLERANCE) -> HoldoutScore:
    """The largest cutoff whose held-out error is within ``1 + tolerance`` of the least one.

    Cross-validation's "one standard error" rule: among cutoffs that predict the held-out samples
    about equally well, the larger one inverts fewer small singular values, and so is the less
    likely to blow up at the unsampled entries, which the held-out ones cannot show.
    """
    least = min(s.holdout_error for s in scores)
    ok = [s for s in scores if s.holdout_error <= least * (1.0 + tolerance)]
    return max(ok, key=lambda s: s.cutoff)


def extrapolated_error(near: HoldoutScore, far: HoldoutScore, near_fraction: float, far_fraction: float) -> float:
    """Read a power law through two held-out errors at the full capture size.

    Parameters
    ----------
    near, far : HoldoutScore
        Held-out errors of captures ``near_fraction`` and ``far_fraction`` of the full size
        (``1 - 1/K`` for ``K`` folds), ``far_fraction < near_fraction < 1``.

    Returns
    -------
    float
        ``e_near · (1 / near_fraction)^(-a)`` with ``a = log(e_far / e_near) / log(near / far)``
        clipped to :data:`EXTRAPOLATION_EXPONENT_BOUNDS`.

    Notes
    -----
    .. math:: \\epsilon(S) \\approx \\epsilon(\\phi_1 S)\\, \\phi_1^{a},\\qquad
              a = \\frac{\\log \\epsilon(\\phi_2 S) - \\log \\epsilon(\\phi_1 S)}{\\log \\phi_1 - \\log \\phi_2}
    """
    e1, e2 = near.holdout_error, far.holdout_error
    if not (np.isfinite(e1) and np.isfinite(e2) and e1 > 0 and e2 > 0):
        return e1
    a = np.log(e2 / e1) / np.log(near_fraction / far_fraction)
    a = float(np.clip(a, *EXTRAPOLATION_EXPONENT_BOUNDS))
    return float(e1 * near_fraction**a)


def fraction_kept(samples: Samples, folds: int) -> float:
    """The size of each fold's reduced capture relative to the full one, ``1 - 1/K``."""
    return 1.0 - 1.0 / fold_count(samples, folds)


def with_extrapolation(samples: Samples, gamma: float, chosen: HoldoutScore, *, folds: int, seed: int,
                       scale: float, exact: bool = False) -> HoldoutScore:
    """``chosen`` (scored with ``folds``) with its error extrapolated to the full capture.

    Scores the same cutoff with :data:`EXTRAPOLATION_FOLDS` folds (fewer, so a smaller capture)
    and applies :func:`extrapolated_error`. Returns ``chosen`` unchanged when the two fold counts
    coincide (tiny captures).
    """
    far_folds = min(EXTRAPOLATION_FOLDS, folds - 1)
    if far_folds < 2 or fold_count(samples, far_folds) >= fold_count(samples, folds):
        return chosen
    far = holdout_scores(samples, gamma, cutoffs=(chosen.cutoff,), folds=far_folds, seed=seed, scale=scale, **_sizes(exact))[0]
    value = extrapolated_error(chosen, far, fraction_kept(samples, folds), fraction_kept(samples, far_folds))
    return replace(chosen, extrapolated=value)


def _blow_up_groups(samples: Samples, gamma: float, cutoff: float, scale: float):
    """Per group of rows sharing a ``Q`` (one, or one per channel for symmetric samples): its
    channel (None for all rows), the factors ``P = V_k Σ_k⁻¹`` ``(c, k)`` and ``U_kᵀ`` ``(k, p)`` of ``f(A)⁺``,
    and its measured rows ``R_g`` ``(p, n)``: a reconstructed entry is ``f(C_i) P · U_kᵀ f(R_g)_j``."""
    Cn = samples.n_channels
    R = samples.measured_rows()
    if samples.symmetric:
        for ch in range(Cn):
            A_ch = samples.columns[samples.pixels * Cn + ch].astype(np.float64)
            U, sv, Vt = _truncated_svd(kernel_map(0.5 * (A_ch + A_ch.T), gamma, scale, dtype=np.float64), cutoff)
            yield ch, Vt.T / sv, U.T, R[ch::Cn]
    else:
        U, sv, Vt = _truncated_svd(kernel_map(samples.intersection, gamma, scale, dtype=np.float64), cutoff)
        yield None, Vt.T / sv, U.T, R


def _truncated_svd(fA: np.ndarray, cutoff: float):
    """The singular triplets of ``f(A)`` that :func:`~relume.core.linalg.truncated_pinv` inverts at a relative cutoff."""
    U, sv, Vt = np.linalg.svd(fA, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0:
        return U[:, :0], sv[:0], Vt[:0]
    k = Truncation("relative", cutoff).kept(sv, fA.shape)
    k = max(1, min(k, sv.size, int(np.count_nonzero(sv > FLOAT64_FLOOR * sv[0]))))
    return U[:, :k], sv[:k], Vt[:k]


def _value(K: np.ndarray, gamma: float, scale: float) -> np.ndarray:
    """``f⁻¹`` of kernel-space values, clamped to the models' bound (:meth:`~relume.core.nystrom.Model.block`), float64."""
    from .kernel import reconstruction_bound

    return inverse_kernel_map(np.asarray(K, dtype=np.float64), gamma, scale, bound=reconstruction_bound(scale))


def blow_up_estimate(samples: Samples, gamma: float, cutoff: float, scale: float, *, seed: int = 0,
                     rows: int | None = BLOW_UP_ROWS, lights: int | None = BLOW_UP_LIGHTS) -> tuple[float, float]:
    """The part of eq 15's error that implausibly bright reconstructed entries make, seen without truth.

    Held-out samples cannot show a blow-up at a few unsampled entries (where ``f⁻¹ = x^{1/γ}``
    magnifies an overshoot of ``f(C) Q``), but the reconstruction itself can: every unsampled entry
    above ``b = PLAUSIBLE_FACTOR · scale`` is wrong by at least its excess over ``b`` (if the
    truth is at most ``b``). Entries are reconstructed as :meth:`relume.core.nystrom.Model.block`
    does (eq 8, clamped to the model's bound), never the whole block:

    - the excess (numerator) where it can occur: with ``f(A)⁺ = V_k Σ_k⁻¹ U_kᵀ``, an entry is
      ``a_i · b_j`` with ``a_i = f(C_i) V_k Σ_k⁻¹`` and ``b_j = U_kᵀ f(R_j)``, so it exceeds
      ``f(b)`` only where ``|a_i| |b_j| > f(b)`` (Cauchy-Schwarz). The norms of every unsampled row
      and light cost ``O(m c + n c r)``; the pairs they allow are counted, and reconstructed all if
      at most :data:`BLOW_UP_CANDIDATES`, else :data:`BLOW_UP_PAIRS` of them drawn uniformly. So a
      blow-up confined to a few entries is found, which no uniform subset would;
    - the energy (denominator) on a grid of ``rows`` unsampled rows by ``lights`` unsampled lights,
      drawn by :func:`draw_units`.

    Parameters
    ----------
    samples : Samples
    gamma, cutoff, scale : float
        The kernel exponent, the relative pseudoinverse cutoff and the kernel's normalisation.
    seed : int, keyword-only
        Seeds the grid and any draw of pairs (their own stream).
    rows, lights : int or None, keyword-only
        The grid's size (:data:`BLOW_UP_ROWS`, :data:`BLOW_UP_LIGHTS`). With both None every
        entry of eq 15's block is reconstructed (the reference computation, ``m x n`` work).

    Returns
    -------
    value : float
        ``sqrt(Σ max(x - b, 0)² / Σ min(x, b)²)`` over eq 15's block of the reconstruction ``x``.
        The numerator is a lower bound on those entries' squared error; the denominator stands in
        for the block's unknown energy, so the ratio is an estimate, not a bound.
    standard_error : float
        Of ``value`` from the draws (:func:`ratio_standard_error` over the grid's rows and over its
        lights for the denominator, the drawn pairs' spread for the numerator where drawn), combined
        in relative terms; 0 where nothing was drawn or no excess was found.
    """
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng([seed, _BLOW_UP_STREAM])
    light_mask = np.ones(samples.n, bool)
    light_mask[samples.lights] = False
    row_mask = np.ones(samples.m, bool)
    row_mask[samples.row_index] = False
    free_rows, free_lights = np.flatnonzero(row_mask), np.flatnonzero(light_mask)
    row_energy = np.ones(samples.m) if samples.symmetric else samples.row_energy
    light_energy = np.ones(samples.n) if samples.symmetric else samples.light_energy
    grid_rows, row_w, rows_drawn = draw_units(free_rows, row_energy, rows, rng)
    grid_lights, light_w, lights_drawn = draw_units(free_lights, light_energy, lights, rng)
    if grid_rows.size == 0 or grid_lights.size == 0:
        return 0.0, 0.0
    bound = PLAUSIBLE_FACTOR * scale
    kb = float(PLAUSIBLE_FACTOR) ** gamma  # f(b) in the kernel's units
    with threadpool_limits(limits=1, user_api="blas"):
        groups = list(_blow_up_groups(samples, gamma, cutoff, scale))
        # The grid: energy (and, where it is the whole block, the excess too). Where it is drawn, it
        # gives the energy of the pairs that cannot blow up only; the candidate pairs' energy is
        # summed with their excess (a blow-up's rows and lights need not be bright in C and R, so
        # a grid drawn by energy would miss them in the denominator as in the numerator).
        census = not (rows_drawn or lights_drawn)
        X = np.zeros((grid_rows.size, grid_lights.size))
        possible = np.zeros(X.shape, bool)
        for ch, P, Ut, Rg in groups:
            mine = np.ones(grid_rows.size, bool) if ch is None else grid_rows % samples.n_channels == ch
            if P.shape[1] and mine.any():
                left = kernel_map(samples.columns[grid_rows[mine]], gamma, scale, dtype=np.float64) @ P
                right = Ut @ kernel_map(Rg[:, grid_lights], gamma, scale, dtype=np.float64)
                X[mine] = _value(left @ right, gamma, scale)
                possible[mine] = np.outer(np.linalg.norm(left, axis=1), np.linalg.norm(right, axis=0)) > kb
        w = np.outer(row_w, light_w)
        if census:
            E = float(np.sum(w * np.maximum(X - bound, 0.0) ** 2))
            T = float(np.sum(w * np.minimum(X, bound) ** 2))
            se_E = se_T = 0.0
        else:
            energy = np.where(possible, 0.0, w * np.minimum(X, bound) ** 2)
            T = float(energy.sum())
            se_T = float(np.hypot(ratio_standard_error(T, 1.0, energy.sum(1), np.zeros(grid_rows.size), None),
                                  ratio_standard_error(T, 1.0, energy.sum(0), np.zeros(grid_lights.size), None)))
            E = se_E = 0.0
            for ch, P, Ut, Rg in groups:
                g_rows = free_rows if ch is None else free_rows[free_rows % samples.n_channels == ch]
                e, se, t, se_t = _excess_where_possible(samples, g_rows, free_lights, P, Ut, Rg, gamma, scale, kb, rng)
                E, se_E = E + e, float(np.hypot(se_E, se))
                T, se_T = T + t, float(np.hypot(se_T, se_t))
    value = ratio_error(E, T)
    if E == 0 or not np.isfinite(value) or T <= 0:
        return value, 0.0
    rel = np.hypot(se_E / E, se_T / T)  # of the ratio E / T
    return value, float(value * rel / 2.0)


#: Candidate pairs (an unsampled row and an unsampled light whose norms allow a blow-up,
#: :func:`blow_up_estimate`) reconstructed all when there are at most this many: 4 million, about
#: the cost of the energy grid.
BLOW_UP_CANDIDATES = 1 << 22

#: Candidate pairs drawn uniformly where there are more: the excess is then a mean over them, to
#: ``sd / sqrt(2^18)`` of it (0.2 % of the spread of a pair's squared excess; returned).
BLOW_UP_PAIRS = 1 << 18


def _excess_where_possible(samples, rows, lights, P, Ut, Rg, gamma, scale, kb, rng) -> tuple[float, float, float, float]:
    """``Σ max(x - b, 0)²`` and ``Σ min(x, b)²`` over the pairs of ``rows`` x ``lights`` whose norms
    allow ``K > f(b)``, each with its standard error (0 where every such pair was reconstructed)."""
    if P.shape[1] == 0 or rows.size == 0 or lights.size == 0:
        return 0.0, 0.0, 0.0, 0.0
    bound = PLAUSIBLE_FACTOR * scale
    step = 1 << 14
    a_norm = np.empty(rows.size)
    # a_i for every row kept where that is small (at most 2^24 values), else made again where needed
    A_all = np.empty((rows.size, P.shape[1])) if rows.size * P.shape[1] <= 1 << 24 else None
    for lo in range(0, rows.size, step):
        a = kernel_map(samples.columns[rows[lo:lo + step]], gamma, scale, dtype=np.float64) @ P
        a_norm[lo:lo + step] = np.sqrt(np.einsum("ij,ij->i", a, a))
        if A_all is not None:
            A_all[lo:lo + step] = a

    def a_of(positions):
        if A_all is not None:
            return A_all[positions]
        return kernel_map(samples.columns[rows[positions]], gamma, scale, dtype=np.float64) @ P
    B = np.empty((Ut.shape[0], lights.size))  # b_j for every unsampled light, (k, n - c): kept
    for lo in range(0, lights.size, step):
        B[:, lo:lo + step] = Ut @ kernel_map(Rg[:, lights[lo:lo + step]], gamma, scale, dtype=np.float64)
    b_norm = np.sqrt(np.einsum("ij,ij->j", B, B))
    by_b = np.argsort(-b_norm, kind="stable")  # lights by norm, largest first
    b_sorted = b_norm[by_b]
    with np.errstate(divide="ignore"):
        need = np.where(a_norm > 0, kb / a_norm, np.inf)
    # Lights whose norm exceeds each row's need: a prefix of the sorted order.
    counts = np.searchsorted(-b_sorted, -need, side="left")
    total = int(counts.sum())
    if total == 0:
        return 0.0, 0.0, 0.0, 0.0

    if total <= BLOW_UP_CANDIDATES:
        E = T = 0.0
        order = np.argsort(-counts, kind="stable")
        order = order[counts[order] > 0]
        for lo in range(0, order.size, 256):
            chunk = order[lo:lo + 256]
            width = int(counts[chunk[0]])
            x = _value(a_of(chunk) @ B[:, by_b[:width]], gamma, scale)
            x[np.arange(width)[None, :] >= counts[chunk][:, None]] = 0.0  # pairs the norms rule out
            E += float(np.sum(np.maximum(x - bound, 0.0) ** 2))
            T += float(np.sum(np.minimum(x, bound) ** 2))
        return E, 0.0, T, 0.0
    # Too many: draw pairs uniformly among them (a row by its count, then one of its lights).
    N = BLOW_UP_PAIRS
    r_pick = rng.choice(rows.size, N, replace=True, p=counts / total)
    l_pick = by_b[np.floor(rng.random(N) * counts[r_pick]).astype(np.int64)]
    x = np.empty(N)
    for lo in range(0, N, step):
        x[lo:lo + step] = _value(np.einsum("ij,ji->i", a_of(r_pick[lo:lo + step]), B[:, l_pick[lo:lo + step]]), gamma, scale)
    y, z = np.maximum(x - bound, 0.0) ** 2, np.minimum(x, bound) ** 2
    root = np.sqrt(N)
    return float(total * y.mean()), float(total * y.std(ddof=1) / root), float(total * z.mean()), float(total * z.std(ddof=1) / root)


def blow_up_error(samples: Samples, gamma: float, cutoff: float, scale: float, *, seed: int = 0,
                  rows: int | None = BLOW_UP_ROWS, lights: int | None = BLOW_UP_LIGHTS) -> float:
    """The value of :func:`blow_up_estimate` (without its standard error)."""
    return blow_up_estimate(samples, gamma, cutoff, scale, seed=seed, rows=rows, lights=lights)[0]


def _combined(error: float, blow_up: float) -> float:
    return float(np.hypot(error, blow_up))


def _sizes(exact: bool) -> dict:
    """The subset sizes of :func:`holdout_scores`: the defaults, or every unsampled row and light (``exact``)."""
    return {"rows": None, "lights": None} if exact else {}


def _blow_up(samples, gamma, cutoff, scale, *, seed, exact) -> float:
    if exact:
        return blow_up_error(samples, gamma, cutoff, scale, seed=seed, rows=None, lights=None)
    return blow_up_error(samples, gamma, cutoff, scale, seed=seed)


def select_truncation(samples: Samples, gamma: float, *, folds: int = HOLDOUT_FOLDS, seed: int = 0,
                      extrapolate: bool = True, exact: bool = False) -> HoldoutScore:
    """The relative cutoff (among :data:`~relume.core.linalg.HOLDOUT_CUTOFFS`) with the least held-out error.

    Its ``relative_error`` is the estimate of eq 15 for the full capture: extrapolated, and combined
    with :func:`blow_up_error` (both unless ``extrapolate=False``). ``exact`` scores every
    unsampled row and light instead of the default subsets (the reference the subsets are tested
    against: its cost grows with ``m x n``).
    """
    scale = samples.scale
    chosen = best_score(holdout_scores(samples, gamma, folds=folds, seed=seed, scale=scale, **_sizes(exact)))
    if extrapolate:
        chosen = with_extrapolation(samples, gamma, chosen, folds=folds, seed=seed, scale=scale, exact=exact)
        chosen = replace(chosen, extrapolated=_combined(chosen.relative_error, _blow_up(samples, gamma, chosen.cutoff, scale, seed=seed, exact=exact)))
    return chosen


def minimise_log_gamma(objective, lo: float, hi: float, *, grid_points: int = AUTO_GAMMA_GRID,
                       xtol: float = AUTO_GAMMA_XTOL, steps: int = AUTO_GAMMA_STEPS, bounded_objective=None) -> float:
    """The held-out estimator's search over ``t = log γ``: :func:`relume.core.kernel.minimise_log_gamma`
    with this estimator's grid, tolerance and steps, by Brent's method (each evaluation is a held-out
    scoring, so parabolic steps pay); ``bounded_objective`` lets a grid point's scoring stop once it
    cannot be the grid's best (:func:`estimate_gamma_holdout`)."""
    return kernel.minimise_log_gamma(objective, lo, hi, grid_points=grid_points, xtol=xtol, steps=steps, method="brent",
                                     bounded_objective=bounded_objective)


def estimate_gamma_holdout(samples: Samples, *, folds: int = HOLDOUT_FOLDS, bounds: tuple[float, float] = AUTO_GAMMA_BOUNDS,
                           seed: int = 0, extrapolate: bool = True, exact: bool = False) -> GammaEstimate:
    """Choose γ and the pseudoinverse cutoff minimising the held-out error (the ``auto`` estimator).

    The search over ``log γ`` (:func:`minimise_log_gamma`, about ten held-out scorings) has
    γ = 1 (plain Nyström) on its grid, and ``auto`` keeps γ = 1 unless another γ predicts the held-out
    samples better, so it falls back to exactly what ``nystrom`` does (the same cutoff) where the
    kernel does not help. (Searching with fewer folds is cheaper but biased: a smaller reduced
    capture prefers a smaller γ, measured 0.32 against 0.5 on ``dev.npz`` at S = 40.) The chosen
    error is extrapolated to the full capture from a second fold count (:func:`extrapolated_error`).
    Both candidates' reconstructions are checked for blow-ups (:func:`blow_up_error`), which count
    in the comparison and in the estimate.

    Every scoring reads the samples and random subsets of the unsampled rows and lights
    (:func:`holdout_scores`, :func:`blow_up_estimate`), so the cost does not grow with ``m x n``;
    ``exact=True`` scores every unsampled row and light instead (the reference computation). The
    fold split, subsets and targets are made once per fold count (:func:`holdout_plan`), and the
    grid's points are scored from γ = 1 outwards, each stopped as soon as its folds prove its error
    above the least one found (:func:`holdout_error_bound`): what the search chooses is unchanged.

    Returns
    -------
    GammaEstimate
        ``objective`` is the estimate of eq 15 at ``gamma``, ``truncation`` the chosen rule,
        ``rank_factor`` eq 12's ``e_r`` of ``f(A)``, ``evaluations`` the (γ, fold count) pairs scored.
    """
    scale = samples.scale
    cache: dict[tuple[float, int], list[HoldoutScore]] = {}
    plans: dict[int, HoldoutPlan] = {}  # per fold count: the split, subsets and targets, the same for every γ

    def scores(t: float, k: int, cutoffs=HOLDOUT_CUTOFFS) -> list[HoldoutScore]:
        if (t, k) not in cache:
            if k not in plans:
                plans[k] = holdout_plan(samples, folds=k, seed=seed, scale=scale, **_sizes(exact))
            cache[t, k] = holdout_scores(samples, float(np.exp(t)), cutoffs=cutoffs, scale=scale, plan=plans[k])
        return cache[t, k]

    cut_short: dict[float, float] = {}  # grid points whose scoring stopped above the grid's least error

    def bounded(t: float, ceiling: float) -> float:
        if (t, folds) in cache:
            return best_score(cache[t, folds]).holdout_error
        if folds not in plans:
            plans[folds] = holdout_plan(samples, folds=folds, seed=seed, scale=scale, **_sizes(exact))
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            result, bound = _holdout_scores(plans[folds], float(np.exp(t)), cutoffs=HOLDOUT_CUTOFFS, units=False,
                                            ceiling=ceiling)
        if result is None:
            cut_short[t] = bound
            return bound
        cache[t, folds] = result
        return best_score(result).holdout_error

    t = minimise_log_gamma(lambda t: best_score(scores(t, folds)).holdout_error, np.log(bounds[0]), np.log(bounds[1]),
                           bounded_objective=bounded)
    final = {u: best_score(scores(u, folds)) for u in {t, 0.0}}
    far_folds = EXTRAPOLATION_FOLDS
    can_extrapolate = extrapolate and far_folds < folds and fold_count(samples, far_folds) < fold_count(samples, folds)

    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small products: one BLAS thread, the same bits everywhere
        blow = {u: _blow_up(samples, float(np.exp(u)), final[u].cutoff, scale, seed=seed, exact=exact) for u in sorted(final)}

    def estimate(u: float) -> HoldoutScore:
        chosen = final[u]
        if not extrapolate:
            return chosen
        value = chosen.holdout_error
        if can_extrapolate:
            far = scores(u, far_folds, cutoffs=(chosen.cutoff,))[0]  # the chosen cutoff only: one rank per fold
            value = extrapolated_error(chosen, far, fraction_kept(samples, folds), fraction_kept(samples, far_folds))
        return replace(chosen, extrapolated=_combined(value, blow[u]))

    # Keep γ = 1 unless the other γ predicts better, blow-ups counted (what held-out samples miss).
    if _combined(final[0.0].holdout_error, blow[0.0]) <= _combined(final[t].holdout_error, blow[t]):
        t = 0.0
    estimates = {t: estimate(t)}
    gamma = float(np.exp(t))
    chosen = estimates[t]
    fA = kernel_map(samples.columns[samples.row_index], gamma, scale, dtype=np.float64)
    evaluations = len(cache) + sum(1 for u in cut_short if (u, folds) not in cache)
    return GammaEstimate(gamma, chosen.relative_error, rank_factor(fA), float("nan"), evaluations, "holdout",
                         truncation=str(Truncation("relative", chosen.cutoff)))
