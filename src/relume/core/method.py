"""The kernel Nyström method end to end: choose the kernel and the pseudoinverse rule, then
reconstruct (paper, section 3).

This is where the choices that need held-out scoring are made (:mod:`relume.core.holdout`): γ
(``gamma="auto"``) and the ``holdout`` pseudoinverse rule, which :func:`fit` resolves to a relative
cutoff before :func:`relume.core.nystrom.nystrom_fit` reconstructs. The held-out estimator scores
its own small pseudoinverses on subsets of the samples and imports neither, so the imports run
one way: ``nystrom, holdout <- method``. relume's default beyond the paper, interpolation or kernel
Nyström by their held-out estimates (:func:`relume_default`, :func:`probe_rows`), is here too.

References
----------
Wang et al. 2009, section 3 ("In summary, our kernel Nyström method works as follows").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, require
from .holdout import estimate_gamma_holdout, measures_A_twice, reconstruction_score, relative_fold_se, select_truncation
from .noise_estimate import BlockNoise, CaptureNoise, with_noise_estimate
from .kernel import GAMMA_BOUNDS, GammaEstimate, check_gamma, estimate_gamma_paper, kernel_map, rank_factor
from .linalg import DEFAULT_TRUNCATION, Truncation
from .nystrom import Model, nystrom_fit
from .samples import Samples

GAMMA_CHOICES = ("auto", "paper")


def parse_gamma(value, name: str = "gamma") -> str | float:
    """``"auto"``, ``"paper"`` or a float in :data:`relume.core.kernel.GAMMA_BOUNDS`, from a CLI or API value.

    A fixed γ outside the estimators' interval [1e-3, 1e3] is refused here, since a model store
    with such a γ is refused on load (:data:`relume.io.models.MODEL_GAMMA_RANGE`): ``f`` is
    numerically degenerate there in float32. ``name`` is the option the value came from
    (``"gamma"``, ``"stop-gamma"``), as the error names it.
    """
    if isinstance(value, str) and value in GAMMA_CHOICES:
        return value
    try:
        g = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 'auto', 'paper' or a number > 0, got {value!r}") from None
    require(np.isfinite(g) and g > 0, f"{name} must be 'auto', 'paper' or a number > 0, got {value!r}")
    lo, hi = GAMMA_BOUNDS
    require(lo <= g <= hi, f"{name} must be 'auto', 'paper' or a number in [{lo:g}, {hi:g}], got {value!r}")
    return g


def fit(samples: Samples, *, gamma: float = 1.0, truncation: Truncation = DEFAULT_TRUNCATION, seed: int = 0,
        validate: bool = True, coordinates: np.ndarray | None = None) -> Model:
    """Reconstruct from samples with a given kernel exponent (generalized or symmetric Nyström).

    Parameters
    ----------
    samples : Samples
    gamma : float, keyword-only
        The kernel exponent; 1 is plain Nyström (eq 5), other values the kernel Nyström method (eq 8).
    truncation : Truncation, keyword-only
        The pseudoinverse rule (eq 7). The default ``holdout`` rule is resolved here to the relative
        cutoff that best predicts held-out samples (:func:`relume.core.holdout.select_truncation`); its
        held-out error is kept in ``model.estimated_error``, against the clean transport
        (the captures' noise removed, :func:`capture_noise`), with ``estimated_noise``,
        ``estimated_error_interval`` and ``info["holdout_error"]`` (:mod:`relume.core.noise_estimate`).
    seed : int, keyword-only
        Seeds the held-out folds.
    coordinates : ndarray of shape (n, d), keyword-only, optional
        The lights' coordinates, for :func:`capture_noise`.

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
        folds = int(truncation.value)
        chosen = select_truncation(samples, gamma, folds=folds, seed=seed)
        truncation = Truncation("relative", chosen.cutoff)
        noise = capture_noise(samples, coordinates, seed=seed)
        info = _estimate_record(samples, gamma, chosen.cutoff, chosen, noise, seed=seed, folds=folds)
    model = nystrom_fit(samples, gamma=gamma, truncation=truncation, validate=False)
    return model.with_info(**info) if info else model


def capture_noise(samples: Samples, coordinates: np.ndarray | None = None, *, seed: int = 0) -> CaptureNoise:
    """The captures' noise from their two measurements of ``A`` and the columns' measured noise
    (:func:`relume.core.noise_estimate.capture_noise`): none for a symmetric capture, or one without
    rows whose rig did not measure its columns' noise (``A`` measured once). ``coordinates``: the
    lights' (default: their grid's, :func:`relume.core.interpolation.light_coordinates`)."""
    none = BlockNoise(0.0, 0.0, 0)
    no_rows = samples.rows is None or not len(samples.pixels)
    if samples.symmetric or (no_rows and samples.column_noise is None):
        return CaptureNoise(none, none, none, False)
    from .interpolation import interpolation_noise, light_coordinates

    if coordinates is None:
        coordinates = light_coordinates(tuple(samples.light_shape))
    return interpolation_noise(samples.columns, None if no_rows else samples.rows, samples.pixels, samples.lights,
                               samples.n_channels, coordinates, seed=seed, column_noise=samples.column_noise)


def _sides_noise(noise: CaptureNoise, side_errors) -> BlockNoise:
    """The noise in kernel Nyström's held-out estimate: its rows side's targets are rows, its columns
    side's columns, weighed equally (:attr:`relume.core.holdout_scoring.HoldoutScore.holdout_error`)."""
    if len(side_errors) != 2:  # a symmetric capture (one side) or none: A measured once
        return BlockNoise(0.0, 0.0, 0)
    return noise.for_sides(side_errors, (1.0, 1.0))


def _estimate_record(samples: Samples, gamma: float, cutoff: float, searched, noise: CaptureNoise, *, seed: int,
                     folds: int | None = None) -> dict:
    """The noise-aware estimate a kernel Nyström model records (:func:`relume.core.noise_estimate.with_noise_estimate`).

    ``searched`` is the held-out score the choice of γ and cutoff made (a
    :class:`~relume.core.holdout_scoring.HoldoutScore` or :class:`~relume.core.kernel.GammaEstimate`:
    ``relative_error`` or ``objective``, ``side_errors``, its relative standard error). Where the
    capture measured ``A`` twice (:func:`relume.core.holdout.measures_A_twice`) the estimate is
    rescored as the reconstruction predicts (:func:`relume.core.holdout.reconstruction_score`) and
    the searched one kept as ``comparison_error``: what :func:`relume_default` compares, its margins
    measured on it."""
    if isinstance(searched, GammaEstimate):
        value, rse, sides = searched.objective, searched.relative_se, searched.side_errors
    else:
        value, rse, sides = searched.relative_error, relative_fold_se(searched), searched.side_errors
    record = with_noise_estimate({}, value, rse, _sides_noise(noise, sides), noise.mean)
    if measures_A_twice(samples):
        kw = {} if folds is None else {"folds": folds}
        score = reconstruction_score(samples, gamma, cutoff, seed=seed, **kw)
        compared = record["estimated_error"]
        record = with_noise_estimate({}, score.relative_error, relative_fold_se(score), _sides_noise(noise, score.side_errors),
                                     noise.mean)
        record["comparison_error"] = compared
    return record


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


def kernel_nystrom(samples: Samples, *, gamma="auto", truncation: Truncation = DEFAULT_TRUNCATION, seed: int = 0,
                   coordinates: np.ndarray | None = None) -> Model:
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
    coordinates : ndarray of shape (n, d), keyword-only, optional
        The lights' coordinates, for the noise estimate (:func:`capture_noise`).

    Returns
    -------
    Model
        With ``info["gamma_estimate"]`` the :class:`~relume.core.kernel.GammaEstimate` and
        ``estimated_error`` the held-out estimate of eq 15 against the clean transport where
        one was made (:mod:`relume.core.noise_estimate`: with ``estimated_noise``,
        ``estimated_error_interval`` and ``info["holdout_error"]``).
    """
    samples.validate()
    estimate = estimate_gamma(samples, gamma, seed=seed)
    if estimate.truncation and truncation.rule == "holdout":
        model = fit(samples, gamma=estimate.gamma, truncation=Truncation.parse(estimate.truncation), validate=False)
        noise = capture_noise(samples, coordinates, seed=seed)
        cutoff = float(Truncation.parse(estimate.truncation).value)
        model = model.with_info(**_estimate_record(samples, estimate.gamma, cutoff, estimate, noise, seed=seed))
    else:
        model = fit(samples, gamma=estimate.gamma, truncation=truncation, seed=seed, validate=False, coordinates=coordinates)
    return model.with_info(gamma_estimate=estimate)


# ---- relume's default: interpolation, kernel Nyström or the smoothed row fit, chosen from the samples alone

#: The methods :func:`relume_default` chooses between (the names of ``relume evaluate --method``).
DEFAULT_CANDIDATES = ("interpolation", "kernel-nystrom", "smooth-nystrom")

#: Share of the probe's sampled lights held out as its targets (:func:`probe_rows`): a quarter
#: leaves three quarters to predict from, about the budget the probe compares the methods at.
PROBE_HOLDOUT = 0.25

#: Hold-out splits the probe pools (:func:`probe_rows`): two halve the noise of one split's
#: draw of targets at twice the cost of one kernel Nyström fit on the columns.
PROBE_SPLITS = 2

#: The least sampled lights a probe runs on: with fewer, the sub-capture it simulates (a few
#: rows and columns of the columns) is too small to rank the methods.
PROBE_MIN_LIGHTS = 16

#: How far apart two held-out estimates of *different* methods must be before the lower one is
#: believed, as a log ratio: the standard deviation of ``log(estimate / true)`` of (kernel-space)
#: interpolation minus that of kernel Nyström, paired over the same seed and budget, is 0.155 over
#: 40 pairs (shadow, interreflection, caustic, general at 32x32 lights, a development capture and the test
#: fixture, 100-400 images; 0.142 with marble's 8 added): ``python benchmarks/bench_budget.py
#: --from-json ...`` prints it as "paired estimate spread". Each estimate is calibrated on its own
#: held-out scheme (interpolation's has no blow-up term, kernel Nyström's has), so a gap smaller
#: than this says nothing about which model is better; 0.15 is that spread, rounded.
ESTIMATE_COMPARISON_SPREAD = 0.15


def _model_estimate(model: Model) -> float:
    """The estimate the choice compares: ``estimated_error``, or where a fit reads its estimate at
    the full capture size (the smoothed fit, interpolation:
    :func:`relume.core.noise_estimate.with_full_capture_estimate`) the estimate before that step,
    ``info["comparison_error"]``: the choice's margins were measured on those."""
    value = model.info.get("comparison_error", model.estimated_error)
    return float("inf") if value is None or not np.isfinite(value) else float(value)


def choose_method(candidates: dict, *, prefer: str | None = None, margin: float = 0.0) -> tuple[str, Model]:
    """The candidate model with the least held-out estimate (``estimated_error``), or a preferred one on a tie.

    Parameters
    ----------
    candidates : dict of str -> Model
        Method name to fitted model, e.g. ``{"interpolation": ..., "kernel-nystrom": ...}``.
    prefer : str, keyword-only, optional
        A candidate kept unless another's estimate is below its own by more than ``margin``.
    margin : float, keyword-only
        The tie band, a log ratio (:data:`ESTIMATE_COMPARISON_SPREAD`): ``prefer`` loses only to an
        estimate below ``exp(-margin)`` times its own.

    Returns
    -------
    (str, Model)
        The chosen name and model; the model's ``method`` is the name and ``candidates`` every
        candidate's estimate (ties go to ``prefer``, else the first candidate).
    """
    require(bool(candidates), "candidates must hold at least one model")
    require(prefer is None or prefer in candidates, f"prefer must be one of the candidates {tuple(candidates)}, got {prefer!r}")
    require(np.isfinite(margin) and margin >= 0, f"margin must be a log ratio >= 0, got {margin!r}")
    estimates = {name: _model_estimate(m) for name, m in candidates.items()}
    name = min(estimates, key=lambda k: estimates[k])
    if prefer is not None and np.isfinite(estimates[prefer]) and estimates[name] >= estimates[prefer] * np.exp(-margin):
        name = prefer
    model = candidates[name].with_info(method=name, candidates={k: (None if not np.isfinite(v) else v)
                                                                for k, v in estimates.items()})
    return name, model


#: The methods that fit the rows, among :func:`relume_default`'s candidates: the smoothed row fit
#: (:func:`relume.core.smooth_nystrom.smooth_nystrom`) and kernel Nyström (the paper's).
ROW_METHODS = ("smooth-nystrom", "kernel-nystrom")

#: How far below the smoothed fit's estimate kernel Nyström's must be for the default to take
#: kernel Nyström instead, as a log ratio (log 1.5). Over 152 paired trials (the same samples, 2
#: trials per budget: the README's rendered datasets at 100-400 images, its three cleaner 24x18
#: truths, and the clean truths of both noise modes; ``python benchmarks/bench_budget.py
#: --from-json ...`` prints them as "row methods", docs/validation.md "The smoothed row fit in the
#: default") the smoothed fit was worse than kernel Nyström in 4, by at most 1.17x, while its
#: held-out estimate was the higher of the two in 82 (its scheme scores held-out pixels from their
#: noisy columns, which kernel Nyström's does not), at most 1.36x kernel Nyström's where it was the
#: better fit: the lower estimate would pick the worse fit in 80 of 152, this rule in the 4.
#: Kernel Nyström keeps the cases the smoothed fit's ridge cannot reach, an exactly low-rank
#: transport that it reconstructs exactly.
ROW_COMPARISON_MARGIN = float(np.log(1.5))


def choose_row_method(estimates: dict) -> str:
    """The row method :func:`relume_default` takes, from the candidates' held-out estimates.

    ``"smooth-nystrom"`` unless ``"kernel-nystrom"``'s estimate is below its own by more than
    :data:`ROW_COMPARISON_MARGIN`; ``"kernel-nystrom"`` when the smoothed fit was not fitted or
    has no finite estimate.

    Parameters
    ----------
    estimates : dict of str -> float
        Method name to held-out estimate (``inf`` for none), among :data:`ROW_METHODS`.
    """
    smooth = estimates.get("smooth-nystrom")
    if smooth is None or not np.isfinite(smooth):
        return "kernel-nystrom"
    kn = estimates.get("kernel-nystrom", np.inf)
    return "kernel-nystrom" if kn < smooth * np.exp(-ROW_COMPARISON_MARGIN) else "smooth-nystrom"


def smooth_gammas(gamma="auto") -> tuple[float, ...]:
    """The γ grid of the smoothed row fit for a γ rule: a number fixes it, ``"auto"`` and
    ``"paper"`` leave its own held-out choice (:data:`relume.core.smooth_nystrom.SMOOTH_GAMMAS`)."""
    from .smooth_nystrom import SMOOTH_GAMMAS

    g = parse_gamma(gamma)
    return (g,) if isinstance(g, float) else SMOOTH_GAMMAS


def smooth_applies(samples: Samples, coordinates: np.ndarray | None = None) -> bool:
    """Whether :func:`relume_default` also fits the smoothed row fit: rows (or a symmetric capture)
    with at least 2 sampled pixels and 2 sampled lights, on at most
    :func:`relume.core.smooth_nystrom.smooth_light_limit` lights (16384 on a regular grid of
    ``coordinates``, whose Laplacian eigenbasis is a DCT; 4096 otherwise, a dense eigenbasis)."""
    from .smooth_nystrom import smooth_light_limit

    r = len(samples.lights) if samples.symmetric else len(samples.pixels)
    return samples.n <= smooth_light_limit(coordinates, samples.light_shape) and r >= 2 and len(samples.lights) >= 2


#: The fewest sampled pixels and lights for :func:`relume_default`'s paired comparison (two per fold).
PAIRED_MIN_SAMPLES = 8


def relume_default(samples: Samples, coordinates: np.ndarray, *, gamma="auto", seed: int = 0,
                   paired_choice: bool = True) -> Model:
    """relume's default reconstruction: interpolation or a row fit, whichever the samples predict better.

    All are fitted to the same samples. The two row fits use the rows and columns: the smoothed row
    fit (:func:`relume.core.smooth_nystrom.smooth_nystrom`: Nyström's coefficients fit to the rows,
    pulled toward the interpolation weights and smooth over the light plane; beyond the paper;
    where :func:`smooth_applies`) and kernel Nyström (:func:`kernel_nystrom`, the paper's method).
    Interpolation over the light plane
    (:func:`relume.core.interpolation.interpolation_model`, in kernel space with the γ its held-out
    estimate prefers, γ = 1 among them) to the columns, the rows kept as measured. Each has its own
    held-out estimate of eq 15. A capture with rows keeps a row fit unless interpolation's estimate
    is below both row fits' by more than :data:`ESTIMATE_COMPARISON_SPREAD`
    (:func:`interpolation_beats_rows`); the row fit is then the smoothed one unless kernel Nyström's
    estimate is lower by more than :data:`ROW_COMPARISON_MARGIN` (:func:`choose_row_method`, which
    says why). Rows are captured only once the equal-images comparison on
    the columns (:func:`probe_rows`, both methods scored on the same targets) says they pay; the
    two estimates here come from different held-out schemes on different captures (interpolation
    from half the images), and a gap within their spread cannot overturn that comparison. A
    symmetric capture (every image a row and a column, no probe) takes the smaller estimate.

    With ``paired_choice`` (the default) and rows of at least :data:`PAIRED_MIN_SAMPLES` pixels
    and lights, a paired comparison checks that choice: every candidate refit on the same reduced
    captures and scored on the same held-out entries (:func:`paired_fold_errors`). The rules'
    choice stands unless its paired difference from the least error exceeds :data:`PAIRED_Z`
    standard errors; then the least error, or a candidate the comparison cannot tell from it and
    whose error is more certain, is taken (:func:`choose_paired`). ``info["paired"]`` records it.

    Parameters
    ----------
    samples : Samples
        Columns and rows (a capture with no rows is interpolated).
    coordinates : ndarray of shape (n, d)
        The lights' coordinates (:func:`relume.core.interpolation.light_coordinates`).
    gamma : keyword-only
        Kernel Nyström's γ rule (see :func:`estimate_gamma`); a number also fixes the smoothed fit's γ.
    seed : int, keyword-only

    Returns
    -------
    Model
        With ``method`` (``"interpolation"``, ``"smooth-nystrom"`` or ``"kernel-nystrom"``),
        ``candidates`` (every candidate's estimate) and ``estimated_error``.
    """
    from .interpolation import interpolation_model
    from .smooth_nystrom import smooth_nystrom

    candidates = {"interpolation": interpolation_model(
        samples.columns, samples.lights, samples.image_shape, samples.light_shape, coordinates,
        rows=None if samples.symmetric or not len(samples.pixels) else samples.rows,
        pixels=None if samples.symmetric or not len(samples.pixels) else samples.pixels, seed=seed, gamma="auto",
        column_noise=samples.column_noise)}
    if not (samples.symmetric or len(samples.pixels)):
        return choose_method(candidates)[1]
    candidates["kernel-nystrom"] = kernel_nystrom(samples, gamma=gamma, seed=seed, coordinates=coordinates)
    if smooth_applies(samples, coordinates):
        candidates["smooth-nystrom"] = smooth_nystrom(samples, coordinates, seed=seed, gammas=smooth_gammas(gamma))
    estimates = {name: _model_estimate(m) for name, m in candidates.items()}
    paired = None
    ahead = interpolation_beats_rows(estimates, margin=0.0 if samples.symmetric else ESTIMATE_COMPARISON_SPREAD)
    name = "interpolation" if ahead else choose_row_method(estimates)
    if paired_choice and not samples.symmetric and min(len(samples.pixels), len(samples.lights)) >= PAIRED_MIN_SAMPLES:
        E, T = paired_fold_errors(samples, coordinates, candidates, seed=seed)
        name, paired = choose_paired(E, T, prefer=name)
    return candidates[name].with_info(method=name, candidates={k: (None if not np.isfinite(v) else v) for k, v in estimates.items()},
                                      **({"paired": paired} if paired is not None else {}))


def interpolation_beats_rows(estimates: dict, *, margin: float) -> bool:
    """Whether interpolation's held-out estimate is below every row method's by more than ``margin`` (a log ratio).

    The lower of the row methods' estimates is compared: the interpolation-against-rows spread
    (:data:`ESTIMATE_COMPARISON_SPREAD`) was measured against kernel Nyström's estimate, and the
    smoothed fit's is the more pessimistic of the two (:data:`ROW_COMPARISON_MARGIN`), so
    comparing it alone would hand interpolation captures whose rows pay. Which row fit is then
    taken is :func:`choose_row_method`'s.

    Parameters
    ----------
    estimates : dict of str -> float
        ``"interpolation"`` and at least one of :data:`ROW_METHODS`, to held-out estimates (``inf``: none).
    margin : float >= 0, keyword-only
    """
    rows = [estimates[m] for m in ROW_METHODS if m in estimates and np.isfinite(estimates[m])]
    interp = estimates.get("interpolation", np.inf)
    if not rows:
        return bool(np.isfinite(interp))
    return bool(interp < min(rows) * np.exp(-margin))


@dataclass(frozen=True)
class Probe:
    """Interpolation against kernel Nyström at equal images on a capture's columns alone (:func:`probe_rows`).

    Attributes
    ----------
    interpolation_error, nystrom_error : float
        Eq 15's measure on the probe's targets.
    images : int
        The images each method used in the probe.
    rows_pay : bool
        Kernel Nyström predicted the targets better: spend the next images on rows.
    """

    interpolation_error: float
    nystrom_error: float
    images: int
    rows_pay: bool

    def record(self) -> dict:
        return {"interpolation_error": self.interpolation_error, "nystrom_error": self.nystrom_error,
                "images": self.images, "rows_pay": self.rows_pay}


def _kernel_interpolation(columns: np.ndarray, keep: np.ndarray, held: np.ndarray, coordinates: np.ndarray, *,
                          seed: int) -> np.ndarray:
    """Columns ``held`` interpolated from columns ``keep`` in kernel space, γ chosen by the held-out estimate."""
    from .interpolation import interpolation_gamma, kernel_interpolate

    scale = float(np.max(columns[:, keep])) or 1.0
    g, _ = interpolation_gamma(columns[:, keep], keep, coordinates, seed=seed, scale=scale)
    return kernel_interpolate(columns[:, keep], keep, held, coordinates, gamma=g, scale=scale)


def probe_rows(columns: np.ndarray, lights: np.ndarray, image_shape, coordinates: np.ndarray, *, gamma="auto",
               seed: int = 0, splits: int = PROBE_SPLITS, holdout: float = PROBE_HOLDOUT) -> Probe:
    """Would rows pay for themselves? Both methods at equal images on the columns alone.

    The sampled columns ``C`` ``(m, c)`` are themselves a light transport matrix over ``c`` lights,
    fully known, so a capture of *it* can be simulated without another image: hold out a share of
    its lights as targets ``H``; interpolation predicts them from the other ``k`` lights (in kernel
    space, with the γ its held-out estimate prefers on those lights, as :func:`relume_default`'s); kernel
    Nyström from ``k/2`` of them (the first in capture order, which for the Sobol sequence of
    :func:`relume.capture.sampling.next_lights` are themselves spread over the plane) and ``k/2``
    pixels, whose rows of this smaller matrix are their values under every sampled light, also in
    ``C``. Both spend ``k`` images; their errors on ``H`` (at the pixels Nyström did not sample)
    say which method the next images serve better. Errors are pooled over ``splits`` draws of ``H``.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    lights : ndarray of shape (c,), int
        The sampled lights, in the order they were captured.
    image_shape : (H, W, C)
    coordinates : ndarray of shape (n, d)
        Every light's coordinates (:func:`relume.core.interpolation.light_coordinates`).
    gamma, seed : keyword-only
        Kernel Nyström's γ rule; the seed of the splits and of the probe's pixels.

    Returns
    -------
    Probe
    """
    from .metrics import squared_error_sums

    lights = np.asarray(lights, dtype=np.int64)
    c = lights.size
    H, W, Ch = (int(s) for s in image_shape)
    require(c >= PROBE_MIN_LIGHTS, f"a probe needs at least {PROBE_MIN_LIGHTS} sampled lights, got {c}")
    rng = np.random.default_rng(seed)
    sums = np.zeros((2, 2))  # (method, [squared error, squared truth])
    images = 0
    local = coordinates[lights]
    for _ in range(int(splits)):
        held = np.sort(rng.choice(c, max(1, int(round(holdout * c))), replace=False))
        keep = np.setdiff1d(np.arange(c), held)  # capture order is index order
        k = keep.size
        r = k // 2
        pixels = np.sort(rng.choice(H * W, r, replace=False))
        rows_idx = (pixels[:, None] * Ch + np.arange(Ch)).ravel()
        sub_lights = keep[: k - r]
        sub = Samples(columns[:, sub_lights], np.ascontiguousarray(columns[rows_idx]), pixels, sub_lights,
                      (H, W, Ch), (c,), False)
        truth = columns[:, held]
        nys = kernel_nystrom(sub, gamma=gamma, seed=seed).block(0, columns.shape[0], held)
        interp = _kernel_interpolation(columns, keep, held, local, seed=seed)
        for i, pred in enumerate((interp, nys)):
            e, t = squared_error_sums(truth, pred, sampled_rows=rows_idx)
            sums[i] += (e, t)
        images = k
    errors = np.sqrt(sums[:, 0] / np.maximum(sums[:, 1], 1e-300))
    return Probe(float(errors[0]), float(errors[1]), int(images), bool(errors[1] < errors[0]))


# ---- the default's choice by paired folds: every candidate refit on the same reduced captures, scored on the same entries

#: Folds of :func:`paired_fold_errors`: each holds out a quarter of the sampled pixels and lights.
PAIRED_FOLDS = 4

#: Standard errors a paired difference must exceed before one candidate is believed better than
#: another (:func:`choose_paired`): one, the usual bar of cross-validation's "one standard error" rule
#: (Hastie, Tibshirani and Friedman 2009, section 7.10).
PAIRED_Z = 1.0

#: Most unsampled flat rows :func:`paired_fold_errors` scores (drawn uniformly).
PAIRED_ROWS = 4096


def paired_difference(squared_a: np.ndarray, squared_b: np.ndarray, squared_truth: np.ndarray) -> tuple[float, float]:
    """The difference of two candidates' held-out errors on the same folds, and its standard error.

    Parameters
    ----------
    squared_a, squared_b : ndarray of shape (K,)
        Per fold, each candidate's sum of squared errors on the fold's held-out entries (the same entries).
    squared_truth : ndarray of shape (K,)
        Per fold, their sum of squared truth.

    Returns
    -------
    (float, float)
        ``e_a - e_b`` with ``e = sqrt(Σ_k E_k / Σ_k T_k)`` (eq 15's ratio), and the delete-one-fold
        jackknife's standard error of the difference (the folds are paired, so what every candidate
        finds hard in a fold cancels); inf with fewer than 2 folds.
    """
    Ea, Eb, T = (np.asarray(x, dtype=np.float64) for x in (squared_a, squared_b, squared_truth))
    K = T.size
    tot = float(T.sum())
    if tot <= 0:
        return 0.0, float("inf")
    d = float(np.sqrt(Ea.sum() / tot) - np.sqrt(Eb.sum() / tot))
    if K < 2 or np.any(tot - T <= 0):
        return d, float("inf")
    rest = tot - T
    loo = np.sqrt((Ea.sum() - Ea) / rest) - np.sqrt((Eb.sum() - Eb) / rest)
    return d, float(np.sqrt((K - 1) / K * np.sum((loo - loo.mean()) ** 2)))


def choose_paired(squared_errors: dict, squared_truth: np.ndarray, *, z: float = PAIRED_Z,
                  prefer: str | None = None) -> tuple[str, dict]:
    """The candidate a paired comparison supports: the least error, or among those it cannot tell from it, ``prefer`` or the most certain.

    Parameters
    ----------
    squared_errors : dict of str -> ndarray of shape (K,)
        Per candidate, per fold, the sum of squared errors (:func:`paired_fold_errors`).
    squared_truth : ndarray of shape (K,)
    z : float, keyword-only
        :data:`PAIRED_Z`.
    prefer : str, keyword-only, optional
        The choice without the comparison (the rules of :func:`relume_default`), kept while the
        comparison cannot tell it from the least error.

    Returns
    -------
    (str, dict)
        The name, and per candidate ``{"error", "difference", "standard_error", "relative_se"}``:
        its paired error, its difference from the least one with that difference's standard
        error, and its own error's relative standard error (:func:`relume.core.noise_estimate.fold_standard_error`).
        Candidates whose difference from the least is within ``z`` standard errors cannot be told
        from it. Of those, ``prefer`` is kept where it is one: the comparison overturns a choice
        only on evidence. Else the one whose error has the least relative standard error is taken:
        where the folds cannot rank the fits, the one whose error varies least from fold to fold is
        the one least likely to be far off on the entries no fold scored.
    """
    from .noise_estimate import fold_standard_error

    T = np.asarray(squared_truth, dtype=np.float64)
    tot = max(float(T.sum()), 1e-300)
    errors = {k: float(np.sqrt(np.sum(v) / tot)) for k, v in squared_errors.items()}
    best = min(errors, key=errors.get)
    out = {}
    for k, v in squared_errors.items():
        d, se = paired_difference(v, squared_errors[best], T)
        rse = fold_standard_error(np.asarray(v)[:, None], T[:, None]) / errors[k] if errors[k] > 0 else 0.0
        out[k] = {"error": errors[k], "difference": d, "standard_error": se, "relative_se": float(rse)}
    tied = [k for k in out if out[k]["difference"] <= z * out[k]["standard_error"]]
    name = prefer if prefer in tied else min(tied, key=lambda k: (out[k]["relative_se"], errors[k]))
    return name, out


def _refit(name: str, model: Model, reduced: Samples, coordinates: np.ndarray) -> Model:
    """``model``'s method with its chosen settings (γ, cutoff, λ, μ, design) on a reduced capture."""
    from .interpolation import interpolation_model
    from .smooth_nystrom import smooth_nystrom

    if name == "interpolation":
        return interpolation_model(reduced.columns, reduced.lights, reduced.image_shape, reduced.light_shape, coordinates,
                                   estimate=False, gamma=float(model.gamma))
    if name == "smooth-nystrom":
        info = model.info
        return smooth_nystrom(reduced, coordinates, gammas=(float(model.gamma),), lambdas=(float(info["lambda"]),),
                              mus=(float(info["mu"]),), designs=(str(info.get("design", "rows")),))
    return nystrom_fit(reduced, gamma=float(model.gamma), truncation=Truncation.parse(model.truncation), validate=False)


def paired_fold_errors(samples: Samples, coordinates: np.ndarray, candidates: dict, *, folds: int = PAIRED_FOLDS,
                       seed: int = 0, rows: int = PAIRED_ROWS) -> tuple[dict, np.ndarray]:
    """Every candidate refit on the same reduced captures and scored on the same held-out entries (eq 15's block).

    Holding out pixel fold ``i`` and light fold ``i`` (paired, as :mod:`relume.core.holdout_scoring`
    does) leaves a smaller capture of the same aspect; each candidate is refit on it with the
    settings it chose on the full capture (:func:`_refit`) and predicts the held-out lights'
    columns at the unsampled pixels (a uniform subset of at most ``rows`` flat rows): entries of
    eq 15's block for that capture, the same for every candidate, measured by the columns, whose
    noise is the same for every candidate and so drops out of their differences.

    Returns
    -------
    (dict of str -> ndarray of shape (K,), ndarray of shape (K,))
        Per candidate, per fold, the sum of squared errors; per fold, the sum of squared truth.
    """
    from .samples import sampled_rows

    rng = np.random.default_rng([seed, 6])
    r, c, Cn = len(samples.pixels), len(samples.lights), samples.n_channels
    K = max(2, min(int(folds), r, c))
    unsampled = np.ones(samples.m, dtype=bool)
    unsampled[samples.row_index] = False
    free = np.flatnonzero(unsampled)
    if free.size > rows:
        free = np.sort(rng.choice(free, rows, replace=False))
    E = {k: np.zeros(K) for k in candidates}
    T = np.zeros(K)
    for f, (held_p, held_l) in enumerate(zip(np.array_split(rng.permutation(r), K), np.array_split(rng.permutation(c), K))):
        keep_p, keep_l = np.setdiff1d(np.arange(r), held_p), np.setdiff1d(np.arange(c), held_l)
        reduced = Samples(np.ascontiguousarray(samples.columns[:, keep_l]),
                          np.ascontiguousarray(samples.rows[sampled_rows(keep_p, Cn)]),
                          samples.pixels[keep_p], samples.lights[keep_l], samples.image_shape, samples.light_shape, False)
        truth = np.asarray(samples.columns[free][:, held_l], dtype=np.float64)
        T[f] = float(np.sum(truth**2))
        for name, model in candidates.items():
            pred = np.asarray(_refit(name, model, reduced, coordinates).block(0, samples.m, samples.lights[held_l])[free],
                              dtype=np.float64)
            E[name][f] = float(np.sum((pred - truth) ** 2))
    return E, T
