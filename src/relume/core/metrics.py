"""Error and rank measures of the paper's section 5.1.

References
----------
Wang et al. 2009, section 5.1 (rank at 95 % energy) and equation 15 (relative error).
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from .linalg import energy_rank
from .samples import sampled_rows

#: The energy fraction that defines the rank in section 5.1.
RANK_ENERGY = 0.95

#: Rows of a model reconstructed per step when measuring eq 15 against a full matrix: 16 of the
#: engine's 256-row blocks (:data:`relume.core.nystrom.BLOCK_ROWS`), so each step runs the blocks
#: on all cores; the step's float64 copies of truth and estimate are 32 MiB each at 1024 lights.
ERROR_BLOCK_ROWS = 4096


def rank_at_energy(X: np.ndarray, energy: float = RANK_ENERGY) -> int:
    """The smallest k with ``Σ_{i≤k} σ_i² ≥ energy · Σ σ_i²`` (section 5.1).

    Parameters
    ----------
    X : ndarray of shape (p, q)
        A matrix (``f(A)``, or a whole ``f(T)``).
    energy : float
        The fraction of squared singular values to hold, default 0.95.

    Returns
    -------
    int
        0 for a zero matrix.
    """
    require(0 < energy <= 1, f"energy must be in (0, 1], got {energy}")
    X = np.asarray(X, dtype=np.float64)
    if X.size == 0:
        return 0
    # σ² are the eigenvalues of the smaller Gram matrix: cheap for tall matrices such as f(T).
    G = X.T @ X if X.shape[0] >= X.shape[1] else X @ X.T
    return energy_rank(np.clip(np.linalg.eigvalsh(G)[::-1], 0, None), energy)


def relative_error(truth: np.ndarray, estimate: np.ndarray, *, sampled_rows=None, sampled_lights=None) -> float:
    """The relative error of eq 15 over the entries outside the sampled rows and columns.

    Parameters
    ----------
    truth, estimate : ndarray of shape (m, n)
    sampled_rows : ndarray of int, optional
        Flat row indices that were sampled (excluded).
    sampled_lights : ndarray of int, optional
        Light indices that were sampled (excluded).

    Returns
    -------
    float
        :math:`\\sqrt{\\sum |B - \\tilde B|^2 / \\sum |B|^2}`.
    """
    require(truth.shape == estimate.shape, f"estimate must have the truth's shape {truth.shape}, got {estimate.shape}")
    num, den = squared_error_sums(truth, estimate, sampled_rows=sampled_rows, sampled_lights=sampled_lights)
    return ratio_error(num, den)


def squared_error_sums(truth, estimate, *, sampled_rows=None, sampled_lights=None, row_offset: int = 0) -> tuple[float, float]:
    """``(Σ |B - B̃|², Σ |B|²)`` over a block of rows, for accumulating eq 15 blockwise.

    ``row_offset`` is the flat index of the block's first row.
    """
    m, n = truth.shape
    rows = np.ones(m, bool)
    if sampled_rows is not None and len(sampled_rows):
        local = np.asarray(sampled_rows) - row_offset
        rows[local[(local >= 0) & (local < m)]] = False
    cols = np.ones(n, bool)
    if sampled_lights is not None and len(sampled_lights):
        cols[np.asarray(sampled_lights)] = False
    t = np.asarray(truth, dtype=np.float64)[rows][:, cols]
    e = np.asarray(estimate, dtype=np.float64)[rows][:, cols]
    return float(np.sum((t - e) ** 2)), float(np.sum(t**2))


def ratio_error(squared_error: float, squared_truth: float) -> float:
    """``sqrt(Σ err² / Σ truth²)``; 0 when both are 0, inf when only the truth is 0."""
    if squared_truth <= 0:
        return 0.0 if squared_error <= 0 else float("inf")
    return float(np.sqrt(squared_error / squared_truth))


def model_relative_error(model, truth) -> float:
    """Eq 15 for a :class:`~relume.core.nystrom.Model` against a full matrix, block by block.

    Parameters
    ----------
    model : Model
    truth : array of shape (m, n)
        May be lazily read (a Zarr array reshaped is not; pass a loaded matrix or use blocks).
    """
    require(tuple(truth.shape) == (model.m, model.n), f"truth must have shape (m, n) = ({model.m}, {model.n}), got {tuple(truth.shape)}")
    rows = sampled_rows(model.pixels, model.n_channels)
    num = den = 0.0
    step = ERROR_BLOCK_ROWS
    for a in range(0, model.m, step):
        b = min(a + step, model.m)
        e, t = squared_error_sums(np.asarray(truth[a:b]), model.block(a, b), sampled_rows=rows, sampled_lights=model.lights, row_offset=a)
        num += e
        den += t
    return ratio_error(num, den)
