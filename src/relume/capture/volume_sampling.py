"""Choosing the next lights and pixels to maximise the volume of the kernel-mapped intersection.

The pseudoskeleton bound (Goreinov, Tyrtyshnikov, Zamarashkin 1997) says a cross approximation
``C A⁺ R`` is accurate when the intersection ``A`` has a large volume (product of singular values)
among the submatrices of its size. Greedily, the next light whose column of ``f(R)`` (the sampled
pixels' kernel-mapped responses) is farthest from the span of the lights already sampled adds the
most volume to ``f(A)``; likewise the next pixel whose row of ``f(C)`` is farthest from the span
of the sampled pixels' rows. Column-pivoted QR (``scipy.linalg.qr(..., pivoting=True)``) on the
residuals picks a batch of such candidates at once.

Unlike the paper's choices (lights uniform on the plane, pixels by k-means on the columns), these
use the values measured so far; docs/ideas.md gives the comparison and the commit of its script.

References
----------
Goreinov, Tyrtyshnikov, Zamarashkin, "A theory of pseudoskeleton approximations", Linear Algebra
Appl. 261, 1997. Wang et al. 2009, section 4 (the paper's sampling).
"""

from __future__ import annotations

import numpy as np

from ..errors import require


def _residual_against_span(X: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """``X - Q Qᵀ X`` with ``Q`` an orthonormal basis of ``basis``'s columns (X returned if basis is empty)."""
    if basis.shape[1] == 0:
        return X
    Q, _ = np.linalg.qr(basis)
    return X - Q @ (Q.T @ X)


def pivoted_choice(candidates: np.ndarray, residual: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` candidates picked first by column-pivoted QR of ``residual`` (one column each)."""
    from scipy.linalg import qr

    require(0 <= count <= candidates.size, f"count must be in [0, {candidates.size}], got {count}")
    if count == 0:
        return np.zeros(0, np.int64)
    _, _, piv = qr(residual, mode="economic", pivoting=True)
    return np.sort(candidates[piv[:count]])


def next_lights_by_volume(f_rows: np.ndarray, taken: np.ndarray, count: int) -> np.ndarray:
    """Lights adding the most volume to ``f(A)``: pivoted QR on ``f(R)``'s unsampled columns.

    Parameters
    ----------
    f_rows : ndarray of shape (r·C, n)
        Kernel-mapped sampled rows ``f(R)``.
    taken : ndarray of shape (c,), int
        Lights already sampled.
    count : int

    Returns
    -------
    ndarray of shape (count,), int64, sorted
    """
    n = f_rows.shape[1]
    free = np.setdiff1d(np.arange(n), taken)
    X = np.asarray(f_rows, dtype=np.float64)
    return pivoted_choice(free, _residual_against_span(X[:, free], X[:, np.asarray(taken, np.int64)]), count)


def next_pixels_by_volume(f_columns: np.ndarray, n_channels: int, taken: np.ndarray, count: int) -> np.ndarray:
    """Pixels adding the most volume to ``f(A)``: pivoted QR on ``f(C)``'s unsampled pixel rows.

    Each pixel contributes its C channel rows at once, so a pixel is the vector of its C·c
    kernel-mapped values.

    Parameters
    ----------
    f_columns : ndarray of shape (m, c)
        Kernel-mapped sampled columns ``f(C)`` (row ``p·C + ch``).
    n_channels : int
    taken : ndarray of shape (r,), int
        Pixels already sampled.
    count : int

    Returns
    -------
    ndarray of shape (count,), int64, sorted
    """
    m, c = f_columns.shape
    F = np.asarray(f_columns, dtype=np.float64).reshape(m // n_channels, n_channels * c)  # (P, C·c)
    free = np.setdiff1d(np.arange(F.shape[0]), taken)
    return pivoted_choice(free, _residual_against_span(F[free].T, F[np.asarray(taken, np.int64)].T), count)
