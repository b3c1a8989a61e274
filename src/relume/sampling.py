"""Choosing and taking samples from a rig.

This module holds the uniform random choice of section 5.1 (the validation's simulated capture)
and the gathering of a rig's rows and columns into :class:`~relume.nystrom.Samples`.
"""

from __future__ import annotations

import numpy as np

from .errors import require
from .nystrom import Samples


def take_samples(rig, pixels, lights, *, symmetric: bool = False) -> Samples:
    """Measure the given pixels (rows) and lights (columns) on a rig.

    Parameters
    ----------
    rig : Rig
    pixels : array of int, shape (r,)
        Flat pixel indices ``y·W + x`` (ignored for symmetric rigs: the lit points are ``lights``).
    lights : array of int, shape (c,)

    Returns
    -------
    Samples
    """
    H, W, C = rig.image_shape
    lights = np.asarray(lights, dtype=np.int64)
    cols = rig.columns(lights)  # (c, H, W, C)
    columns = np.ascontiguousarray(cols.reshape(len(lights), H * W * C).T, dtype=np.float32)
    if symmetric:
        return Samples(columns, None, lights.copy(), lights, (H, W, C), tuple(rig.light_shape), True)
    pixels = np.asarray(pixels, dtype=np.int64)
    rows = np.asarray(rig.rows(pixels), dtype=np.float32).reshape(len(pixels) * C, -1)
    return Samples(columns, np.ascontiguousarray(rows), pixels, lights, (H, W, C), tuple(rig.light_shape), False)


def random_indices(count: int, size: int, rng: np.random.Generator, name: str) -> np.ndarray:
    """``count`` distinct indices of ``range(size)``, uniformly at random, sorted."""
    require(1 <= count <= size, f"{name} must be >= 1 and <= {size}, got {count}")
    return np.sort(rng.choice(size, size=count, replace=False))


def uniform_random_samples(rig, samples: int, *, seed: int = 0, symmetric: bool = False) -> Samples:
    """Section 5.1's simulated capture: S pixels and S lights uniformly at random.

    Parameters
    ----------
    rig : Rig
    samples : int
        ``S``: pixels and lights each (lights only when symmetric).
    seed : int, keyword-only

    Raises
    ------
    InputError
        If S is not in ``[1, min(H·W, n) - 1]`` (at least one light must stay unsampled).
    """
    H, W, _ = rig.image_shape
    n = int(np.prod(rig.light_shape))
    limit = min(H * W, n) - 1
    require(1 <= samples <= limit, f"samples must be >= 1 and < min(pixels={H * W}, lights={n}) = {limit + 1}, got {samples}")
    rng = np.random.default_rng(seed)
    lights = random_indices(samples, n, rng, "samples")
    pixels = lights.copy() if symmetric else random_indices(samples, H * W, rng, "samples")
    return take_samples(rig, pixels, lights, symmetric=symmetric)
