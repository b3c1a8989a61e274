"""Synthetic light transport with a known structure, for tests, the demo and benchmarks.

``T = X^{1/γ0}`` with ``X`` a non-negative rank-d matrix: exactly the structure the kernel of eq 8
undoes (``f(T) = T^{γ0} = X`` has rank d). Optional sharp shadows (a pixel's light blocked for
lights beyond an occluder edge) raise the rank as real occlusion does.
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from ..capture.rigs.matrix import NoisyRig  # noqa: F401  (its home is the rigs; kept importable here)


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


def hemisphere_directions(count: int, *, min_elevation: float = 15.0) -> np.ndarray:
    """``count`` unit light directions spread over the upper hemisphere (a dome), ``(count, 3)``.

    A golden-angle spiral: elevations from near the zenith down to ``min_elevation`` degrees,
    equal area per light, as the rings of an RTI dome.
    """
    require(count >= 1, f"count must be >= 1, got {count}")
    i = np.arange(count) + 0.5
    z_min = np.sin(np.radians(min_elevation))
    z = 1.0 - (1.0 - z_min) * i / count
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def shiny_sphere(directions, *, size: int = 32, albedo=(0.6, 0.5, 0.4), specular: float = 0.3,
                 shininess: float = 40.0) -> np.ndarray:
    """A sphere under directional lights seen from above: Lambertian plus a Blinn-Phong lobe.

    Each pixel of the ``size x size`` image sees the sphere's point with normal ``n`` (the
    orthographic view along -z; background 0): ``ρ max(n·l, 0) + k_s max(n·h, 0)^s`` where lit,
    ``h`` the half vector of ``l`` and the view ``(0, 0, 1)``. The kind of object an RTI dome
    captures, with a highlight that moves with the light.

    Parameters
    ----------
    directions : ndarray of shape (L, 3)
        Unit light directions (``z`` towards the camera).
    size : int, keyword-only
    albedo : (3,) floats, keyword-only
    specular, shininess : float, keyword-only

    Returns
    -------
    ndarray of shape (size, size, 3, L), float32, values in [0, 1] for the defaults
    """
    d = np.asarray(directions, dtype=np.float64)
    require(d.ndim == 2 and d.shape[1] == 3, f"directions must have shape (L, 3), got {d.shape}")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    y, x = np.mgrid[0:size, 0:size]
    u = (x + 0.5) / size * 2 - 1
    v = 1 - (y + 0.5) / size * 2
    r2 = u * u + v * v
    inside = r2 < 1
    n = np.stack([u, v, np.sqrt(np.clip(1 - r2, 0, None))], -1)
    h = d + np.array([0.0, 0.0, 1.0])
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    nl = np.clip(n @ d.T, 0, None)  # (size, size, L)
    spec = specular * np.clip(n @ h.T, 0, None) ** shininess * (nl > 0)
    T = (np.asarray(albedo, dtype=np.float64)[None, None, :, None] * nl[:, :, None, :] + spec[:, :, None, :])
    return (T * inside[:, :, None, None]).astype(np.float32)


