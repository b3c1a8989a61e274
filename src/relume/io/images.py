"""Images in and out at the edge of relume: EXR (linear), PNG (sRGB), MP4 and numbered sequences.

Everything a command writes goes through :func:`relume.io.atomic.publish` (a temporary file beside the
target, marked as relume's, then renamed over it), so a failed or killed command leaves the old file
or nothing at the ``-o`` path, and a file relume did not write (a photo) is never replaced without
``force``. Numbered sequences go through :func:`relume.io.atomic.publish_frames`: the frames are
written into a temporary folder and replace the old sequence all at once.

- Markers (what makes a file "an image written by relume"): a PNG ``tEXt`` chunk
  ``relume_output=image``, an EXR header string attribute ``relume_output``, MP4 metadata
  ``comment=relume_output=video``.

- EXR: linear float32 radiance, channels ``R, G, B`` (``Y`` for one channel), no alpha, written
  and read with the ``openexr`` package (imageio would write a TIFF named ``.exr``).
- PNG: tone-mapped sRGB, 8 bits: ``srgb_encode(clip(image · 2^exposure, 0, 1))``.
- MP4: tone-mapped frames through imageio-ffmpeg (libx264, ``macro_block_size=1`` so that frames
  are never resized).
- Reading (illumination patterns): EXR as stored; PNG decoded from sRGB to linear, 8-bit 255 and
  16-bit 65535 being 1.0.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._optional import attempt_import
from ..errors import InputError, require
from .atomic import FRAME_FIELD, publish, publish_frames  # noqa: F401 (re-exported)
from .markers import VIDEO_MARKER
from .image_headers import MAX_IMAGE_PIXELS, PNG_MAGIC, check_exr_file, check_png_file  # noqa: F401 (re-exported)

#: Suffixes the image writers understand.
IMAGE_SUFFIXES = (".exr", ".png")
#: Suffixes of video outputs.
VIDEO_SUFFIXES = (".mp4",)
#: The EXR header attribute that marks an image written by relume.
EXR_MARKER = {"relume_output": "image"}


# ---- colour ---------------------------------------------------------------------------------

def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1].

    Parameters
    ----------
    linear : ndarray, values in [0, 1]

    Returns
    -------
    ndarray of the same shape, float32, in [0, 1]
    """
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055).astype(np.float32)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """The inverse sRGB transfer function: encoded values in [0, 1] to linear.

    Returns
    -------
    ndarray of the same shape, float32, in [0, 1]
    """
    v = np.clip(np.asarray(encoded, dtype=np.float32), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4)).astype(np.float32)


#: Stops of ``--exposure`` accepted either way. A gain of 2^64 (1.8e19) is far beyond the dynamic range
#: of any capture, and keeps ``value · 2^exposure`` finite in float32 (2^128) for every value below
#: 2^64; ``2^1e308`` is an OverflowError, not an image.
MAX_EXPOSURE_STOPS = 64.0


def check_exposure(stops, name: str = "--exposure") -> float:
    """``stops`` as a float, or :class:`InputError` unless it is a finite number in ``[-64, 64]``."""
    try:
        e = float(stops)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number of stops in [-{MAX_EXPOSURE_STOPS:g}, {MAX_EXPOSURE_STOPS:g}], got {stops!r}") from None
    require(np.isfinite(e) and abs(e) <= MAX_EXPOSURE_STOPS,
            f"{name} must be a number of stops in [-{MAX_EXPOSURE_STOPS:g}, {MAX_EXPOSURE_STOPS:g}] (a gain of 2^stops), got {stops!r}")
    return e


#: The tone-mapping operators of PNG and MP4 output (``--tonemap``), shared with the browser
#: viewer's display shader (``relume/viewer/static/shaders.js``), which must match them:
#: ``linear`` clips and stores linear values, ``srgb`` clips and sRGB-encodes (the default), ``aces``
#: applies the ACES filmic curve (Narkowicz's fit, below) and sRGB-encodes.
TONEMAPS = ("linear", "srgb", "aces")

#: Coefficients of Narkowicz's rational fit of the ACES filmic tone curve,
#: ``(x (a x + b)) / (x (c x + d) + e)`` (K. Narkowicz, "ACES Filmic Tone Mapping Curve", 2016):
#: maps 0 to 0, 1 to 0.80 and approaches 1.03 (clipped to 1) for bright values.
ACES_FIT = (2.51, 0.03, 2.43, 0.59, 0.14)


def check_tonemap(name: str, what: str = "--tonemap") -> str:
    """``name`` if it is one of :data:`TONEMAPS`, else :class:`InputError`."""
    require(name in TONEMAPS, f"{what} must be one of {', '.join(TONEMAPS)}, got {name!r}")
    return name


def aces_filmic(x: np.ndarray) -> np.ndarray:
    """The ACES filmic curve (:data:`ACES_FIT`) of linear values, clipped to [0, 1], float32."""
    a, b, c, d, e = (np.float32(v) for v in ACES_FIT)
    x = np.maximum(np.asarray(x, dtype=np.float32), np.float32(0))
    return np.clip((x * (a * x + b)) / (x * (c * x + d) + e), 0.0, 1.0).astype(np.float32)


def tone_map_unit(image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb") -> np.ndarray:
    """Linear radiance to display values in [0, 1] (before 8-bit rounding): ``2^exposure`` gain, then the operator.

    Returns
    -------
    ndarray of the image's shape, float32, in [0, 1]
    """
    exposure = check_exposure(exposure, "exposure")
    check_tonemap(tonemap, "tonemap")
    scaled = np.asarray(image, dtype=np.float32) * np.float32(2.0 ** exposure)
    if tonemap == "linear":
        return np.clip(scaled, 0.0, 1.0).astype(np.float32)
    return srgb_encode(aces_filmic(scaled) if tonemap == "aces" else scaled)


def tone_map(image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb") -> np.ndarray:
    """Linear radiance to 8 bits: scale by ``2^exposure`` stops, then the operator (:data:`TONEMAPS`;
    ``srgb``: clip to [0, 1] and encode).

    Parameters
    ----------
    image : ndarray of shape (H, W, C), linear
    exposure : float, keyword-only
        Stops; +1 doubles the radiance before clipping.
    tonemap : str, keyword-only
        ``linear``, ``srgb`` or ``aces``.

    Returns
    -------
    ndarray of shape (H, W, C), uint8
    """
    return np.round(tone_map_unit(image, exposure=exposure, tonemap=tonemap) * 255.0).astype(np.uint8)


# ---- atomic output ----------------------------------------------------------------------------

def check_output_path(path: str | os.PathLike, *, suffixes=IMAGE_SUFFIXES, what: str = "output") -> Path:
    """Check that ``path`` names a writable file with a known suffix in an existing folder.

    Raises
    ------
    InputError
        If the folder is missing or the suffix is not one of ``suffixes``.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    require(parent.is_dir(), f"{what} folder {str(parent)!r} must exist, no such folder")
    require(p.suffix.lower() in suffixes, f"{what} {str(p)!r} must end with one of {', '.join(suffixes)}, got {p.suffix or 'no suffix'!r}")
    require(not p.is_dir(), f"{what} {str(p)!r} must be a file path, it is a folder")
    return p


# ---- writing ----------------------------------------------------------------------------------

def _as_image(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image, dtype=np.float32)
    if a.ndim == 2:
        a = a[:, :, None]
    require(a.ndim == 3 and a.shape[0] >= 1 and a.shape[1] >= 1, f"image must have shape (H, W, C), got {np.shape(image)}")
    return a


def channel_names(n_channels: int) -> list[str]:
    """EXR channel names: ``R, G, B`` for 3 channels, ``Y`` for 1, ``C0, C1, ...`` otherwise."""
    if n_channels == 3:
        return ["R", "G", "B"]
    if n_channels == 1:
        return ["Y"]
    return [f"C{i}" for i in range(n_channels)]


def _exr_file(path, image: np.ndarray) -> None:
    """Write an EXR file at ``path`` (no temporary, no check): ZIP compression, the relume marker."""
    OpenEXR = attempt_import("OpenEXR")
    a = _as_image(image)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **EXR_MARKER}
    channels = {name: np.ascontiguousarray(a[:, :, i]) for i, name in enumerate(channel_names(a.shape[2]))}
    with OpenEXR.File(header, channels) as f:
        f.write(str(path))


def _png_file(path, image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb") -> None:
    """Write a tone-mapped PNG at ``path`` (no temporary, no check; the marker is added on publishing)."""
    iio = attempt_import("imageio.v3")
    pixels = tone_map(_as_image(image), exposure=exposure, tonemap=tonemap)
    if pixels.shape[2] == 1:
        pixels = pixels[:, :, 0]
    iio.imwrite(str(path), pixels, extension=".png")


def _image_file(path, image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb") -> None:
    if Path(path).suffix.lower() == ".exr":
        _exr_file(path, image)
    else:
        _png_file(path, image, exposure=exposure, tonemap=tonemap)


def write_exr(path: str | os.PathLike, image: np.ndarray, *, force: bool = False) -> None:
    """Write linear float32 radiance as an OpenEXR file (ZIP compression, no alpha), atomically.

    Parameters
    ----------
    path : str or PathLike
        Exactly where to write: absent or an image relume wrote, unless ``force``.
    image : ndarray of shape (H, W, C) or (H, W), linear
    force : bool, keyword-only
        Replace a file relume did not write (:func:`relume.io.atomic.check_output`).
    """
    a = _as_image(image)
    p = check_output_path(path, suffixes=(".exr",))
    with publish(p, "image", force=force) as tmp:
        _exr_file(tmp, a)


def write_png(path: str | os.PathLike, image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb",
              force: bool = False) -> None:
    """Write linear radiance as a tone-mapped 8-bit PNG (:func:`tone_map`), atomically."""
    a = _as_image(image)
    p = check_output_path(path, suffixes=(".png",))
    require(np.isfinite(exposure), f"exposure must be a finite number of stops, got {exposure}")
    check_tonemap(tonemap)
    with publish(p, "image", force=force) as tmp:
        _png_file(tmp, a, exposure=exposure, tonemap=tonemap)


def write_image(path: str | os.PathLike, image: np.ndarray, *, exposure: float = 0.0, tonemap: str = "srgb",
                force: bool = False) -> None:
    """Write an image by suffix: ``.exr`` linear float32, ``.png`` tone-mapped (:data:`TONEMAPS`)."""
    p = check_output_path(path)
    if p.suffix.lower() == ".exr":
        write_exr(p, image, force=force)
    else:
        write_png(p, image, exposure=exposure, tonemap=tonemap, force=force)


def is_frame_pattern(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a numbered sequence (a printf field such as ``%04d`` in its name)."""
    return bool(FRAME_FIELD.search(Path(path).name))


def check_frame_pattern(path: str | os.PathLike) -> Path:
    """Check a numbered pattern: exactly one field ``%d``, ``%4d`` or ``%04d`` in the file name and
    no other ``%`` (``f_%d_%d.png`` would need two numbers).

    Raises
    ------
    InputError
    """
    p = Path(path)
    fields = FRAME_FIELD.findall(p.name)
    rest = FRAME_FIELD.sub("", p.name, count=1)
    require(len(fields) == 1 and "%" not in rest,
            f"sequence output {str(p)!r} must hold exactly one frame number field such as %04d and no other %, "
            f"got {len(fields)} fields" + (" and a stray %" if len(fields) == 1 else ""))
    return p


def check_sequence_output(path: str | os.PathLike) -> Path:
    """Check an animation output: an ``.mp4`` file or a numbered ``.png``/``.exr`` pattern.

    Raises
    ------
    InputError
        If the folder is missing, or the path is neither a video nor a numbered image pattern.
    """
    p = Path(path)
    if p.suffix.lower() in VIDEO_SUFFIXES:
        return check_output_path(p, suffixes=VIDEO_SUFFIXES)
    check_output_path(p, suffixes=IMAGE_SUFFIXES + VIDEO_SUFFIXES, what="sequence output")
    require(is_frame_pattern(p), f"sequence output {str(p)!r} must be an .mp4 or a numbered image pattern such as frame_%04d.png, got no %d field")
    return check_frame_pattern(p)


class FrameWriter:
    """Write frames one at a time to an MP4 or a numbered sequence, published on :meth:`close`.

    Parameters
    ----------
    path : str or PathLike
        ``out.mp4`` or a pattern such as ``frames/f_%04d.png`` (frame numbers start at 0).
    fps : float
    exposure : float
        Stops of the tone map (PNG and MP4).
    force : bool, keyword-only
        Replace a video, or frames of the pattern, that relume did not write.

    Notes
    -----
    Use as a context manager; an exception inside (Ctrl-C included) leaves the old video or the old
    sequence as it was. A sequence's frames go to a temporary folder and replace the old sequence
    (every file the pattern names) all at once (:func:`relume.io.atomic.publish_frames`); a video to a
    temporary file renamed over the old one (:func:`relume.io.atomic.publish`).
    """

    def __init__(self, path: str | os.PathLike, *, fps: float = 24.0, exposure: float = 0.0, force: bool = False):
        from .atomic import check_output

        self.path = check_sequence_output(path)
        require(np.isfinite(fps) and fps > 0, f"fps must be > 0, got {fps}")
        require(np.isfinite(exposure), f"exposure must be a finite number of stops, got {exposure}")
        check_output(self.path, "video" if self.is_video else "frames", force=force)
        self.fps = float(fps)
        self.exposure = float(exposure)
        self.force = force
        self.count = 0
        self._writer = None
        self._publish = None
        self._tmp = None

    @property
    def is_video(self) -> bool:
        return self.path.suffix.lower() in VIDEO_SUFFIXES

    def frame_path(self, k: int) -> Path:
        """The file of frame ``k`` in a numbered sequence (its final path)."""
        return self.path.with_name(self.path.name % k)

    def _open(self) -> None:
        if self._publish is None:
            self._publish = (publish(self.path, "video", force=self.force) if self.is_video
                             else publish_frames(self.path, force=self.force))
            self._tmp = self._publish.__enter__()

    def write(self, image: np.ndarray) -> None:
        """Append one linear ``(H, W, C)`` frame."""
        self._open()
        if not self.is_video:
            _image_file(self._tmp / (self.path.name % self.count), image, exposure=self.exposure)
            self.count += 1
            return
        frame = tone_map(_as_image(image), exposure=self.exposure)
        if frame.shape[2] == 1:
            frame = np.repeat(frame, 3, axis=2)
        if self._writer is None:
            iio2 = attempt_import("imageio.v2")
            attempt_import("imageio_ffmpeg")
            H, W = frame.shape[:2]
            # libx264's 4:2:0 subsampling needs even sizes; 4:4:4 keeps odd sizes exact.
            pix = "yuv420p" if H % 2 == 0 and W % 2 == 0 else "yuv444p"
            self._writer = iio2.get_writer(str(self._tmp), format="FFMPEG", mode="I", fps=self.fps, codec="libx264",
                                           macro_block_size=1, pixelformat=pix, quality=8,
                                           output_params=["-metadata", f"comment={VIDEO_MARKER}"])
        self._writer.append_data(frame)
        self.count += 1

    def close(self, ok: bool = True) -> None:
        """Finish and publish the video or the sequence (or drop it when ``ok`` is False)."""
        error = None
        if self._writer is not None:
            try:
                self._writer.close()
            except BaseException as exc:  # an unfinished video is not published
                error, ok = exc, False
            finally:
                self._writer = None
        if self._publish is not None:
            pub, self._publish = self._publish, None
            if ok:
                pub.__exit__(None, None, None)
            else:
                exc = error or RuntimeError("frames not published")
                pub.__exit__(type(exc), exc, exc.__traceback__)
        if error is not None:
            raise error

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(ok=exc_type is None)
        return False


# ---- reading ----------------------------------------------------------------------------------

def read_exr(path: str | os.PathLike) -> np.ndarray:
    """Read an OpenEXR file as linear float32 ``(H, W, C)``.

    Channels ``R, G, B`` (in that order) when present, else ``Y``, else every channel by name;
    an ``A`` channel is dropped when it is fully opaque.

    Raises
    ------
    InputError
        If the file cannot be read as EXR (checked first: :func:`~relume.io.image_headers.check_exr_file`),
        or it has a non-opaque alpha channel.
    """
    OpenEXR = attempt_import("OpenEXR")
    p = Path(path)
    require(p.is_file(), f"image {str(path)!r} must exist, no such file")
    check_exr_file(p)
    try:
        with OpenEXR.File(str(p), separate_channels=True) as f:
            chans = {name: np.asarray(c.pixels, dtype=np.float32) for name, c in f.channels().items()}
    except Exception as exc:
        raise InputError(f"image {str(path)!r} must be an OpenEXR file, could not read it ({exc})") from exc
    alpha = chans.pop("A", None)
    require(alpha is None or bool(np.all(alpha == 1.0)), f"image {str(path)!r} must be opaque, its alpha channel A is not all 1.0")
    if all(k in chans for k in "RGB"):
        names = ["R", "G", "B"]
    elif "Y" in chans:
        names = ["Y"]
    else:
        names = sorted(chans)
    require(len(names) >= 1, f"image {str(path)!r} must hold at least one colour channel, found none")
    return np.stack([chans[k] for k in names], axis=2)


def read_png(path: str | os.PathLike) -> np.ndarray:
    """Read an 8- or 16-bit PNG, decoded from sRGB to linear float32 ``(H, W, C)`` (1.0 = full scale).

    Raises
    ------
    InputError
        If the file cannot be read as PNG (checked first: :func:`~relume.io.image_headers.check_png_file`),
        or it has a non-opaque alpha channel.
    """
    cv2 = attempt_import("cv2")
    p = Path(path)
    require(p.is_file(), f"image {str(path)!r} must exist, no such file")
    check_png_file(p)
    a = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)  # keeps 16 bits and alpha
    require(a is not None, f"image {str(path)!r} must be a PNG file, could not read it")
    if a.ndim == 3:  # OpenCV's BGR(A) order to RGB(A)
        a = a[:, :, [2, 1, 0, 3][: a.shape[2]]] if a.shape[2] in (3, 4) else a
    require(a.dtype in (np.uint8, np.uint16), f"image {str(path)!r} must be an 8- or 16-bit PNG, got dtype {a.dtype}")
    full = float(np.iinfo(a.dtype).max)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[2] in (2, 4):  # grey + alpha or RGBA
        require(bool(np.all(a[:, :, -1] == full)), f"image {str(path)!r} must be opaque, its alpha channel is not all {int(full)}")
        a = a[:, :, :-1]
    return srgb_decode(a.astype(np.float32) / np.float32(full))


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG (sRGB-decoded) or EXR (as stored) as linear float32 ``(H, W, C)``.

    Raises
    ------
    InputError
        If the suffix is neither ``.png`` nor ``.exr``, or the file cannot be read.
    """
    suffix = Path(path).suffix.lower()
    require(suffix in IMAGE_SUFFIXES, f"image {str(path)!r} must be a .png or .exr file, got {suffix or 'no suffix'!r}")
    return read_exr(path) if suffix == ".exr" else read_png(path)
