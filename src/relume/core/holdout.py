"""Held-out estimates from the samples themselves: the expected error of a capture without ground
truth, and the choice of γ and of the pseudoinverse cutoff that minimise it.

Paired folds of the sampled pixels and lights are held out and predicted from the rest
(:mod:`relume.core.holdout_scoring`, one fold's predictions at every cutoff by one SVD:
:mod:`relume.core.fold_prediction`), which estimates eq 15's error of a capture of ``(1 - 1/K)``
the size. That estimate is of a smaller capture, so it is pessimistic. :func:`extrapolated_error`
corrects it: scoring with two fold counts gives the error at two capture sizes, and a power law
through them (errors of sampled reconstructions fall as a power of the sample count) is read at the
full size. Held-out samples cannot show blow-ups at unsampled entries; the check of
:mod:`relume.core.blow_up` can, and its error is added to the estimate.

Nothing here reads eq 15's whole ``m x n`` block: the held-out predictions and the blow-up check
are scored at random subsets of the unsampled lights and rows (:mod:`relume.core.subsampling`).
``exact=True`` scores every unsampled entry (the reference computation, ``m x n`` work).

References
----------
Wang et al. 2009, equation 15 (the error estimated) and section 3.3 (the paper's own estimator,
:func:`relume.core.kernel.estimate_gamma_paper`, which this replaces as the default).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import kernel
from .blow_up import blow_up_error
from .holdout_scoring import (HOLDOUT_FOLDS, HoldoutPlan, HoldoutScore, best_score, fold_count, holdout_plan, holdout_scores,
                              score_plan)
from .kernel import GammaEstimate, kernel_map, rank_factor
from .linalg import HOLDOUT_CUTOFFS, Truncation
from .noise_estimate import power_law_error
from .samples import Samples

#: The extrapolation's second fold count: predictions from 80 % of the samples (docs/validation.md#the-estimators-constants).
EXTRAPOLATION_FOLDS = 5


#: The interval searched by the held-out γ estimator (docs/validation.md#the-estimators-constants).
AUTO_GAMMA_BOUNDS = (0.01, 10.0)

#: Points of the coarse grid over log γ, half a decade apart over the bounds (docs/validation.md#the-estimators-constants).
AUTO_GAMMA_GRID = 7

#: Tolerance of the refinement in log γ: γ to 5 % (docs/validation.md#the-estimators-constants).
AUTO_GAMMA_XTOL = 0.05

#: Brent iterations after the grid, each one held-out scoring (docs/validation.md#the-estimators-constants).
AUTO_GAMMA_STEPS = 4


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
        clipped to :data:`relume.core.noise_estimate.EXTRAPOLATION_EXPONENT_BOUNDS`.

    Notes
    -----
    .. math:: \\epsilon(S) \\approx \\epsilon(\\phi_1 S)\\, \\phi_1^{a},\\qquad
              a = \\frac{\\log \\epsilon(\\phi_2 S) - \\log \\epsilon(\\phi_1 S)}{\\log \\phi_1 - \\log \\phi_2}
    """
    return power_law_error(near.holdout_error, far.holdout_error, near_fraction, far_fraction)


def fraction_kept(samples: Samples, folds: int) -> float:
    """The size of each fold's reduced capture relative to the full one, ``1 - 1/K``."""
    return 1.0 - 1.0 / fold_count(samples, folds)


def with_extrapolation(samples: Samples, gamma: float, chosen: HoldoutScore, *, folds: int, seed: int,
                       scale: float, exact: bool = False, design: str = "rows") -> HoldoutScore:
    """``chosen`` (scored with ``folds``) with its error extrapolated to the full capture.

    Scores the same cutoff with :data:`EXTRAPOLATION_FOLDS` folds (fewer, so a smaller capture)
    and applies :func:`extrapolated_error`. Returns ``chosen`` unchanged when the two fold counts
    coincide (tiny captures). ``design``: the measurement of ``A`` both are scored on
    (:func:`~relume.core.holdout_scoring.holdout_plan`).
    """
    far_folds = min(EXTRAPOLATION_FOLDS, folds - 1)
    if far_folds < 2 or fold_count(samples, far_folds) >= fold_count(samples, folds):
        return chosen
    far = holdout_scores(samples, gamma, cutoffs=(chosen.cutoff,), folds=far_folds, seed=seed, scale=scale, design=design,
                         **_sizes(exact))[0]
    value = extrapolated_error(chosen, far, fraction_kept(samples, folds), fraction_kept(samples, far_folds))
    return replace(chosen, extrapolated=value)


def _combined(error: float, blow_up: float) -> float:
    return float(np.hypot(error, blow_up))


def _sizes(exact: bool) -> dict:
    """The subset sizes of :func:`~relume.core.holdout_scoring.holdout_scores`: the defaults, or every unsampled row and light (``exact``)."""
    return {"rows": None, "lights": None} if exact else {}


def _blow_up(samples, gamma, cutoff, scale, *, seed, exact) -> float:
    if exact:
        return blow_up_error(samples, gamma, cutoff, scale, seed=seed, rows=None, lights=None)
    return blow_up_error(samples, gamma, cutoff, scale, seed=seed)


def select_truncation(samples: Samples, gamma: float, *, folds: int = HOLDOUT_FOLDS, seed: int = 0,
                      extrapolate: bool = True, exact: bool = False) -> HoldoutScore:
    """The relative cutoff (among :data:`~relume.core.linalg.HOLDOUT_CUTOFFS`) with the least held-out error.

    Its ``relative_error`` is the estimate of eq 15 for the full capture: extrapolated, and combined
    with :func:`~relume.core.blow_up.blow_up_error` (both unless ``extrapolate=False``). ``exact`` scores every
    unsampled row and light instead of the default subsets (the reference the subsets are tested
    against: its cost grows with ``m x n``).
    """
    scale = samples.scale
    chosen = best_score(holdout_scores(samples, gamma, folds=folds, seed=seed, scale=scale, **_sizes(exact)))
    if extrapolate:
        chosen = with_extrapolation(samples, gamma, chosen, folds=folds, seed=seed, scale=scale, exact=exact)
        chosen = replace(chosen, extrapolated=_combined(chosen.relative_error, _blow_up(samples, gamma, chosen.cutoff, scale, seed=seed, exact=exact)))
    return chosen


def measures_A_twice(samples: Samples) -> bool:
    """Whether the columns and the rows measured the block ``A`` apart (a rig's capture: each with its
    own noise), so that the columns' measurement, the one the reconstruction reads, differs from the rows'."""
    if samples.symmetric or samples.rows is None or not len(samples.pixels):
        return False
    return not np.array_equal(samples.columns[samples.row_index], np.asarray(samples.rows)[:, samples.lights])


def reconstruction_score(samples: Samples, gamma: float, cutoff: float, *, folds: int = HOLDOUT_FOLDS, seed: int = 0,
                         exact: bool = False) -> HoldoutScore:
    """The held-out estimate of eq 15 at a chosen γ and cutoff, its folds predicting as the reconstruction does.

    The γ search scores each fold's reduced capture on ``A`` as the rows measured it
    (:func:`estimate_gamma_holdout`). The reconstruction reads ``f(A)`` from the columns
    (:func:`relume.core.nystrom.nystrom_fit`), and an unsampled pixel's entries at the sampled lights
    are its entries in the columns; on a rig the rows are the noisier measurement (a row is one
    pixel's response to every light), so predicting the held-out pixels from their rows' entries
    carries noise into the predictions that no unsampled pixel's has, and the estimate is pessimistic
    (docs/validation.md, "The noise-aware estimate", measures it). Here
    the folds read ``A`` from the columns (``design="columns"`` of
    :func:`~relume.core.holdout_scoring.holdout_plan`): cross-validation scores the procedure as it is
    applied (Hastie, Tibshirani and Friedman 2009, *The Elements of Statistical Learning*, 7.10.2).
    Extrapolated from a second fold count and with the blow-up check's error added, as
    :func:`select_truncation`'s estimate is.

    Parameters
    ----------
    samples : Samples
    gamma, cutoff : float
        The chosen kernel exponent and relative pseudoinverse cutoff.
    folds, seed : int, keyword-only
    exact : bool, keyword-only
        Score every unsampled row and light.

    Returns
    -------
    HoldoutScore
        ``relative_error`` the estimate; the rows-design score of :func:`select_truncation` where ``A``
        was measured once (:func:`measures_A_twice` false: the two designs are the same fit).
    """
    scale = samples.scale
    design = "columns" if measures_A_twice(samples) else "rows"
    chosen = holdout_scores(samples, gamma, cutoffs=(float(cutoff),), folds=folds, seed=seed, scale=scale, design=design,
                            **_sizes(exact))[0]
    chosen = with_extrapolation(samples, gamma, chosen, folds=folds, seed=seed, scale=scale, exact=exact, design=design)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as estimate_gamma_holdout's blow-up check: the same bits everywhere
        blow = _blow_up(samples, gamma, chosen.cutoff, scale, seed=seed, exact=exact)
    return replace(chosen, extrapolated=_combined(chosen.relative_error, blow))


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
    capture prefers a smaller γ, measured 0.32 against 0.5 on a rendered development capture at S = 40.) The chosen
    error is extrapolated to the full capture from a second fold count (:func:`extrapolated_error`).
    Both candidates' reconstructions are checked for blow-ups (:func:`~relume.core.blow_up.blow_up_error`), which count
    in the comparison and in the estimate.

    Every scoring reads the samples and random subsets of the unsampled rows and lights
    (:func:`~relume.core.holdout_scoring.holdout_scores`, :func:`~relume.core.blow_up.blow_up_estimate`), so the cost does not grow with ``m x n``;
    ``exact=True`` scores every unsampled row and light instead (the reference computation). The
    fold split, subsets and targets are made once per fold count (:func:`~relume.core.holdout_scoring.holdout_plan`), and the
    grid's points are scored from γ = 1 outwards, each stopped as soon as its folds prove its error
    above the least one found (:func:`~relume.core.holdout_scoring.holdout_error_bound`): what the search chooses is unchanged.

    Returns
    -------
    GammaEstimate
        ``objective`` is the estimate of eq 15 at ``gamma``, ``truncation`` the chosen rule,
        ``rank_factor`` eq 12's ``e_r`` of ``f(A)``, ``evaluations`` the (γ, fold count) pairs scored.
    """
    from threadpoolctl import threadpool_limits

    scale = samples.scale
    cache: dict[tuple[float, int], list[HoldoutScore]] = {}
    plans: dict[int, HoldoutPlan] = {}  # per fold count: the split, subsets and targets, the same for every γ

    def scores(t: float, k: int, cutoffs=HOLDOUT_CUTOFFS) -> list[HoldoutScore]:
        if (t, k) not in cache:
            if k not in plans:
                plans[k] = holdout_plan(samples, folds=k, seed=seed, scale=scale, **_sizes(exact))
            with threadpool_limits(limits=1, user_api="blas"):  # as holdout_scores scores a plan
                cache[t, k] = score_plan(plans[k], float(np.exp(t)), cutoffs=cutoffs, units=False)
        return cache[t, k]

    cut_short: dict[float, float] = {}  # grid points whose scoring stopped above the grid's least error

    def bounded(t: float, ceiling: float) -> float:
        if (t, folds) in cache:
            return best_score(cache[t, folds]).holdout_error
        if folds not in plans:
            plans[folds] = holdout_plan(samples, folds=folds, seed=seed, scale=scale, **_sizes(exact))
        with threadpool_limits(limits=1, user_api="blas"):
            result, bound = score_plan(plans[folds], float(np.exp(t)), cutoffs=HOLDOUT_CUTOFFS, units=False, ceiling=ceiling)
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
                         truncation=str(Truncation("relative", chosen.cutoff)), relative_se=relative_fold_se(chosen),
                         side_errors=chosen.side_errors)


def relative_fold_se(score: HoldoutScore) -> float:
    """``se / e`` of a score's held-out error: the relative spread carried to the extrapolated
    estimate, which scales the held-out error.

    Two independent sources, their variances added: the folds' (:attr:`HoldoutScore.fold_standard_error`,
    corrected for the folds' overlap: :func:`relume.core.noise_estimate.overlap_corrected_se`) and
    the random subsets of unsampled rows and lights scored (:attr:`HoldoutScore.standard_error`, 0
    where every one was scored). The subsets are drawn once and scored in every fold, so the
    folds' spread cannot show their draw's error; the draw is independent of the fold split, so the
    two errors' variances add.
    """
    from .noise_estimate import overlap_corrected_se

    h = score.holdout_error
    if not np.isfinite(h) or h <= 0:
        return float("nan")
    folds = 0 if score.fold_sums is None else int(np.shape(score.fold_sums[0])[0])
    fold_se = overlap_corrected_se(score.fold_standard_error, folds)
    return float(np.hypot(fold_se, score.standard_error) / h)
