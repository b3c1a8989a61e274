"""What an image file claims, read from its header before a decoder sees it (PNG and OpenEXR).

A decoder given a damaged or hostile file allocates what the header claims (an EXR claiming
100000x100000 px: 37 GiB) or prints its own complaint from C (libpng's ``Read Error``, OpenEXR's
``corrupt leader``) beside relume's line. These checks read only the header and the file's layout
(PNG: its chunks up to ``IEND``; EXR: its attributes and offset table) and refuse such a file first,
with one :class:`~relume.errors.InputError` naming it.

Not checked: the compressed pixel data itself (a garbled chunk of a complete file is still the
decoder's to find), nor the offset tables of deep or mip-mapped single-part EXR files.
"""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path

from ..errors import require
from .markers import PNG_MAGIC
from .checks import check_fits_in_memory

#: The most pixels relume decodes from one image: 2^28 (16384 x 16384), far beyond a projector's or
#: a light grid's resolution; more is a damaged or hostile header.
MAX_IMAGE_PIXELS = 2**28

#: Channels of each PNG colour type (grey, RGB, palette, grey + alpha, RGBA).
PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}

#: The first 4 bytes of every OpenEXR file.
EXR_MAGIC = b"\x76\x2f\x31\x01"
#: Version-field flags: tiled single part, deep data, multi-part.
EXR_TILED, EXR_DEEP, EXR_MULTIPART = 0x200, 0x800, 0x1000
#: Scan lines per chunk of each compression (OpenEXR's ``numLinesInBuffer``); others are not checked.
EXR_LINES_PER_CHUNK = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256, 10: 256, 11: 32}


def _check_size(path, width: int, height: int, channels: int) -> None:
    """Refuse an image of more than :data:`MAX_IMAGE_PIXELS`, or whose float32 pixels exceed the memory."""
    require(width >= 1 and height >= 1, f"image {str(path)!r} must have a positive size, its header says {width}x{height}")
    require(width * height <= MAX_IMAGE_PIXELS,
            f"image {str(path)!r} claims {width}x{height} pixels in its header, more than the {MAX_IMAGE_PIXELS} "
            f"(2^28) relume reads (a damaged or foreign file)")
    check_fits_in_memory(width * height * channels * 4, f"image {str(path)!r} of {width}x{height} pixels")


# ---- PNG ----------------------------------------------------------------------------------------

def check_png_file(path: str | os.PathLike) -> tuple[int, int]:
    """Check a PNG's signature, its ``IHDR`` size and that its chunks run whole to ``IEND``.

    Returns
    -------
    (width, height)

    Raises
    ------
    InputError
        If the file is not a PNG, is truncated, or claims more than :data:`MAX_IMAGE_PIXELS`.
    """
    size = Path(path).stat().st_size
    with open(path, "rb") as fh:
        require(fh.read(8) == PNG_MAGIC, f"image {str(path)!r} must be a PNG file, its first bytes are not PNG's")
        head = fh.read(8 + 13)
        require(len(head) == 21 and head[4:8] == b"IHDR" and struct.unpack(">I", head[:4])[0] == 13,
                f"image {str(path)!r} must be a PNG file, it has no IHDR chunk first (damaged or truncated)")
        width, height, _, colour = struct.unpack(">IIBB", head[8:18])
        require(colour in PNG_CHANNELS, f"image {str(path)!r} must be a PNG file, its colour type {colour} is not PNG's")
        _check_size(path, width, height, PNG_CHANNELS[colour])
        _walk_png_chunks(fh, path, size)
    return width, height


def _walk_png_chunks(fh, path, size: int) -> None:
    """Follow the chunk lengths from after ``IHDR`` to ``IEND``: each must lie whole inside the file."""
    at, kinds = 8 + 25, set()
    while True:
        fh.seek(at)
        head = fh.read(8)
        require(len(head) == 8, f"image {str(path)!r} is truncated: it ends after {at} bytes, before its IEND chunk")
        length, kind = struct.unpack(">I", head[:4])[0], head[4:8]
        require(at + 12 + length <= size,
                f"image {str(path)!r} is truncated: its {kind.decode('latin-1')!r} chunk at byte {at} claims {length} bytes, "
                f"past the file's end ({size} bytes)")
        kinds.add(kind)
        if kind == b"IEND":
            break
        at += 12 + length
    require(b"IDAT" in kinds, f"image {str(path)!r} must be a PNG file with image data, it has no IDAT chunk")


# ---- OpenEXR ------------------------------------------------------------------------------------

class _Reader:
    """Bounded reads of an EXR file's layout: each read must lie inside the file, or the file is truncated."""

    def __init__(self, fh, path, size: int):
        self.fh, self.path, self.size = fh, path, size

    def take(self, n: int) -> bytes:
        at = self.fh.tell()
        data = self.fh.read(n)
        require(len(data) == n, f"image {str(self.path)!r} is truncated: it ends at byte {self.size} "
                                f"(reading {n} bytes of its header or tables at {at})")
        return data

    def name(self) -> str:
        """A NUL-terminated string of at most 255 bytes."""
        out = bytearray()
        while (c := self.take(1)) != b"\0":
            out += c
            require(len(out) <= 255, f"image {str(self.path)!r} must be an OpenEXR file, its header is garbled")
        return out.decode("latin-1")


def _exr_header(r: _Reader) -> dict | None:
    """One part's header: the attributes checked here (raw bytes), or None at the multi-part list's end."""
    wanted, attrs = ("dataWindow", "compression", "chunkCount", "channels", "tiles", "type"), {}
    while name := r.name():
        r.name()  # the type name
        (n,) = struct.unpack("<i", r.take(4))
        require(0 <= n <= r.size, f"image {str(r.path)!r} must be an OpenEXR file, attribute {name!r} claims {n} bytes")
        if name in wanted:
            attrs[name] = r.take(n)
        else:
            r.fh.seek(n, os.SEEK_CUR)
    return attrs or None


def _exr_channels(path, chlist: bytes) -> int:
    """The number of channels in a ``chlist`` attribute (each a NUL-terminated name and 16 bytes)."""
    count, at = 0, 0
    while at < len(chlist) and chlist[at] != 0:
        end = chlist.find(b"\0", at)
        require(end != -1 and end + 17 <= len(chlist), f"image {str(path)!r} must be an OpenEXR file, its channel list is garbled")
        at, count = end + 17, count + 1
    return max(count, 1)


def _exr_part_size(path, attrs: dict) -> tuple[int, int]:
    """Check one part's dataWindow (and channels) against the limits; its (width, height)."""
    require("dataWindow" in attrs and len(attrs["dataWindow"]) == 16,
            f"image {str(path)!r} must be an OpenEXR file, its header has no dataWindow")
    x0, y0, x1, y1 = struct.unpack("<4i", attrs["dataWindow"])
    width, height = x1 - x0 + 1, y1 - y0 + 1
    _check_size(path, width, height, _exr_channels(path, attrs.get("channels", b"")))
    return width, height


def _exr_chunk_count(attrs: dict, width: int, height: int, flags: int) -> int | None:
    """A part's number of chunks (its offset table's length), or None where it is not told here
    (deep data, mip-mapped tiles, an unknown compression)."""
    if "chunkCount" in attrs:
        return struct.unpack("<i", attrs["chunkCount"][:4])[0]
    if flags & (EXR_DEEP | EXR_MULTIPART):
        return None
    if flags & EXR_TILED:
        tiles = attrs.get("tiles", b"")
        if len(tiles) != 9 or tiles[8] & 0x0F != 0:  # not ONE_LEVEL
            return None
        tx, ty = struct.unpack("<II", tiles[:8])
        return math.ceil(width / tx) * math.ceil(height / ty) if tx and ty else None
    lines = EXR_LINES_PER_CHUNK.get(attrs.get("compression", b"\0")[0])
    return math.ceil(height / lines) if lines else None


def _check_exr_offsets(r: _Reader, counts: list[int]) -> int:
    """Every chunk offset must point after the tables and inside the file (a truncated or unfinished
    file has offsets past its end, or zero); returns the largest (the last chunk's), 0 for none."""
    path, total = r.path, sum(counts)
    require(0 <= total and r.fh.tell() + 8 * total <= r.size,
            f"image {str(path)!r} is truncated: its offset table of {total} chunks runs past the file's end")
    end, last, block = r.fh.tell() + 8 * total, 0, 1 << 16
    for start in range(0, total, block):
        offsets = struct.unpack(f"<{min(block, total - start)}Q", r.take(8 * min(block, total - start)))
        require(min(offsets) >= end and max(offsets) < r.size,
                f"image {str(path)!r} is truncated or unfinished: a chunk offset points outside the file's "
                f"{r.size} bytes")
        last = max(last, max(offsets))
    return last


def _check_last_chunk(r: _Reader, last: int, parts: list[dict], flags: int) -> None:
    """The chunk at ``last`` must end inside the file: its leader (a part number in multi-part files,
    then a scan line's y or a tile's 4 coordinates) then its data size. Deep data are not checked."""
    r.fh.seek(last)
    kind = (parts[0].get("type", b"tiledimage" if flags & EXR_TILED else b"scanlineimage")
            if not flags & EXR_MULTIPART else None)
    if kind is None:
        (index,) = struct.unpack("<i", r.take(4))
        require(0 <= index < len(parts), f"image {str(r.path)!r} must be an OpenEXR file, a chunk names part {index}")
        kind = parts[index].get("type", b"")
    if flags & EXR_DEEP or kind.rstrip(b"\0") not in (b"scanlineimage", b"tiledimage"):
        return
    r.fh.seek(16 if kind.startswith(b"tiled") else 4, os.SEEK_CUR)
    (n,) = struct.unpack("<i", r.take(4))
    require(0 <= n and r.fh.tell() + n <= r.size,
            f"image {str(r.path)!r} is truncated: its last chunk at byte {last} claims {n} bytes, past the file's end")


def check_exr_file(path: str | os.PathLike) -> tuple[int, int]:
    """Check an OpenEXR file's magic, each part's dataWindow and its offset tables against the file size.

    Returns
    -------
    (width, height) of the first part

    Raises
    ------
    InputError
        If the file is not OpenEXR, is truncated or unfinished, or claims more than :data:`MAX_IMAGE_PIXELS`.
    """
    size = Path(path).stat().st_size
    with open(path, "rb") as fh:
        r = _Reader(fh, path, size)
        require(fh.read(4) == EXR_MAGIC, f"image {str(path)!r} must be an OpenEXR file, its first bytes are not OpenEXR's")
        (flags,) = struct.unpack("<I", r.take(4))
        parts = []
        while (attrs := _exr_header(r)) is not None:
            parts.append(attrs)
            if not flags & EXR_MULTIPART:
                break
        require(parts, f"image {str(path)!r} must be an OpenEXR file, its header is empty")
        sizes = [_exr_part_size(path, attrs) for attrs in parts]
        require(sum(w * h for w, h in sizes) <= MAX_IMAGE_PIXELS,
                f"image {str(path)!r} claims more than {MAX_IMAGE_PIXELS} (2^28) pixels in its parts")
        counts = [_exr_chunk_count(attrs, w, h, flags) for attrs, (w, h) in zip(parts, sizes)]
        if None not in counts and sum(counts):
            _check_last_chunk(r, _check_exr_offsets(r, counts), parts, flags)
    return sizes[0]
