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


# ---- eq 15 against a partial truth (test lights and test pixels), with a bootstrap interval ---

#: Bootstrap resamples for the interval of a partial-truth eq 15: the percentile interval's ends
#: move by about 0.5 % of its width from one set of 2000 resamples to another (the 2.5 % quantile
#: of 2000 draws rests on 50 of them), and they cost one (B x K) @ (K,) product.
BOOTSTRAP_RESAMPLES = 2000
#: Two-sided level of the interval.
INTERVAL_LEVEL = 0.95


def partial_error_terms(truth: np.ndarray, estimate: np.ndarray, *, skip_rows=None, skip_lights=None,
                        row_offset: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-unit ``(Σ |B - B̃|², Σ |B|²)`` of eq 15, one unit per column (or per row) of a block.

    Parameters
    ----------
    truth, estimate : ndarray of shape (p, q)
        ``q`` test columns (the sums run down each column), or, transposed, rows.
    skip_rows : ndarray of int, optional
        Row indices (of the full matrix; ``row_offset`` is the block's first) left out: sampled rows.
    skip_lights : ndarray of bool of shape (q,), optional
        Units left out entirely (sampled lights): their terms are 0 and they are reported by the mask.

    Returns
    -------
    num, den : ndarray of shape (q,), float64
    """
    require(truth.shape == estimate.shape, f"estimate must have the truth's shape {truth.shape}, got {estimate.shape}")
    p, q = truth.shape
    rows = np.ones(p, bool)
    if skip_rows is not None and len(skip_rows):
        local = np.asarray(skip_rows, dtype=np.int64) - row_offset
        rows[local[(local >= 0) & (local < p)]] = False
    t = np.asarray(truth, dtype=np.float64)[rows]
    e = np.asarray(estimate, dtype=np.float64)[rows]
    num, den = np.sum((t - e) ** 2, axis=0), np.sum(t**2, axis=0)
    if skip_lights is not None:
        num[skip_lights], den[skip_lights] = 0.0, 0.0
    return num, den


def bootstrap_ratio_interval(groups, *, resamples: int = BOOTSTRAP_RESAMPLES, level: float = INTERVAL_LEVEL,
                             seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``sqrt(Σ num / Σ den)`` over independently drawn units.

    Parameters
    ----------
    groups : sequence of (num, den)
        Each a pair of ``(k,)`` arrays, one entry per unit drawn at random (test lights; test
        pixels). Each group is resampled with replacement on its own (a stratified bootstrap),
        keeping its size.
    resamples, level, seed
        ``level`` two-sided (default 95 %).

    Returns
    -------
    (low, high) : float
        Equal to the estimate at both ends when every group has one unit or none.
    """
    require(0 < level < 1, f"level must be in (0, 1), got {level}")
    rng = np.random.default_rng(seed)
    num = np.zeros(int(resamples))
    den = np.zeros(int(resamples))
    for a, b in groups:
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        if a.size == 0:
            continue
        counts = rng.multinomial(a.size, np.full(a.size, 1.0 / a.size), size=int(resamples)).astype(np.float64)
        num += counts @ a
        den += counts @ b
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(den > 0, np.sqrt(num / np.where(den > 0, den, 1.0)), np.where(num > 0, np.inf, 0.0))
    tail = (1.0 - level) / 2.0
    lo, hi = np.quantile(r, [tail, 1.0 - tail])
    return float(lo), float(hi)


def partial_relative_error(truth_columns, estimate_columns, test_lights, truth_rows=None, estimate_rows=None,
                           test_pixels=None, *, n_channels: int, sampled_pixels=(), sampled_lights=(),
                           resamples: int = BOOTSTRAP_RESAMPLES, level: float = INTERVAL_LEVEL, seed: int = 0) -> dict:
    """Eq 15 over the entries a partial truth holds, with a bootstrap confidence interval.

    The entries: the test columns at every unsampled row, and the test rows at every light that is
    neither sampled nor a test light (those entries are in the test columns already). Test lights
    and pixels that were sampled are left out (their entries are measured, not reconstructed).
    Because the test lights (and pixels) are a uniform random draw, the sums estimate eq 15's
    sums over the whole matrix; the interval resamples the test lights and the test pixels, each
    with replacement (:func:`bootstrap_ratio_interval`).

    Parameters
    ----------
    truth_columns, estimate_columns : ndarray of shape (m, K)
    test_lights : ndarray of shape (K,), int
    truth_rows, estimate_rows : ndarray of shape (P·C, n), optional
        Pixel-major rows of the test pixels.
    test_pixels : ndarray of shape (P,), int, optional
    n_channels : int, keyword-only
    sampled_pixels, sampled_lights : array of int, keyword-only
        The reconstruction's samples.

    Returns
    -------
    dict
        ``relative_error``, ``relative_error_interval`` ([low, high]), ``interval_level``,
        ``test_lights`` and ``test_pixels`` (the units used, sampled ones left out) and ``entries``.
    """
    test_lights = np.asarray(test_lights, dtype=np.int64)
    sampled_lights = np.asarray(sampled_lights, dtype=np.int64)
    sampled_pixels = np.asarray(sampled_pixels, dtype=np.int64)
    skip_rows = sampled_rows(sampled_pixels, n_channels)
    used_lights = ~np.isin(test_lights, sampled_lights)
    m = truth_columns.shape[0]
    cnum, cden = partial_error_terms(truth_columns, estimate_columns, skip_rows=skip_rows, skip_lights=~used_lights)
    cnum, cden = cnum[used_lights], cden[used_lights]
    entries = int(used_lights.sum()) * (m - skip_rows.size)
    groups = [(cnum, cden)]
    used_pixels = 0
    if truth_rows is not None and test_pixels is not None and len(test_pixels):
        test_pixels = np.asarray(test_pixels, dtype=np.int64)
        keep_pixel = ~np.isin(test_pixels, sampled_pixels)
        n = truth_rows.shape[1]
        lights = np.ones(n, bool)
        lights[sampled_lights] = False
        lights[test_lights] = False
        C = int(n_channels)
        t = np.asarray(truth_rows).reshape(-1, C, n)[keep_pixel][:, :, lights].reshape(-1, int(lights.sum()))
        e = np.asarray(estimate_rows).reshape(-1, C, n)[keep_pixel][:, :, lights].reshape(t.shape)
        rnum, rden = partial_error_terms(t.T, e.T)  # one term per row (pixel, channel)
        rnum, rden = rnum.reshape(-1, C).sum(axis=1), rden.reshape(-1, C).sum(axis=1)  # per pixel
        groups.append((rnum, rden))
        used_pixels = int(keep_pixel.sum())
        entries += used_pixels * C * int(lights.sum())
    require(int(used_lights.sum()) + used_pixels >= 1,
            "partial truth must hold at least one test light or test pixel that was not sampled, "
            f"got {test_lights.size} test lights, all sampled")
    num = float(sum(g[0].sum() for g in groups))
    den = float(sum(g[1].sum() for g in groups))
    lo, hi = bootstrap_ratio_interval(groups, resamples=resamples, level=level, seed=seed)
    return {"relative_error": ratio_error(num, den), "relative_error_interval": [lo, hi], "interval_level": float(level),
            "test_lights": int(used_lights.sum()), "test_pixels": used_pixels, "entries": int(entries)}


def model_partial_error(model, partial, **kwargs) -> dict:
    """:func:`partial_relative_error` of a :class:`~relume.core.nystrom.Model` against a
    :class:`~relume.io.datasets.PartialTruth` (reconstructs only the test columns and rows)."""
    require(tuple(partial.image_shape) == tuple(model.image_shape) and tuple(partial.light_shape) == tuple(model.light_shape),
            f"partial truth must match the model's image {tuple(model.image_shape)} and lights {tuple(model.light_shape)}, "
            f"got image {tuple(partial.image_shape)} and lights {tuple(partial.light_shape)}")
    est_cols = model.block(0, model.m, partial.lights)
    est_rows = model.rows_at(partial.pixels).reshape(-1, model.n) if len(partial.pixels) else None
    return partial_relative_error(partial.column_matrix(), est_cols, partial.lights,
                                  partial.row_matrix() if len(partial.pixels) else None, est_rows, partial.pixels,
                                  n_channels=model.n_channels, sampled_pixels=model.pixels, sampled_lights=model.lights, **kwargs)
