"""Calibration of a physical rig (section 4, "Device Setup and Calibration"): what it measured and
how it is read.

The calibration file (``.npz``, :func:`save_calibration`) holds the lights' colour and intensity
on a coarse grid of the light plane (the paper: 40 x 40), interpolated bilinearly for every light
(:func:`light_gains`); the dual camera's correspondence with the plane (a homography, or a table
of each light's position) and image size; and optionally the cameras' response curves. A row's
value at each light is read from the dual camera's image at that light's position, averaged over
its footprint (:func:`dual_positions`, :func:`footprint_radius`, :func:`sample_at`).

References
----------
Wang et al. 2009, section 4.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import InputError, require
from ...io.checks import open_npz, read_npz_member
from ...io.durable import atomic_save_npz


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
        with open_npz(path, where) as z:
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
    if H is not None:
        check_homography(H.astype(np.float64), f"calibration {str(path)!r}: homography")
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


def check_homography(H: np.ndarray, what: str) -> None:
    """Refuse a finite 3x3 ``H`` that is singular, or that sends a point of the light plane's unit
    square (where the lights lie, :func:`light_centres`) to infinity.

    ``H``'s third output coordinate is affine in ``(u, v)``: it keeps one sign over the square
    exactly when it has that sign, away from zero, at the four corners.

    Raises
    ------
    InputError
    """
    scale = float(np.abs(H).max())
    require(scale > 0 and abs(float(np.linalg.det(H / scale))) > 1e-12,
            f"{what} must be invertible (a plane-to-dual-camera mapping), got a singular matrix "
            f"{np.round(H, 6).tolist()}")
    corners = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]], np.float64) @ H.T
    w = corners[:, 2] / scale
    require(bool(np.all(w > 1e-9) or np.all(w < -1e-9)),
            f"{what} must map the light plane's unit square to finite dual-camera pixels, "
            f"it sends part of it to infinity (third coordinate {np.round(corners[:, 2], 6).tolist()} at the corners)")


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
