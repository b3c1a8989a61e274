"""Which units stand for the unsampled entries in the held-out estimator, and how much each weighs:
random subsets of the unsampled rows and lights, their sizes and the standard errors they leave,
and the cell weights of the held-out pixels and lights.

The held-out scoring (:mod:`relume.core.holdout_scoring`) and the blow-up check
(:mod:`relume.core.blow_up`) never read eq 15's whole ``m x n`` block: they score random subsets
of the unsampled lights and rows (:data:`HOLDOUT_LIGHTS`, :data:`HOLDOUT_ROWS`, drawn by
:func:`draw_units` in proportion to their energy in the samples), whose sizes are set by the
precision they need (:data:`SUBSET_PRECISION`, :func:`subset_size`) and whose standard errors each
score states (:func:`ratio_standard_error`). The held-out pixels and lights themselves are sampled
ones; each is weighted by the share of the image or light plane it stands for, its
nearest-neighbour cell among the sampled ones (:func:`cell_weights`).

References
----------
Cochran, "Sampling Techniques", 3rd ed., 1977: the standard error of a ratio of sums (section 6.4)
and the Hansen-Hurwitz estimator of a total (section 9A.2). Hesterberg, "Weighted average
importance sampling and defensive mixture distributions", Technometrics 37(2), 1995. Sugiyama,
Krauledat and Müller 2007, JMLR 8 (importance-weighted cross-validation, whose weights the cell
weights flatten in the same way).
"""

from __future__ import annotations

import numpy as np

#: Target relative standard error of a held-out error scored on a subset: 3 % (docs/validation.md#the-estimators-constants).
SUBSET_PRECISION = 0.03

#: Coefficients of variation ``κ`` of the lights and rows drawn, rounded up (docs/validation.md#the-estimators-constants).
UNIT_SPREAD_LIGHTS = 6.0
UNIT_SPREAD_ROWS = 4.0

#: Exponent ``λ`` of the flattened cell weights ``w^λ`` (docs/validation.md#the-estimators-constants).
CELL_WEIGHT_POWER = 0.5

#: Points :func:`cell_weights` places in cells: all up to this many, else a subset (docs/validation.md#the-estimators-constants).
CELL_WEIGHT_POINTS = 1 << 16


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


def draw_subset(candidates: np.ndarray, size: int | None, rng: np.random.Generator) -> np.ndarray:
    """``size`` of ``candidates`` drawn uniformly without replacement, sorted (all of them if fewer or ``size`` is None)."""
    candidates = np.asarray(candidates)
    if size is None or candidates.size <= size:
        return candidates
    return np.sort(rng.choice(candidates, int(size), replace=False))


#: Share of each draw spread evenly over the candidates (docs/validation.md#the-estimators-constants).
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
