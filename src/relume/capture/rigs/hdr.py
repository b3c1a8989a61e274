"""HDR images of a physical capture: exposure brackets merged, EXR files checked, larger camera
images area-averaged down.

A capture arrives as ``NAME.exr`` (HDR) or ``NAME/`` (8-bit PNG brackets listed with their exposure
times in ``NAME/exposures.json``, :func:`find_capture`); brackets are merged with OpenCV's Debevec
calibration and merge, channel by channel (:func:`merge_brackets`).

References
----------
Debevec and Malik 1997 (HDR from exposure brackets); Wang et al. 2009, section 4 ("Column
Sampling": eight exposures).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import require
from ...io.checks import is_number, read_json_file, safe_child
from ...io.image_headers import check_png_file


#: Pixel values of 8-bit brackets trusted as unsaturated/unclipped when checking that a bracket set
#: covers a pixel: a pixel clipped at 255 in every exposure (or at 0 in every one) has no usable
#: measurement. Only full saturation is rejected; dark pixels are legitimately black.
SATURATED = 255

#: Most exposures in one bracket set: cameras bracket 3 to 9 exposures; 64 is far beyond any, so
#: a longer manifest is a mistake (and each PNG is read).
MAX_BRACKETS = 64

#: Pixels the response calibration samples (OpenCV's default), on a grid over the image
#: (fewer in an image too small for that grid: :func:`debevec_samples`).
RESPONSE_SAMPLES = 100


def calibrate_response(brackets: list[list[np.ndarray]], times: list[np.ndarray]) -> np.ndarray:
    """A camera response curve from bracket sets (OpenCV ``createCalibrateDebevec``).

    Parameters
    ----------
    brackets : list of lists of uint8 ndarray (h, w, 3), RGB
    times : list of ndarray of shape (k,), seconds

    Returns
    -------
    ndarray of shape (256, 1, 3), float32
    """
    import cv2

    # Calibrate on the bracket set with the widest spread of values (most informative).
    best = int(np.argmax([np.ptp(np.stack(b)) for b in brackets]))
    imgs = [np.ascontiguousarray(im[..., ::-1]) for im in brackets[best]]
    h, w = imgs[0].shape[:2]
    calibrate = cv2.createCalibrateDebevec(samples=debevec_samples(w, h), random=False)
    return calibrate.process(imgs, np.asarray(times[best], np.float32))


def debevec_samples(width: int, height: int, want: int = RESPONSE_SAMPLES) -> int:
    """The number of samples nearest to ``want`` whose grid OpenCV's ``CalibrateDebevec`` fits in the image.

    Without random sampling OpenCV lays ``x = int(sqrt(samples · w / h))`` columns and
    ``samples // x`` rows of samples, and refuses a grid larger than the image (an 8x6 px image
    cannot hold 100 samples: 11 columns). Images of ``want`` pixels or more of a usual aspect take ``want``.
    """
    def fits(s: int) -> bool:
        x = int(np.sqrt(s * width / height))
        return 0 < x <= width and 0 < s // x <= height

    for d in range(width * height):  # s = width * height always fits (a sample on every pixel)
        for s in (want - d, want + d):
            if 1 <= s <= width * height and fits(s):
                return s
    return width * height


def merge_brackets(images: list[np.ndarray], times: np.ndarray, response: np.ndarray) -> np.ndarray:
    """HDR radiance from 8-bit exposure brackets (OpenCV ``createMergeDebevec``), channel by channel.

    OpenCV weighs each exposure of a pixel by its triangle weight *averaged over the channels*, so
    in a strongly coloured pixel an exposure that saturates one channel still counts fully for it
    (and biases it low, by 25 % in our simulated captures). Merging each channel on its own keeps
    every channel's weights its own.

    Parameters
    ----------
    images : list of uint8 ndarray (h, w, C), RGB
    times : ndarray of shape (k,), seconds
    response : ndarray of shape (256, 1, C)

    Returns
    -------
    ndarray of shape (h, w, C), float32
    """
    import cv2

    merge = cv2.createMergeDebevec()
    times = np.asarray(times, np.float32)
    response = np.asarray(response, np.float32).reshape(256, 1, -1)
    channels = []
    for ch in range(images[0].shape[2]):
        imgs = [np.ascontiguousarray(im[..., ch]) for im in images]
        channels.append(merge.process(imgs, times, np.ascontiguousarray(response[:, :, ch:ch + 1])).reshape(imgs[0].shape))
    return np.stack(channels, axis=-1).astype(np.float32)


def area_downsample(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Area-average an ``(h, w, C)`` image down to ``size = (W, H)`` (OpenCV ``INTER_AREA``)."""
    import cv2

    W, H = size
    if image.shape[:2] == (H, W):
        return image
    out = cv2.resize(np.ascontiguousarray(image, dtype=np.float32), (W, H), interpolation=cv2.INTER_AREA)
    return out.reshape(H, W, -1)


@dataclass(frozen=True)
class CapturedImage:
    """One capture as found in a batch folder: an EXR, or a bracket folder (PNGs + exposures.json)."""

    name: str
    exr: Path | None = None
    brackets: tuple = ()
    times: np.ndarray | None = None


def find_capture(folder: Path, name: str) -> CapturedImage:
    """Locate ``NAME.exr`` or ``NAME/`` (bracket PNGs listed in ``NAME/exposures.json``) in a batch folder."""
    safe_child(folder, name, f"batch {str(folder)!r}: item name")
    exr = safe_child(folder, f"{name}.exr", f"batch {str(folder)!r}: image")
    if exr.is_file():
        return CapturedImage(name, exr=exr)
    bdir = safe_child(folder, name, f"batch {str(folder)!r}: bracket folder")
    require(bdir.is_dir(), f"batch {str(folder)!r} must hold {name}.exr or a bracket folder {name}/, found neither")
    manifest = safe_child(bdir, "exposures.json", f"bracket folder {str(bdir)!r}: manifest")
    require(manifest.is_file(), f"bracket folder {str(bdir)!r} must hold exposures.json (file name -> seconds)")
    exposures = read_json_file(manifest, f"bracket manifest {str(manifest)!r}")
    require(isinstance(exposures, dict) and 2 <= len(exposures) <= MAX_BRACKETS,
            f"bracket manifest {str(manifest)!r} must map 2 to {MAX_BRACKETS} PNG names to exposure seconds, got {str(exposures)[:80]}")
    for f, t in exposures.items():
        safe_child(bdir, f, f"bracket manifest {str(manifest)!r}: image")
        require(is_number(t) and t > 0, f"bracket manifest {str(manifest)!r}: exposure of {f!r} must be a finite number of seconds > 0, got {t!r}")
    items = sorted(exposures.items(), key=lambda kv: float(kv[1]))
    times = np.asarray([float(t) for _, t in items], dtype=np.float32)
    require(np.unique(times).size == times.size,
            f"bracket manifest {str(manifest)!r} must list distinct exposures, got {times.tolist()}")
    return CapturedImage(name, brackets=tuple(bdir / f for f, _ in items), times=times)


def read_brackets(cap: CapturedImage) -> list[np.ndarray]:
    """The 8-bit RGB images of a bracket set, checked (readable, same size, 3 channels)."""
    import cv2

    out = []
    for f in cap.brackets:
        require(f.is_file(), f"bracket image {str(f)!r} must exist, no such file")
        check_png_file(f)  # a truncated or huge-claiming PNG: one line, before libpng prints its own
        im = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        require(im is not None, f"bracket image {str(f)!r} must be a readable 8-bit PNG, could not decode it")
        require(im.dtype == np.uint8 and im.ndim == 3 and im.shape[2] == 3,
                f"bracket image {str(f)!r} must be 8-bit RGB, got dtype {im.dtype} shape {im.shape}")
        if out:
            require(im.shape == out[0].shape, f"bracket image {str(f)!r} must have the size of its set {out[0].shape[1::-1]}, got {im.shape[1::-1]}")
        out.append(np.ascontiguousarray(im[..., ::-1]))
    return out


def check_hdr(image: np.ndarray, size: tuple[int, int], where: str, *, channels: int, allow_larger: bool) -> np.ndarray:
    """Check an HDR image's size and values; area-average it to ``size`` when larger (and allowed)."""
    W, H = size
    require(image.ndim == 3 and image.shape[2] == channels, f"image {where} must have {channels} channels, got shape {image.shape}")
    h, w = image.shape[:2]
    ok = (h, w) == (H, W) or (allow_larger and h >= H and w >= W and h * W == w * H)
    require(ok, f"image {where} must be {W}x{H}" + (" or a larger image of the same aspect" if allow_larger else "") + f", got {w}x{h}")
    require(bool(np.all(np.isfinite(image))), f"image {where} must be finite, found NaN or Inf")
    require(float(image.min()) >= 0, f"image {where} must be non-negative (linear radiance), found {float(image.min()):g}")
    return area_downsample(image, size) if (h, w) != (H, W) else image
