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

# The interpolation baseline lives in the core (relume's default chooses between it and kernel
# Nyström, :func:`relume.core.method.relume_default`); its names stay importable from here.
from ..core.interpolation import (FLAT_DIRECTION_TOLERANCE, interpolate_lights, interpolation_holdout_error,  # noqa: F401
                                  interpolation_matrix, interpolation_model, interpolation_weights, light_coordinates)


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
