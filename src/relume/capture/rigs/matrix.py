"""A rig over a known transport array: a dataset on disk or in memory (``dataset:PATH``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...io.datasets import Dataset, load_dataset
from .base import check_light_indices, check_pixel_indices


@dataclass(frozen=True)
class MatrixRig:
    """Sample rows and columns of a known transport array.

    Parameters
    ----------
    T : ndarray or zarr.Array of shape (H, W, C) + light_shape
    """

    T: object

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
