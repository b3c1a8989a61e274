"""Interpolation over the light plane: the images under unsampled lights from the sampled lights'
images alone, as a :class:`~relume.core.nystrom.Model`, with its own held-out estimate.

This is the simplest alternative to the kernel Nyström method at equal images (every image a
column): "directly interpolating the nearby sample images" (paper, Figure 11e). The interpolant is
a thin-plate spline with a degree-1 polynomial term over the light coordinates, which is linear
in the data: the image under light ``j`` is ``C w_j`` with weights ``w_j`` that depend on the
light positions only. Stacking them gives ``W`` of shape ``(c, n)``, and ``T ≈ C W`` is a model of
the same form as Nyström's ``T ≈ f⁻¹(f(C) Q)`` with ``γ = 1``, ``Q = W`` and no rows, so every tool
that relights a stored model (``relume render``, the viewer) relights an interpolation model too.

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, section 5.3 (Figure 11e), equation 15.
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from .kernel import sample_scale
from .nystrom import Model
from .samples import sampled_rows

#: Directions of the light positions with less spread than this fraction of the largest are
#: dropped before interpolating: lights on a plane given as 3-D points span 2 dimensions, and a
#: degree-1 polynomial term over a flat direction is singular.
FLAT_DIRECTION_TOLERANCE = 1e-9

#: The ``truncation`` field of an interpolation model (it inverts nothing).
INTERPOLATION_RULE = "interpolation"

#: The kernel exponents interpolation in kernel space chooses among (``gamma="auto"``,
#: :func:`interpolation_model`): ``f(x) = (x / scale)^γ`` (eq 8) flattens the bright peaks and
#: sharp falls of an image's values along the light plane, so a spline through ``f(C)`` overshoots
#: less than one through ``C``. γ = 1 is plain interpolation; below 1/8 the inverse map
#: ``x^{1/γ}`` (an 8th power and more) turns the spline's small errors in dark entries into large
#: ones. Measured: docs/ideas.md (γ = 1/4-1/8 gives 0.87-0.95x the
#: error of γ = 1 on interreflection and a development capture at 100-200 images; the held-out estimate keeps
#: γ = 1 on the shadow scene, where smaller γ is worse).
INTERPOLATION_GAMMAS = (1.0, 0.5, 0.25, 0.125)

#: Folds of the held-out estimate (:func:`interpolation_holdout_error`): each fold's lights are
#: predicted from the other 90 %, as the Nyström estimator's ten folds (:mod:`relume.core.holdout`).
INTERPOLATION_FOLDS = 10

#: The second fold count of the interpolation's estimate (:func:`interpolation_model`): predictions
#: from four fifths of the lights beside nine tenths, read at the full capture through a power law
#: (:func:`relume.core.noise_estimate.with_full_capture_estimate`).
INTERPOLATION_EXTRAPOLATION_FOLDS = 5


def light_coordinates(light_shape: tuple[int, ...], light_positions: np.ndarray | None = None) -> np.ndarray:
    """Coordinates of every light for interpolation, ``(n, d)``.

    Parameters
    ----------
    light_shape : (Ly, Lx) or (L,)
    light_positions : ndarray of shape light_shape + (3,), optional
        Positions on the plane or unit directions; default the grid indices ``(lx, ly)`` (or ``(l,)``).

    Returns
    -------
    ndarray of shape (n, d), float64
        Centred and rotated onto the directions the lights actually span (``d`` <= 3).
    """
    n = int(np.prod(light_shape))
    if light_positions is None:
        grids = np.meshgrid(*[np.arange(s, dtype=np.float64) for s in light_shape], indexing="ij")
        P = np.stack([g.ravel() for g in grids[::-1]], axis=1)
    else:
        P = np.asarray(light_positions, dtype=np.float64).reshape(n, -1)
    if n < 2:
        return (P - P.mean(axis=0))[:, :1]
    mean, basis = light_frame(P)
    return (P - mean) @ basis


def light_frame(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frame :func:`light_coordinates` puts lights in: their mean and the directions they span.

    Parameters
    ----------
    positions : ndarray of shape (n, p), n >= 2

    Returns
    -------
    mean : ndarray of shape (p,)
    basis : ndarray of shape (p, d)
        Orthonormal; the coordinates of any point ``x`` (a light, or a query between lights) are
        ``(x - mean) @ basis``. Directions of less spread than :data:`FLAT_DIRECTION_TOLERANCE`
        of the largest are dropped.
    """
    P = np.asarray(positions, dtype=np.float64)
    mean = P.mean(axis=0)
    _, s, Vt = np.linalg.svd(P - mean, full_matrices=False)
    keep = s > FLAT_DIRECTION_TOLERANCE * max(s[0], 1e-300)
    return mean, Vt[keep].T


def _check_sampled(sampled: np.ndarray, coordinates: np.ndarray) -> None:
    d = coordinates.shape[1]
    require(sampled.size >= d + 1, f"interpolation needs at least {d + 1} sampled lights (d + 1 for d={d} light dimensions), got {sampled.size}")


def interpolation_weights(sampled: np.ndarray, targets: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """The weights ``W`` with ``image(target j) = Σ_i C[:, i] W[i, j]`` of the thin-plate spline.

    Parameters
    ----------
    sampled : ndarray of shape (c,), int
        The sampled lights.
    targets : ndarray of shape (k,), int
        Lights to predict.
    coordinates : ndarray of shape (n, d)
        From :func:`light_coordinates`.

    Returns
    -------
    ndarray of shape (c, k), float64
        The spline fitted to the identity (the interpolant is linear in the data), read at the targets.
    """
    from scipy.interpolate import RBFInterpolator

    sampled = np.asarray(sampled, dtype=np.int64)
    targets = np.asarray(targets, dtype=np.int64)
    _check_sampled(sampled, coordinates)
    rbf = RBFInterpolator(coordinates[sampled], np.eye(sampled.size), kernel="thin_plate_spline", degree=1)
    return rbf(coordinates[targets]).T


def interpolate_lights(columns: np.ndarray, sampled: np.ndarray, targets: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """Images under the target lights interpolated from the sampled lights' images.

    A thin-plate spline with a degree-1 polynomial term (``scipy.interpolate.RBFInterpolator``)
    over the light coordinates: it reproduces any image that varies linearly with the light
    position exactly, inside and outside the sampled lights' hull. Negative values (no radiance
    is negative) are clamped to 0.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        The sampled columns ``C``.
    sampled : ndarray of shape (c,), int
        Their light indices.
    targets : ndarray of shape (k,), int
        Light indices to predict.
    coordinates : ndarray of shape (n, d)
        From :func:`light_coordinates`.

    Returns
    -------
    ndarray of shape (m, k), float32
    """
    sampled = np.asarray(sampled, dtype=np.int64)
    targets = np.asarray(targets, dtype=np.int64)
    require(columns.shape[1] == sampled.size, f"columns must have one column per sampled light ({sampled.size}), got {columns.shape[1]}")
    _check_sampled(sampled, coordinates)
    if targets.size == 0:
        return np.zeros((columns.shape[0], 0), dtype=np.float32)
    W = interpolation_weights(sampled, targets, coordinates)
    out = np.asarray(columns, dtype=np.float64) @ W
    return np.maximum(out, 0.0).astype(np.float32)


def interpolation_matrix(columns: np.ndarray, sampled: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """The whole flat matrix from sampled columns alone: measured at sampled lights, interpolated elsewhere.

    Returns
    -------
    ndarray of shape (m, n), float32
    """
    n = coordinates.shape[0]
    sampled = np.asarray(sampled, dtype=np.int64)
    missing = np.setdiff1d(np.arange(n), sampled)
    out = np.empty((columns.shape[0], n), dtype=np.float32)
    out[:, sampled] = columns
    out[:, missing] = interpolate_lights(columns, sampled, missing, coordinates)
    return out


def interpolation_holdout_error(columns: np.ndarray, sampled: np.ndarray, coordinates: np.ndarray, *,
                                folds: int = INTERPOLATION_FOLDS, seed: int = 0, gamma: float = 1.0,
                                scale: float | None = None) -> float:
    """Held-out estimate of the interpolation's error: predict each fold of sampled lights from the rest.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    sampled : ndarray of shape (c,), int
    coordinates : ndarray of shape (n, d)
    folds : int, keyword-only
    seed : int, keyword-only
        Seeds the folds.
    gamma, scale : float, keyword-only
        Interpolate in kernel space, ``f(x) = (x / scale)^γ`` (scale: the largest value of
        ``columns`` by default), and score the mapped-back images; γ = 1 is plain interpolation.

    Returns
    -------
    float
        The pooled relative error (eq 15's measure) of the held-out lights' predicted images: an
        estimate for a capture of ``1 - 1/folds`` the lights, so slightly pessimistic. NaN when too
        few lights are sampled for any fold to be predicted (fewer than ``d + 2``).
    """
    sums = interpolation_holdout_sums(columns, sampled, coordinates, folds=folds, seed=seed, gamma=gamma, scale=scale)
    if sums.shape[0] == 0:  # no fold left enough lights to interpolate from: nothing to estimate with
        return float("nan")
    se, st = float(sums[:, 0].sum()), float(sums[:, 1].sum())
    return float(np.sqrt(se / st)) if st > 0 else 0.0


def interpolation_holdout_sums(columns: np.ndarray, sampled: np.ndarray, coordinates: np.ndarray, *,
                               folds: int = INTERPOLATION_FOLDS, seed: int = 0, gamma: float = 1.0,
                               scale: float | None = None, skip_rows: np.ndarray | None = None) -> np.ndarray:
    """Per fold, the squared error and squared truth of :func:`interpolation_holdout_error` (same parameters).

    ``skip_rows``: rows of ``columns`` not scored, the sampled pixels' of a capture with rows, which
    the model keeps as measured (eq 15's block leaves them out, as the truth's score does).

    Returns
    -------
    ndarray of shape (K', 2)
        One row per fold scored (those that left at least ``d + 1`` lights to interpolate from):
        what the pooled error and its folds' spread
        (:func:`relume.core.noise_estimate.fold_standard_error`) are computed from.
    """
    sampled = np.asarray(sampled, dtype=np.int64)
    c = sampled.size
    rng = np.random.default_rng(seed)
    out = []
    gamma = float(gamma)
    if scale is None:
        scale = float(np.max(columns)) if columns.size else 1.0
    scale = scale if scale > 0 else 1.0
    if skip_rows is not None and len(skip_rows):
        scored = np.ones(columns.shape[0], bool)
        scored[np.asarray(skip_rows, dtype=np.int64)] = False
        columns = columns[scored]
    mapped = columns if gamma == 1.0 else (np.asarray(columns, dtype=np.float64) / scale) ** gamma
    for held in np.array_split(rng.permutation(c), max(2, min(folds, c))):
        keep = np.setdiff1d(np.arange(c), held)
        if keep.size < coordinates.shape[1] + 1:
            continue
        pred = interpolate_lights(mapped[:, keep], sampled[keep], sampled[held], coordinates)
        if gamma != 1.0:
            pred = scale * np.asarray(pred, dtype=np.float64) ** (1.0 / gamma)
        truth = np.asarray(columns[:, held], dtype=np.float64)
        out.append((float(np.sum((pred - truth) ** 2)), float(np.sum(truth**2))))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def interpolation_gamma(columns: np.ndarray, sampled: np.ndarray, coordinates: np.ndarray, *, seed: int = 0,
                        scale: float | None = None) -> tuple[float, dict]:
    """The γ of :data:`INTERPOLATION_GAMMAS` whose held-out estimate (:func:`interpolation_holdout_error`) is least.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    sampled : ndarray of shape (c,), int
    coordinates : ndarray of shape (n, d)
    seed, scale : keyword-only
        As for :func:`interpolation_holdout_error`.

    Returns
    -------
    (float, dict)
        The γ (1 when no estimate is finite) and every γ's estimate (NaN where none).
    """
    scores = {g: interpolation_holdout_error(columns, sampled, coordinates, seed=seed, gamma=g, scale=scale)
              for g in INTERPOLATION_GAMMAS}
    finite = {g: v for g, v in scores.items() if np.isfinite(v)}
    return (min(finite, key=finite.get) if finite else 1.0), scores


def kernel_interpolate(columns: np.ndarray, sampled: np.ndarray, targets: np.ndarray, coordinates: np.ndarray, *,
                       gamma: float, scale: float) -> np.ndarray:
    """:func:`interpolate_lights` in kernel space: ``scale · interp((C / scale)^γ)^{1/γ}``.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    sampled, targets : ndarray of shape (c,) and (t,), int
    coordinates : ndarray of shape (n, d)
    gamma, scale : float, keyword-only
        γ = 1 is plain interpolation.

    Returns
    -------
    ndarray of shape (m, t)
    """
    if gamma == 1.0:
        return interpolate_lights(columns, sampled, targets, coordinates)
    mapped = (np.asarray(columns, dtype=np.float64) / scale) ** gamma
    return scale * np.asarray(interpolate_lights(mapped, sampled, targets, coordinates), dtype=np.float64) ** (1.0 / gamma)


def interpolation_noise(columns: np.ndarray, rows: np.ndarray | None, pixels: np.ndarray, lights: np.ndarray, n_channels: int,
                        coordinates: np.ndarray, *, seed: int = 0, column_noise: np.ndarray | None = None):
    """The captures' noise (:func:`relume.core.noise_estimate.capture_noise`), ``A``'s columns predicted by
    interpolating each fold of sampled lights from the others over the light plane (``coordinates`` ``(n, d)``);
    ``column_noise`` ``(m, c)``: each column entry's noise variance, where the rig measured it.

    Returns
    -------
    relume.core.noise_estimate.CaptureNoise
    """
    from .noise_estimate import capture_noise

    coordinates = np.asarray(coordinates, dtype=np.float64)
    return capture_noise(columns, rows, pixels, lights, n_channels,
                         lambda cols, sampled, targets: interpolate_lights(cols, sampled, targets, coordinates),
                         seed=seed, min_kept=coordinates.shape[1] + 1, column_noise=column_noise)


def interpolation_model(columns: np.ndarray, lights: np.ndarray, image_shape, light_shape, coordinates: np.ndarray, *,
                        rows: np.ndarray | None = None, pixels: np.ndarray | None = None, estimate: bool = True,
                        seed: int = 0, gamma="plain", column_noise: np.ndarray | None = None) -> Model:
    """The interpolation as a :class:`~relume.core.nystrom.Model`: ``Q = W``, no rows, ``γ = 1`` (or in kernel space).

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        The images under the sampled lights, flat.
    lights : ndarray of shape (c,), int
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)
    coordinates : ndarray of shape (n, d)
        From :func:`light_coordinates`.
    rows, pixels : ndarray of shape (r·C, n) and (r,), keyword-only, optional
        Rows already measured (a capture that sampled some): kept as measured, as any model's.
    estimate : bool, keyword-only
        Record the held-out estimate (:func:`interpolation_holdout_error`, the captures' measured
        noise removed and read at the full capture from a second fold count,
        :data:`INTERPOLATION_EXTRAPOLATION_FOLDS`) as ``estimated_error``; ``info["comparison_error"]``
        is the estimate before that last step.
    seed : int, keyword-only
    gamma : "plain", "auto" or float, keyword-only
        ``"plain"`` (γ = 1): the interpolation baseline. ``"auto"``: interpolation in kernel space
        with the γ of :data:`INTERPOLATION_GAMMAS` whose held-out estimate is least (the model is then
        ``f⁻¹(f(C) W)``, again a Nyström-form model with ``Q = W``). A number: that γ.
    column_noise : ndarray of shape (m, c), keyword-only, optional
        Each column entry's noise variance, where the rig measured it
        (:attr:`relume.core.samples.Samples.column_noise`): removed from the estimate.

    Returns
    -------
    Model
        ``coefficients`` ``(1, c, n)``: ``W`` (:func:`interpolation_weights`) at every light; the
        reconstruction ``C W`` is clamped to ``[0, margin · scale]`` as any model's, and measured
        columns are kept as measured. ``rows`` is ``(0, n)`` and ``pixels`` empty unless given;
        ``truncation`` is ``"interpolation"``; ``method`` is ``"interpolation"``.
    """
    lights = np.asarray(lights, dtype=np.int64)
    columns = np.ascontiguousarray(columns, dtype=np.float32)
    n = int(np.prod(light_shape))
    require(coordinates.shape[0] == n, f"coordinates must have one row per light ({n}), got {coordinates.shape[0]}")
    W = interpolation_weights(lights, np.arange(n), coordinates)
    rows = np.zeros((0, n), dtype=np.float32) if rows is None else np.ascontiguousarray(rows, dtype=np.float32)
    scale = sample_scale(columns, rows)
    info = {"method": "interpolation"}
    if gamma == "plain":
        gamma = 1.0
    if gamma == "auto":
        gamma, scores = interpolation_gamma(columns, lights, coordinates, seed=seed, scale=scale)
        info["gamma_scores"] = {str(g): (None if not np.isfinite(v) else v) for g, v in scores.items()}
    pixels = np.zeros(0, dtype=np.int64) if pixels is None else np.asarray(pixels, dtype=np.int64)
    if estimate:
        from .noise_estimate import fold_standard_error, with_full_capture_estimate, with_noise_estimate

        # eq 15's block: the sampled pixels' rows are kept as measured, so their entries are not scored
        measured = sampled_rows(pixels, int(image_shape[2])) if pixels.size else None
        sums = interpolation_holdout_sums(columns, lights, coordinates, seed=seed, gamma=float(gamma), scale=scale,
                                          skip_rows=measured)
        se, st = float(sums[:, 0].sum()), float(sums[:, 1].sum())
        holdout = float("nan") if sums.shape[0] == 0 else (float(np.sqrt(se / st)) if st > 0 else 0.0)
        rse = fold_standard_error(sums[:, :1], sums[:, 1:2], overlap=True) / holdout if np.isfinite(holdout) and holdout > 0 else float("nan")
        # the held-out columns carry the columns' own noise: A measured again by the rows, where the capture has them
        noise = interpolation_noise(columns, rows if pixels.size else None, pixels, lights, int(image_shape[2]), coordinates,
                                    seed=seed, column_noise=column_noise)
        with_noise_estimate(info, holdout, rse, noise.for_columns, noise.mean)
        # the estimate of the full capture: the same γ scored with fewer folds, read through a power law
        near_k, far_k = max(2, min(INTERPOLATION_FOLDS, lights.size)), max(2, min(INTERPOLATION_EXTRAPOLATION_FOLDS, lights.size))
        far = None
        if far_k < near_k and np.isfinite(holdout) and holdout > 0:
            far_sums = interpolation_holdout_sums(columns, lights, coordinates, folds=far_k, seed=seed, gamma=float(gamma),
                                                  scale=scale, skip_rows=measured)
            if far_sums.shape[0] and far_sums[:, 1].sum() > 0:
                far = float(np.sqrt(far_sums[:, 0].sum() / far_sums[:, 1].sum()))
        with_full_capture_estimate(info, far, rse, noise.for_columns, 1.0 - 1.0 / near_k, 1.0 - 1.0 / far_k)
    require(rows.shape == (pixels.size * int(image_shape[2]), n),
            f"rows must have shape (r*C, n) = ({pixels.size * int(image_shape[2])}, {n}), got {rows.shape}")
    return Model(
        columns=columns,
        rows=rows,
        coefficients=np.ascontiguousarray(W[None].astype(np.float32)),
        pixels=pixels,
        lights=lights,
        gamma=float(gamma),
        scale=scale,
        image_shape=tuple(int(s) for s in image_shape),
        light_shape=tuple(int(s) for s in light_shape),
        symmetric=False,
        rank=0,
        truncation=INTERPOLATION_RULE,
    ).with_info(**info)
