"""Synthetic light transport with a known structure, for tests, the demo and benchmarks.

``T = X^{1/γ0}`` with ``X`` a non-negative rank-d matrix: exactly the structure the kernel of eq 8
undoes (``f(T) = T^{γ0} = X`` has rank d). Optional sharp shadows (a pixel's light blocked for
lights beyond an occluder edge) raise the rank as real occlusion does.
"""

from __future__ import annotations

import numpy as np

from ..errors import require


def synthetic_transport(*, image_shape=(24, 32, 3), light_shape=(16, 16), rank: int = 8, gamma0: float = 0.25,
                        shadows: int = 0, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """A transport array ``(H, W, C) + light_shape`` with ``f(T) = T^{γ0}`` of rank ``rank``.

    Parameters
    ----------
    image_shape : (H, W, C), keyword-only
    light_shape : (Ly, Lx) or (L,), keyword-only
    rank : int, keyword-only
        Rank d of ``X = T^{γ0}`` before shadows and noise.
    gamma0 : float, keyword-only
        The exponent that linearises T.
    shadows : int, keyword-only
        Number of occluders; each zeroes, for the pixels under it, the lights on one side of a
        random line across the light plane (a sharp shadow boundary).
    noise : float, keyword-only
        Relative standard deviation of multiplicative noise, frozen across lights (one draw per
        pixel, as a fixed-seed renderer gives) when 0 < noise.
    seed : int, keyword-only

    Returns
    -------
    ndarray of shape (H, W, C) + light_shape, float32, values in [0, 1]
    """
    H, W, C = image_shape
    require(rank >= 1, f"rank must be >= 1, got {rank}")
    rng = np.random.default_rng(seed)
    n = int(np.prod(light_shape))
    m = H * W * C
    # Smooth non-negative light features over the plane, random non-negative pixel weights.
    grid = np.linspace(0.0, 1.0, n)
    if len(light_shape) == 2:
        ly, lx = np.meshgrid(np.linspace(0, 1, light_shape[0]), np.linspace(0, 1, light_shape[1]), indexing="ij")
        coords = np.stack([lx.ravel(), ly.ravel()], 1)
    else:
        coords = np.stack([grid, np.zeros(n)], 1)
    centres = rng.uniform(0, 1, (rank, 2))
    widths = rng.uniform(0.15, 0.5, rank)
    V = np.exp(-np.sum((coords[None] - centres[:, None]) ** 2, -1) / (2 * widths[:, None] ** 2))  # (d, n)
    U = rng.gamma(0.7, 1.0, (m, rank))
    X = U @ V
    X /= X.max()
    T = X ** (1.0 / gamma0)
    T = T.reshape(H, W, C, n)
    for _ in range(shadows):
        y0, x0 = rng.integers(0, H), rng.integers(0, W)
        h, w = rng.integers(H // 6 + 1, H // 3 + 2), rng.integers(W // 6 + 1, W // 3 + 2)
        normal = rng.normal(size=2)
        offset = rng.uniform(0.3, 0.7)
        blocked = (coords - 0.5) @ normal > (offset - 0.5) * np.linalg.norm(normal)
        T[y0 : y0 + h, x0 : x0 + w, :, blocked] = 0.0
    if noise > 0:
        T = T * (1.0 + noise * rng.standard_normal((H, W, C, 1)))
        T = np.clip(T, 0.0, None)
    return T.reshape((H, W, C) + tuple(light_shape)).astype(np.float32)
