"""Checks every loader shares: claimed sizes against memory, Zarr arrays, ``.npz`` members, JSON.

A file on disk is a claim, not a fact: its header may claim a shape of terabytes, a Zarr store may
lack a chunk (which Zarr would silently read as the fill value), a chunk may be truncated or
garbage, a JSON file may nest deeper than the parser's recursion limit. Each helper here turns
such a file into one :class:`~relume.errors.InputError` naming the file and what was expected,
*before* anything large is allocated or anything wrong is computed (issue 13, "Every load is
validated").
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputError, require

#: Deepest nesting accepted in any JSON a loader reads (attributes, sessions, sequences,
#: checkpoints). relume itself writes at most 4 levels; 64 leaves room for a user's provenance
#: while staying far below Python's recursion limit (1000), so that neither the parser nor any
#: later walk over the value can raise RecursionError.
MAX_JSON_DEPTH = 64

#: Largest JSON file a loader reads (session, batch and exposure files, sequences): these are
#: descriptions, not data (relume's largest, a batch.json of 10 items, is ~3 kB; a sequence of
#: 10^5 keyframes is ~10 MB), so a bigger file is a mistake and is refused before it is read.
MAX_JSON_BYTES = 64 << 20


#: Array options of every Zarr array relume writes: store every chunk, zeros included. Zarr's
#: default skips (and deletes) a chunk equal to the fill value, which a loader could not tell from
#: a chunk that was lost (:func:`check_chunks_complete`).
ZARR_WRITE_CONFIG = {"write_empty_chunks": True}


# ---- memory -----------------------------------------------------------------------------------

def available_memory() -> int | None:
    """Bytes of memory this process may still allocate, or None where it cannot be told.

    The smaller of the kernel's ``MemAvailable`` (``/proc/meminfo``; ``os.sysconf`` elsewhere)
    and what the cgroup (v2) still allows, so that a container's limit counts.
    """
    candidates = []
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    candidates.append(int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    if not candidates:
        try:
            candidates.append(int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE")))
        except (OSError, ValueError, AttributeError):
            pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            candidates.append(max(0, int(limit) - used))
    except (OSError, ValueError):
        pass
    return min(candidates) if candidates else None


def format_bytes(n: float) -> str:
    """``11983725412352`` -> ``"10.9 TiB"``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def check_fits_in_memory(nbytes: int, what: str) -> None:
    """Raise :class:`InputError` if ``nbytes`` exceeds the memory available now.

    Parameters
    ----------
    nbytes : int
        What loading ``what`` would allocate (as claimed by the file's metadata).
    what : str
        Names the input and the part of it, e.g. ``"model 'm.zarr': columns of shape (m, c)"``.

    Notes
    -----
    A guard against absurd claims (a damaged header, a shape edited by hand), made before any
    allocation; a load that passes may still need some working memory beyond ``nbytes``.
    """
    available = available_memory()
    if available is None:
        return
    require(int(nbytes) <= available,
            f"{what} needs {format_bytes(nbytes)} in memory, more than the {format_bytes(available)} available "
            f"(a damaged or foreign file, or one too large for this machine)")


def array_nbytes(shape, dtype) -> int:
    """Bytes of an array of ``shape`` and ``dtype`` (exact integer arithmetic, no overflow)."""
    return math.prod(int(s) for s in shape) * int(np.dtype(dtype).itemsize)


# ---- JSON -------------------------------------------------------------------------------------

def json_depth(value) -> int:
    """Nesting depth of a JSON value (a scalar is 0, ``[]`` is 1), without recursion."""
    depth, stack = 0, [(value, 0)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            stack.extend((x, d + 1) for x in v.values())
            depth = max(depth, d + 1)
        elif isinstance(v, (list, tuple)):
            stack.extend((x, d + 1) for x in v)
            depth = max(depth, d + 1)
    return depth


def check_json_depth(value, what: str, *, limit: int = MAX_JSON_DEPTH) -> None:
    """Raise :class:`InputError` if ``value`` nests deeper than ``limit``."""
    d = json_depth(value)
    require(d <= limit, f"{what} must nest JSON at most {limit} levels deep, got {d}")


def parse_json(text: str | bytes, what: str, *, limit: int = MAX_JSON_DEPTH, constants: bool = False):
    """``json.loads`` that raises :class:`InputError` (never RecursionError) and bounds the depth.

    Non-finite numbers (``NaN``, ``Infinity``) are refused unless ``constants`` (a checkpoint's
    history may hold a NaN statistic, which Python's JSON writes).
    """
    def no_constant(name):
        raise ValueError(f"{name} is not a JSON number")

    try:
        value = json.loads(text, **({} if constants else {"parse_constant": no_constant}))
    except RecursionError:
        raise InputError(f"{what} must nest JSON at most {limit} levels deep, got more than Python can parse") from None
    except (ValueError, UnicodeDecodeError, TypeError) as exc:
        raise InputError(f"{what} must be valid JSON, could not parse it ({exc})") from None
    check_json_depth(value, what, limit=limit)
    return value


def read_json_file(path, what: str, *, max_bytes: int = MAX_JSON_BYTES, limit: int = MAX_JSON_DEPTH):
    """Read and parse a JSON file with :func:`parse_json`, refusing files over ``max_bytes``.

    Raises
    ------
    InputError
        If the file is missing, too large, unreadable, not JSON, or nested deeper than ``limit``.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise InputError(f"{what} must be a readable file, could not open it ({exc.strerror or exc})") from None
    require(p.is_file(), f"{what} must be a file, got a folder or a special file")
    require(size <= max_bytes, f"{what} must be at most {format_bytes(max_bytes)} of JSON, got {format_bytes(size)}")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} must be a readable file, could not read it ({exc.strerror or exc})") from None
    return parse_json(data, what, limit=limit)


def is_int(x) -> bool:
    """A JSON integer (``bool`` excluded, though Python counts it as one)."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def is_number(x) -> bool:
    """A finite JSON number (``bool`` excluded)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)) and math.isfinite(x)


def check_int_list(value, what: str, *, lengths: tuple[int, ...], minimum: int = 1) -> tuple[int, ...]:
    """``value`` as a tuple of ints >= ``minimum`` of one of ``lengths``, or :class:`InputError`."""
    ok = isinstance(value, (list, tuple)) and len(value) in lengths and all(is_int(v) and v >= minimum for v in value)
    want = " or ".join(str(n) for n in lengths)
    require(ok, f"{what} must be a list of {want} integers >= {minimum}, got {_short(value)}")
    return tuple(int(v) for v in value)


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


# ---- .npz members -----------------------------------------------------------------------------

def npz_member_header(npz, key: str, what: str) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype an ``.npz`` member claims, read from its header without reading its data.

    Parameters
    ----------
    npz : numpy.lib.npyio.NpzFile
        From ``np.load(path, allow_pickle=False)``.
    key : str
        The member (``"T"`` for ``T.npy``).
    what : str
        Names the file, for messages.

    Raises
    ------
    InputError
        If the header is unreadable, the dtype holds Python objects, or the member holds fewer
        bytes than the claimed shape needs (a truncated file or an edited header).
    """
    name = key + ".npy"
    try:
        info = npz.zip.getinfo(name)
        with npz.zip.open(name) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            header_bytes = fh.tell()
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, RuntimeError) as exc:
        raise InputError(f"{what}: array {key!r} must have a valid .npy header, could not read it ({exc})") from None
    require(not dtype.hasobject, f"{what}: array {key!r} must hold numbers, got dtype {dtype} (pickled objects are refused)")
    need = array_nbytes(shape, dtype)
    require(info.file_size >= header_bytes + need,
            f"{what}: array {key!r} claims shape {tuple(shape)} ({format_bytes(need)}) but holds only "
            f"{format_bytes(max(0, info.file_size - header_bytes))} (truncated or edited)")
    return tuple(int(s) for s in shape), dtype


#: The first bytes of a .npy file (one array, not an archive of them).
NPY_MAGIC = b"\x93NUMPY"


def open_npz(path, what: str, expected: str = "a .npz file"):
    """``np.load(path, allow_pickle=False)`` for a ``.npz`` archive, or an InputError naming ``what``
    when the file is not a zip archive (a text file, a single ``.npy`` array), before numpy reads it
    and reports it as pickled data or as an array without a context manager. ``expected`` says what
    the input may be (``"a .npz file or a Zarr store"`` where a store is accepted too).

    Returns
    -------
    numpy.lib.npyio.NpzFile
        Use as a context manager.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(len(NPY_MAGIC))
    except OSError as exc:
        raise InputError(f"{what} must be a readable file, could not open it ({exc.strerror or exc})") from None
    require(head != NPY_MAGIC, f"{what} must be {expected}, got a single .npy array (np.savez writes named arrays)")
    require(zipfile.is_zipfile(path), f"{what} must be {expected}, could not read it: not a zip archive "
                                      f"(truncated, or another format)")
    return np.load(path, allow_pickle=False)


def read_npz_member(npz, key: str, what: str) -> np.ndarray:
    """An ``.npz`` member, its claimed size checked against memory before it is read.

    Raises
    ------
    InputError
        As :func:`npz_member_header`, or if it does not fit in memory or does not decode.
    """
    shape, dtype = npz_member_header(npz, key, what)
    check_fits_in_memory(array_nbytes(shape, dtype), f"{what}: array {key!r} of shape {shape} {dtype}")
    try:
        return np.asarray(npz[key])
    except Exception as exc:  # zlib.error, ValueError, OSError, EOFError
        raise InputError(f"{what}: array {key!r} could not be read ({type(exc).__name__}: {exc})") from None


# ---- Zarr -------------------------------------------------------------------------------------

def open_zarr_group(path, what: str):
    """``zarr.open_group(path, mode="r")``, any failure (bad ``zarr.json``, a node that is an
    array, unknown codecs, deep JSON) as :class:`InputError`."""
    import zarr

    try:
        group = zarr.open_group(str(path), mode="r")
        attrs = dict(group.attrs)
    except RecursionError:
        raise InputError(f"{what}: its zarr.json must nest JSON at most {MAX_JSON_DEPTH} levels deep, "
                         "got more than Python can parse") from None
    except Exception as exc:  # FileNotFoundError, JSONDecodeError, ValueError, ...
        raise InputError(f"{what} must be a Zarr store (a folder with zarr.json), could not read it ({_reason(exc)})") from None
    check_json_depth(attrs, f"{what}: attributes")
    return group


def zarr_array(group, name: str, what: str, *, dtype=None, kinds: str | None = None, ndim: int | None = None):
    """The array ``name`` of an open group, checked: present, an array (not a group), its
    metadata readable (codecs known), of ``dtype`` (or of a dtype kind in ``kinds``, e.g. ``"f"``)
    and ``ndim``.

    Raises
    ------
    InputError
        Naming ``what``, the array and the rule it breaks.
    """
    import zarr

    try:
        present = name in group
        node = group[name] if present else None
    except Exception as exc:
        raise InputError(f"{what}: array {name!r} must have readable metadata, could not read it ({_reason(exc)})") from None
    require(present, f"{what} must hold an array named {name!r}")
    require(isinstance(node, zarr.Array), f"{what}: {name!r} must be an array, found a {type(node).__name__.lower()}")
    try:
        got = np.dtype(node.dtype)
    except Exception as exc:
        raise InputError(f"{what}: array {name!r} must have a NumPy data type, got {node.metadata.data_type!r} ({_reason(exc)})") from None
    if dtype is not None:
        require(got == np.dtype(dtype), f"{what}: {name} must be {np.dtype(dtype)}, got {got}")
    if kinds is not None:
        require(got.kind in kinds, f"{what}: {name} must be of a {_kind_names(kinds)} type, got {got}")
    if ndim is not None:
        require(len(node.shape) == ndim, f"{what}: {name} must have {ndim} dimension(s), got shape {tuple(node.shape)}")
    return node


def _kind_names(kinds: str) -> str:
    names = {"f": "floating point", "i": "signed integer", "u": "unsigned integer", "b": "boolean"}
    return " or ".join(names.get(k, k) for k in kinds)


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    text = text if len(text) <= 200 else text[:200] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def chunk_grid(array) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(grid, chunk_shape)``: chunks along each dimension and the shape of the stored unit
    (a shard where the array is sharded, since a shard is what is one file)."""
    unit = tuple(int(s) for s in (array.shards or array.chunks))
    grid = tuple(-(-int(s) // u) if int(s) else 0 for s, u in zip(array.shape, unit))
    return grid, unit


def _stored_keys(array) -> set[str] | None:
    """Chunk keys present on disk (relative to the array's folder), or None for a non-local store."""
    store = array.store_path.store
    root = getattr(store, "root", None)
    if root is None:
        return None
    base = Path(root) / array.store_path.path
    keys = set()
    for folder, _, files in os.walk(base):
        rel = Path(folder).relative_to(base)
        for f in files:
            key = (rel / f).as_posix()
            if key not in ("zarr.json", ".zarray", ".zattrs", ".zgroup", ".zmetadata") and not f.startswith("."):
                keys.add(key[2:] if key.startswith("./") else key)
    return keys


def check_chunks_complete(array, what: str) -> None:
    """Raise :class:`InputError` unless every chunk of ``array`` is stored.

    Zarr reads a missing chunk as the fill value, so a store that lost a chunk would load as
    zeros (a wrong image, silently). relume's writers store every chunk, zeros included
    (``write_empty_chunks``), so a missing one is damage. Costs one listing of the array's folder
    and at most (chunks stored + 1) key lookups, whatever the claimed shape.
    """
    grid, _ = chunk_grid(array)
    total = math.prod(grid)
    if total == 0:
        return
    present = _stored_keys(array)
    if present is None:  # pragma: no cover - only local stores are opened by relume
        stored = int(array.nchunks_initialized)
        require(stored == total, f"{what}: {array.basename} must have all {total} chunks stored, found {stored}")
        return
    encode = array.metadata.encode_chunk_key
    found = 0
    for index in range(min(total, len(present) + 1)):
        coords = np.unravel_index(index, grid)
        key = encode(tuple(int(c) for c in coords))
        if key not in present:
            stored = sum(1 for k in present if _is_chunk_key(k))
            raise InputError(f"{what}: {array.basename} must have all {total} chunks stored, chunk {key!r} is missing "
                             f"({min(stored, total)} found; a missing chunk would read as {_fill(array)})")
        found += 1
    require(found == total, f"{what}: {array.basename} must have all {total} chunks stored, found {found}")


def _fill(array) -> str:
    try:
        return repr(np.asarray(array.fill_value).item())
    except Exception:  # pragma: no cover
        return "the fill value"


def _is_chunk_key(key: str) -> bool:
    return key.startswith("c/") or key.replace(".", "").replace("/", "").isdigit()


def max_chunk_bytes(array) -> int:
    """Bytes one stored unit (chunk or shard) of ``array`` decodes to."""
    _, unit = chunk_grid(array)
    return array_nbytes(unit, array.dtype)


def read_zarr(array, what: str, selection=slice(None)) -> np.ndarray:
    """``array[selection]`` with decoding errors (a truncated or garbage chunk, a codec that fails)
    as :class:`InputError` naming the chunk.

    ``selection`` is a slice (or tuple of slices) in the first dimension(s), or an integer index
    array for :meth:`zarr.Array.get_orthogonal_selection` along the first dimension.
    """
    try:
        if isinstance(selection, np.ndarray):
            return np.asarray(array.get_orthogonal_selection((selection,) + (slice(None),) * (array.ndim - 1)))
        return np.asarray(array[selection])
    except InputError:
        raise
    except Exception as exc:
        name = what if what.endswith(f": {array.basename}") else f"{what}: {array.basename}"
        raise InputError(f"{name} could not be decoded{_bad_chunk(array, selection)} "
                         f"({_reason(exc)}; the store is damaged)") from None


def _bad_chunk(array, selection) -> str:
    """`` at chunk 'c/3/0'`` for the first chunk of the selection that fails alone (error path only)."""
    try:
        _, unit = chunk_grid(array)
        n0 = int(array.shape[0])
        if isinstance(selection, np.ndarray):
            firsts = sorted({int(i) // unit[0] for i in selection.ravel()})
        else:
            s = selection[0] if isinstance(selection, tuple) else selection
            start, stop, _ = s.indices(n0) if isinstance(s, slice) else (int(s), int(s) + 1, 1)
            firsts = range(start // unit[0], -(-stop // unit[0]))
        grid, _ = chunk_grid(array)
        for k in list(firsts)[:4096]:
            for rest in np.ndindex(*grid[1:]):
                coords = (k,) + tuple(int(c) for c in rest)
                region = tuple(slice(c * u, min((c + 1) * u, int(n))) for c, u, n in zip(coords, unit, array.shape))
                try:
                    array[region]
                except Exception:
                    return f" at chunk {array.metadata.encode_chunk_key(coords)!r}"
    except Exception:  # pragma: no cover - the message only loses the chunk's name
        pass
    return ""


def check_values(block: np.ndarray, what: str, *, non_negative: bool, offset=0) -> tuple[float, float]:
    """Raise :class:`InputError` unless every value of ``block`` is finite (and >= 0 if asked).

    ``offset`` is the first row of ``block`` in the whole array, or the array's row of each row
    of ``block`` (an index array), for the message.

    Returns
    -------
    (min, max) : (float, float)
        Of ``block`` ((0, 0) when empty). Two passes without temporaries (NaN propagates through
        ``min`` and ``max``); the offending element is located only on the error path.
    """
    def index_of(bad) -> tuple:
        row = int(offset[bad[0]]) if isinstance(offset, np.ndarray) else int(bad[0]) + int(offset)
        return (row,) + tuple(int(b) for b in bad[1:])

    if block.size == 0:
        return 0.0, 0.0
    low, high = float(block.min()), float(block.max())
    if not (math.isfinite(low) and math.isfinite(high)):
        bad = np.argwhere(~np.isfinite(block))[0]
        raise InputError(f"{what} must be finite, found {block[tuple(bad)]} at index {index_of(bad)}")
    if non_negative and low < 0:
        bad = np.argwhere(block < 0)[0]
        raise InputError(f"{what} must be non-negative (linear radiance), found {low:g} at index {index_of(bad)}")
    return low, high


def check_indices(idx: np.ndarray, size: int, what: str) -> np.ndarray:
    """``idx`` as int64 if it is a 1-D integer array of distinct values in ``[0, size)``."""
    idx = np.asarray(idx)
    require(idx.ndim == 1, f"{what} must be a 1-D index array, got shape {idx.shape}")
    require(idx.dtype.kind in "iu" or idx.size == 0, f"{what} must be integers, got dtype {idx.dtype}")
    idx = idx.astype(np.int64)
    if idx.size:
        bad = idx[(idx < 0) | (idx >= size)]
        if bad.size:
            raise InputError(f"{what} must be in [0, {size}), got {int(bad[0])}")
        values, counts = np.unique(idx, return_counts=True)
        if values.size != idx.size:
            raise InputError(f"{what} must not repeat an index, got {int(values[counts > 1][0])} {int(counts.max())} times")
    return idx


def safe_child(folder: Path, name, what: str) -> Path:
    """``folder / name`` where ``name`` is one plain file or folder name inside ``folder``.

    Refuses absolute names, separators, ``.`` and ``..``, and a result that resolves (through
    symbolic links) outside ``folder``.

    Raises
    ------
    InputError
    """
    ok = isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name and "\0" not in name
    require(ok, f"{what} must be a plain name inside {str(folder)!r} (no folder, no '..', not absolute), got {_short(name)}")
    path = Path(folder) / name
    if path.exists() or path.is_symlink():
        inside = path.resolve().is_relative_to(Path(folder).resolve())
        require(inside, f"{what} {name!r} must stay inside {str(folder)!r}, but it links to {str(path.resolve())!r}")
    return path
