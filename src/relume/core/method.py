"""The kernel Nyström method end to end: choose the kernel and the pseudoinverse rule, then
reconstruct (paper, section 3).

This is where the choices that need held-out scoring are made (:mod:`relume.core.holdout`): γ
(``gamma="auto"``) and the ``holdout`` pseudoinverse rule, which :func:`fit` resolves to a relative
cutoff before :func:`relume.core.nystrom.nystrom_fit` reconstructs. The held-out estimator itself
fits with :func:`~relume.core.nystrom.nystrom_fit`, so the imports run one way:
``nystrom <- holdout <- method``.

References
----------
Wang et al. 2009, section 3 ("In summary, our kernel Nyström method works as follows").
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .holdout import estimate_gamma_holdout, select_truncation
from .kernel import GAMMA_BOUNDS, GammaEstimate, check_gamma, estimate_gamma_paper, kernel_map, rank_factor
from .linalg import DEFAULT_TRUNCATION, Truncation
from .nystrom import Model, nystrom_fit
from .samples import Samples

GAMMA_CHOICES = ("auto", "paper")


def parse_gamma(value) -> str | float:
    """``"auto"``, ``"paper"`` or a float in :data:`relume.core.kernel.GAMMA_BOUNDS`, from a CLI or API value.

    A fixed γ outside the estimators' interval [1e-3, 1e3] is refused here, since a model store
    with such a γ is refused on load (:data:`relume.io.models.MODEL_GAMMA_RANGE`): ``f`` is
    numerically degenerate there in float32.
    """
    if isinstance(value, str) and value in GAMMA_CHOICES:
        return value
    try:
        g = check_gamma(float(value))
    except (TypeError, ValueError):
        raise InputError(f"gamma must be 'auto', 'paper' or a number > 0, got {value!r}") from None
    lo, hi = GAMMA_BOUNDS
    if not lo <= g <= hi:
        raise InputError(f"gamma must be 'auto', 'paper' or a number in [{lo:g}, {hi:g}], got {value!r}")
    return g


def fit(samples: Samples, *, gamma: float = 1.0, truncation: Truncation = DEFAULT_TRUNCATION, seed: int = 0,
        validate: bool = True) -> Model:
    """Reconstruct from samples with a given kernel exponent (generalized or symmetric Nyström).

    Parameters
    ----------
    samples : Samples
    gamma : float, keyword-only
        The kernel exponent; 1 is plain Nyström (eq 5), other values the kernel Nyström method (eq 8).
    truncation : Truncation, keyword-only
        The pseudoinverse rule (eq 7). The default ``holdout`` rule is resolved here to the relative
        cutoff that best predicts held-out samples (:func:`relume.core.holdout.select_truncation`); its
        held-out error is kept in ``model.info["estimated_error"]``.
    seed : int, keyword-only
        Seeds the held-out folds.

    Returns
    -------
    Model

    Notes
    -----
    Generalized (eq 5, 8): :math:`f(T) \\approx f(C)\\, f(A)^+ f(R)`. Symmetric (eq 2), per channel:
    :math:`f(T_{ch}) \\approx f(C_{ch})\\, f(A_{ch})^+ f(C_{ch})^T` with :math:`A_{ch}` symmetrised
    (:func:`relume.core.nystrom.nystrom_fit`).
    """
    if validate:
        samples.validate()
    gamma = check_gamma(gamma)
    info = {}
    if truncation.rule == "holdout":
        chosen = select_truncation(samples, gamma, folds=int(truncation.value), seed=seed)
        truncation = Truncation("relative", chosen.cutoff)
        info["estimated_error"] = chosen.relative_error
    model = nystrom_fit(samples, gamma=gamma, truncation=truncation, validate=False)
    model.info.update(info)
    return model


def estimate_gamma(samples: Samples, gamma="auto", *, seed: int = 0) -> GammaEstimate:
    """Choose the kernel exponent for a set of samples.

    Parameters
    ----------
    samples : Samples
    gamma : {"auto", "paper"} or float
        ``"auto"``: the held-out estimator (:func:`relume.core.holdout.estimate_gamma_holdout`);
        ``"paper"``: eq 12-14 as written (:func:`relume.core.kernel.estimate_gamma_paper`);
        a number: that γ (1 is plain Nyström).

    Returns
    -------
    GammaEstimate
    """
    gamma = parse_gamma(gamma)
    if gamma == "auto":
        return estimate_gamma_holdout(samples, seed=seed)
    A = samples.columns[samples.row_index]
    scale = samples.scale
    if gamma == "paper":
        return estimate_gamma_paper(A, scale=scale)
    fA = kernel_map(A, gamma, scale, dtype=np.float64)
    return GammaEstimate(float(gamma), float("nan"), rank_factor(fA), float("nan"), 0, "fixed")


def kernel_nystrom(samples: Samples, *, gamma="auto", truncation: Truncation = DEFAULT_TRUNCATION, seed: int = 0) -> Model:
    """Estimate the kernel, map the samples, reconstruct with Nyström, invert (eq 8).

    Parameters
    ----------
    samples : Samples
        Columns and rows (columns only if symmetric) of the transport matrix.
    gamma : {"auto", "paper"} or float, keyword-only
        How to choose γ (see :func:`estimate_gamma`); ``gamma=1`` is plain Nyström.
    truncation : Truncation, keyword-only
        The pseudoinverse rule. With ``gamma="auto"`` and the default ``holdout`` rule, γ and the
        cutoff are chosen together.

    Returns
    -------
    Model
        With ``info["gamma_estimate"]`` the :class:`~relume.core.kernel.GammaEstimate` and
        ``info["estimated_error"]`` the held-out estimate of eq 15 where one was made.
    """
    samples.validate()
    estimate = estimate_gamma(samples, gamma, seed=seed)
    if estimate.truncation and truncation.rule == "holdout":
        model = fit(samples, gamma=estimate.gamma, truncation=Truncation.parse(estimate.truncation), validate=False)
        model.info["estimated_error"] = estimate.objective
    else:
        model = fit(samples, gamma=estimate.gamma, truncation=truncation, seed=seed, validate=False)
    model.info["gamma_estimate"] = estimate
    return model
