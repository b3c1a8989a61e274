"""Light transport datasets on disk (``.npz`` or a Zarr store), validated on load.

A dataset is an array ``T`` of shape ``(H, W, C) + light_shape``, float32 linear radiance, with
``light_shape`` either ``(Ly, Lx)`` (a grid of lights on a plane) or ``(L,)`` (any list of lights),
plus optional ``light_positions`` of shape ``light_shape + (3,)``, an optional ``mask`` of shape
``(H, W)`` (bool: the pixels that see the object, e.g. a photometric-stereo capture's ``mask.png``)
and a ``description`` string (see docs/architecture.md, "Data contracts"). ``T.reshape(H*W*C, -1)`` is the paper's ``m x n`` matrix.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import recover_before_read
from ..errors import InputError, require
from .checks import (array_nbytes, open_npz, check_chunks_complete, chunk_grid, check_fits_in_memory, check_values, is_int, max_chunk_bytes,
                         npz_member_header, open_zarr_group, read_npz_member, read_zarr, zarr_array, ZARR_WRITE_CONFIG)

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
        Free text (JSON from the virtual rig and from ``relume import``).
    path : str
        Where it was loaded from ("" for one built in memory).
    mask : ndarray of shape (H, W), bool, or None
        The pixels that see the object (an imported capture's mask); None: every pixel.
    """

    T: object
    light_positions: np.ndarray | None = None
    description: str = ""
    path: str = ""
    mask: np.ndarray | None = None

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
        where = f"dataset {self.path!r}" if self.path else "dataset"
        if isinstance(self.T, np.ndarray):
            return np.ascontiguousarray(np.asarray(self.T, dtype=np.float32).reshape(self.n_rows, self.n_lights))
        check_fits_in_memory(array_nbytes(self.T.shape, np.float32), f"{where}: T of shape {tuple(self.T.shape)} as float32")
        return np.ascontiguousarray(np.asarray(read_zarr(self.T, where), dtype=np.float32).reshape(self.n_rows, self.n_lights))


def check_transport_array(T, name: str = "T") -> None:
    """Validate a transport array's shape, dtype and values.

    A Zarr array is read block by block (never whole), each block's decoding errors as
    InputError naming the chunk.

    Raises
    ------
    InputError
        Unless ``T`` has shape ``(H, W, C) + light_shape`` with 1 or 2 light dimensions, a floating
        dtype, and only finite, non-negative values.
    """
    check_transport_shape(T, name)
    shape = tuple(T.shape)
    if isinstance(T, np.ndarray):
        # Block by block (a few MiB each), so the temporaries of the checks stay small.
        step = max(1, _VALIDATE_BLOCK_ROWS // max(1, int(np.prod(shape[1:3]))))
        regions = [(slice(y0, y0 + step),) for y0 in range(0, shape[0], step)]
    else:  # one stored chunk at a time: each is read once and the memory held is one chunk
        grid, unit = chunk_grid(T)
        regions = (tuple(slice(c * u, (c + 1) * u) for c, u in zip(coords, unit)) for coords in np.ndindex(*grid))
    for region in regions:
        block = np.asarray(T[region] if isinstance(T, np.ndarray) else read_zarr(T, name, region))
        _check_block(block, name, tuple(s.start for s in region))


def _check_block(block: np.ndarray, name: str, origin: tuple[int, ...]) -> None:
    """Finite and non-negative, or InputError naming the element's index in the whole array."""
    def at(mask) -> str:
        local = np.argwhere(mask)[0]
        index = tuple(int(i) + (origin[k] if k < len(origin) else 0) for k, i in enumerate(local))
        return f"{block[tuple(local)]:g} at T{list(index)}"

    if block.size == 0:
        return
    low, high = float(block.min()), float(block.max())  # NaN propagates: no temporaries on the good path
    if not (np.isfinite(low) and np.isfinite(high)):
        raise InputError(f"{name} must be finite, found {at(~np.isfinite(block))}")
    if low < 0:
        raise InputError(f"{name} must be non-negative (linear radiance), found {at(block < 0)}")


#: The channel counts relume relights, writes (PNG, MP4, EXR) and views: grey and RGB.
IMAGE_CHANNELS = (1, 3)


def check_transport_shape(T, name: str = "T") -> None:
    """The shape and dtype part of :func:`check_transport_array` (reads no values)."""
    shape = tuple(T.shape)
    require(len(shape) in (4, 5), f"{name} must have shape (H, W, C, Ly, Lx) or (H, W, C, L), got {shape}")
    require(all(s >= 1 for s in shape), f"{name} must have no empty dimension, got shape {shape}")
    require(shape[2] in IMAGE_CHANNELS, f"{name} must have 1 (grey) or 3 (RGB) channels, got C = {shape[2]} "
                                        f"(shape {shape}): relume relights, writes and views grey or RGB images")
    require(np.issubdtype(np.dtype(T.dtype), np.floating), f"{name} must be floating point, got dtype {T.dtype}")


def _is_zarr_path(path: Path) -> bool:
    return path.suffix == ".zarr" or (path.is_dir() and (path / "zarr.json").exists())


def load_dataset(path: str | os.PathLike, *, validate: bool = True) -> Dataset:
    """Load a dataset from ``.npz`` (key ``T``) or a Zarr store (array ``T``).

    Checked before anything large is read: ``T`` is present and an array (not a group) of shape
    ``(H, W, C) + light_shape`` and a floating dtype; an ``.npz`` member's claimed size against
    the memory available and the bytes it holds; every chunk of a Zarr array stored (a missing
    chunk would read as zeros) and one chunk's size against memory; ``light_positions`` of shape
    ``light_shape + (3,)``, finite. Then, with ``validate``, every value of ``T`` (block by block).

    Parameters
    ----------
    path : str or PathLike
        A ``.npz`` file or a Zarr store directory.
    validate : bool, keyword-only
        Check that every value is finite and non-negative (block by block).

    Returns
    -------
    Dataset
        ``T`` is an ndarray for ``.npz``, a lazily read ``zarr.Array`` for Zarr.

    Raises
    ------
    InputError
        If the file is missing, not a dataset, damaged, or holds invalid values.
    """
    p = Path(path)
    recover_before_read(p)
    require(p.exists(), f"dataset {str(path)!r} must exist, no such file or folder")
    where = f"dataset {str(path)!r}"
    ds = _load_zarr(p) if _is_zarr_path(p) else _load_npz(p)
    if validate:
        check_transport_array(ds.T, name=f"{where}: T")
    return ds


#: A dataset file up to this size is hashed whole for its identity (:func:`dataset_identity`,
#: ~0.1 s at SHA-256's ~1 GB/s); a larger one by its size, metadata and three samples of this size.
_IDENTITY_WHOLE_BYTES = 128 << 20
_IDENTITY_SAMPLE_BYTES = 4 << 20


def dataset_identity(path) -> dict:
    """What identifies a dataset's content, for a checkpoint to check it resumes on the same one.

    Returns
    -------
    dict
        ``{"kind": "dataset", "content": hex SHA-256, "bytes": int, "path": resolved path}``. The
        content hash covers the whole file (or, for a Zarr store, every file's name, size and
        bytes) up to :data:`_IDENTITY_WHOLE_BYTES`; beyond, every file's name and size, the
        metadata files whole, and the first, middle and last :data:`_IDENTITY_SAMPLE_BYTES` of
        the data. The path is for messages only: a dataset moved or copied keeps its identity.
    """
    import hashlib

    p = Path(path).resolve()
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    sizes = [f.stat().st_size for f in files]
    total = sum(sizes)
    h = hashlib.sha256()
    whole = total <= _IDENTITY_WHOLE_BYTES
    for f, size in zip(files, sizes):
        name = f.relative_to(p).as_posix() if p.is_dir() else ""
        h.update(f"{name}\0{size}\0".encode())
        if whole or f.name in ("zarr.json", ".zarray", ".zattrs", ".zgroup"):
            h.update(f.read_bytes())
    if not whole:
        data = [(f, size) for f, size in zip(files, sizes) if f.name not in ("zarr.json", ".zarray", ".zattrs", ".zgroup")]
        picks = {0, len(data) // 2, len(data) - 1} if p.is_dir() else {0}
        for k in sorted(picks):
            f, size = data[k]
            with open(f, "rb") as fh:
                for offset in sorted({0, max(0, size // 2 - _IDENTITY_SAMPLE_BYTES // 2), max(0, size - _IDENTITY_SAMPLE_BYTES)}):
                    fh.seek(offset)
                    h.update(fh.read(_IDENTITY_SAMPLE_BYTES))
    return {"kind": "dataset", "content": h.hexdigest(), "bytes": int(total), "path": str(p)}


def _check_light_positions(pos: np.ndarray | None, light_shape: tuple[int, ...], where: str) -> np.ndarray | None:
    if pos is None:
        return None
    want = tuple(light_shape) + (3,)
    require(tuple(pos.shape) == want, f"{where}: light_positions must have shape {want}, got {tuple(pos.shape)}")
    require(pos.dtype.kind in "fiu", f"{where}: light_positions must be numbers, got dtype {pos.dtype}")
    pos = np.asarray(pos, dtype=np.float64)
    check_values(pos, f"{where}: light_positions", non_negative=False)
    return pos


def check_mask(mask: np.ndarray | None, image_size: tuple[int, int], where: str = "dataset") -> np.ndarray | None:
    """Validate a dataset's ``mask``: shape ``(H, W)``, boolean, at least one pixel set.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool, or None
    image_size : (H, W)
    where : str
        Names the dataset in the error.

    Returns
    -------
    ndarray of shape (H, W), bool, or None

    Raises
    ------
    InputError
        If the shape or dtype differs, or no pixel is set.
    """
    if mask is None:
        return None
    mask = np.asarray(mask)
    want = tuple(int(s) for s in image_size)
    require(tuple(mask.shape) == want, f"{where}: mask must have shape (H, W) = {want}, got {tuple(mask.shape)}")
    require(mask.dtype == np.bool_, f"{where}: mask must be boolean (True: a pixel that sees the object), got dtype {mask.dtype}")
    require(bool(mask.any()), f"{where}: mask must keep at least one pixel, got none set")
    return mask


def _load_npz(p: Path) -> Dataset:
    where = f"dataset {str(p)!r}"
    try:
        with open_npz(p, where, "a .npz file or a Zarr store") as z:
            require("T" in z.files, f"{where} must hold an array named 'T', found {sorted(z.files)}")
            shape, dtype = npz_member_header(z, "T", where)
            check_transport_shape(_Claim(shape, dtype), f"{where}: T")  # before T is read
            T = read_npz_member(z, "T", where)
            pos = read_npz_member(z, "light_positions", where) if "light_positions" in z.files else None
            desc = read_npz_member(z, "description", where) if "description" in z.files else ""
            mask = read_npz_member(z, "mask", where) if "mask" in z.files else None
    except InputError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError (pickled object), OSError, EOFError
        raise InputError(f"{where} must be a .npz file or a Zarr store holding T, could not read it ({exc})") from exc
    pos = _check_light_positions(pos, tuple(T.shape[3:]), where)
    mask = check_mask(mask, tuple(T.shape[:2]), where)
    if T.dtype != np.float32:
        T = T.astype(np.float32)
    return Dataset(T=T, light_positions=pos, description=_description(desc, where), path=str(p), mask=mask)


@dataclass(frozen=True)
class _Claim:
    """The shape and dtype an array's header claims (for the checks that read no values)."""

    shape: tuple
    dtype: object


def _description(value, where: str) -> str:
    """A dataset's ``description``: a string (a 0-d string array in ``.npz``)."""
    if isinstance(value, np.ndarray):
        require(value.ndim == 0 and value.dtype.kind in "US", f"{where}: description must be a string, got an array of shape {value.shape}")
        value = str(value)
    require(isinstance(value, str), f"{where}: description must be a string, got {type(value).__name__}")
    return value


def _load_zarr(p: Path) -> Dataset:
    where = f"dataset {str(p)!r}"
    group = open_zarr_group(p, where)
    T = zarr_array(group, "T", where)
    check_transport_shape(T, f"{where}: T")
    check_fits_in_memory(max_chunk_bytes(T), f"{where}: one chunk of T, {tuple(T.shards or T.chunks)}")
    check_chunks_complete(T, where)
    pos = None
    if "light_positions" in group:
        a = zarr_array(group, "light_positions", where)
        require(tuple(a.shape) == tuple(T.shape[3:]) + (3,),
                f"{where}: light_positions must have shape {tuple(T.shape[3:]) + (3,)}, got {tuple(a.shape)}")
        check_chunks_complete(a, where)
        pos = read_zarr(a, where)
    pos = _check_light_positions(pos, tuple(T.shape[3:]), where)
    mask = None
    if "mask" in group:
        a = zarr_array(group, "mask", where)
        require(tuple(a.shape) == tuple(T.shape[:2]), f"{where}: mask must have shape (H, W) = {tuple(T.shape[:2])}, got {tuple(a.shape)}")
        check_chunks_complete(a, where)
        mask = read_zarr(a, where)
    mask = check_mask(mask, tuple(T.shape[:2]), where)
    desc = _description(group.attrs.get("description", ""), where)
    return Dataset(T=T, light_positions=pos, description=desc, path=str(p), mask=mask)


def save_dataset(path: str | os.PathLike, T: np.ndarray, *, light_positions: np.ndarray | None = None, description: str = "",
                 force: bool = False, mask: np.ndarray | None = None) -> None:
    """Write a dataset as ``.npz`` or Zarr (by suffix) through :func:`relume.io.atomic.publish`.

    Parameters
    ----------
    path : str or PathLike
        Destination, written exactly there. A ``.zarr`` suffix writes a Zarr store, anything else ``.npz``.
        It must be absent or a relume dataset (the ``relume_output`` marker), unless ``force``.
    T : ndarray of shape (H, W, C) + light_shape
    light_positions : ndarray of shape light_shape + (3,), optional
    description : str, optional
    force : bool, keyword-only
        Replace whatever is at ``path`` (see :func:`relume.io.atomic.check_output` for what is never replaced).
    mask : ndarray of shape (H, W), bool, keyword-only, optional
        The pixels that see the object (:func:`check_mask`).
    """
    from .atomic import publish
    from .markers import marker_array

    p = Path(path)
    T = np.asarray(T, dtype=np.float32)
    check_transport_array(T)
    mask = check_mask(mask, T.shape[:2], f"dataset {str(path)!r}")
    with publish(p, "dataset", force=force) as tmp:
        if p.suffix == ".zarr":
            import zarr

            group = zarr.open_group(str(tmp), mode="w")
            group.create_array("T", data=T, chunks=_zarr_chunks(T.shape), config=ZARR_WRITE_CONFIG)
            if light_positions is not None:
                group.create_array("light_positions", data=np.asarray(light_positions, dtype=np.float64), config=ZARR_WRITE_CONFIG)
            if mask is not None:
                group.create_array("mask", data=mask, config=ZARR_WRITE_CONFIG)
            group.attrs.update({"description": description, "relume_output": "dataset"})
            return
        arrays = {"T": T, "description": np.asarray(description), "relume_output": marker_array("dataset")}
        if light_positions is not None:
            arrays["light_positions"] = np.asarray(light_positions, dtype=np.float64)
        if mask is not None:
            arrays["mask"] = mask
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def _zarr_chunks(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Chunks of whole light planes for a few image rows (about 16 MiB of float32)."""
    per_row = int(np.prod(shape[1:])) * 4
    rows = max(1, min(shape[0], (16 << 20) // max(1, per_row)))
    return (rows,) + tuple(shape[1:])


# ---- partial truth: test lights (columns) and test pixels (rows) only -----------------------

#: The ``format`` tag of a partial truth (``.npz`` member or Zarr attribute), beside the dataset marker.
PARTIAL_FORMAT = "relume-partial-truth"
PARTIAL_VERSION = 1


@dataclass(frozen=True)
class PartialTruth:
    """Some columns and some rows of a transport matrix: a validation set without the whole truth.

    Attributes
    ----------
    columns : ndarray of shape (H, W, C, K), float32
        ``columns[..., k]`` is the image under test light ``lights[k]`` alone at unit power.
    lights : ndarray of shape (K,), int64
        The test lights' flat indices ``ly·Lx + lx``, distinct, increasing.
    rows : ndarray of shape (P, C) + light_shape, float32
        ``rows[q]`` is test pixel ``pixels[q]``'s response to every light (rendered by reciprocity).
    pixels : ndarray of shape (P,), int64
        The test pixels' flat indices ``y·W + x``, distinct, increasing (P may be 0).
    light_shape : tuple
        ``(Ly, Lx)`` or ``(L,)`` of the whole matrix.
    light_positions : ndarray of shape light_shape + (3,), or None
    description : str
    path : str
    """

    columns: np.ndarray
    lights: np.ndarray
    rows: np.ndarray
    pixels: np.ndarray
    light_shape: tuple
    light_positions: np.ndarray | None = None
    description: str = ""
    path: str = ""

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.columns.shape[:3])

    @property
    def n_lights(self) -> int:
        return int(np.prod(self.light_shape))

    @property
    def n_rows(self) -> int:
        H, W, C = self.image_shape
        return H * W * C

    def column_matrix(self) -> np.ndarray:
        """The test columns as ``(m, K)`` float32 (flat rows ``(y·W + x)·C + ch``)."""
        return np.ascontiguousarray(self.columns.reshape(self.n_rows, -1))

    def row_matrix(self) -> np.ndarray:
        """The test rows as ``(P·C, n)`` float32 (pixel-major, as :func:`relume.core.samples.sampled_rows`)."""
        return np.ascontiguousarray(self.rows.reshape(-1, self.n_lights))


def check_partial_truth(pt: PartialTruth, where: str = "partial truth") -> PartialTruth:
    """Validate shapes, indices and values of a :class:`PartialTruth`; return it with int64 indices.

    Raises
    ------
    InputError
        Naming ``where``, the member and the rule it breaks.
    """
    from .checks import check_indices

    light_shape = tuple(int(s) for s in pt.light_shape)
    require(len(light_shape) in (1, 2) and all(s >= 1 for s in light_shape),
            f"{where}: light_shape must be (Ly, Lx) or (L,) with sizes >= 1, got {light_shape}")
    n = int(np.prod(light_shape))
    cols = np.asarray(pt.columns)
    require(cols.ndim == 4 and all(s >= 1 for s in cols.shape[:3]),
            f"{where}: test_columns must have shape (H, W, C, K), got {tuple(cols.shape)}")
    H, W, C, K = cols.shape
    lights = check_indices(pt.lights, n, f"{where}: test_lights")
    require(lights.size == K and K >= 1, f"{where}: test_lights must have one index per test column (K={K} >= 1), got {lights.size}")
    require(bool(np.all(np.diff(lights) > 0)), f"{where}: test_lights must be increasing, got {lights[:8].tolist()}...")
    pixels = check_indices(pt.pixels, H * W, f"{where}: test_pixels")
    rows = np.asarray(pt.rows)
    want = (pixels.size, C) + light_shape
    require(tuple(rows.shape) == want, f"{where}: test_rows must have shape (P, C) + light_shape = {want}, got {tuple(rows.shape)}")
    require(bool(np.all(np.diff(pixels) > 0)), f"{where}: test_pixels must be increasing, got {pixels[:8].tolist()}...")
    for name, a in (("test_columns", cols), ("test_rows", rows)):
        require(np.issubdtype(a.dtype, np.floating), f"{where}: {name} must be floating point, got dtype {a.dtype}")
        if a.size:
            check_values(a, f"{where}: {name}", non_negative=True)
    pos = _check_light_positions(pt.light_positions, light_shape, where)
    return PartialTruth(cols.astype(np.float32, copy=False), lights, rows.astype(np.float32, copy=False), pixels, light_shape,
                        pos, pt.description, pt.path)


def is_partial_truth(path) -> bool:
    """Whether ``path`` holds a partial truth (its ``format`` tag), not a whole dataset; reads no data."""
    p = Path(path)
    try:
        if _is_zarr_path(p):
            import zarr

            return zarr.open_group(str(p), mode="r").attrs.get("format") == PARTIAL_FORMAT
        with np.load(p, allow_pickle=False) as z:
            return "format" in z.files and str(z["format"]) == PARTIAL_FORMAT
    except Exception:  # absent, foreign or damaged: load_dataset reports it
        return False


def save_partial_truth(path: str | os.PathLike, pt: PartialTruth, *, force: bool = False) -> None:
    """Write a partial truth as ``.npz`` or a Zarr store (by suffix) through :func:`relume.io.atomic.publish`.

    Layout (docs/datasets.md): ``test_columns (H, W, C, K)``, ``test_lights (K,)``,
    ``test_rows (P, C) + light_shape``, ``test_pixels (P,)``, ``light_shape``, optional
    ``light_positions``, ``description``, ``format = "relume-partial-truth"``, ``version``, and the
    dataset marker (:mod:`relume.io.atomic`), so a partial truth replaces or is replaced by a dataset.
    """
    from .atomic import publish
    from .markers import marker_array

    pt = check_partial_truth(pt, f"partial truth {str(path)!r}")
    p = Path(path)
    arrays = {"test_columns": pt.columns, "test_lights": pt.lights, "test_rows": pt.rows, "test_pixels": pt.pixels,
              "light_shape": np.asarray(pt.light_shape, dtype=np.int64)}
    if pt.light_positions is not None:
        arrays["light_positions"] = np.asarray(pt.light_positions, dtype=np.float64)
    with publish(p, "dataset", force=force) as tmp:
        if p.suffix == ".zarr":
            import zarr

            group = zarr.open_group(str(tmp), mode="w")
            for name, a in arrays.items():
                group.create_array(name, data=a, config=ZARR_WRITE_CONFIG)
            group.attrs.update({"description": pt.description, "format": PARTIAL_FORMAT, "version": PARTIAL_VERSION,
                                "relume_output": "dataset"})
            return
        arrays.update(description=np.asarray(pt.description), format=np.asarray(PARTIAL_FORMAT),
                      version=np.asarray(PARTIAL_VERSION), relume_output=marker_array("dataset"))
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


_PARTIAL_MEMBERS = ("test_columns", "test_lights", "test_rows", "test_pixels", "light_shape")


def _check_partial_version(version, where: str) -> None:
    """Refuse a partial truth whose ``version`` is not :data:`PARTIAL_VERSION` (another layout, or edited)."""
    require(is_int(version) and version == PARTIAL_VERSION,
            f"{where} must have format version {PARTIAL_VERSION}, got {version!r}")


def load_partial_truth(path: str | os.PathLike) -> PartialTruth:
    """Load and validate a partial truth written by :func:`save_partial_truth` (every load check of
    :mod:`relume.io.checks`: headers and sizes before data, every chunk stored, values finite and
    non-negative, indices distinct and in range).

    Raises
    ------
    InputError
        If the file is missing, not a partial truth, damaged, or holds invalid values.
    """
    p = Path(path)
    recover_before_read(p)
    where = f"partial truth {str(path)!r}"
    require(p.exists(), f"{where} must exist, no such file or folder")
    if _is_zarr_path(p):
        group = open_zarr_group(p, where)
        require(group.attrs.get("format") == PARTIAL_FORMAT,
                f"{where} must be a partial truth (attribute format = {PARTIAL_FORMAT!r}), got {group.attrs.get('format')!r}")
        _check_partial_version(group.attrs.get("version"), where)
        arrays = {}
        for name in _PARTIAL_MEMBERS + (("light_positions",) if "light_positions" in group else ()):
            a = zarr_array(group, name, where)
            check_chunks_complete(a, where)
            arrays[name] = read_zarr(a, where)
        desc = _description(group.attrs.get("description", ""), where)
    else:
        try:
            with open_npz(p, where, "a .npz file or a Zarr store") as z:
                fmt = str(read_npz_member(z, "format", where)) if "format" in z.files else None
                require(fmt == PARTIAL_FORMAT, f"{where} must be a partial truth (member format = {PARTIAL_FORMAT!r}), got {fmt!r}")
                _check_partial_version(read_npz_member(z, "version", where).item() if "version" in z.files else None, where)
                missing = [k for k in _PARTIAL_MEMBERS if k not in z.files]
                require(not missing, f"{where} must hold {', '.join(_PARTIAL_MEMBERS)}, missing {', '.join(missing)}")
                arrays = {k: read_npz_member(z, k, where) for k in z.files
                          if k in _PARTIAL_MEMBERS + ("light_positions",)}
                desc = _description(read_npz_member(z, "description", where), where) if "description" in z.files else ""
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{where} must be a .npz file or a Zarr store, could not read it ({exc})") from exc
    shape = np.asarray(arrays["light_shape"])
    require(shape.ndim == 1 and shape.dtype.kind in "iu", f"{where}: light_shape must be a 1-D integer array, got {shape.dtype} {shape.shape}")
    pt = PartialTruth(arrays["test_columns"], arrays["test_lights"], arrays["test_rows"], arrays["test_pixels"],
                      tuple(int(s) for s in shape), arrays.get("light_positions"), desc, str(p))
    return check_partial_truth(pt, where)


def load_truth(path: str | os.PathLike) -> "Dataset | PartialTruth":
    """A ground truth for ``--truth``: a partial truth (:func:`load_partial_truth`, test lights and
    pixels only) if the file is one, else a full dataset (:func:`load_dataset`)."""
    return load_partial_truth(path) if is_partial_truth(path) else load_dataset(path)
