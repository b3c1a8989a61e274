"""The viewer's light widget as a hemisphere, for models of light directions (``relume fit`` of a
dome's or a handheld capture).

A model of ``n`` light directions relights at a new direction by its column there
(:func:`relume.core.directions.extend_to_directions`, exact for PTM, HSH and RBF models). The
page cannot solve for those weights itself, so the packed model carries the columns at a grid of
``G x G`` directions over the hemisphere seen from above (the orthographic disk: widget point
``(u, v)`` in ``[0, 1]²`` is ``x = 2u - 1``, ``y = 1 - 2v``, ``z = sqrt(1 - x² - y²)``; outside the
disk, the horizon direction ``(x, y, 0) / r``), as ``G²`` more lights after the model's own. A
light the user drags to ``(u, v)`` is bilinear between the four nearest grid directions
(:func:`relume.lighting.lights.bilinear_light_weights` on the ``(G, G)`` grid), which is
``relume render`` with those four ``--direction`` lights at the bilinear weights; at a grid
direction (the zenith is one: ``G`` is odd) it is ``relume render --direction`` there.

References
----------
Wang et al. 2009, eq 1 (relighting is linear in the light vector).
"""

from __future__ import annotations

import numpy as np

from ..errors import require

#: Grid directions per side (odd, so that the zenith is one). 33² = 1089 directions: about 6° apart
#: at the zenith, finer than the 15-25° between a 48-light dome's lights, so the bilinear step is
#: well inside the spacing the model itself interpolates over.
HEMISPHERE_GRID = 33


def disk_direction(u, v) -> np.ndarray:
    """Unit directions ``(k, 3)`` of widget points ``(u, v)`` in ``[0, 1]²`` (module docstring)."""
    x = 2.0 * np.asarray(u, dtype=np.float64).ravel() - 1.0
    y = 1.0 - 2.0 * np.asarray(v, dtype=np.float64).ravel()
    r = np.hypot(x, y)
    outside = r > 1.0
    x = np.where(outside, x / np.where(outside, r, 1.0), x)
    y = np.where(outside, y / np.where(outside, r, 1.0), y)
    z = np.sqrt(np.clip(1.0 - x * x - y * y, 0.0, None))
    return np.stack([x, y, z], axis=1)


def disk_position(directions) -> np.ndarray:
    """Widget points ``(k, 2)`` of unit directions (the inverse of :func:`disk_direction` on the disk)."""
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    return np.stack([(d[:, 0] + 1.0) / 2.0, (1.0 - d[:, 1]) / 2.0], axis=1)


def grid_directions(size: int = HEMISPHERE_GRID) -> np.ndarray:
    """The grid's directions ``(size², 3)``, row ``iy`` outer: node ``(ix, iy)`` at widget point
    ``((ix + 0.5) / size, (iy + 0.5) / size)`` (the centres :func:`relume.lighting.lights.bilinear_light_weights` uses)."""
    require(int(size) >= 2, f"the hemisphere grid needs at least 2 directions per side, got {size}")
    t = (np.arange(int(size)) + 0.5) / int(size)
    uu, vv = np.meshgrid(t, t)
    return disk_direction(uu.ravel(), vv.ravel())


def add_hemisphere(model, light_directions: np.ndarray, *, coefficients_at=None, size: int = HEMISPHERE_GRID):
    """The model with the grid's directions as ``size²`` more lights, and the manifest's entries.

    Parameters
    ----------
    model : Model
        Of ``n`` light directions (a list, not symmetric).
    light_directions : ndarray of shape (n, 3)
    coefficients_at : callable, keyword-only, optional
        The model's exact coefficients at new directions
        (:func:`relume.lighting.direction_lights.stored_coefficients_at`); else interpolated.
    size : int, keyword-only

    Returns
    -------
    (Model, dict)
        The extended model (lights ``0..n-1`` as before, ``n + iy·size + ix`` the grid's) and
        ``{"hemisphere": {"grid": size, "first": n}, "light_positions": [[u, v], ...]}``: the
        widget points of every light (the captured ones where they are on the disk).
    """
    from ..core.directions import extend_to_directions

    grid = grid_directions(size)
    dirs = np.asarray(light_directions, dtype=np.float64)
    coefficients = coefficients_at(dirs, grid) if coefficients_at is not None else None
    extended = extend_to_directions(model, dirs, grid, coefficients=coefficients)
    t = (np.arange(int(size)) + 0.5) / int(size)
    nodes = np.stack([np.tile(t, int(size)), np.repeat(t, int(size))], axis=1)
    positions = np.concatenate([disk_position(dirs), nodes])
    return extended, {"hemisphere": {"grid": int(size), "first": int(model.n)},
                      "light_positions": [[round(float(a), 6), round(float(b), 6)] for a, b in positions]}
