"""Sample algebra of the loops: the union of two sample sets of one rig, and rows brought to the columns' scale.

Both loops of ``relume acquire`` (:mod:`relume.capture.paper_loop`, :mod:`relume.capture.target_loop`)
and capture sessions extend their samples batch by batch (:func:`merge_samples`) and scale the rows
per channel to the columns on their overlap ``A`` (:func:`row_scale`, :func:`aligned`), as the
paper does for its device (section 4).

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, section 4.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.samples import Samples, sampled_rows


def row_scale(samples: Samples) -> np.ndarray:
    """Per-channel scale ``s_ch`` that brings the rows to the columns' scale on their overlap ``A``.

    ``s_ch = <A_cols, A_rows> / <A_rows, A_rows>`` over channel ``ch``'s entries at sampled pixels
    and lights: the least-squares fit of the columns' ``A`` by the rows' (section 4: "we scale the
    sampled columns so that the matrix element values captured by both rows and columns become
    the same"; we scale the rows, so the columns keep the rig's unit-power units). Exactly 1 for a
    rig whose rows and columns come from one matrix.

    Returns
    -------
    ndarray of shape (C,), float64 (ones for symmetric samples)
    """
    if samples.symmetric:
        return np.ones(samples.n_channels)
    return rows_to_columns_scale(samples.columns, samples.rows, samples.pixels, samples.lights, samples.n_channels)


def rows_to_columns_scale(columns: np.ndarray, rows: np.ndarray, pixels: np.ndarray, lights: np.ndarray,
                          n_channels: int) -> np.ndarray:
    """:func:`row_scale` on the arrays of a sample set.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    rows : ndarray of shape (r·C, n)
    pixels : ndarray of shape (r,), int
    lights : ndarray of shape (c,), int
    n_channels : int

    Returns
    -------
    ndarray of shape (C,), float64
    """
    C = int(n_channels)
    pixels, lights = np.asarray(pixels, np.int64), np.asarray(lights, np.int64)
    r = len(pixels)
    A_cols = np.asarray(columns)[sampled_rows(pixels, C)].reshape(r, C, -1).astype(np.float64)
    A_rows = np.asarray(rows).reshape(r, C, -1)[:, :, lights].astype(np.float64)
    num = np.einsum("rcl,rcl->c", A_cols, A_rows)
    den = np.einsum("rcl,rcl->c", A_rows, A_rows)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)


def aligned(samples: Samples) -> Samples:
    """The samples with rows scaled per channel by :func:`row_scale` (unchanged where it is 1)."""
    scale = row_scale(samples)
    if np.all(scale == 1.0):
        return samples
    C = samples.n_channels
    rows = (samples.rows.reshape(len(samples.pixels), C, -1) * scale[None, :, None]).astype(np.float32)
    return replace(samples, rows=np.ascontiguousarray(rows.reshape(samples.rows.shape)))


def merge_samples(old: Samples | None, new: Samples) -> Samples:
    """The union of two disjoint sample sets of one rig (old first).

    Returns
    -------
    Samples
        Columns ``(m, c_old + c_new)``, rows ``((r_old + r_new)·C, n)``.
    """
    if old is None:
        return new
    columns = np.concatenate([old.columns, new.columns], axis=1)
    lights = np.concatenate([old.lights, new.lights])
    if new.symmetric:
        return Samples(columns, None, lights.copy(), lights, old.image_shape, old.light_shape, True)
    rows = np.concatenate([old.rows, new.rows], axis=0)
    pixels = np.concatenate([old.pixels, new.pixels])
    return Samples(columns, rows, pixels, lights, old.image_shape, old.light_shape, False,
                   column_noise=merged_column_noise(old, new))


def merged_column_noise(old: Samples, new: Samples) -> np.ndarray | None:
    """The columns' noise of :func:`merge_samples`' union, ``(m, c_old + c_new)``: None unless both
    measured it (a capture resumed on a rig that does not, or from a checkpoint without it)."""
    if old.column_noise is None or new.column_noise is None:
        return None
    return np.concatenate([old.column_noise, new.column_noise], axis=1)
