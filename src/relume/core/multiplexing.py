"""Whether multiplexing pays on a rig: its measured noise under a bright pattern against a dim one.

Multiplexed illumination (Schechner, Nayar and Belhumeur 2003) turns on half the lights in each
image and decodes every light's response from ``n`` such images. Its gain in signal-to-noise over
one light at a time is ``G = (n + 1) / (2 √n)`` when an image's noise does not depend on what it
shows (a camera's read noise at a fixed exposure), and falls as the noise grows with the light:
photon noise, or the Monte Carlo noise of a render, which is a share of the image's own brightness
(Ratner, Schechner and Goldberg 2007; docs/validation.md measures a half-on pattern's noise at 675x
a column's on the virtual rig). With the noise ``σ_bright`` of an image under half the lights and
``σ_dim`` of one under a light or two, the gain is

    ``G = (n + 1) / (2 √n) · σ_dim / σ_bright``

and ``G > 1`` says the multiplexed patterns measure each light's response with less noise than
single lights do: the regime where, measured on every built-in scene, a pattern method beats
every column/row method (docs/validation.md, "The field's other methods at equal images").

The noise is measured without repeating an image (a rig that caches or a dataset that answers from
a stored matrix would give the same image twice), by linear identities that the clean transport
satisfies exactly (:func:`check_patterns`): with a random half-on pattern ``b``, its complement
``1 - b`` and the all-on pattern, ``T b + T (1 - b) - T 1 = 0``; with two single lights ``j, k``,
``T (e_j + e_k) - T e_j - T e_k = 0``. Each residual is the sum of three images' noise, so its mean
square over the image's entries is three times their noise variance.

References
----------
Schechner, Nayar, Belhumeur, "A theory of multiplexed illumination", ICCV 2003.
Ratner, Schechner, Goldberg, "Optimal multiplexed sensing: bounds, conditions and a graph theory
link", Optics Express 15(25):17072, 2007 (multiplexing under photon noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import require

#: Images the check takes beyond the two single-light columns it also needs (which a column/row
#: capture keeps as its first columns): the half-on probe, its complement, the all-on pattern and
#: the two lights together.
CHECK_PATTERNS = 4

#: The fewest images at which relume's default checks multiplexing (``relume acquire --max-images``,
#: a capture session's ``--patterns auto --images``): what the check takes leaves at least 14 images
#: for columns and rows, or for a pattern capture's probes and a dozen patterns.
MIN_CHECK_IMAGES = 20

#: Noise below this share of the all-on image's RMS is rounding, not noise (float32 images of
#: exact products differ by about 1e-7 of their values): counted as none.
ROUNDING = 1e-5

#: Multiplex when the measured gain exceeds this: 1, the gain at which a multiplexed image and a
#: single light's image measure a light's response equally well (Schechner et al. 2003).
MIN_GAIN = 1.0


def check_patterns(light_shape, lights, probe: np.ndarray) -> np.ndarray:
    """The check's patterns ``(4,) + light_shape``: ``b``, ``1 - b``, ``1``, ``e_j + e_k``.

    Parameters
    ----------
    light_shape : tuple of int
    lights : array of int, shape (2,)
        Two distinct flat light indices ``j, k`` (the columns whose images the check also takes).
    probe : ndarray of shape light_shape
        A binary pattern ``b`` (0 or 1), about half on.

    Returns
    -------
    ndarray of shape (4,) + light_shape, float64
    """
    light_shape = tuple(int(s) for s in light_shape)
    n = int(np.prod(light_shape))
    lights = np.asarray(lights, dtype=np.int64).ravel()
    require(lights.size == 2 and lights[0] != lights[1] and lights.min() >= 0 and lights.max() < n,
            f"lights must be two distinct light indices in [0, {n}), got {lights.tolist()}")
    b = np.asarray(probe, dtype=np.float64).reshape(n)
    require(bool(np.all((b == 0) | (b == 1))) and 0 < b.sum() < n,
            f"probe must be a binary pattern with some lights on and some off, got {b.sum():g} of {n} on")
    pair = np.zeros(n)
    pair[lights] = 1.0
    return np.stack([b, 1.0 - b, np.ones(n), pair]).reshape((4,) + light_shape)


@dataclass(frozen=True)
class MultiplexingCheck:
    """The measured noise of bright and dim images, and the multiplexing gain they imply.

    Attributes
    ----------
    bright_noise : float
        ``σ_bright``, the RMS noise per entry of an image under about half the lights (and the all-on);
        0 below :data:`ROUNDING`, as ``dim_noise``.
    dim_noise : float
        ``σ_dim``, the RMS noise per entry of an image under one or two lights.
    gain : float
        ``(n + 1) / (2 √n) · σ_dim / σ_bright``; ``inf`` where only the dim images are noisy, NaN
        where neither is (exact products: there is no noise for multiplexing to reduce).
    lights : int
        ``n``.
    images : int
        Images the check took beyond the two columns (:data:`CHECK_PATTERNS`).
    """

    bright_noise: float
    dim_noise: float
    gain: float
    lights: int
    images: int = CHECK_PATTERNS

    @property
    def multiplex(self) -> bool:
        """Whether multiplexed patterns beat single lights on noise: ``gain > MIN_GAIN``."""
        return bool(self.gain > MIN_GAIN)  # NaN (no noise at all) is not

    def record(self) -> dict:
        """JSON-ready: the fields and ``multiplex``."""
        return {"bright_noise": float(self.bright_noise), "dim_noise": float(self.dim_noise),
                "gain": float(self.gain), "lights": int(self.lights), "images": int(self.images),
                "multiplex": self.multiplex}

    @classmethod
    def from_record(cls, record: dict) -> "MultiplexingCheck":
        return cls(float(record["bright_noise"]), float(record["dim_noise"]), float(record["gain"]),
                   int(record["lights"]), int(record.get("images", CHECK_PATTERNS)))


def multiplexing_check(pattern_images: np.ndarray, columns: np.ndarray, lights: int) -> MultiplexingCheck:
    """Measure the noise of bright and dim images from the check's identities (module docstring).

    Parameters
    ----------
    pattern_images : ndarray of shape (4, m)
        The flat images under :func:`check_patterns`'s four patterns, in order.
    columns : ndarray of shape (2, m)
        The flat images of the two single lights ``j, k``.
    lights : int
        ``n``, the lights of the plane.

    Returns
    -------
    MultiplexingCheck
    """
    P = np.asarray(pattern_images, dtype=np.float64)
    Cl = np.asarray(columns, dtype=np.float64)
    require(P.ndim == 2 and P.shape[0] == 4, f"pattern images must have shape (4, m), got {P.shape}")
    require(Cl.shape == (2, P.shape[1]), f"columns must have shape (2, m) = (2, {P.shape[1]}), got {Cl.shape}")
    bright = float(np.sqrt(np.mean((P[0] + P[1] - P[2]) ** 2) / 3.0))
    dim = float(np.sqrt(np.mean((P[3] - Cl[0] - Cl[1]) ** 2) / 3.0))
    floor = ROUNDING * float(np.sqrt(np.mean(P[2] ** 2)))
    bright, dim = (0.0 if v <= floor else v for v in (bright, dim))
    return MultiplexingCheck(bright, dim, multiplexing_gain(bright, dim, int(lights)), int(lights))


def multiplexing_gain(bright_noise: float, dim_noise: float, lights: int) -> float:
    """``(n + 1) / (2 √n) · σ_dim / σ_bright`` (Schechner et al. 2003, with each image's own noise).

    Returns
    -------
    float
        ``inf`` if only ``dim_noise`` is positive; NaN if neither is, or ``lights`` < 1.
    """
    if lights < 1 or not (bright_noise > 0 or dim_noise > 0):
        return float("nan")
    if bright_noise <= 0:
        return float("inf")
    n = float(lights)
    return float((n + 1.0) / (2.0 * np.sqrt(n)) * dim_noise / bright_noise)
