"""A rig over a known transport array: a dataset on disk or in memory (``dataset:PATH``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import require
from ...io.datasets import Dataset, load_dataset
from .base import check_light_indices, check_patterns, check_pixel_indices

#: Bytes of ``T`` read and multiplied at once by :meth:`MatrixRig.patterns` and
#: :meth:`MatrixRig.pixel_patterns`: a slab of whole image rows of about 32 MiB (float64 while in
#: the product), so a Zarr-backed ``T`` larger than memory is never read whole.
PRODUCT_SLAB_BYTES = 32 << 20


@dataclass(frozen=True)
class MatrixRig:
    """Sample rows and columns of a known transport array, and image it under patterns.

    A :class:`~relume.capture.rigs.base.DualPatternRig`: :meth:`patterns` and
    :meth:`pixel_patterns` are the exact products ``T x`` and ``yᵀ T``.

    Parameters
    ----------
    T : ndarray or zarr.Array of shape (H, W, C) + light_shape
    """

    T: object

    #: The products are exact (the stored transport's own noise is frozen in it): nothing for
    #: multiplexing to reduce (:mod:`relume.capture.pattern_default`).
    pattern_noise = "none"

    @classmethod
    def from_path(cls, path) -> "MatrixRig":
        """Open a dataset file (``.npz`` or Zarr) as a rig."""
        return cls(load_dataset(path).T)

    @classmethod
    def from_dataset(cls, dataset: Dataset) -> "MatrixRig":
        return cls(dataset.T)

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.T.shape[:3])

    @property
    def light_shape(self) -> tuple[int, ...]:
        return tuple(int(s) for s in self.T.shape[3:])

    @property
    def n_lights(self) -> int:
        return int(np.prod(self.light_shape))

    @property
    def n_pixels(self) -> int:
        H, W, _ = self.image_shape
        return H * W

    def columns(self, lights) -> np.ndarray:
        """Images under single lights.

        Returns
        -------
        ndarray of shape (k, H, W, C), float32
        """
        idx = check_light_indices(lights, self.n_lights)
        H, W, C = self.image_shape
        flat = np.asarray(self.T if isinstance(self.T, np.ndarray) else self._read(slice(None), whole=True)).reshape(H, W, C, self.n_lights)
        return np.ascontiguousarray(np.moveaxis(flat[..., idx], -1, 0), dtype=np.float32)

    def _read(self, selection, *, whole: bool = False) -> np.ndarray:
        """Read part of a Zarr ``T``: decoding errors (a chunk damaged since the dataset was
        loaded) as InputError, and the whole array's size checked against memory first."""
        from ...io.checks import array_nbytes, check_fits_in_memory, read_zarr

        where = f"dataset {str(getattr(self.T, 'store_path', ''))!r}"
        if whole:
            check_fits_in_memory(array_nbytes(self.T.shape, self.T.dtype), f"{where}: T of shape {tuple(self.T.shape)}")
        return np.asarray(read_zarr(self.T, f"{where}: T", selection))

    def rows(self, pixels) -> np.ndarray:
        """Responses of single pixels to every light.

        Returns
        -------
        ndarray of shape (k, C) + light_shape, float32
        """
        idx = check_pixel_indices(pixels, self.n_pixels)
        H, W, C = self.image_shape
        ys, xs = np.divmod(idx, W)
        if isinstance(self.T, np.ndarray):
            out = self.T[ys, xs]
        else:  # zarr: read pixel by pixel (orthogonal reads of few rows)
            out = np.stack([self._read((int(y), int(x))) for y, x in zip(ys, xs)]) if idx.size else np.zeros((0, C) + self.light_shape)
        return np.ascontiguousarray(out, dtype=np.float32).reshape((idx.size, C) + self.light_shape)

    def _slabs(self):
        """Ranges of image rows ``[y0, y1)`` of about :data:`PRODUCT_SLAB_BYTES` of ``T`` in float64."""
        H, W, C = self.image_shape
        step = max(1, min(H, PRODUCT_SLAB_BYTES // max(1, 8 * W * C * self.n_lights)))
        return [(y, min(y + step, H)) for y in range(0, H, step)]

    def _slab(self, y0: int, y1: int) -> np.ndarray:
        """``T[y0:y1]`` as float64 ``((y1 - y0)·W·C, n)``."""
        part = self.T[y0:y1] if isinstance(self.T, np.ndarray) else self._read(slice(y0, y1))
        return np.asarray(part, dtype=np.float64).reshape(-1, self.n_lights)

    def patterns(self, X) -> np.ndarray:
        """Images under light patterns: ``T x`` for each pattern (the columns weighted by ``x``).

        Parameters
        ----------
        X : array of shape (k,) + light_shape
            Non-negative, finite (:func:`~relume.capture.rigs.base.check_patterns`).

        Returns
        -------
        ndarray of shape (k, H, W, C), float32
            Products made in float64, a slab of image rows at a time.
        """
        X = check_patterns(X, self.light_shape).reshape(-1, self.n_lights).astype(np.float64)
        H, W, C = self.image_shape
        out = np.empty((X.shape[0], H, W * C), dtype=np.float32)
        for y0, y1 in self._slabs():
            out[:, y0:y1] = (self._slab(y0, y1) @ X.T).T.reshape(X.shape[0], y1 - y0, W * C)
        return out.reshape((X.shape[0], H, W, C))

    def pixel_patterns(self, Y) -> np.ndarray:
        """The light plane under pixel patterns (the dual setup): ``yᵀ T`` per channel.

        Parameters
        ----------
        Y : array of shape (k, H, W)
            Non-negative, finite.

        Returns
        -------
        ndarray of shape (k, C) + light_shape, float32
            ``out[i, c] = Σ_{y,x} Y[i, y, x] T[y, x, c]``, made in float64 a slab of image rows at a time.
        """
        H, W, C = self.image_shape
        Y = check_patterns(Y, (H, W), name="pixel patterns").astype(np.float64)
        k, n = Y.shape[0], self.n_lights
        out = np.zeros((k, C * n))
        for y0, y1 in self._slabs():
            out += Y[:, y0:y1].reshape(k, -1) @ self._slab(y0, y1).reshape(-1, C * n)
        return out.astype(np.float32).reshape((k, C) + self.light_shape)


class NoisyRig:
    """A rig over a known transport whose every image carries fresh additive Gaussian noise, as a
    camera's: columns, rows and light and pixel patterns alike, clipped at 0, a new draw on every call.

    Parameters
    ----------
    T : ndarray of shape (H, W, C) + light_shape
    sigma : float
        The noise's standard deviation, in T's units.
    seed : int
        Seeds the noise's sequence of draws.

    Notes
    -----
    Its noise is not declared (no ``pattern_noise``): relume's default measures it
    (:mod:`relume.capture.pattern_default`), as on a physical camera. ``dataset:PATH,noise=S``
    opens one (:func:`relume.capture.rigs.registry.open_rig`).
    """

    def __init__(self, T, sigma: float, seed: int = 0):
        require(np.isfinite(sigma) and sigma >= 0, f"sigma must be a finite number >= 0, got {sigma}")
        self.rig = MatrixRig(T)
        self.sigma, self.rng = float(sigma), np.random.default_rng(seed)
        self.image_shape, self.light_shape = self.rig.image_shape, self.rig.light_shape
        self.n_lights, self.n_pixels = self.rig.n_lights, self.rig.n_pixels

    def _noisy(self, x: np.ndarray) -> np.ndarray:
        return np.maximum(x + self.sigma * self.rng.standard_normal(x.shape), 0).astype(np.float32)

    def columns(self, lights) -> np.ndarray:
        """Images under single lights, each with its own noise: ``(k, H, W, C)``."""
        return self._noisy(self.rig.columns(lights))

    def rows(self, pixels) -> np.ndarray:
        """Pixels' responses to every light, each with its own noise: ``(k, C) + light_shape``."""
        return self._noisy(self.rig.rows(pixels))

    def patterns(self, X) -> np.ndarray:
        """Images under light patterns, ``T x``, each with its own noise of the same ``sigma``: ``(k, H, W, C)``.

        The noise does not grow with the light a pattern turns on (a camera at a fixed exposure, its
        read noise): the regime where multiplexing gains (Schechner, Nayar and Belhumeur 2003).
        """
        return self._noisy(self.rig.patterns(X))

    def pixel_patterns(self, Y) -> np.ndarray:
        """The light plane under pixel patterns (the dual setup), ``yᵀ T``, each with its own noise: ``(k, C) + light_shape``."""
        return self._noisy(self.rig.pixel_patterns(Y))
