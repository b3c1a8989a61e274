"""A capture session under optical Arnoldi (O'Toole and Kutulakos 2010): one pattern a step, each
chosen from the images before it.

Optical Arnoldi's next pattern is a Krylov vector made from the last image, so its session is a
sequence of one-image steps (``relume capture init DIR ... --patterns arnoldi --images K``):

- a **light-patterns** step: the projector shows a light pattern (``x - min(x)`` of a signed Krylov
  vector, scaled to the projector's full range) and the prime camera takes the image ``T G x``
  (``G`` the lights' colour and intensity), read as a columns step reads one;
- a **pixel-patterns** step (the dual setup: a projector beside the prime camera, through a beam
  splitter, lights the scene with a pattern over the model's pixels): the dual camera's image of
  the diffuser, read at each light's position as a rows step reads one, ``s_c yᵀ T_c`` in the dual
  camera's units ``s_c``;
- the last step: :func:`relume.core.pattern_models.probe_count` random binary light patterns at
  once, the held-out estimate of eq 15 (as ``relume acquire --method arnoldi``).

The first light pattern is the all-on one (the iteration starts from ``1 / √n``), which also serves
as the shared offset of every signed light pattern; the dual side's offset is its all-on pixel
pattern. ``K`` counts every image, offsets and probes included.

The session holds only what was captured (``data/batch-KKKK-light-patterns.npz`` or
``-pixel-patterns.npz``: the patterns shown and their images). Its next step is found by replaying
the iteration on them (:func:`next_arnoldi_step`: :func:`relume.capture.pattern_capture.capture_patterns_estimated`
on a rig that answers from the records, :class:`RecordsRig`): the same images give the same next
pattern, so plan, ingest, status and finish agree without any state beside the data files, and a
record that is not the pattern the replay asks for is refused. ``finish`` replays the whole
capture, brings the dual images to the prime camera's units per channel by least squares on the
products measured from both sides (:func:`dual_scales`: ``yᵀ (F_c x)`` from a light pattern's
image against ``(yᵀ F_c) x`` from a pixel pattern's, the block ``A`` of the paper measured twice),
scores the aligned model on the probes, and divides the lights' gains out
(:func:`relume.capture.rigs.session_patterns.divide_light_gains`).

The steps' files (plan, ingest, finish) are written and read by :mod:`relume.capture.rigs.session_steps`;
this module holds the records, the replay and the model, and touches no file.

References
----------
O'Toole, Kutulakos, "Optical computing for fast light transport analysis", SIGGRAPH Asia 2010;
Wang et al. 2009, section 4 (the device, its dual camera and calibration).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from ...errors import InputError, require

#: The steps' kinds, in ``batch.json`` and the data files' names.
LIGHT_PATTERNS, PIXEL_PATTERNS = "light-patterns", "pixel-patterns"

#: How far a record's pattern may differ from the one the replay asks for (the largest difference
#: over the pattern's largest value): round-off between processes is far below it, another pattern above.
SAME_PATTERN = 1e-5


@dataclass(frozen=True)
class Record:
    """One ingested step of an Arnoldi session.

    Attributes
    ----------
    kind : :data:`LIGHT_PATTERNS` or :data:`PIXEL_PATTERNS`
    patterns : ndarray of shape (k,) + light_shape or (k, H, W)
        What was shown, values in [0, 1].
    images : ndarray of shape (k, m) or (k, C, n)
        Light patterns: the prime camera's images, flat (``T G x``). Pixel patterns: each light's
        value in the dual camera's image, per channel (``s_c yᵀ T_c``).
    """

    kind: str
    patterns: np.ndarray
    images: np.ndarray


class PatternNeeded(Exception):
    """The replay has reached a pattern that is not captured yet: the session's next step."""

    def __init__(self, kind: str, patterns: np.ndarray):
        super().__init__(f"{kind}: {len(patterns)} to capture")
        self.kind = kind
        self.patterns = patterns


class RecordsRig:
    """The records of an Arnoldi session as a dual pattern rig (:class:`~relume.capture.rigs.base.DualPatternRig`).

    Each request is answered by the next record, which must be of its kind and hold the patterns
    asked for (within :data:`SAME_PATTERN`); past the last record it raises :class:`PatternNeeded`
    with the patterns asked for. Pixel patterns' light-plane images are multiplied by the lights'
    gains, so the iteration runs on ``F = T G`` from both sides (up to the dual camera's units,
    ``scales``).

    Parameters
    ----------
    records : list of Record
    gains : ndarray of shape (n, C)
    image_shape : (H, W, C)
    light_shape : (Ly, Lx)
    scales : ndarray of shape (C,), optional
        The dual camera's units per channel (divided out of its images); ones by default.

    Attributes
    ----------
    pattern_levels : int
        A session's patterns are 8-bit images (the projectors show ``round(255 x) / 255``), so the
        iteration rounds each Krylov vector to them before it is shown and builds the model from
        what was (:func:`relume.core.arnoldi.arnoldi_model`'s ``levels``).
    """

    pattern_levels = 255

    def __init__(self, records, gains, image_shape, light_shape, scales=None):
        self.image_shape = tuple(int(s) for s in image_shape)
        self.light_shape = tuple(int(s) for s in light_shape)
        self.records = list(records)
        self.used = 0
        self._gains = np.asarray(gains, dtype=np.float64)
        C = self.image_shape[2]
        self._scales = np.ones(C) if scales is None else np.asarray(scales, dtype=np.float64)

    def _next(self, kind: str, X: np.ndarray) -> Record:
        if self.used == len(self.records):
            raise PatternNeeded(kind, np.asarray(X, dtype=np.float32))
        rec = self.records[self.used]
        same = rec.kind == kind and rec.patterns.shape == X.shape and \
            float(np.max(np.abs(rec.patterns - X))) <= SAME_PATTERN * max(float(np.max(X)), 1e-30)
        require(same, f"step {self.used + 1} of this Arnoldi session holds {rec.kind} other than the "
                      f"{kind} the iteration asks for there (captured for another plan?); move its data file out of the session")
        self.used += 1
        return rec

    def patterns(self, X) -> np.ndarray:
        """Images ``(k, H, W, C)`` under light patterns ``X`` ``(k,) + light_shape``."""
        X = np.asarray(X, dtype=np.float64).reshape((-1,) + self.light_shape)
        rec = self._next(LIGHT_PATTERNS, X)
        return np.asarray(rec.images, dtype=np.float64).reshape((len(X),) + self.image_shape)

    def pixel_patterns(self, Y) -> np.ndarray:
        """``yᵀ F_c`` ``(k, C) + light_shape`` under pixel patterns ``Y`` ``(k, H, W)``."""
        H, W, C = self.image_shape
        Y = np.asarray(Y, dtype=np.float64).reshape(-1, H, W)
        rec = self._next(PIXEL_PATTERNS, Y)
        d = np.asarray(rec.images, dtype=np.float64).reshape(len(Y), C, -1)
        d = d * self._gains.T[None] / self._scales[None, :, None]
        return d.reshape((len(Y), C) + self.light_shape)


def next_arnoldi_step(records, images: int, gains, image_shape, light_shape, *, seed: int = 0):
    """Replay the capture on ``records``: the next step's patterns, or the model once all are in.

    Parameters
    ----------
    records : list of Record
    images : int
        ``K``, every image of the session.
    gains : ndarray of shape (n, C)
    image_shape : (H, W, C)
    light_shape : (Ly, Lx)
    seed : int, keyword-only
        The probes' draw.

    Returns
    -------
    (PatternNeeded, None) or (None, Model)
        The next step's kind and patterns, or the model of ``T G`` (the dual images in the dual
        camera's units) when the capture is complete.

    Raises
    ------
    InputError
        A record that is not what the replay asks for, or records beyond the capture's end.
    """
    from ..pattern_capture import capture_patterns_estimated

    rig = RecordsRig(records, gains, image_shape, light_shape)
    try:
        model = capture_patterns_estimated(rig, "arnoldi", int(images), seed=seed)
    except PatternNeeded as need:
        return need, None
    require(rig.used == len(rig.records), f"this Arnoldi session holds {len(rig.records)} steps, its capture "
                                          f"ends after {rig.used}; move the later data files out of the session")
    return None, model


def dual_scales(records, gains, image_shape) -> np.ndarray:
    """The dual camera's units ``s_c`` per channel, by least squares on products measured twice.

    A light pattern ``x``'s image gives ``yᵀ (F_c x)`` for every pixel pattern ``y``, and ``y``'s
    dual image ``s_c yᵀ T_c`` gives ``s_c (yᵀ F_c) x`` with ``F_c = T_c G_c``: ``s_c`` fits the
    second to the first over every pair (the paper aligns its rows to its columns on ``A`` the same way).

    Parameters
    ----------
    records : list of Record
    gains : ndarray of shape (n, C)
    image_shape : (H, W, C)

    Returns
    -------
    ndarray of shape (C,)
        Ones where no pair sees light.
    """
    H, W, C = (int(s) for s in image_shape)
    gains = np.asarray(gains, dtype=np.float64)
    X = np.concatenate([r.patterns.reshape(len(r.patterns), -1) for r in records if r.kind == LIGHT_PATTERNS]).astype(np.float64)
    FX = np.concatenate([r.images.reshape(len(r.images), -1) for r in records if r.kind == LIGHT_PATTERNS]).astype(np.float64)
    pix = [r for r in records if r.kind == PIXEL_PATTERNS]
    if not pix:
        return np.ones(C)
    Y = np.concatenate([r.patterns.reshape(len(r.patterns), -1) for r in pix]).astype(np.float64)  # (ky, H·W)
    D = np.concatenate([r.images.reshape(len(r.images), C, -1) for r in pix]).astype(np.float64)  # (ky, C, n)
    out = np.ones(C)
    for c in range(C):
        prime = Y @ FX.reshape(len(FX), H * W, C)[:, :, c].T  # (ky, kx): yᵀ F_c x
        dual = D[:, c] @ (X * gains[:, c][None]).T  # (ky, kx): s_c yᵀ T_c G_c x
        denom = float(np.sum(prime * prime))
        if denom > 0:
            out[c] = float(np.sum(prime * dual)) / denom
    require(bool(np.all(out > 0)), f"the dual camera's images must see the light the prime camera's see (their "
                                   f"units came out {out.tolist()}); check the calibration's homography")
    return out


def arnoldi_session_model(records, images: int, gains, image_shape, light_shape, *, seed: int = 0):
    """The model of ``T`` from a complete Arnoldi session (module notes).

    Parameters
    ----------
    records, images, gains, image_shape, light_shape, seed
        As :func:`next_arnoldi_step`.

    Returns
    -------
    Model
        ``estimated_error``: the probes' estimate of eq 15 on the images as captured (the dual
        images aligned); ``info``: ``dual_scales``, ``images``, ``light_patterns``, ``pixel_patterns``.

    Raises
    ------
    InputError
        An incomplete capture (naming the next step).
    """
    from ...core.pattern_models import pattern_model
    from ..pattern_capture import pattern_probe_estimate
    from .session_patterns import divide_light_gains

    H, W, C = (int(s) for s in image_shape)
    n = int(np.prod(light_shape))
    need, raw = next_arnoldi_step(records, images, gains, image_shape, light_shape, seed=seed)
    if need is not None:
        raise InputError(f"this Arnoldi session is not complete: it still has to capture {need.kind} "
                         "(relume capture plan, then ingest)")
    scales = dual_scales(records, gains, image_shape)
    columns = np.asarray(raw.columns, np.float64)
    Q = np.asarray(raw.coefficients[0], np.float64)
    kv, ku = int(raw.info["light_patterns"]), int(raw.info["pixel_patterns"])
    for c in range(C):  # Uᵀ F_c (I - V Vᵀ) from the dual images, linear in them: to the prime camera's units
        Q[kv + c * ku: kv + (c + 1) * ku] /= scales[c]
    info = {k: v for k, v in raw.info.items() if k not in ("method", "estimated_error", "estimate", "clipped_entries")}
    info.update(images=int(raw.images), estimate=raw.info.get("estimate"))
    all_on = columns[:, 0] * np.sqrt(float(n))  # T G 1: the first pattern is 1 / √n
    raw = pattern_model(columns, Q, (H, W, C), tuple(light_shape), all_on=all_on, method="arnoldi")
    probes = records[-1]
    est = pattern_probe_estimate(raw, probes.patterns, probes.images.reshape(len(probes.images), -1), all_on=all_on)[0]
    cols, Q = divide_light_gains(columns, Q, np.asarray(gains, np.float64), C)
    info.update(estimated_error=float(est), dual_scales=[float(s) for s in scales],
                light_gains="divided out per channel")
    return pattern_model(cols, Q, (H, W, C), tuple(light_shape), all_on=all_on / np.tile(np.asarray(gains).min(axis=0), H * W),
                         method="arnoldi", info=info)


def record_bytes(record: Record) -> bytes:
    """A record as the ``.npz`` bytes of its data file."""
    b = io.BytesIO()
    np.savez(b, kind=np.asarray(record.kind), patterns=np.asarray(record.patterns, np.float32),
             images=np.asarray(record.images, np.float32))
    return b.getvalue()


def check_record(d: dict, where: str, image_shape, light_shape) -> Record:
    """A data file's arrays as a :class:`Record`, or :class:`InputError` naming it."""
    from ...io.checks import check_values

    H, W, C = image_shape
    n = int(np.prod(light_shape))
    kind = str(d["kind"])
    require(kind in (LIGHT_PATTERNS, PIXEL_PATTERNS), f"{where} must hold {LIGHT_PATTERNS} or {PIXEL_PATTERNS}, got {kind!r}")
    P, M = np.asarray(d["patterns"]), np.asarray(d["images"])
    k = P.shape[0] if P.ndim else 0
    pshape = (k,) + tuple(light_shape) if kind == LIGHT_PATTERNS else (k, H, W)
    ishape = (k, H * W * C) if kind == LIGHT_PATTERNS else (k, C, n)
    require(k >= 1 and P.shape == pshape and M.shape == ishape and P.dtype.kind == "f" and M.dtype.kind == "f",
            f"{where} must hold patterns {pshape} and images {ishape}, got {P.shape} and {M.shape}")
    check_values(P, where, non_negative=True)
    check_values(M, where, non_negative=True)
    return Record(kind, P.astype(np.float64), M.astype(np.float64))
