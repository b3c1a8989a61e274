"""A capture session under light patterns (issue 29): the plan lists patterns, the operator shows each
and takes one image, the session ingests them and fits a pattern model.

A pattern session is made with ``relume capture init DIR ... --patterns hadamard|compressive --images K``.
Its one step, ``capture/batch-0001-patterns/``, holds ``batch.json`` (the patterns: name, role,
lights on, the projector image's file), ``patterns/pattern-KKKK.png`` (the projector image: every
light's dot, as a columns step draws it, at the pattern's value: white where the light is on) and
``patterns/patterns.npy`` (the light values ``(K, Ly, Lx)``, for a rig driven by a script). Every
pattern is binary, so one image each: Hadamard's are the all-on pattern and half-on Walsh patterns,
decoded with the all-on image as the shared offset (``T w = 2 T b - T 1``: a ±1 pattern without an
x⁺/x⁻ pair), plus :func:`relume.core.pattern_models.probe_count` random probe patterns for the
held-out estimate; compressive sensing's are the all-on pattern and Bernoulli ones (its estimate
holds out a fifth of them). ``K`` is every image the session takes.

The images arrive as for a columns step (``NAME.exr``, or ``NAME/`` with 8-bit brackets and
``exposures.json``; a larger camera image is area-averaged down) and are stored as captured, in
``data/batch-0001-patterns.npz`` (one atomic file). ``finish`` decodes them with the method's own
decoder (:func:`pattern_model_from_images`: :func:`relume.capture.pattern_capture.capture_patterns_estimated`
on the images as a pattern rig, :class:`PatternImagesRig`, so the same patterns give the same model
as ``relume acquire --method`` on a rig), then divides out the lights' colour and intensity from the
calibration (:func:`divide_light_gains`): an image under a pattern ``x`` is ``T G x`` with ``G`` the
lights' gains, so the decoded model is of ``T G`` and ``T = (T G) G⁻¹``, per channel.

``--patterns auto`` (relume's default) first captures the multiplexing check (:func:`check_plan`,
batch 0), whose verdict makes the session one of optical Arnoldi, Hadamard or the loop's columns
and rows (:func:`resolved_patterns`).

This module holds the patterns and their decoding; the session's steps are in
:mod:`relume.capture.rigs.session_steps` (``plan``, ``ingest``, ``finish`` on a pattern session).

References
----------
Schechner, Nayar, Belhumeur 2003 (multiplexed illumination); Peers et al. 2009 (compressive light
transport sensing); Wang et al. 2009, section 4 (the device and its calibration).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ...errors import InputError, require
from ..pattern_capture import capture_patterns_estimated
from .base import check_patterns

#: The pattern methods a session can plan in one step: those whose patterns do not depend on the
#: images before them.
SESSION_PATTERN_METHODS = ("hadamard", "compressive")

#: Every pattern method a session runs: optical Arnoldi chooses each pattern from the last image, so
#: its session is one step per pattern (:mod:`relume.capture.rigs.session_arnoldi`).
SESSION_METHODS = SESSION_PATTERN_METHODS + ("arnoldi",)

#: ``--patterns auto``: relume's default on a rig that shows patterns. Its first step (batch 0, kind
#: :data:`CHECK_KIND`) is the multiplexing check (:mod:`relume.core.multiplexing`), whose verdict
#: makes the session one of optical Arnoldi (with the dual setup) or Hadamard, or the loop's
#: columns and rows (:func:`resolved_patterns`).
AUTO = "auto"

#: The step's kind, in ``batch.json`` and the data file's name.
PATTERNS_KIND = "patterns"

#: The kind of an auto session's check step, and its images: the two single lights the
#: column/row loop would start with, then the check's four patterns.
CHECK_KIND = "check"
CHECK_IMAGES = 6


@dataclass(frozen=True)
class PlannedPatterns:
    """The patterns a pattern session shows, in order.

    Attributes
    ----------
    patterns : ndarray of shape (K,) + light_shape, float32
        Binary light values (1: the light on at full power).
    roles : tuple of str
        ``"all-on"``, ``"walsh"``, ``"probe"`` (Hadamard) or ``"bernoulli"`` (compressive), per pattern.
    keys : tuple of str
        Each pattern's SHA-1 of its float32 bytes (how the session finds the image of a pattern).
    """

    patterns: np.ndarray
    roles: tuple
    keys: tuple


def pattern_key(x: np.ndarray) -> str:
    """The SHA-1 of a pattern's float32 bytes, C order."""
    return hashlib.sha1(np.ascontiguousarray(x, dtype=np.float32).tobytes()).hexdigest()


def check_session_patterns(method, images, light_shape) -> tuple[str, int]:
    """``(method, images)`` of a pattern session, or :class:`InputError`.

    Hadamard leaves :func:`relume.core.pattern_models.probe_count` images for its probes, and needs
    at least 2 patterns and at most a full set beside them; optical Arnoldi leaves them too, and needs
    at least 2 images beside them (a light and a pixel pattern); compressive sensing at least 8 images
    (its held-out fifth needs a few patterns).
    """
    from ...core.hadamard import full_pattern_count
    from ...core.pattern_models import probe_count
    from ...io.checks import is_int

    from ...core.multiplexing import MIN_CHECK_IMAGES

    require(method in SESSION_METHODS + (AUTO,), f"patterns must be one of {SESSION_METHODS + (AUTO,)}, got {method!r}")
    require(is_int(images), f"images must be an integer, got {images!r}")
    images = int(images)
    if method == AUTO:
        require(images >= MIN_CHECK_IMAGES, f"images must be >= {MIN_CHECK_IMAGES} for patterns auto (the check's "
                                            f"{CHECK_IMAGES} images and a capture after them), got {images}")
    elif method == "arnoldi":
        h = probe_count(images)
        require(images - h >= 2, f"images must leave at least 2 Arnoldi images (a light and a pixel pattern) beside "
                                 f"the {h} probe images of the estimate, got {images}")
    elif method == "hadamard":
        h = probe_count(images)
        full = full_pattern_count(light_shape)
        require(2 <= images - h <= full, f"images must leave 2 to {full} (a full set) Hadamard patterns beside the "
                                         f"{h} probe images of the estimate, got {images}")
    else:
        require(images >= 8, f"images must be >= 8 for compressive patterns, got {images}")
    return method, images


def planned_patterns(method: str, light_shape, images: int, *, seed: int = 0) -> PlannedPatterns:
    """The patterns that :func:`relume.capture.pattern_capture.capture_patterns_estimated` asks a rig
    for, with ``images`` images: what a pattern session shows.

    Parameters
    ----------
    method : one of :data:`SESSION_PATTERN_METHODS`
    light_shape : (Ly, Lx)
    images : int
    seed : int, keyword-only
        The session's seed (the probes' and the compressive patterns' draw).

    Returns
    -------
    PlannedPatterns
    """
    from ...capture.compressive import compressive_patterns
    from ...core.hadamard import hadamard_patterns
    from ...core.pattern_models import probe_count, probe_patterns

    light_shape = tuple(int(s) for s in light_shape)
    method, images = check_session_patterns(method, images, light_shape)
    require(method in SESSION_PATTERN_METHODS, f"{method} chooses each pattern from the image before it: it has "
                                               "no plan made in advance (relume.capture.rigs.session_arnoldi)")
    if method == "hadamard":
        h = probe_count(images)
        X = np.concatenate([hadamard_patterns(light_shape, images - h).patterns.reshape((-1,) + light_shape),
                            probe_patterns(light_shape, h, seed=seed)])
        roles = ("all-on",) + ("walsh",) * (images - h - 1) + ("probe",) * h
    else:
        X = compressive_patterns(light_shape, images, seed=seed).reshape((-1,) + light_shape)
        roles = ("all-on",) + ("bernoulli",) * (images - 1)
    X = X.astype(np.float32)
    assert np.all((X == 0) | (X == 1)), "a session's patterns are binary (one 8-bit projector image each)"
    return PlannedPatterns(patterns=X, roles=roles, keys=tuple(pattern_key(x) for x in X))


def projector_image(pattern: np.ndarray, projector: tuple[int, int], dot: int) -> np.ndarray:
    """The projector's 8-bit image of a pattern: each light's ``dot`` x ``dot`` square (a columns
    step's pattern) at ``round(255 x)``, ``(PH, PW)`` uint8; overlapping dots take the larger value.

    Parameters
    ----------
    pattern : ndarray of shape (Ly, Lx)
        Values in [0, 1].
    projector : (PW, PH)
    dot : int
    """
    Ly, Lx = pattern.shape
    PW, PH = projector
    img = np.zeros((PH, PW), np.uint8)
    values = np.round(255.0 * np.clip(pattern, 0.0, 1.0)).astype(np.uint8)
    for ly, lx in zip(*np.nonzero(values)):
        x, y = (lx + 0.5) / Lx * PW, (ly + 0.5) / Ly * PH
        x0, y0 = int(round(x - dot / 2)), int(round(y - dot / 2))
        block = img[max(0, y0): max(0, y0 + dot), max(0, x0): max(0, x0 + dot)]
        np.maximum(block, values[ly, lx], out=block)
    return img


def pattern_values_from_image(img: np.ndarray, light_shape) -> np.ndarray:
    """The light values a projector image shows: each light's dot centre, ``/ 255``, ``(Ly, Lx)``
    float64 (what a rig that reads the PNG, or the simulator, shows at each light)."""
    Ly, Lx = (int(s) for s in light_shape)
    PH, PW = img.shape[:2]
    ys = np.minimum(((np.arange(Ly) + 0.5) / Ly * PH).astype(int), PH - 1)
    xs = np.minimum(((np.arange(Lx) + 0.5) / Lx * PW).astype(int), PW - 1)
    return img[np.ix_(ys, xs)].astype(np.float64) / 255.0


def divide_light_gains(columns: np.ndarray, coefficients: np.ndarray, gains: np.ndarray, channels: int):
    """The factors of ``T = (T G) G⁻¹`` from those of ``T G ≈ columns · Q``, per channel.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        Rows ordered pixel-major, channel-minor (``(y·W + x)·C + ch``).
    coefficients : ndarray of shape (c, n)
    gains : ndarray of shape (n, C)
        Each light's gain per channel (> 0).
    channels : int

    Returns
    -------
    (ndarray of shape (m, C·c), ndarray of shape (C·c, n))
        Block-diagonal by channel: channel ``ch``'s rows use block ``ch`` of the columns, whose
        coefficients are ``Q diag(1 / g_ch)``.

    Notes
    -----
    ``T_ch = (T G)_ch diag(1 / g_ch)``: a pattern model's shared ``Q`` becomes one ``Q`` per channel,
    held as ``C`` column blocks so that every tool that relights a model relights it.
    """
    m, c = columns.shape
    C = int(channels)
    gains = np.asarray(gains, dtype=np.float64)
    require(gains.ndim == 2 and gains.shape[1] == C and gains.shape[0] == coefficients.shape[1] and np.all(gains > 0),
            f"gains must be positive of shape (n, C) = ({coefficients.shape[1]}, {C}), got {gains.shape}")
    cols = np.zeros((m, C * c), dtype=np.float64)
    Q = np.empty((C * c, coefficients.shape[1]), dtype=np.float64)
    for ch in range(C):
        cols[ch::C, ch * c:(ch + 1) * c] = columns[ch::C]
        Q[ch * c:(ch + 1) * c] = coefficients / gains[:, ch][None, :]
    return cols, Q


class PatternImagesRig:
    """Images under planned patterns as a :class:`~relume.capture.rigs.base.PatternRig`: ``patterns(X)``
    gives the image of each planned pattern in ``X`` (found by :func:`pattern_key`); any other pattern
    is an error. A pattern session's images, as captured (``T G x``), are such a rig.

    Parameters
    ----------
    images : ndarray of shape (m, K)
        Column ``k`` under planned pattern ``k``.
    keys : sequence of str
        The planned patterns' :func:`pattern_key`.
    image_shape : (H, W, C)
    light_shape : (Ly, Lx)
    where : str
        What holds the images, for the error.
    """

    def __init__(self, images: np.ndarray, keys, image_shape, light_shape, where: str = "the capture"):
        self.image_shape = tuple(int(s) for s in image_shape)
        self.light_shape = tuple(int(s) for s in light_shape)
        self._images = np.asarray(images, dtype=np.float32)
        self._where = {str(key): k for k, key in enumerate(keys)}
        self._name = where
        require(self._images.shape == (int(np.prod(self.image_shape)), len(self._where)),
                f"images must have shape (m, K) = ({int(np.prod(self.image_shape))}, {len(self._where)}), got {self._images.shape}")

    def patterns(self, X) -> np.ndarray:
        """Images ``(k, H, W, C)`` float32 of planned patterns ``X`` ``(k,) + light_shape``."""
        X = check_patterns(X, self.light_shape)
        idx = [self._where.get(pattern_key(x)) for x in X]
        missing = [i for i, j in enumerate(idx) if j is None]
        if missing:
            raise InputError(f"{self._name} has not captured pattern {missing[0]} of the {len(X)} asked for "
                             f"(it holds the {len(self._where)} patterns of its plan)")
        return np.ascontiguousarray(self._images[:, idx].T.reshape((len(idx),) + self.image_shape))


def _recorded(model, key: str):
    """A model's record ``key`` (``estimated_error``, ``images``): its field, else its ``info`` entry."""
    value = getattr(model, key, None)
    return model.info.get(key) if value is None else value


def pattern_model_from_images(images: np.ndarray, method: str, count: int, image_shape, light_shape, *,
                              gains: np.ndarray | None = None, seed: int = 0):
    """Decode the images under :func:`planned_patterns` into a model of ``T`` (module notes).

    Parameters
    ----------
    images : ndarray of shape (m, K)
        Column ``k`` under planned pattern ``k``, as captured: ``T G x_k``.
    method : one of :data:`SESSION_PATTERN_METHODS`
    count : int
        ``K``.
    image_shape : (H, W, C)
    light_shape : (Ly, Lx)
    gains : ndarray of shape (n, C), keyword-only, optional
        The lights' gains ``G`` (the calibration's); None or all ones: nothing to divide.
    seed : int, keyword-only
        The plan's seed.

    Returns
    -------
    Model
        A pattern model (``estimated_error``: the method's held-out estimate on the images as
        captured; ``images``: ``K``, the probes included).
    """
    from ...core.pattern_models import pattern_model

    H, W, C = (int(s) for s in image_shape)
    light_shape = tuple(int(s) for s in light_shape)
    n = int(np.prod(light_shape))
    plan = planned_patterns(method, light_shape, count, seed=seed)
    rig = PatternImagesRig(images, plan.keys, (H, W, C), light_shape)
    raw = capture_patterns_estimated(rig, method, int(count), seed=seed)
    info = {k: v for k, v in raw.info.items() if k not in ("method", "clipped_entries", "estimated_error", "images")}
    gains = np.ones((n, C)) if gains is None else np.asarray(gains, dtype=np.float64).reshape(n, C)
    info.update(estimated_error=_recorded(raw, "estimated_error"), images=int(_recorded(raw, "images") or count),
                light_gains="divided out per channel" if np.any(gains != 1) else "none (unit gains)")
    columns, Q = np.asarray(raw.columns, np.float64), np.asarray(raw.coefficients[0], np.float64)
    all_on = np.asarray(images, np.float64)[:, 0]  # T G 1: the first pattern is all on
    if np.any(gains != 1):
        columns, Q = divide_light_gains(columns, Q, gains, C)
        all_on = all_on / np.tile(gains.min(axis=0), H * W)  # (T 1)_i <= (T G 1)_i / min_j g_j: the bound stays an upper one
    return pattern_model(columns, Q, (H, W, C), light_shape, all_on=all_on, method=method, info=info)


def check_plan(light_shape, lights, *, seed: int = 0) -> PlannedPatterns:
    """The check step of an auto session: ``e_j``, ``e_k`` (the two lights ``lights`` the column/row
    loop starts with), then :func:`relume.core.multiplexing.check_patterns` (``b``, ``1 - b``, ``1``,
    ``e_j + e_k``, the probe ``b`` drawn as the pattern captures' first probe).

    Returns
    -------
    PlannedPatterns
        Six patterns ``(6,) + light_shape``, roles ``"light"``, ``"light"``, ``"probe"``,
        ``"probe-complement"``, ``"all-on"``, ``"two-lights"``.
    """
    from ...core.multiplexing import check_patterns as multiplexing_patterns
    from ...core.pattern_models import probe_patterns

    light_shape = tuple(int(s) for s in light_shape)
    lights = np.asarray(lights, dtype=np.int64)
    require(lights.shape == (2,), f"the check needs two lights, got {lights.tolist()}")
    single = np.zeros((2, int(np.prod(light_shape))), np.float64)
    single[[0, 1], lights] = 1.0
    X = np.concatenate([single.reshape((2,) + light_shape),
                        multiplexing_patterns(light_shape, lights, probe_patterns(light_shape, 1, seed=seed)[0])])
    X = X.astype(np.float32)
    return PlannedPatterns(X, ("light", "light", "probe", "probe-complement", "all-on", "two-lights"),
                           tuple(pattern_key(x) for x in X))


def session_check(images: np.ndarray, lights: int):
    """The multiplexing check of an auto session's six images ``(m, 6)`` (as :func:`check_plan`
    orders them, as captured): :func:`relume.core.multiplexing.multiplexing_check`."""
    from ...core.multiplexing import multiplexing_check

    M = np.asarray(images, dtype=np.float64)
    return multiplexing_check(M[:, 2:6].T, M[:, 0:2].T, int(lights))


def resolved_patterns(images: int, check, *, dual: bool, light_shape) -> dict | None:
    """What an auto session of ``images`` images becomes after its check: ``{"method", "images"}``
    of a pattern session with the images left (optical Arnoldi with the dual setup, else Hadamard,
    its patterns capped at a full set), or None where multiplexing does not pay (the loop's columns
    and rows, as ``relume acquire``'s default)."""
    from ...core.hadamard import full_pattern_count
    from ...core.pattern_models import probe_count

    if not check.multiplex:
        return None
    left = int(images) - CHECK_IMAGES
    if dual:
        return {"method": "arnoldi", "images": left}
    full = full_pattern_count(tuple(int(s) for s in light_shape))
    while left - probe_count(left) > full:
        left -= 1
    return {"method": "hadamard", "images": left}

