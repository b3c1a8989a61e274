"""Samples of a transport matrix: what a capture measured (docs/architecture.md, "Data contracts").

Vocabulary: the flat matrix ``T`` is ``(m, n)`` with ``m = H·W·C`` rows (row ``(y·W + x)·C + ch``)
and ``n`` lights; ``r`` pixels are sampled (each gives its C rows) and ``c`` lights.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import require
from .kernel import sample_scale


def sampled_rows(pixels: np.ndarray, n_channels: int) -> np.ndarray:
    """Flat row indices of sampled pixels, pixel-major: ``pixel·C + ch``.

    Returns
    -------
    ndarray of shape (r·C,), int64
    """
    pixels = np.asarray(pixels, dtype=np.int64)
    return (pixels[:, None] * n_channels + np.arange(n_channels)).ravel()


class TransportShape:
    """The flat matrix's sizes from ``image_shape`` ``(H, W, C)`` and ``light_shape``.

    A mixin for values that carry both shapes (:class:`Samples`, :class:`~relume.core.nystrom.Model`).
    """

    image_shape: tuple[int, int, int]
    light_shape: tuple[int, ...]

    @property
    def m(self) -> int:
        """Rows of the flat matrix, ``H·W·C``."""
        H, W, C = self.image_shape
        return H * W * C

    @property
    def n(self) -> int:
        """Lights, ``prod(light_shape)``."""
        return int(np.prod(self.light_shape))

    @property
    def n_channels(self) -> int:
        """``C``."""
        return int(self.image_shape[2])


@dataclass(frozen=True)
class Samples(TransportShape):
    """What a capture measured: sampled columns and rows of the flat transport matrix.

    Attributes
    ----------
    columns : ndarray of shape (m, c), float32
        ``C``: the image under each sampled light, flattened (row ``(y·W + x)·C + ch``).
    rows : ndarray of shape (r·C, n), float32, or None
        ``R``: each sampled pixel's C channel responses to every light; None for symmetric samples.
    pixels : ndarray of shape (r,), int64
        Flat pixel indices ``y·W + x`` of the sampled rows (for symmetric samples, the surface
        points lit, equal to ``lights``).
    lights : ndarray of shape (c,), int64
        Flat indices of the sampled lights.
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)
    symmetric : bool
        Columns only, ``light_shape == (H, W)``, each channel a symmetric ``(H·W, H·W)`` matrix.
    column_noise : ndarray of shape (m, c), float32, or None
        Each column entry's noise variance, where the rig measured it (a second measurement of
        every entry: :func:`relume.capture.rigs.base.column_noise_of`); the held-out estimate
        removes it where it scores (:func:`relume.core.noise_estimate.capture_noise`). None: not
        measured (a dataset's simulated captures, whose truth carries the same noise; a physical rig);
        always None for symmetric samples.
    """

    columns: np.ndarray
    rows: np.ndarray | None
    pixels: np.ndarray
    lights: np.ndarray
    image_shape: tuple[int, int, int]
    light_shape: tuple[int, ...]
    symmetric: bool = False
    column_noise: np.ndarray | None = None

    @property
    def row_index(self) -> np.ndarray:
        """Flat row indices of the sampled pixels, ``(r·C,)``."""
        return sampled_rows(self.pixels, self.n_channels)

    @property
    def intersection(self) -> np.ndarray:
        """``A``: the sampled columns at the sampled rows, ``(r·C, c)`` (taken from C)."""
        return self.columns[self.row_index]

    @property
    def scale(self) -> float:
        """The kernel's normalisation: the largest measured value, in C or R (:func:`~relume.core.kernel.sample_scale`).

        For symmetric samples R is C's entries rearranged (:meth:`measured_rows`), so C alone gives it.
        """
        return sample_scale(self.columns) if self.symmetric else sample_scale(self.columns, self.rows)

    @cached_property
    def row_energy(self) -> np.ndarray:
        """Each row's squared norm over the sampled lights, ``Σ_j C_ij²``, ``(m,)`` float64.

        What the held-out estimator draws unsampled rows by (:func:`relume.core.subsampling.draw_units`):
        a row's share of the squared truth and of the squared error is, to first order, its share
        of this. One pass over C, a block of :data:`ENERGY_BLOCK_ROWS` rows at a time; computed once.
        """
        return _squared_norms(self.columns, axis=1)

    @cached_property
    def light_energy(self) -> np.ndarray:
        """Each light's squared norm over the sampled pixels' rows, ``Σ_k R_kj²``, ``(n,)`` float64 (computed once)."""
        return _squared_norms(self.measured_rows(), axis=0)

    def measured_rows(self) -> np.ndarray:
        """``R``, ``(r·C, n)``; for symmetric samples the rows that symmetry gives from C."""
        if not self.symmetric:
            return self.rows
        C = self.n_channels
        return symmetric_rows(self.columns, C)

    def validate(self, *, rows_required: bool = True) -> "Samples":
        """Check shapes, indices and values; return self.

        Parameters
        ----------
        rows_required : bool, keyword-only
            A non-symmetric capture must hold at least one pixel (row); False accepts columns
            alone (``rows`` of shape ``(0, n)``), as a capture that has not bought rows yet.

        Raises
        ------
        InputError
            Naming the array and the rule it breaks.
        """
        H, W, C = self.image_shape
        require(H >= 1 and W >= 1 and C >= 1, f"image_shape must be positive (H, W, C), got {self.image_shape}")
        m, n = self.m, self.n
        r, c = len(self.pixels), len(self.lights)
        require(c >= 1, "samples must include at least one light (column), got 0")
        require(self.columns.shape == (m, c), f"columns must have shape (m, c) = ({m}, {c}), got {self.columns.shape}")
        _check_indices(self.lights, n, "lights")
        _check_indices(self.pixels, H * W, "pixels")
        if self.symmetric:
            require(tuple(self.light_shape) == (H, W), f"symmetric samples need light_shape == (H, W) = {(H, W)}, got {self.light_shape}")
            require(np.array_equal(self.pixels, self.lights), "symmetric samples must light the sampled points: pixels must equal lights")
        else:
            require(r >= 1 or not rows_required, "samples must include at least one pixel (row), got 0")
            require(self.rows is not None and self.rows.shape == (r * C, n),
                    f"rows must have shape (r*C, n) = ({r * C}, {n}), got {None if self.rows is None else self.rows.shape}")
        if self.column_noise is not None:
            require(not self.symmetric, "symmetric samples have no column_noise (each entry's one measurement is its column and its row)")
            require(self.column_noise.shape == (m, c),
                    f"column_noise must have shape (m, c) = ({m}, {c}), got {self.column_noise.shape}")
        for name, a in (("columns", self.columns), ("rows", self.rows), ("column_noise", self.column_noise)):
            if a is None or a.size == 0:
                continue
            # min and max propagate NaN: two reductions, no (m, c) temporary.
            lo, hi = float(np.min(a)), float(np.max(a))
            require(np.isfinite(lo) and np.isfinite(hi), f"{name} must be finite, found NaN or Inf")
            require(lo >= 0, f"{name} must be non-negative (linear radiance), found minimum {lo:g}")
        return self


#: Rows of C (or columns of R) per pass of :func:`_squared_norms`: 65536 x 150 float32 is 37.5 MiB.
ENERGY_BLOCK_ROWS = 1 << 16


def _squared_norms(a: np.ndarray, *, axis: int) -> np.ndarray:
    """Sums of squares along ``1 - axis`` of a 2-D array, blockwise along ``axis``, float64 (no full-size temporary)."""
    n = a.shape[0 if axis == 1 else 1]
    out = np.empty(n, dtype=np.float64)
    for lo in range(0, n, ENERGY_BLOCK_ROWS):
        hi = min(lo + ENERGY_BLOCK_ROWS, n)
        block = np.asarray(a[lo:hi] if axis == 1 else a[:, lo:hi], dtype=np.float64)
        out[lo:hi] = np.einsum("ij,ij->i", block, block) if axis == 1 else np.einsum("ij,ij->j", block, block)
    return out


def _check_indices(idx: np.ndarray, size: int, name: str) -> None:
    require(idx.ndim == 1, f"{name} must be a 1-D index array, got shape {idx.shape}")
    if idx.size:  # an empty index array is in range (its min and max do not exist)
        require(idx.min() >= 0 and idx.max() < size, f"{name} must be in [0, {size}), got range [{idx.min()}, {idx.max()}]")
    require(np.unique(idx).size == idx.size, f"{name} must not repeat an index")


def symmetric_rows(columns: np.ndarray, n_channels: int) -> np.ndarray:
    """Rows of a symmetric matrix given by its sampled columns: ``R[k·C + ch] = C_ch[:, k]ᵀ``.

    Parameters
    ----------
    columns : ndarray of shape (H·W·C, c)

    Returns
    -------
    ndarray of shape (c·C, H·W)
    """
    m, c = columns.shape
    per_channel = columns.reshape(m // n_channels, n_channels, c)  # (HW, C, c)
    return np.ascontiguousarray(per_channel.transpose(2, 1, 0).reshape(c * n_channels, m // n_channels))
