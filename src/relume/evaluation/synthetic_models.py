"""Synthetic models at any scale, made from low-rank factors without ever forming ``T``.

For the out-of-core tests and the relighting benchmarks: ``T = (U V)^{1/γ0}`` with ``U`` (``m x d``)
and ``V`` (``d x n``) non-negative, as :func:`relume.evaluation.synthetic.synthetic_transport` does, but only
the sampled columns ``C = T[:, lights]`` and rows ``R = T[rows, :]`` are ever computed, so a
model at 1752x1168 pixels and 1024x768 lights costs its factors, not ``m x n``.
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from ..core.samples import Samples, sampled_rows


def light_features(light_shape, rank: int, rng: np.random.Generator) -> np.ndarray:
    """``V``: ``rank`` smooth non-negative functions over the light plane (Gaussian bumps), ``(d, n)`` float32."""
    if len(light_shape) == 2:
        Ly, Lx = light_shape
        ly, lx = np.meshgrid((np.arange(Ly) + 0.5) / Ly, (np.arange(Lx) + 0.5) / Lx, indexing="ij")
        coords = np.stack([lx.ravel(), ly.ravel()], 1)
    else:
        n = int(light_shape[0])
        coords = np.stack([(np.arange(n) + 0.5) / n, np.zeros(n)], 1)
    centres = rng.uniform(0, 1, (rank, 2))
    widths = rng.uniform(0.15, 0.5, rank)
    V = np.empty((rank, coords.shape[0]), dtype=np.float32)
    for k in range(rank):  # one feature at a time: (n, 2) temporaries only
        V[k] = np.exp(-np.sum((coords - centres[k]) ** 2, 1) / (2 * widths[k] ** 2))
    return V


def lowrank_samples(*, image_shape, light_shape, pixels: int, lights: int, rank: int = 8, gamma0: float = 0.5,
                    seed: int = 0, row_chunk: int = 1 << 16, columns_out=None) -> Samples:
    """Samples of ``T = (U V / s)^{1/γ0}`` (``s`` = the largest sampled ``U V``), never forming ``T``.

    Parameters
    ----------
    image_shape : (H, W, C), keyword-only
    light_shape : (Ly, Lx) or (L,), keyword-only
    pixels, lights : int, keyword-only
        r and c, drawn uniformly without repetition.
    rank : int, keyword-only
        d, the rank of ``f(T) = T^{γ0}``.
    gamma0 : float, keyword-only
    seed : int, keyword-only
    row_chunk : int, keyword-only
        Rows of C made at once (bounds the temporaries).
    columns_out : array-like of shape (m, c), keyword-only, optional
        Where to write C (e.g. a Zarr array, for models larger than memory); the returned samples
        then hold ``columns_out`` itself.

    Returns
    -------
    Samples
        Float32 C (or ``columns_out``) and R.

    Notes
    -----
    U is drawn with a Gamma(0.7) law, chunk by chunk of rows from a per-chunk seed, so the rows of
    U behind R are those behind C.
    """
    H, W, C = image_shape
    m, n = H * W * C, int(np.prod(light_shape))
    require(1 <= pixels <= H * W and 1 <= lights <= n, f"pixels and lights must be in [1, H*W] and [1, n], got {pixels}, {lights}")
    rng = np.random.default_rng(seed)
    V = light_features(light_shape, rank, rng)
    pix = np.sort(rng.choice(H * W, size=pixels, replace=False)).astype(np.int64)
    lit = np.sort(rng.choice(n, size=lights, replace=False)).astype(np.int64)
    rows = sampled_rows(pix, C)

    def U_rows(a: int, b: int) -> np.ndarray:
        return np.random.default_rng((seed, 1, a // row_chunk)).gamma(0.7, 1.0, (b - a, rank)).astype(np.float32)

    def U_at(index: np.ndarray) -> np.ndarray:
        out = np.empty((index.size, rank), dtype=np.float32)
        for chunk in np.unique(index // row_chunk):
            a = int(chunk) * row_chunk
            sel = (index // row_chunk) == chunk
            out[sel] = U_rows(a, min(a + row_chunk, m))[index[sel] - a]
        return out

    R_lin = U_at(rows) @ V  # (r·C, n)
    s = float(R_lin.max())
    Vc = V[:, lit]
    for a in range(0, m, row_chunk):
        s = max(s, float((U_rows(a, min(a + row_chunk, m)) @ Vc).max()))
    power = np.float32(1.0 / gamma0)
    R = np.power(R_lin / np.float32(s), power).astype(np.float32)
    cols = np.empty((m, lights), dtype=np.float32) if columns_out is None else columns_out
    for a in range(0, m, row_chunk):
        b = min(a + row_chunk, m)
        cols[a:b] = np.power((U_rows(a, b) @ Vc) / np.float32(s), power).astype(np.float32)
    return Samples(columns=cols, rows=R, pixels=pix, lights=lit, image_shape=(H, W, C), light_shape=tuple(light_shape))
