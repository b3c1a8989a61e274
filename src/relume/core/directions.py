"""Lights given as directions (a dome, handheld RTI, photometric stereo): angles, and a model's
column at a direction it did not capture.

A model holds ``T ≈ f⁻¹(f(C) Q)`` for its ``n`` lights (:class:`~relume.core.nystrom.Model`).
For lights that are directions on the sphere, the image under a new direction ``d`` is the
model's column there: ``f⁻¹(f(C) q(d))`` with ``q(d) = Q w(d)``, ``w(d)`` the thin-plate spline
weights (:func:`relume.core.interpolation.interpolation_weights`) that read a function of the
light at ``d`` from its values at the ``n`` lights. For an interpolation model over every light
(``Q`` the identity at the lights) this is the interpolation itself, in kernel space when the model's
γ is not 1; for other models it interpolates their coefficients, which vary smoothly with the light.
At a captured direction ``w(d)`` picks that light, so the model's image there is returned.

References
----------
Wang et al. 2009, eq 1 (relighting is a product with the light vector) and eq 8 (the kernel map).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import require
from .interpolation import interpolation_weights, light_frame

#: How far from 1 a direction's length may be (as :data:`relume.io.captures.DIRECTION_TOLERANCE`):
#: six written decimals round to ~1e-6, more than 1e-3 is not a unit vector.
UNIT_TOLERANCE = 1e-3


def direction_from_angles(azimuth: float, elevation: float) -> np.ndarray:
    """A unit direction from azimuth and elevation in degrees.

    Azimuth is measured in the image plane from ``+x`` (right) toward ``+y`` (up), elevation from
    that plane toward ``+z`` (the camera): ``d = (cos el cos az, cos el sin az, sin el)``.

    Returns
    -------
    ndarray of shape (3,), float64
    """
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def angles_of(directions: np.ndarray) -> np.ndarray:
    """Azimuth and elevation in degrees of unit directions (the inverse of :func:`direction_from_angles`).

    Parameters
    ----------
    directions : ndarray of shape (k, 3)

    Returns
    -------
    ndarray of shape (k, 2), float64
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    az = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    el = np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))
    return np.stack([az, el], axis=1)


def check_unit_directions(directions: np.ndarray, what: str) -> np.ndarray:
    """``(k, 3)`` float64 directions, finite and unit within :data:`UNIT_TOLERANCE`, or InputError naming ``what``."""
    d = np.asarray(directions, dtype=np.float64)
    require(d.ndim == 2 and d.shape[1] == 3, f"{what} must have shape (k, 3), got {d.shape}")
    require(bool(np.all(np.isfinite(d))), f"{what} must be finite")
    norms = np.linalg.norm(d, axis=1)
    worst = int(np.argmax(np.abs(norms - 1))) if len(d) else 0
    require(not len(d) or abs(norms[worst] - 1) <= UNIT_TOLERANCE,
            f"{what} must be unit vectors within {UNIT_TOLERANCE:g}, got length {norms[worst]:.6g} at {d[worst].round(6).tolist()}")
    return d


def direction_weights(light_directions: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """The thin-plate spline weights ``w(d)`` reading a function of the light at each query direction.

    Parameters
    ----------
    light_directions : ndarray of shape (n, 3)
        The model's lights.
    queries : ndarray of shape (k, 3)
        Unit directions.

    Returns
    -------
    ndarray of shape (n, k), float64
        ``f(d_q) ≈ Σ_j f(d_j) w[j, q]``; at a light's own direction, that light's indicator.
    """
    P = np.asarray(light_directions, dtype=np.float64)
    Qd = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
    n = P.shape[0]
    mean, basis = light_frame(P)  # the lights' own frame (a ring of one elevation spans a plane), the queries put in it
    coords = (np.concatenate([P, Qd]) - mean) @ basis
    return interpolation_weights(np.arange(n), np.arange(n, n + Qd.shape[0]), coords)


def extend_to_directions(model, light_directions: np.ndarray, queries: np.ndarray, *, coefficients: np.ndarray | None = None):
    """The model with ``k`` more lights: its columns at the query directions (module docstring).

    Parameters
    ----------
    model : Model
        Non-symmetric, with ``n`` lights.
    light_directions : ndarray of shape (n, 3)
    queries : ndarray of shape (k, 3)
    coefficients : ndarray of shape (c, k), keyword-only, optional
        The model's coefficients at the queries when its method knows them exactly (a registered
        method's ``coefficients_at``, :mod:`relume.core.complete_fit`); default ``Q w``.

    Returns
    -------
    Model
        ``light_shape (n + k,)``: lights ``0..n-1`` as before, light ``n + q`` the direction
        ``queries[q]``; coefficients ``[Q, Q w]``, measured rows ``[R, R w]``.
    """
    import dataclasses

    require(not model.symmetric, "direction lights need a model of a light list, not a symmetric one")
    require(len(model.light_shape) == 1 and light_directions.shape == (model.n, 3),
            f"direction lights need a model of {model.n} light directions, got light_shape {model.light_shape} and directions of shape {light_directions.shape}")
    w = direction_weights(light_directions, queries)  # (n, k)
    if coefficients is None:
        coefficients = np.asarray(model.coefficients[0], dtype=np.float64) @ w
    require(np.shape(coefficients) == (model.lights.size, w.shape[1]),
            f"coefficients at the directions must have shape (c, k) = {(model.lights.size, w.shape[1])}, got {np.shape(coefficients)}")
    Qk = np.concatenate([model.coefficients[0], np.asarray(coefficients, dtype=np.float32)], axis=1)[None]
    rows = np.concatenate([model.rows, np.maximum(np.asarray(model.rows, np.float64) @ w, 0).astype(np.float32)], axis=1)
    return dataclasses.replace(model, coefficients=np.ascontiguousarray(Qk), rows=np.ascontiguousarray(rows),
                               light_shape=(model.n + w.shape[1],), factors=None, info=model.info)
