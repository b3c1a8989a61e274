"""Light transport datasets on disk (``.npz`` or a Zarr store), validated on load.

A dataset is an array ``T`` of shape ``(H, W, C) + light_shape``, float32 linear radiance, with
``light_shape`` either ``(Ly, Lx)`` (a grid of lights on a plane) or ``(L,)`` (any list of lights),
plus optional ``light_positions`` of shape ``light_shape + (3,)`` and a ``description`` string
(see DESIGN.md, "Data contracts"). ``T.reshape(H*W*C, -1)`` is the paper's ``m x n`` matrix.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_save_npz
from .errors import InputError, require

#: Rows of the flat matrix checked at a time when validating a large (Zarr) dataset.
_VALIDATE_BLOCK_ROWS = 65536


@dataclass(frozen=True)
class Dataset:
    """A light transport dataset.

    Attributes
    ----------
    T : ndarray or zarr.Array of shape (H, W, C) + light_shape
        Linear radiance of pixel ``(y, x)``, channel ``c`` under light ``j`` alone at unit power.
    light_positions : ndarray of shape light_shape + (3,), or None
        Positions on the light plane, or unit directions for a light list.
    description : str
        Free text (JSON from the virtual rig).
    path : str
        Where it was loaded from ("" for one built in memory).
    """

    T: object
    light_positions: np.ndarray | None = None
    description: str = ""
    path: str = ""

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """``(H, W, C)``."""
        return tuple(int(s) for s in self.T.shape[:3])

    @property
    def light_shape(self) -> tuple[int, ...]:
        """``(Ly, Lx)`` or ``(L,)``."""
        return tuple(int(s) for s in self.T.shape[3:])

    @property
    def n_rows(self) -> int:
        """``m = H * W * C``, rows of the flat matrix."""
        H, W, C = self.image_shape
        return H * W * C

    @property
    def n_lights(self) -> int:
        """``n``, columns of the flat matrix."""
        return int(np.prod(self.light_shape))

    def matrix(self) -> np.ndarray:
        """The flat matrix, loaded into memory.

        Returns
        -------
        ndarray of shape (m, n), float32
        """
        return np.ascontiguousarray(np.asarray(self.T[...], dtype=np.float32).reshape(self.n_rows, self.n_lights))


def check_transport_array(T, name: str = "T") -> None:
    """Validate a transport array's shape, dtype and values.

    Raises
    ------
    InputError
        Unless ``T`` has shape ``(H, W, C) + light_shape`` with 1 or 2 light dimensions, a floating
        dtype, and only finite, non-negative values.
    """
    shape = tuple(T.shape)
    require(len(shape) in (4, 5), f"{name} must have shape (H, W, C, Ly, Lx) or (H, W, C, L), got {shape}")
    require(all(s >= 1 for s in shape), f"{name} must have no empty dimension, got shape {shape}")
    require(np.issubdtype(np.dtype(T.dtype), np.floating), f"{name} must be floating point, got dtype {T.dtype}")
    H, W, C = shape[:3]
    n = int(np.prod(shape[3:]))
    rows_per_pixel = W * C
    # Validate block by block so a large Zarr dataset is never loaded whole.
    step = max(1, _VALIDATE_BLOCK_ROWS // max(1, rows_per_pixel))
    for y0 in range(0, H, step):
        block = np.asarray(T[y0 : y0 + step]).reshape(-1, n)
        if not np.all(np.isfinite(block)):
            bad = np.argwhere(~np.isfinite(block))[0]
            raise InputError(
                f"{name} must be finite, found {block[tuple(bad)]} at flat row {y0 * rows_per_pixel + bad[0]}, light {bad[1]}"
            )
        low = block.min()
        if low < 0:
            raise InputError(f"{name} must be non-negative (linear radiance), found minimum {low:g}")


def _is_zarr_path(path: Path) -> bool:
    return path.suffix == ".zarr" or (path.is_dir() and (path / "zarr.json").exists())


def load_dataset(path: str | os.PathLike, *, validate: bool = True) -> Dataset:
    """Load a dataset from ``.npz`` (key ``T``) or a Zarr store (array ``T``).

    Parameters
    ----------
    path : str or PathLike
        A ``.npz`` file or a Zarr store directory.
    validate : bool, keyword-only
        Check shape, dtype and that every value is finite and non-negative (block by block).

    Returns
    -------
    Dataset
        ``T`` is an ndarray for ``.npz``, a lazily read ``zarr.Array`` for Zarr.

    Raises
    ------
    InputError
        If the file is missing, not a dataset, or holds invalid values.
    """
    p = Path(path)
    require(p.exists(), f"dataset {str(path)!r} must exist, no such file or folder")
    if _is_zarr_path(p):
        ds = _load_zarr(p)
    else:
        ds = _load_npz(p)
    if validate:
        check_transport_array(ds.T, name=f"dataset {str(path)!r}: T")
        if ds.light_positions is not None:
            want = ds.light_shape + (3,)
            require(
                tuple(ds.light_positions.shape) == want,
                f"dataset {str(path)!r}: light_positions must have shape {want}, got {tuple(ds.light_positions.shape)}",
            )
    return ds


def _load_npz(p: Path) -> Dataset:
    try:
        with np.load(p, allow_pickle=False) as z:
            require("T" in z.files, f"dataset {str(p)!r} must hold an array named 'T', found {sorted(z.files)}")
            T = np.asarray(z["T"])
            pos = np.asarray(z["light_positions"], dtype=np.float64) if "light_positions" in z.files else None
            desc = str(z["description"]) if "description" in z.files else ""
    except InputError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError (pickled object), OSError, EOFError
        raise InputError(f"dataset {str(p)!r} must be a .npz file or a Zarr store holding T, could not read it ({exc})") from exc
    if T.dtype != np.float32 and np.issubdtype(T.dtype, np.floating):
        T = T.astype(np.float32)
    return Dataset(T=T, light_positions=pos, description=desc, path=str(p))


def _load_zarr(p: Path) -> Dataset:
    import zarr

    try:
        group = zarr.open_group(str(p), mode="r")
        require("T" in group, f"dataset {str(p)!r} must hold an array named 'T'")
        T = group["T"]
        pos = np.asarray(group["light_positions"][...], dtype=np.float64) if "light_positions" in group else None
        desc = str(group.attrs.get("description", ""))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"dataset {str(p)!r} must be a Zarr store holding an array T, could not read it ({exc})") from exc
    return Dataset(T=T, light_positions=pos, description=desc, path=str(p))


def save_dataset(path: str | os.PathLike, T: np.ndarray, *, light_positions: np.ndarray | None = None, description: str = "") -> None:
    """Write a dataset atomically (temporary file, then rename) as ``.npz`` or Zarr (by suffix).

    Parameters
    ----------
    path : str or PathLike
        Destination, written exactly there. A ``.zarr`` suffix writes a Zarr store, anything else ``.npz``.
    T : ndarray of shape (H, W, C) + light_shape
    light_positions : ndarray of shape light_shape + (3,), optional
    description : str, optional
    """
    p = Path(path)
    require(p.parent.exists() or str(p.parent) == "", f"output folder {str(p.parent)!r} must exist")
    T = np.asarray(T, dtype=np.float32)
    check_transport_array(T)
    if p.suffix == ".zarr":
        import zarr

        tmp = Path(tempfile.mkdtemp(prefix=p.name + ".", suffix=".tmp", dir=p.parent or "."))
        try:
            group = zarr.open_group(str(tmp), mode="w")
            group.create_array("T", data=T, chunks=_zarr_chunks(T.shape))
            if light_positions is not None:
                group.create_array("light_positions", data=np.asarray(light_positions, dtype=np.float64))
            group.attrs["description"] = description
            if p.exists():
                shutil.rmtree(p)
            os.replace(tmp, p)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return
    arrays = {"T": T, "description": np.asarray(description)}
    if light_positions is not None:
        arrays["light_positions"] = np.asarray(light_positions, dtype=np.float64)
    atomic_save_npz(p, **arrays)


def _zarr_chunks(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Chunks of whole light planes for a few image rows (about 16 MiB of float32)."""
    per_row = int(np.prod(shape[1:])) * 4
    rows = max(1, min(shape[0], (16 << 20) // max(1, per_row)))
    return (rows,) + tuple(shape[1:])
