"""Capture sessions for a physical rig (the paper's section 4 device), operated by a person or a script.

A session is a folder that the adaptive loop of Figure 3 fills batch by batch::

    relume capture init DIR --image WxH --lights LXxLY [--calibration FILE]
    relume capture plan DIR        # the next step: lights to show (with projector patterns),
                                   # or, once their columns are in, the pixels to aim the lasers at
    relume capture ingest DIR BATCH   # read what was captured for that step
    relume capture status DIR      # where the loop stands against ε
    relume capture finish DIR -o MODEL

Layout of ``DIR``::

    session.json                       settings (written once, at init)
    calibration.npz                    light gains on a coarse grid, dual-camera correspondence,
                                       camera response curves (optional)
    capture/batch-0001-columns/        what ``plan`` asks for: batch.json (the lights, their
        batch.json, patterns/          projector coordinates) and a pattern image per light;
                                       the operator puts the captured images here
    data/batch-0001-columns.npz        ingested, calibrated columns of batch 1 (one atomic file)
    data/batch-0001-rows.npz           ingested rows of batch 1 and the loop's iteration record

**Durability.** Each ingest validates every image first, then writes exactly one data file by
temporary file, fsync and rename (and fsyncs the folder). The session's state is *which data files
exist*, so a killed ingest leaves the session as it was (a stray ``.tmp`` file is ignored and
removed by the next ingest), and ingesting a batch that is already in changes nothing.

**Columns** (images of the scene under one light) arrive as HDR EXR files or as exposure brackets
(8-bit PNGs with their exposure times) merged with OpenCV's Debevec calibration and merge. Camera
images larger than the model's image are area-averaged down. Each column is divided by its
light's colour and intensity, interpolated bilinearly from the calibration's coarse grid (the
paper: a 40 x 40 grid). **Rows** arrive as dual-camera images of the diffuser; each light's value
is read at its position in the dual image through the calibration's homography (or
correspondence table), averaged over the light's footprint. Rows are then brought to the columns'
scale by least squares per channel on their overlap ``A`` (the paper scales one side to the other;
we scale the rows, so that the columns keep the calibrated unit-power units of the dataset contract).

References
----------
Wang et al. 2009, section 4 ("Device Setup and Calibration", "Column Sampling", "Row Sampling");
Debevec and Malik 1997 (HDR from exposure brackets).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import InputError, require
from ...io.checks import check_indices, check_int_list, is_int, is_number, read_json_file, read_npz_member, safe_child
from ...io.atomic import atomic_save_npz, atomic_write_bytes, atomic_write_json, recover_before_read, releasing_claims
from ...core.samples import Samples
from .base import OpenedRig
from ..loop import (DEFAULT_STOP_GAMMA, SELECTION_PAPER, aligned, iteration_record, next_batch_lights, next_batch_pixels,
                    next_batch_sizes, sample_limits, stop_reason)

SESSION_FORMAT = "relume-capture-session"
SESSION_VERSION = 1

#: The paper's projector resolution (section 4: dual images "downsampled to 1024x768 to match
#: the projector's resolution"), the default for pattern images.
DEFAULT_PROJECTOR = (1024, 768)

#: Side of the projected dot in projector pixels (the paper: a 5x5 pixel beam).
DOT_SIDE = 5

#: Pixel values of 8-bit brackets trusted as unsaturated/unclipped when checking that a bracket set
#: covers a pixel: a pixel clipped at 255 in every exposure (or at 0 in every one) has no usable
#: measurement. Only full saturation is rejected; dark pixels are legitimately black.
SATURATED = 255

BATCH_FILE = "batch.json"

#: Most exposures in one bracket set: cameras bracket 3 to 9 exposures; 64 is far beyond any, so
#: a longer manifest is a mistake (and each PNG is read).
MAX_BRACKETS = 64


# ---- calibration ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Calibration:
    """What the calibration step of section 4 measured.

    Attributes
    ----------
    gains : ndarray of shape (Gy, Gx, C), float32
        Colour and intensity of the lights at the nodes of a coarse regular grid spanning the light
        plane (node ``(i, j)`` at plane position ``(j / (Gx-1), i / (Gy-1))``), in the prime
        camera's HDR units; interpolated bilinearly for the lights between nodes.
    homography : ndarray of shape (3, 3), float64, or None
        Maps plane coordinates ``(u, v, 1)`` (``[0, 1]²``) to dual-camera pixel coordinates.
    correspondence : ndarray of shape (Ly, Lx, 2), float64, or None
        Dual-camera pixel ``(x, y)`` of each light, when measured light by light instead.
    dual_size : (W, H)
        The dual camera's image size.
    response : ndarray of shape (256, 1, 3), float32, or None
        The prime camera's response (OpenCV Debevec) for merging brackets; calibrated from the
        first bracketed batch when absent.
    dual_response : ndarray of shape (256, 1, 3), float32, or None
        The dual camera's.
    """

    gains: np.ndarray
    homography: np.ndarray | None = None
    correspondence: np.ndarray | None = None
    dual_size: tuple[int, int] = (0, 0)
    response: np.ndarray | None = None
    dual_response: np.ndarray | None = None


def save_calibration(path, cal: Calibration) -> None:
    """Write a calibration file (``.npz``) atomically."""
    arrays = {"gains": np.asarray(cal.gains, dtype=np.float32), "dual_size": np.asarray(cal.dual_size, dtype=np.int64)}
    for name in ("homography", "correspondence"):
        if getattr(cal, name) is not None:
            arrays[name] = np.asarray(getattr(cal, name), dtype=np.float64)
    for name in ("response", "dual_response"):
        if getattr(cal, name) is not None:
            arrays[name] = np.asarray(getattr(cal, name), dtype=np.float32)
    atomic_save_npz(Path(path), **arrays)


def load_calibration(path, *, channels: int | None = None) -> Calibration:
    """Read and check a calibration file.

    Raises
    ------
    InputError
        If the file is unreadable, or its arrays have the wrong shapes or values.
    """
    where = f"calibration {str(path)!r}"
    known = ("gains", "homography", "correspondence", "dual_size", "response", "dual_response")
    try:
        with np.load(path, allow_pickle=False) as z:
            a = {k: read_npz_member(z, k, where) for k in z.files if k in known}
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{where} must be a .npz file, could not read it ({exc})") from exc
    require("gains" in a, f"{where} must hold 'gains' (Gy, Gx, C)")
    for k, v in a.items():
        require(v.dtype.kind in "fiu", f"{where}: {k} must hold numbers, got dtype {v.dtype}")
    g = a["gains"].astype(np.float32)
    require(g.ndim == 3 and g.shape[0] >= 2 and g.shape[1] >= 2,
            f"calibration {str(path)!r}: gains must have shape (Gy, Gx, C) with Gy, Gx >= 2, got {g.shape}")
    require(channels is None or g.shape[2] == channels, f"calibration {str(path)!r}: gains must have {channels} channels, got {g.shape[2]}")
    require(bool(np.all(np.isfinite(g))) and float(g.min()) > 0, f"calibration {str(path)!r}: gains must be finite and > 0")
    H = a.get("homography")
    require(H is None or H.shape == (3, 3) and np.all(np.isfinite(H)), f"calibration {str(path)!r}: homography must be a finite 3x3 matrix")
    corr = a.get("correspondence")
    require(corr is None or (corr.ndim == 3 and corr.shape[2] == 2 and bool(np.all(np.isfinite(corr)))),
            f"calibration {str(path)!r}: correspondence must be finite, of shape (Ly, Lx, 2)")
    for name in ("response", "dual_response"):
        r = a.get(name)
        require(r is None or (r.ndim == 3 and r.shape[:2] == (256, 1) and bool(np.all(np.isfinite(r))) and r.min() > 0),
                f"calibration {str(path)!r}: {name} must be a positive (256, 1, C) response curve")
    d = a.get("dual_size", np.zeros(2, np.int64))
    require(d.shape == (2,) and d.dtype.kind in "iu" and d.min() >= 0,
            f"calibration {str(path)!r}: dual_size must be 2 integers (W, H) >= 0, got {d.tolist() if d.size <= 4 else d.shape}")
    dual = tuple(int(v) for v in d)
    return Calibration(g, None if H is None else H.astype(np.float64), None if corr is None else corr.astype(np.float64),
                       dual, a.get("response"), a.get("dual_response"))


def light_centres(light_shape: tuple[int, int]) -> np.ndarray:
    """Plane coordinates ``(u, v)`` in ``[0, 1]²`` of each light's centre, ``(Ly, Lx, 2)``."""
    Ly, Lx = light_shape
    v, u = np.meshgrid((np.arange(Ly) + 0.5) / Ly, (np.arange(Lx) + 0.5) / Lx, indexing="ij")
    return np.stack([u, v], axis=-1)


def light_gains(cal: Calibration, light_shape: tuple[int, int]) -> np.ndarray:
    """Each light's colour and intensity, interpolated bilinearly from the coarse grid.

    Returns
    -------
    ndarray of shape (Ly, Lx, C), float64
    """
    from scipy.interpolate import RegularGridInterpolator

    Gy, Gx, C = cal.gains.shape
    interp = RegularGridInterpolator((np.linspace(0, 1, Gy), np.linspace(0, 1, Gx)), cal.gains.astype(np.float64))
    uv = light_centres(light_shape)
    return interp(np.stack([uv[..., 1], uv[..., 0]], -1).reshape(-1, 2)).reshape(tuple(light_shape) + (C,))


def dual_positions(cal: Calibration, light_shape: tuple[int, int]) -> np.ndarray:
    """Dual-camera pixel ``(x, y)`` of each light's centre, ``(Ly, Lx, 2)`` (homography or table)."""
    if cal.correspondence is not None:
        require(cal.correspondence.shape[:2] == tuple(light_shape),
                f"calibration correspondence must have shape {tuple(light_shape) + (2,)}, got {cal.correspondence.shape}")
        return cal.correspondence
    require(cal.homography is not None, "calibration must hold a homography or a correspondence table to read rows")
    uv = light_centres(light_shape).reshape(-1, 2)
    p = np.c_[uv, np.ones(len(uv))] @ cal.homography.T
    return (p[:, :2] / p[:, 2:]).reshape(tuple(light_shape) + (2,))


def homography_from_points(plane_uv: np.ndarray, dual_xy: np.ndarray) -> np.ndarray:
    """The homography from plane coordinates to dual-camera pixels, from point pairs (OpenCV).

    Parameters
    ----------
    plane_uv, dual_xy : ndarray of shape (k, 2), k >= 4
    """
    import cv2

    H, _ = cv2.findHomography(np.asarray(plane_uv, np.float64), np.asarray(dual_xy, np.float64), 0)
    require(H is not None, "homography: the calibration points must not be degenerate (4 or more, not collinear)")
    return H


# ---- images in --------------------------------------------------------------------------------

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
    return cv2.createCalibrateDebevec(samples=100, random=False).process(imgs, np.asarray(times[best], np.float32))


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


# ---- the session ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Step:
    """Where a session stands: the next thing to capture, or done."""

    batch: int
    kind: str  # "columns", "rows" or "done"
    reason: str = ""


def check_session_config(cfg, where: str) -> dict:
    """Check a session.json's settings (what :func:`init_session` writes); return them.

    Raises
    ------
    InputError
        Naming the file, the setting, the rule and the value.
    """
    require(isinstance(cfg, dict), f"session file {where!r} must be a JSON object, got {type(cfg).__name__}")
    require(cfg.get("format") == SESSION_FORMAT and is_int(cfg.get("version")) and cfg.get("version") == SESSION_VERSION,
            f"session file {where!r} must be {SESSION_FORMAT!r} version {SESSION_VERSION}, got {cfg.get('format')!r} {cfg.get('version')!r}")
    check_int_list(cfg.get("image"), f"session file {where!r}: image", lengths=(2,))
    check_int_list(cfg.get("lights"), f"session file {where!r}: lights", lengths=(2,))
    check_int_list(cfg.get("projector", list(DEFAULT_PROJECTOR)), f"session file {where!r}: projector", lengths=(2,))
    for key in ("channels", "batch"):
        require(is_int(cfg.get(key)) and cfg[key] >= 1, f"session file {where!r}: {key} must be an integer >= 1, got {cfg.get(key)!r}")
    require(is_number(cfg.get("eps")) and cfg["eps"] > 0, f"session file {where!r}: eps must be a finite number > 0, got {cfg.get('eps')!r}")
    require(is_int(cfg.get("seed")) and 0 <= cfg["seed"] < 2**32, f"session file {where!r}: seed must be an integer in [0, 2^32), got {cfg.get('seed')!r}")
    m = cfg.get("max_samples")
    require(m is None or (is_int(m) and m >= 1), f"session file {where!r}: max_samples must be null or an integer >= 1, got {m!r}")
    return cfg


class Session:
    """A capture session folder (see the module notes). Cheap to open; every method reads the files."""

    def __init__(self, path):
        self.path = Path(path)
        recover_before_read(self.path)
        cfg_path = self.path / "session.json"
        require(cfg_path.is_file(), f"session {str(path)!r} must be a capture session folder (no session.json; run relume capture init)")
        cfg = check_session_config(read_json_file(cfg_path, f"session file {str(cfg_path)!r}"), str(cfg_path))
        self.config = cfg
        W, H = cfg["image"]
        self.image_shape = (int(H), int(W), int(cfg["channels"]))
        Lx, Ly = cfg["lights"]
        self.light_shape = (int(Ly), int(Lx))
        self.batch = int(cfg["batch"])
        self.eps = float(cfg["eps"])
        self.seed = int(cfg["seed"])
        self.max_samples = cfg.get("max_samples")
        self._calibration = None

    # -- files
    @property
    def data_dir(self) -> Path:
        return self.path / "data"

    def data_file(self, batch: int, kind: str) -> Path:
        return self.data_dir / f"batch-{batch:04d}-{kind}.npz"

    def capture_dir(self, batch: int, kind: str) -> Path:
        return self.path / "capture" / f"batch-{batch:04d}-{kind}"

    def calibration(self) -> Calibration:
        if self._calibration is None:
            p = self.path / "calibration.npz"
            if p.is_file():
                self._calibration = load_calibration(p, channels=self.image_shape[2])
            else:  # uncalibrated rig: unit gains, no dual correspondence
                self._calibration = Calibration(np.ones((2, 2, self.image_shape[2]), np.float32))
        return self._calibration

    def response(self, which: str) -> np.ndarray | None:
        """A camera's response: the calibration's, else one calibrated from an earlier batch."""
        cal = self.calibration()
        stored = cal.response if which == "prime" else cal.dual_response
        if stored is not None:
            return stored
        p = self.data_dir / f"response-{which}.npy"
        if not p.is_file():
            return None
        try:
            r = np.load(p, allow_pickle=False)
        except Exception as exc:  # ValueError, OSError, EOFError: truncated or foreign
            raise InputError(f"session data {str(p)!r} is damaged, could not read it ({exc})") from None
        require(r.ndim == 3 and r.shape[:2] == (256, 1) and r.dtype.kind == "f" and bool(np.all(np.isfinite(r))) and r.min() > 0,
                f"session data {str(p)!r} must be a positive (256, 1, C) response curve, got shape {r.shape}")
        return r

    # -- state: which data files exist
    def batches(self) -> list[dict]:
        """Ingested batches in order: ``{"batch", "lights", "columns", "pixels", "rows", "iteration"}``."""
        out = []
        k = 1
        H, W, C = self.image_shape
        n = int(np.prod(self.light_shape))
        while self.data_file(k, "columns").is_file():
            entry = {"batch": k}
            f = self.data_file(k, "columns")
            entry.update(_read_npz(f, ("lights", "columns")))
            _check_data(f, entry["lights"], entry["columns"], n, (H * W * C, None))
            rows_file = self.data_file(k, "rows")
            if rows_file.is_file():
                r = _read_npz(rows_file, ("pixels", "rows", "iteration"))
                _check_data(rows_file, r["pixels"], r["rows"], H * W, (None, n), per_index=C)
                entry.update(pixels=r["pixels"], rows=r["rows"], iteration=_check_iteration(r["iteration"], rows_file))
            out.append(entry)
            if "rows" not in entry:
                break
            k += 1
        for key, size in (("lights", n), ("pixels", H * W)):
            parts = [b[key] for b in out if key in b]
            if parts:
                check_indices(np.concatenate(parts), size, f"session {str(self.path)!r}: {key} of all batches")
        return out

    def history(self) -> list[dict]:
        return [b["iteration"] for b in self.batches() if "iteration" in b]

    def taken(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of the lights and pixels ingested so far."""
        bs = self.batches()
        lights = [b["lights"] for b in bs]
        pixels = [b["pixels"] for b in bs if "pixels" in b]
        empty = np.zeros(0, np.int64)
        return (np.concatenate(lights).astype(np.int64) if lights else empty,
                np.concatenate(pixels).astype(np.int64) if pixels else empty)

    def limits(self) -> tuple[int, int]:
        """The most pixels and lights the loop may sample (:func:`relume.capture.loop.sample_limits`)."""
        return sample_limits(self, self.max_samples, symmetric=False)

    def next_step(self) -> Step:
        """The loop's next step: the rows of a batch whose columns are in, a new batch, or done
        (:func:`relume.capture.loop.stop_reason` on the last iteration, as ``relume acquire``)."""
        bs = self.batches()
        if bs and "rows" not in bs[-1]:
            return Step(len(bs), "rows")
        if bs:
            last = bs[-1]["iteration"]
            max_rows, max_cols = self.limits()
            reason = stop_reason(last["ratio"], last["rows"], last["cols"], eps=self.eps, max_rows=max_rows, max_cols=max_cols)
            if reason is not None:
                return Step(len(bs), "done", reason)
        return Step(len(bs) + 1, "columns")

    # -- samples
    def measured(self, new_pixels: np.ndarray | None = None, new_rows: np.ndarray | None = None) -> Samples | None:
        """What the session holds as :class:`~relume.core.samples.Samples`, as measured (rows not aligned).

        Parameters
        ----------
        new_pixels : ndarray of shape (r',), optional
        new_rows : ndarray of shape (r'·C, n), optional
            The rows of the last batch, whose columns are in, before they are written: the samples
            then hold every batch. Without them, the complete batches only.

        Returns
        -------
        Samples, or None when no batch is complete (and no rows are given)
        """
        bs = self.batches()
        if new_rows is None:
            bs = [b for b in bs if "rows" in b]
        if not bs:
            return None
        columns = np.concatenate([b["columns"] for b in bs], axis=1).astype(np.float32)
        lights = np.concatenate([b["lights"] for b in bs]).astype(np.int64)
        rows = [b["rows"] for b in bs if "rows" in b] + ([] if new_rows is None else [new_rows])
        pixels = [b["pixels"] for b in bs if "pixels" in b] + ([] if new_pixels is None else [new_pixels])
        return Samples(np.ascontiguousarray(columns), np.ascontiguousarray(np.concatenate(rows, axis=0), dtype=np.float32),
                       np.concatenate(pixels).astype(np.int64), lights, self.image_shape, self.light_shape, False).validate()

    def samples(self) -> Samples | None:
        """The complete batches, rows aligned to the columns (:func:`relume.capture.loop.aligned`).

        Returns
        -------
        Samples, or None when no batch is complete
        """
        s = self.measured()
        return None if s is None else aligned(s)


def _read_npz(path: Path, keys) -> dict:
    where = f"session data {str(path)!r}"
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            require(not missing, f"{where} is damaged: it must hold {list(keys)}, missing {missing}")
            return {k: read_npz_member(z, k, where) for k in keys}
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{where} is damaged, could not read it ({exc})") from exc


def _check_data(path: Path, index: np.ndarray, values: np.ndarray, size: int, shape: tuple, *, per_index: int = 1) -> None:
    """A session data file's indices (in range, distinct) and values (shape, finite, >= 0)."""
    from ...io.checks import check_values

    where = f"session data {str(path)!r}"
    check_indices(index, size, f"{where}: indices")
    k = index.size * per_index
    want = tuple(k if s is None else s for s in shape) if shape[0] is None else (shape[0], index.size)
    require(values.dtype.kind == "f" and values.shape == want, f"{where} must hold values of shape {want}, got {values.shape} {values.dtype}")
    check_values(values, where, non_negative=True)


def _check_iteration(value: np.ndarray, path: Path) -> dict:
    """The iteration record stored with a rows batch (what :func:`_iteration_record` wrote)."""
    from ...io.checks import parse_json

    where = f"session data {str(path)!r}: iteration"
    require(value.ndim == 0 and value.dtype.kind in "US", f"{where} must be a JSON string")
    record = parse_json(str(value), where, constants=True)
    need = ("iteration", "rows", "cols", "ratio")
    require(isinstance(record, dict) and all(k in record for k in need), f"{where} must be an iteration record with {list(need)}")
    for key in ("iteration", "rows", "cols"):
        require(is_int(record[key]) and record[key] >= 0, f"{where}: {key} must be an integer >= 0, got {record[key]!r}")
    require(isinstance(record["ratio"], (int, float)) and not isinstance(record["ratio"], bool), f"{where}: ratio must be a number, got {record['ratio']!r}")
    return record


@releasing_claims
def init_session(path, *, image: tuple[int, int], lights: tuple[int, int], channels: int = 3,
                 calibration: str | None = None, batch: int = 10, eps: float = 0.05, seed: int = 0,
                 max_samples: int | None = None, projector: tuple[int, int] = DEFAULT_PROJECTOR,
                 force: bool = False) -> Session:
    """Create a session folder (refusing to overwrite a different existing one).

    The folder is made whole in a temporary folder beside it and published in one step
    (:func:`relume.io.atomic.publish`); an existing session with the same settings is returned as it
    is; an existing path that is not an empty folder or a relume session (or a session with other
    settings) is refused unless ``force``.

    Parameters
    ----------
    image : (W, H)
        The model's image size (camera images may be larger: they are area-averaged down).
    lights : (Lx, Ly)
        The light grid on the diffuser.
    calibration : str, optional
        A calibration ``.npz`` (:func:`save_calibration`), copied into the session.
    """
    p = Path(path)
    require(batch >= 1, f"batch must be >= 1, got {batch}")
    require(np.isfinite(eps) and eps > 0, f"eps must be a finite number > 0, got {eps}")
    require(max_samples is None or max_samples >= 1, f"max-samples must be >= 1, got {max_samples}")
    require(is_int(seed) and 0 <= seed < 2**32, f"seed must be an integer in [0, 2^32), got {seed!r}")
    cfg = {"format": SESSION_FORMAT, "version": SESSION_VERSION, "image": list(image), "lights": list(lights),
           "channels": int(channels), "batch": int(batch), "eps": float(eps), "seed": int(seed),
           "max_samples": max_samples, "projector": list(projector)}
    from ...io.atomic import check_output, is_output, publish, release

    check_output(p, "session", inputs=(("--calibration", calibration),), force=force, what="session",
                 make_parents=True)
    if is_output(p, "session") and (p / "session.json").is_file():
        try:
            old = Session(p).config
        except InputError:
            if not force:
                raise
            old = None
        if old is not None and all(old.get(k) == v for k, v in cfg.items()):
            release(p)
            return Session(p)
        require(force, f"session {str(path)!r} already exists with other settings; choose another folder "
                       f"or pass --force to replace it")
    cal = load_calibration(calibration, channels=channels) if calibration else None
    with publish(p, "session", force=force, what="session") as tmp:
        tmp.mkdir()
        (tmp / "data").mkdir()
        if cal is not None:
            save_calibration(tmp / "calibration.npz", cal)
        atomic_write_json(tmp / "session.json", cfg)
    return Session(p)


def plan(session: Session) -> tuple[Step, Path | None]:
    """Write the capture folder of the next step (idempotent) and return it.

    The steps are those of ``relume acquire``'s loop (:mod:`relume.capture.loop`), with the
    session's seed, batch and ε, the paper's sample choice and stopping kernel. Columns step: the
    batch's lights (:func:`relume.capture.loop.next_batch_lights`: uniformly on the plane), each with
    its plane and projector coordinates and a projector pattern (a white dot on black). Rows step:
    the batch's pixels (:func:`relume.capture.loop.next_batch_pixels`: k-means on all ingested
    columns), each with its ``(x, y)`` for the lasers.
    """
    step = session.next_step()
    if step.kind == "done":
        return step, None
    folder = session.capture_dir(step.batch, step.kind)
    current = session.measured()
    taken_lights, taken_pixels = session.taken()
    max_rows, max_cols = session.limits()
    add_rows, add_cols = next_batch_sizes(taken_pixels.size, taken_lights.size, batch_rows=session.batch,
                                          batch_cols=session.batch, max_rows=max_rows, max_cols=max_cols)
    H, W, C = session.image_shape
    Ly, Lx = session.light_shape
    if step.kind == "columns":
        lights = next_batch_lights(session.light_shape, current, add_cols, seed=session.seed, selection=SELECTION_PAPER)
        PW, PH = session.config["projector"]
        items = []
        for j in lights:
            ly, lx = divmod(int(j), Lx)
            u, v = (lx + 0.5) / Lx, (ly + 0.5) / Ly
            items.append({"light": int(j), "name": f"light-{int(j):05d}", "grid": [lx, ly], "plane": [u, v],
                          "projector": [u * PW, v * PH], "pattern": f"patterns/light-{int(j):05d}.png"})
        spec = {"batch": step.batch, "kind": "columns", "items": items,
                "instructions": "for each light, show its pattern and save NAME.exr (HDR) or NAME/ with bracket "
                                "PNGs and NAME/exposures.json {file: seconds}"}
        _write_patterns(folder, items, (PW, PH))
    else:
        columns = np.concatenate([b["columns"] for b in session.batches()], axis=1).astype(np.float32)
        pixels = next_batch_pixels(columns, C, current, add_rows, seed=session.seed, iteration=step.batch,
                                   selection=SELECTION_PAPER)
        items = [{"pixel": int(p), "name": f"pixel-{int(p):06d}", "xy": [int(p) % W, int(p) // W]} for p in pixels]
        spec = {"batch": step.batch, "kind": "rows", "items": items,
                "instructions": "for each pixel, aim the lasers at its surface point and save the dual camera's "
                                "image of the diffuser as NAME.exr or NAME/ brackets"}
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / BATCH_FILE
    if not target.is_file() or _read_plan(target) != spec:  # relume's own plan file: rewritten if damaged
        atomic_write_json(target, spec)
    return step, folder


def _read_plan(path: Path):
    """A batch.json that plan wrote, or None if it is damaged (then plan writes it again)."""
    try:
        return read_json_file(path, f"batch file {str(path)!r}")
    except InputError:
        return None


def _write_patterns(folder: Path, items: list[dict], projector: tuple[int, int]) -> None:
    import cv2

    PW, PH = projector
    pdir = folder / "patterns"
    pdir.mkdir(parents=True, exist_ok=True)
    for it in items:
        f = folder / it["pattern"]
        if f.is_file():
            continue
        img = np.zeros((PH, PW), np.uint8)
        x, y = it["projector"]
        x0, y0 = int(round(x - DOT_SIDE / 2)), int(round(y - DOT_SIDE / 2))
        img[max(0, y0): max(0, y0 + DOT_SIDE), max(0, x0): max(0, x0 + DOT_SIDE)] = 255
        ok, buf = cv2.imencode(".png", img)
        atomic_write_bytes(f, buf.tobytes())


def _read_hdr(cap: CapturedImage, session: Session, which: str, size, *, allow_larger: bool,
              pending_response: dict) -> np.ndarray:
    from ...io.images import read_exr

    C = session.image_shape[2]
    if cap.exr is not None:
        img = read_exr(cap.exr)
        return check_hdr(img, size, repr(str(cap.exr)), channels=C, allow_larger=allow_larger)
    images = read_brackets(cap)
    response = session.response(which)
    if response is None:
        response = pending_response.get(which)
    require(response is not None, "internal: response must be calibrated before merging")
    hdr = merge_brackets(images, cap.times, response)
    return check_hdr(hdr, size, repr(str(cap.brackets[0].parent)), channels=C, allow_larger=allow_larger)


def check_batch_header(spec, where: str) -> tuple[int, str, list]:
    """``(batch, kind, items)`` of a batch.json, or :class:`InputError` naming the file."""
    require(isinstance(spec, dict), f"batch file {where!r} must be a JSON object, got {type(spec).__name__}")
    batch, kind, items = spec.get("batch"), spec.get("kind"), spec.get("items")
    require(is_int(batch) and batch >= 1, f"batch file {where!r}: batch must be an integer >= 1, got {batch!r}")
    require(kind in ("columns", "rows"), f"batch file {where!r}: kind must be 'columns' or 'rows', got {kind!r}")
    require(isinstance(items, list) and items and all(isinstance(it, dict) for it in items),
            f"batch file {where!r}: items must be a non-empty list of objects")
    return int(batch), kind, items


def check_batch_items(session: Session, items: list, kind: str, where: str) -> None:
    """Refuse a batch's items before anything is read or committed.

    Each item must have a plain ``name`` (distinct; a file or folder inside the batch folder, see
    :func:`relume.io.checks.safe_child`) and an integer ``light`` (columns) or ``pixel`` (rows)
    in range, distinct, not already ingested, and no more of them than the session still takes
    (:meth:`Session.limits`). A refused batch leaves the session as it was.

    Raises
    ------
    InputError
        Naming the batch file, the item and the rule.
    """
    key, size = ("light", int(np.prod(session.light_shape))) if kind == "columns" else ("pixel", session.image_shape[0] * session.image_shape[1])
    names = [it.get("name") for it in items]
    for k, it in enumerate(items):
        require(isinstance(it.get("name"), str), f"batch file {where!r}: item {k} must have a string 'name', got {it.get('name')!r}")
        require(is_int(it.get(key)), f"batch file {where!r}: item {k} must have an integer {key!r}, got {it.get(key)!r}")
    require(len(set(names)) == len(names), f"batch file {where!r}: item names must be distinct, got {sorted(n for n in names if names.count(n) > 1)[:3]} repeated")
    index = check_indices(np.asarray([it[key] for it in items], dtype=np.int64), size, f"batch file {where!r}: {key}s")
    taken_lights, taken_pixels = session.taken()
    taken = taken_lights if kind == "columns" else taken_pixels
    again = np.intersect1d(index, taken)
    require(again.size == 0, f"batch file {where!r}: {key}s must not be ingested already, got {key} {int(again[0]) if again.size else ''}")
    max_rows, max_cols = session.limits()
    room = (max_cols - taken_lights.size) if kind == "columns" else (max_rows - taken_pixels.size)
    require(len(items) <= room, f"batch file {where!r} must hold at most {room} {key}s (the session leaves at least one unsampled), got {len(items)}")


def ingest(session: Session, folder) -> dict:
    """Read a capture folder written by :func:`plan` into the session (atomic, idempotent).

    Returns
    -------
    dict
        ``{"batch", "kind", "ingested": bool, "images": int, "iteration": dict or None}``;
        ``ingested`` is False when that batch was already in (nothing changed).

    Raises
    ------
    InputError
        Naming the file, for a missing, unreadable, wrong-size, NaN or negative image, or a folder
        that is not the session's next step. The session is unchanged.
    """
    folder = Path(folder)
    spec_path = folder / BATCH_FILE
    require(spec_path.is_file(), f"batch folder {str(folder)!r} must hold {BATCH_FILE} (written by relume capture plan)")
    spec = read_json_file(spec_path, f"batch file {str(spec_path)!r}")
    batch, kind, items = check_batch_header(spec, str(spec_path))
    target = session.data_file(batch, kind)
    if target.is_file():
        return {"batch": batch, "kind": kind, "ingested": False, "images": len(items), "iteration": None}
    step = session.next_step()
    require((step.batch, step.kind) == (batch, kind),
            f"batch folder {str(folder)!r} holds batch {batch} {kind}, but the session expects "
            + ("nothing more (it is done)" if step.kind == "done" else f"batch {step.batch} {step.kind}"))
    check_batch_items(session, items, kind, str(spec_path))
    for stray in session.data_dir.glob(".*.tmp"):  # left by a killed ingest
        stray.unlink(missing_ok=True)
    H, W, C = session.image_shape
    caps = [find_capture(folder, it["name"]) for it in items]
    which = "prime" if kind == "columns" else "dual"
    pending: dict = {}
    bracketed = [c for c in caps if c.exr is None]
    if bracketed and session.response(which) is None:
        pending[which] = calibrate_response([read_brackets(c) for c in bracketed[:4]], [c.times for c in bracketed[:4]])
    if kind == "columns":
        lights = np.asarray([it["light"] for it in items], np.int64)
        gains = light_gains(session.calibration(), session.light_shape).reshape(-1, C)
        cols = np.empty((H * W * C, len(items)), np.float32)
        for k, cap in enumerate(caps):
            img = _read_hdr(cap, session, which, (W, H), allow_larger=True, pending_response=pending)
            cols[:, k] = (img / gains[lights[k]][None, None, :]).reshape(-1)
        arrays = {"lights": lights, "columns": cols}
        iteration = None
    else:
        pixels = np.asarray([it["pixel"] for it in items], np.int64)
        cal = session.calibration()
        require(cal.dual_size != (0, 0), "session calibration must give the dual camera's size and homography to ingest rows")
        pos = dual_positions(cal, session.light_shape).reshape(-1, 2)
        Ly, Lx = session.light_shape
        footprint = footprint_radius(cal, session.light_shape)
        rows = np.empty((len(items) * C, Ly * Lx), np.float32)
        for k, cap in enumerate(caps):
            img = _read_hdr(cap, session, which, cal.dual_size, allow_larger=False, pending_response=pending)
            rows[k * C:(k + 1) * C] = sample_at(img, pos, footprint).T
        arrays = {"pixels": pixels, "rows": rows}
        iteration = _iteration_record(session, pixels, rows)
        arrays["iteration"] = np.asarray(json.dumps(iteration))
    # Commit: the response first (if newly calibrated; harmless alone), then the one data file.
    if which in pending:
        buf_path = session.data_dir / f"response-{which}.npy"
        import io

        b = io.BytesIO()
        np.save(b, pending[which])
        atomic_write_bytes(buf_path, b.getvalue())
    atomic_save_npz(target, **arrays)
    return {"batch": batch, "kind": kind, "ingested": True, "images": len(items), "iteration": iteration}


def footprint_radius(cal: Calibration, light_shape) -> int:
    """Half-width in dual pixels of the window averaged per light: a third of the light spacing."""
    pos = dual_positions(cal, light_shape)
    Ly, Lx = light_shape
    spacing = []
    if Lx > 1:
        spacing.append(np.median(np.linalg.norm(np.diff(pos, axis=1), axis=-1)))
    if Ly > 1:
        spacing.append(np.median(np.linalg.norm(np.diff(pos, axis=0), axis=-1)))
    return int(max(0, np.floor(min(spacing) / 3))) if spacing else 0


def sample_at(image: np.ndarray, xy: np.ndarray, radius: int) -> np.ndarray:
    """Mean of ``image`` over a ``(2·radius+1)²`` window around each point (pixel centres at integers).

    Returns
    -------
    ndarray of shape (k, C), float32
    """
    h, w, C = image.shape
    out = np.empty((len(xy), C), np.float32)
    for i, (x, y) in enumerate(xy):
        cx, cy = int(np.clip(np.round(x), 0, w - 1)), int(np.clip(np.round(y), 0, h - 1))
        win = image[max(0, cy - radius): cy + radius + 1, max(0, cx - radius): cx + radius + 1]
        out[i] = win.reshape(-1, C).mean(axis=0)
    return out


def _iteration_record(session: Session, new_pixels: np.ndarray, new_rows: np.ndarray) -> dict:
    """The loop's record once this rows batch is in: :func:`relume.capture.loop.iteration_record`, as
    ``relume acquire`` makes it (rows aligned, the paper's stopping kernel, the session's seed)."""
    t0 = time.perf_counter()
    samples = session.measured(new_pixels, new_rows)
    return iteration_record(samples, len(session.batches()), stop_gamma=DEFAULT_STOP_GAMMA, seed=session.seed,
                            align_rows=True, started=t0).record()


def status(session: Session) -> dict:
    """Where the loop stands: the iterations so far, the next step, ε."""
    step = session.next_step()
    lights, pixels = session.taken()
    return {"session": str(session.path), "eps": session.eps, "iterations": session.history(),
            "rows": int(pixels.size), "cols": int(lights.size), "images": int(pixels.size + lights.size),
            "next": {"batch": step.batch, "kind": step.kind, "stopped": step.reason or None}}


@releasing_claims
def finish(session: Session, out, *, gamma="auto", force: bool = False) -> dict:
    """Reconstruct from every complete batch and write the model exactly at ``out`` (absent or a
    relume model, unless ``force``; never inside or over the session, checked before the work).

    Returns
    -------
    dict
        ``{"session", "stopped", "rows", "cols", "images", "gamma", "model", "iterations"}``.
    """
    from ...io.atomic import check_output
    from ...core.method import kernel_nystrom
    from ...io.models import save_model

    check_output(out, "model", inputs=(("session", session.path),), force=force)
    s = session.samples()
    require(s is not None, f"session {str(session.path)!r} must have at least one complete batch (columns and rows) to finish")
    step = session.next_step()
    model = kernel_nystrom(s, gamma=gamma, seed=session.seed)
    history = session.history()
    provenance = {"rig": f"session:{session.path}", "session": session.config, "stopped": step.reason or "unfinished",
                  "gamma": gamma, "method": "kernel-nystrom", "truncation": model.truncation}
    save_model(out, model, history=history, provenance=provenance, force=force)
    return {"session": str(session.path), "stopped": step.reason or None, "rows": len(s.pixels), "cols": len(s.lights),
            "images": len(s.pixels) + len(s.lights), "gamma": float(model.gamma), "model": str(out), "iterations": history}


# ---- the session as a rig (relume acquire --rig session:DIR) -----------------------------------

class SessionRig:
    """The Rig protocol over what a session has captured: asking for anything else is an error
    that says what to capture next. ``relume acquire --rig session:DIR`` replays the session's loop
    (same seed and batch: the same lights and pixels) on its data."""

    def __init__(self, session: Session):
        self.session = session
        self.image_shape = session.image_shape
        self.light_shape = session.light_shape
        self._samples = None

    def _data(self):
        if self._samples is None:
            self._samples = self.session.samples()
            require(self._samples is not None, f"session {str(self.session.path)!r} has no complete batch yet")
        return self._samples

    def columns(self, lights):
        s = self._data()
        where = {int(j): k for k, j in enumerate(s.lights)}
        missing = [int(j) for j in lights if int(j) not in where]
        require(not missing, f"session {str(self.session.path)!r} has not captured light {missing[:3]}; run relume capture plan")
        H, W, C = self.image_shape
        idx = [where[int(j)] for j in lights]
        return np.ascontiguousarray(s.columns[:, idx].T.reshape(len(idx), H, W, C))

    def rows(self, pixels):
        s = self._data()
        where = {int(p): k for k, p in enumerate(s.pixels)}
        missing = [int(p) for p in pixels if int(p) not in where]
        require(not missing, f"session {str(self.session.path)!r} has not captured pixel {missing[:3]}; run relume capture plan")
        C = self.image_shape[2]
        out = np.stack([s.rows[where[int(p)] * C:(where[int(p)] + 1) * C] for p in pixels]) if len(pixels) else np.zeros((0, C, s.n))
        return out.reshape((len(pixels), C) + tuple(self.light_shape))


def open_session_rig(path: str, spec: str):
    """Open ``session:DIR`` for :func:`relume.capture.rigs.registry.open_rig`."""
    session = Session(path)
    return OpenedRig(rig=SessionRig(session), spec=spec, symmetric=False, light_positions=None, truth=None,
                     description={"session": session.config},
                     settings={"batch": session.batch, "seed": session.seed, "eps": session.eps})
