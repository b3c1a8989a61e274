"""One fold's held-out predictions and their errors at every candidate cutoff (eq 6-8, eq 15).

A fold's reduced capture has the kernel-space intersection ``f(A')``; its predictions of the
held-out entries are ``f(C') f(A')⁺_k f(R')`` at the rank ``k`` each relative cutoff keeps. One SVD
of ``f(A')`` (:func:`reduced_svd`) serves every cutoff: the predictions at each rank are those at
the previous one plus rank-one terms (:func:`prediction_factors`), so scoring every cutoff
(:func:`score_ranks`) costs little more than scoring one. The folds themselves, and the sums over
them, are :mod:`relume.core.holdout_scoring`'s.

References
----------
Wang et al. 2009, equations 6-8 (the SVD, the truncated pseudoinverse, the kernel-space
reconstruction) and 15 (the error scored).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kernel import power_inplace
from .linalg import FLOAT64_FLOOR


@dataclass(frozen=True)
class FoldTarget:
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


def fold_target(truth: np.ndarray, row_weights: np.ndarray, column_weights: np.ndarray, unit: int, drawn, scale: float) -> FoldTarget:
    """A :class:`FoldTarget` from measured entries ``truth`` ``(h, w)`` (value units) and their weights."""
    t = np.asarray(truth, dtype=np.float64)
    w = np.outer(row_weights, column_weights)
    truth2 = w * t**2
    drawn_truth = None
    if drawn is not None:
        axis, count = drawn
        drawn_truth = truth2[:count].sum(axis=1, dtype=np.float64) if axis == 0 else truth2[:, :count].sum(axis=0, dtype=np.float64)
    unit_truth = truth2.sum(1).reshape(-1, unit).sum(1) if unit else truth2.sum(0)
    return FoldTarget(np.asfortranarray((t / scale).astype(np.float32)), np.asarray(row_weights, dtype=np.float64),
                   np.asarray(column_weights, dtype=np.float64), int(unit), drawn, float(np.sum(truth2)), drawn_truth,
                   unit_truth)


@dataclass(frozen=True)
class FoldSide:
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
    target : FoldTarget
    """

    left: np.ndarray
    left_columns: np.ndarray | None
    right: tuple
    right_rows: np.ndarray | None
    target: FoldTarget


def _embedded(factor: np.ndarray, index: np.ndarray | None, size: int) -> np.ndarray:
    """``factor`` ``(k, p)`` scattered into the columns ``index`` of a zero ``(k, size)`` array (``factor`` itself if ``index`` is None)."""
    if index is None:
        return factor
    out = np.zeros((factor.shape[0], size))
    out[:, index] = factor
    return out


#: Σ, V from the Gram matrix where the least cutoff lies this far above round-off (docs/validation.md#the-estimators-constants).
GRAM_MARGIN = 4.0


def reduced_svd(fA: np.ndarray, smallest_cutoff: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The singular values and right singular vectors of ``f(A')`` ``(p, q)``: ``s`` ``(q',)``, ``Vᵀ`` ``(q', q)`` (eq 6).

    The held-out prediction needs ``Σ`` and ``V`` only (it gets ``U_k = f(A') V_k Σ_k⁻¹`` for the
    ranks it uses, :meth:`relume.core.holdout_scoring._Accumulator.score`), so for ``p >= q`` they come from the eigenvectors of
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


def prediction_factors(side: FoldSide, Ut: np.ndarray, s: np.ndarray, Vt: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The rank-``k`` factors ``P`` ``(h, k)`` and ``Z`` ``(k, w)`` of a side's predictions, ``K_k = P Z``.

    Parameters
    ----------
    side : FoldSide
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


def score_ranks(P: np.ndarray, Z: np.ndarray, ks: np.ndarray, target: FoldTarget, gamma: float, scale: float, *,
                units: bool = False):
    """Score a side's predictions at each rank of ``ks`` against its target (eq 15's sums, weighted).

    Parameters
    ----------
    P, Z : ndarray of shape (h, k), (k, w)
        :func:`prediction_factors` at ``k >= max(ks)``.
    ks : ndarray of int, shape (n,)
        The rank of each cutoff (:func:`retained_ranks`).
    target : FoldTarget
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
