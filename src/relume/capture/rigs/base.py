"""The Rig protocol (docs/architecture.md, "Data contracts"), the optional pattern capabilities
(:class:`PatternRig`, :class:`DualPatternRig`) and :class:`OpenedRig`, what opening a rig by its spec gives."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from ...errors import InputError


@runtime_checkable
class Rig(Protocol):
    """A source of rows and columns of a light transport matrix.

    Attributes
    ----------
    image_shape : tuple (H, W, C)
    light_shape : tuple (Ly, Lx) or (L,)

    Methods
    -------
    columns(lights) -> ndarray of shape (k, H, W, C)
        Images under each of the flat light indices ``lights`` (k,), alone at unit power.
    rows(pixels) -> ndarray of shape (k, C) + light_shape
        Each flat pixel index's (``y * W + x``) response to every light, all C channels at once.
    """

    image_shape: tuple[int, int, int]
    light_shape: tuple[int, ...]

    def columns(self, lights) -> np.ndarray: ...

    def rows(self, pixels) -> np.ndarray: ...


def column_noise_of(rig, lights) -> np.ndarray | None:
    """The noise variance a rig measured in each of its last images under ``lights``, if it measures one.

    A rig may offer ``column_noise(lights) -> (k, H, W, C)`` or None: each entry's noise variance
    in the column :meth:`Rig.columns` returned for that light (the virtual rig's two passes,
    :meth:`relume.capture.rigs.mitsuba.MitsubaRig.column_noise`). The held-out estimate removes it
    (:func:`relume.core.noise_estimate.capture_noise`).

    Returns
    -------
    ndarray of shape (H·W·C, k), float32, or None
        Flat as :class:`~relume.core.samples.Samples` columns are; None where the rig has no
        ``column_noise`` or did not measure one of these lights.
    """
    measure = getattr(rig, "column_noise", None)
    if not callable(measure):
        return None
    idx = np.asarray(lights, dtype=np.int64)
    noise = measure(idx)
    if noise is None:
        return None
    noise = np.asarray(noise, dtype=np.float32)
    H, W, C = rig.image_shape
    if noise.shape != (idx.size, H, W, C):
        raise InputError(f"rig {type(rig).__name__}'s column_noise must have shape (k, H, W, C) = "
                         f"{(idx.size, H, W, C)}, got {noise.shape}")
    return np.ascontiguousarray(noise.reshape(idx.size, H * W * C).T)


@runtime_checkable
class PatternRig(Protocol):
    """A rig that also images the scene under any non-negative light pattern (optional; issue 29).

    Methods
    -------
    patterns(X) -> ndarray of shape (k, H, W, C), float32
        ``X`` of shape ``(k,) + light_shape``, non-negative and finite: the image ``T x`` under each
        pattern, light ``j`` on at power ``X[i, j]`` (the sum of the columns weighted by ``X[i]``).
        A rig measures one pattern with one image (one render, one photograph).

    Notes
    -----
    The light patterns of optical computing (O'Toole and Kutulakos 2010), compressive sensing
    (Peers et al. 2009) and multiplexing (Schechner, Nayar and Belhumeur 2003). A rig refuses a
    negative value (:func:`check_patterns`): a signed pattern costs two images, ``x⁺`` and ``x⁻``,
    and that bookkeeping belongs to the method that asks for it, not to the rig.
    """

    image_shape: tuple[int, int, int]
    light_shape: tuple[int, ...]

    def patterns(self, X) -> np.ndarray: ...


@runtime_checkable
class DualPatternRig(PatternRig, Protocol):
    """A pattern rig with the dual setup: the light plane's response to any non-negative pixel pattern.

    Methods
    -------
    pixel_patterns(Y) -> ndarray of shape (k, C) + light_shape, float32
        ``Y`` of shape ``(k, H, W)``, non-negative and finite: ``yᵀ T`` per channel, the sum of the
        rows weighted by ``Y[i]`` (the dual camera's image with the dual projector showing ``Y[i]``).

    Notes
    -----
    A rig without the dual setup has no ``pixel_patterns``, or one that raises
    :class:`~relume.errors.InputError` (the virtual rig under a list of directions).
    """

    def pixel_patterns(self, Y) -> np.ndarray: ...


def check_patterns(X, shape: tuple[int, ...], name: str = "patterns") -> np.ndarray:
    """Return ``X`` as a float32 array of shape ``(k,) + shape``, or raise :class:`InputError`.

    The rule of :class:`PatternRig`: finite and non-negative, one pattern per leading index.

    Parameters
    ----------
    X : array of shape (k,) + shape
    shape : tuple
        ``light_shape`` (light patterns) or ``(H, W)`` (pixel patterns).
    """
    shape = tuple(int(s) for s in shape)
    try:
        a = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of numbers of shape (k,) + {shape}, got {type(X).__name__} ({exc})") from None
    if a.ndim != len(shape) + 1 or tuple(a.shape[1:]) != shape:
        raise InputError(f"{name} must have shape (k,) + {shape}, got {a.shape}")
    bad = ~np.isfinite(a) | (np.abs(np.nan_to_num(a)) > np.finfo(np.float32).max)  # finite, and in float32
    if bad.any():
        raise InputError(f"{name} must be finite numbers within float32's range, got {a[bad].ravel()[0]} "
                         f"in pattern {int(np.argwhere(bad)[0, 0])}")
    if a.size and a.min() < 0:
        i = int(np.argwhere(a < 0)[0, 0])
        raise InputError(f"{name} must be non-negative (a signed pattern is two images, x+ and x-, that the method "
                         f"asks for separately), got {a.min():.6g} in pattern {i}")
    return a.astype(np.float32)


def check_light_indices(lights, n_lights: int, name: str = "lights") -> np.ndarray:
    """Return ``lights`` as a 1-D int64 array, or raise :class:`InputError` if any is out of range."""
    idx = np.asarray(lights)
    if idx.ndim == 0:
        idx = idx.reshape(1)
    if idx.ndim != 1 or not (np.issubdtype(idx.dtype, np.integer) or idx.size == 0):
        raise InputError(f"{name} must be a 1-D sequence of integer indices, got shape {idx.shape} dtype {idx.dtype}")
    idx = idx.astype(np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n_lights):
        bad = idx[(idx < 0) | (idx >= n_lights)][0]
        raise InputError(f"{name} must be in [0, {n_lights}), got {bad}")
    return idx


def check_pixel_indices(pixels, n_pixels: int, name: str = "pixels") -> np.ndarray:
    """Return ``pixels`` as a 1-D int64 array, or raise :class:`InputError` if any is out of range."""
    return check_light_indices(pixels, n_pixels, name=name)


@dataclass(frozen=True)
class OpenedRig:
    """A rig opened from a spec, with what the caller needs beside the Rig protocol.

    Attributes
    ----------
    rig : Rig
    spec : str
        The spec it was opened from.
    symmetric : bool
        Columns only (``light_shape == (H, W)``, section 5.3).
    light_positions : ndarray of shape light_shape + (d,), or None
    truth : callable () -> ndarray of shape (m, n), or None
        Loads the full flat matrix, when the rig knows it (a dataset).
    description : dict
        Provenance (the dataset's description, the scene's parameters).
    settings : dict
        Loop settings the rig carries (a capture session's ``batch``, ``seed``, ``eps``): the
        defaults of ``relume acquire`` on it, so that it replays the session's own loop.
    """

    rig: object
    spec: str
    symmetric: bool = False
    light_positions: np.ndarray | None = None
    truth: Callable[[], np.ndarray] | None = None
    description: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
