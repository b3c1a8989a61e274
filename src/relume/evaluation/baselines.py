"""Baselines the kernel Nyström method is compared with (paper, sections 5.3-5.4).

- :func:`interpolate_lights`: the missing lights' images interpolated over the light positions
  from the sampled lights' images (Figure 11e's "directly interpolating the nearby sample images").
- :func:`haar_coefficient_count`: how many Haar wavelet coefficients per row a sparsity-based
  method must recover for a given error (section 5.4).
- :func:`projection_error`: the best any method could do with a set of sampled lights, knowing
  every pixel of them: the projection of the missing columns onto the span of the sampled ones.

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, sections 5.3 (Figure 11) and 5.4, equation 15.
"""

from __future__ import annotations

import numpy as np

from ..errors import require

#: Directions of the light positions with less spread than this fraction of the largest are
#: dropped before interpolating: lights on a plane given as 3-D points span 2 dimensions, and a
#: degree-1 polynomial term over a flat direction is singular.
FLAT_DIRECTION_TOLERANCE = 1e-9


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
    P = P - P.mean(axis=0)
    if n < 2:
        return P[:, :1]
    _, s, Vt = np.linalg.svd(P, full_matrices=False)
    keep = s > FLAT_DIRECTION_TOLERANCE * max(s[0], 1e-300)
    return P @ Vt[keep].T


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
    from scipy.interpolate import RBFInterpolator

    sampled = np.asarray(sampled, dtype=np.int64)
    targets = np.asarray(targets, dtype=np.int64)
    require(columns.shape[1] == sampled.size, f"columns must have one column per sampled light ({sampled.size}), got {columns.shape[1]}")
    d = coordinates.shape[1]
    require(sampled.size >= d + 1, f"interpolation needs at least {d + 1} sampled lights (d + 1 for d={d} light dimensions), got {sampled.size}")
    if targets.size == 0:
        return np.zeros((columns.shape[0], 0), dtype=np.float32)
    rbf = RBFInterpolator(coordinates[sampled], np.asarray(columns, dtype=np.float64).T, kernel="thin_plate_spline", degree=1)
    out = rbf(coordinates[targets]).T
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


def interpolation_holdout_error(columns: np.ndarray, sampled: np.ndarray, coordinates: np.ndarray, *, folds: int = 10,
                                seed: int = 0) -> float:
    """Held-out estimate of the interpolation baseline's error: predict each fold of sampled lights from the rest.

    Returns
    -------
    float
        The pooled relative error of the held-out lights' predicted images.
    """
    sampled = np.asarray(sampled, dtype=np.int64)
    c = sampled.size
    rng = np.random.default_rng(seed)
    se = st = 0.0
    for held in np.array_split(rng.permutation(c), max(2, min(folds, c))):
        keep = np.setdiff1d(np.arange(c), held)
        if keep.size < coordinates.shape[1] + 1:
            continue
        pred = interpolate_lights(columns[:, keep], sampled[keep], sampled[held], coordinates)
        truth = np.asarray(columns[:, held], dtype=np.float64)
        se += float(np.sum((pred - truth) ** 2))
        st += float(np.sum(truth**2))
    return float(np.sqrt(se / st)) if st > 0 else 0.0


def _haar_rows(X: np.ndarray, light_shape: tuple[int, ...]) -> np.ndarray:
    """Orthonormal Haar coefficients of each row over the light plane, ``(p, n')``.

    Rows are zero-padded to a power of two on each light axis (where the grid is not one already),
    so that the full-depth periodized Haar transform is orthonormal.
    """
    import pywt

    shape = tuple(light_shape)
    padded = tuple(1 << int(np.ceil(np.log2(max(s, 1)))) for s in shape)
    Y = np.zeros((X.shape[0],) + padded)
    Y[(slice(None),) + tuple(slice(0, s) for s in shape)] = X.reshape((X.shape[0],) + shape)
    axes = tuple(range(1, 1 + len(shape)))
    coeffs = pywt.wavedecn(Y, "haar", mode="periodization", axes=axes)
    arr, _ = pywt.coeffs_to_array(coeffs, axes=axes)
    return arr.reshape(X.shape[0], -1)


def haar_tail_energy(T: np.ndarray, light_shape: tuple[int, ...], *, block_rows: int = 2048) -> tuple[np.ndarray, float]:
    """Squared error of keeping each row's k largest Haar coefficients, summed over rows, for every k.

    Parameters
    ----------
    T : ndarray of shape (m, n)
        The flat matrix (rows over the light plane ``light_shape``).

    Returns
    -------
    tail : ndarray of shape (n' + 1,)
        ``tail[k]``: ``Σ_rows Σ (coefficients beyond the k largest)²``, the squared error of the
        k-term approximation (the transform is orthonormal).
    total : float
        ``Σ T²``.
    """
    m = T.shape[0]
    tail = None
    total = 0.0
    for a in range(0, m, block_rows):
        c2 = np.sort(_haar_rows(np.asarray(T[a : a + block_rows], dtype=np.float64), light_shape) ** 2, axis=1)[:, ::-1]
        cum = np.concatenate([np.zeros((c2.shape[0], 1)), np.cumsum(c2, axis=1)], axis=1)
        rows_total = cum[:, -1:]
        part = np.sum(rows_total - cum, axis=0)
        tail = part if tail is None else tail + part
        total += float(rows_total.sum())
    return np.maximum(tail, 0.0), total


def haar_coefficient_count(T: np.ndarray, light_shape: tuple[int, ...], *, error: float = 0.05) -> int:
    """The smallest k such that each row's k largest Haar coefficients give ``error`` over the whole matrix (section 5.4).

    Parameters
    ----------
    T : ndarray of shape (m, n)
    light_shape : (Ly, Lx) or (L,)
        A 2-D light plane gets the 2-D transform, a light list the 1-D one.
    error : float
        Relative error (eq 15's measure, over every entry), default 5 %.

    Returns
    -------
    int
        The image count a sparsity-based method would need at least (one measurement per unknown
        coefficient of a row).
    """
    require(0 < error < 1, f"error must be in (0, 1), got {error}")
    tail, total = haar_tail_energy(T, light_shape)
    if total <= 0:
        return 0
    ok = np.flatnonzero(np.sqrt(tail / total) <= error)
    return int(ok[0])


def projection_error(T: np.ndarray, lights: np.ndarray, pixels_rows: np.ndarray) -> float:
    """Eq 15 for the best reconstruction from the sampled lights, all pixels known.

    The missing columns are projected (least squares, all ``m`` rows) onto the span of the sampled
    columns; the error is measured over eq 15's block (unsampled rows and lights), as for Nyström.

    Parameters
    ----------
    T : ndarray of shape (m, n)
    lights : ndarray of shape (c,), int
    pixels_rows : ndarray of int
        Flat sampled rows (excluded from the error).
    """
    T = np.asarray(T, dtype=np.float64)
    n = T.shape[1]
    missing = np.setdiff1d(np.arange(n), lights)
    C = T[:, lights]
    Q, _ = np.linalg.qr(C)
    B = T[:, missing]
    residual = B - Q @ (Q.T @ B)
    rows = np.ones(T.shape[0], bool)
    rows[np.asarray(pixels_rows, dtype=np.int64)] = False
    num = float(np.sum(residual[rows] ** 2))
    den = float(np.sum(B[rows] ** 2))
    return float(np.sqrt(num / den)) if den > 0 else 0.0
