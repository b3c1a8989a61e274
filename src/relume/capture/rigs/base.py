"""The Rig protocol (docs/architecture.md, "Data contracts") and :class:`OpenedRig`, what opening a rig by its spec gives."""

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
