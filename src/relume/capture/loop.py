"""The adaptive capture of the paper's Figure 3, over any :class:`~relume.capture.rigs.Rig`.

Each batch first captures ``c'`` columns (lights uniformly distributed on the light plane,
:func:`relume.capture.sampling.next_lights`), then ``r'`` rows (pixels chosen by k-means on the pixels'
values under every light sampled so far, :func:`relume.capture.sampling.kmeans_pixels`). After each batch
the kernel f is estimated from the intersection ``A`` and the loop stops when the rank factor of
``f(A)`` is much less than the number of samples::

    e_r / min(r, c) < ε,        e_r = ||f(A)||_* / ||f(A)||_2   (eq 12)

with ``r`` the sampled pixels (each gives C rows) and ``c`` the sampled lights. A symmetric rig
(subsurface scattering, section 5.3) samples columns only: ``r = c``.

The stopping rule's kernel is the paper's (eq 12-14, ``stop_gamma="paper"``): the rule's
``e_r`` is defined on ``f(A)`` with the f the paper estimates. The final model is reconstructed
with :func:`relume.core.method.kernel_nystrom` and its own ``gamma`` choice (default ``"auto"``).

The loop is resumable: :class:`AcquisitionState` (the samples so far and the history) can be
saved after every iteration with :func:`save_checkpoint` and passed back as ``resume``; since the
light and pixel choices are deterministic given the seed and what is already sampled, a resumed
loop continues exactly as an uninterrupted one would.

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, Figure 3, equation 12 and section 4.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..io.atomic import publish, recover_before_read
from ..io.markers import marker_array
from ..errors import InputError, require
from ..io.checks import is_int
from ..core.kernel import kernel_map
from ..core.method import PROBE_MIN_LIGHTS, estimate_gamma, kernel_nystrom, parse_gamma
from ..core.metrics import rank_at_energy
from ..core.nystrom import Model
from ..core.samples import Samples, sampled_rows
from .sampling import kmeans_pixels, next_lights, pixel_features

#: The paper's batch sizes and threshold (section 5: "we capture a batch of 10 rows and 10 columns
#: in each adaptive capture step and experimentally set the threshold as ε = 0.05").
DEFAULT_BATCH = 10
DEFAULT_EPS = 0.05

#: The stopping rule's kernel: the paper's own estimator (eq 12-14), whose f the rule's e_r is defined on.
DEFAULT_STOP_GAMMA = "paper"

STOPPED_THRESHOLD = "threshold"
STOPPED_MAX_SAMPLES = "max-samples"

#: Format tag and version of a loop checkpoint (the samples so far, not a model).
CHECKPOINT_FORMAT = "relume-acquire-checkpoint"
CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class Iteration:
    """One pass of Figure 3's loop: the samples after a batch and the stopping statistics.

    Attributes
    ----------
    iteration : int
        1 for the first batch.
    rows : int
        ``r``: pixels sampled so far (each gives C rows of the matrix).
    cols : int
        ``c``: lights sampled so far.
    gamma : float
        The kernel exponent the stopping rule estimated from ``A``.
    rank_factor : float
        ``e_r`` of ``f(A)`` (eq 12).
    ratio : float
        ``e_r / min(r, c)``, compared with ε.
    rank_fA : int
        Rank of ``f(A)`` at 95 % energy (section 5.1).
    seconds : float
        Wall time of this iteration: capture, pixel selection and kernel estimation.
    capture_seconds : float
        The part spent in the rig's ``columns`` and ``rows``.
    """

    iteration: int
    rows: int
    cols: int
    gamma: float
    rank_factor: float
    ratio: float
    rank_fA: int
    seconds: float
    capture_seconds: float
    estimated_error: float | None = None
    method: str | None = None

    def record(self) -> dict:
        """The iteration as a JSON-ready dict (the ``iterations`` entries of ``acquire --json``).

        ``estimated_error`` and ``method`` (the target rule's, :func:`acquire_to_target`) only where set.
        """
        out = asdict(self)
        for key in ("estimated_error", "method"):
            if out[key] is None:
                del out[key]
        return out


@dataclass(frozen=True)
class AcquisitionState:
    """What a loop has measured so far: enough to resume it.

    Attributes
    ----------
    samples : Samples or None
        None before the first batch.
    history : tuple of Iteration
    """

    samples: Samples | None = None
    history: tuple = ()


@dataclass(frozen=True)
class Acquisition:
    """The outcome of :func:`acquire`.

    Attributes
    ----------
    samples : Samples
        Everything captured (rows aligned to the columns when ``align_rows``).
    history : tuple of Iteration
    stopped : {"threshold", "max-samples"}
        Why the loop ended: the rule held, or the budget (or the rig's size) was reached.
    model : Model or None
        The reconstruction, unless ``fit_model=False``.
    """

    samples: Samples
    history: tuple
    stopped: str
    model: Model | None = None
    #: The last columns-only probe of whether rows pay (:meth:`relume.core.method.Probe.record`), or
    #: None where the target rule ran none.
    probe: dict | None = None

    @property
    def rows(self) -> int:
        """``r``, pixels sampled."""
        return len(self.samples.pixels)

    @property
    def cols(self) -> int:
        """``c``, lights sampled."""
        return len(self.samples.lights)

    @property
    def images(self) -> int:
        """``r + c``: one HDR image per light, one dual-camera image per pixel (docs/architecture.md, "Data contracts")."""
        return self.rows + self.cols if not self.samples.symmetric else self.cols


@dataclass(frozen=True)
class StopStatistics:
    """The stopping rule's figures for one sample set (see :func:`stopping_statistics`)."""

    gamma: float
    rank_factor: float
    ratio: float
    rank_fA: int


def stopping_statistics(samples: Samples, *, gamma=DEFAULT_STOP_GAMMA, seed: int = 0) -> StopStatistics:
    """Estimate f from ``A`` and compute ``e_r`` of ``f(A)`` and ``e_r / min(r, c)`` (Figure 3).

    Parameters
    ----------
    samples : Samples
    gamma : {"paper", "auto"} or float, keyword-only
        How f is estimated; the paper's rule uses its own estimator (eq 12-14).
    seed : int, keyword-only
        For the held-out estimator (``"auto"``).

    Returns
    -------
    StopStatistics

    Notes
    -----
    .. math:: e_r = \\frac{\\|f(A)\\|_*}{\\|f(A)\\|_2}, \\qquad \\text{stop when } \\frac{e_r}{\\min(r, c)} < \\varepsilon
    """
    estimate = estimate_gamma(samples, gamma, seed=seed)
    A = samples.intersection
    fA = kernel_map(A, estimate.gamma, samples.scale, dtype=np.float64)
    r, c = len(samples.pixels), len(samples.lights)
    e_r = float(estimate.rank_factor)
    return StopStatistics(float(estimate.gamma), e_r, e_r / min(r, c), rank_at_energy(fA))


def row_scale(samples: Samples) -> np.ndarray:
    """Per-channel scale ``s_ch`` that brings the rows to the columns' scale on their overlap ``A``.

    ``s_ch = <A_cols, A_rows> / <A_rows, A_rows>`` over channel ``ch``'s entries at sampled pixels
    and lights: the least-squares fit of the columns' ``A`` by the rows' (section 4: "we scale the
    sampled columns so that the matrix element values captured by both rows and columns become
    the same"; we scale the rows, so the columns keep the rig's unit-power units). Exactly 1 for a
    rig whose rows and columns come from one matrix.

    Returns
    -------
    ndarray of shape (C,), float64 (ones for symmetric samples)
    """
    if samples.symmetric:
        return np.ones(samples.n_channels)
    return rows_to_columns_scale(samples.columns, samples.rows, samples.pixels, samples.lights, samples.n_channels)


def rows_to_columns_scale(columns: np.ndarray, rows: np.ndarray, pixels: np.ndarray, lights: np.ndarray,
                          n_channels: int) -> np.ndarray:
    """:func:`row_scale` on the arrays of a sample set.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    rows : ndarray of shape (r·C, n)
    pixels : ndarray of shape (r,), int
    lights : ndarray of shape (c,), int
    n_channels : int

    Returns
    -------
    ndarray of shape (C,), float64
    """
    C = int(n_channels)
    pixels, lights = np.asarray(pixels, np.int64), np.asarray(lights, np.int64)
    r = len(pixels)
    A_cols = np.asarray(columns)[sampled_rows(pixels, C)].reshape(r, C, -1).astype(np.float64)
    A_rows = np.asarray(rows).reshape(r, C, -1)[:, :, lights].astype(np.float64)
    num = np.einsum("rcl,rcl->c", A_cols, A_rows)
    den = np.einsum("rcl,rcl->c", A_rows, A_rows)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)


def aligned(samples: Samples) -> Samples:
    """The samples with rows scaled per channel by :func:`row_scale` (unchanged where it is 1)."""
    scale = row_scale(samples)
    if np.all(scale == 1.0):
        return samples
    C = samples.n_channels
    rows = (samples.rows.reshape(len(samples.pixels), C, -1) * scale[None, :, None]).astype(np.float32)
    return Samples(samples.columns, np.ascontiguousarray(rows.reshape(samples.rows.shape)), samples.pixels,
                   samples.lights, samples.image_shape, samples.light_shape, samples.symmetric)


def merge_samples(old: Samples | None, new: Samples) -> Samples:
    """The union of two disjoint sample sets of one rig (old first).

    Returns
    -------
    Samples
        Columns ``(m, c_old + c_new)``, rows ``((r_old + r_new)·C, n)``.
    """
    if old is None:
        return new
    columns = np.concatenate([old.columns, new.columns], axis=1)
    lights = np.concatenate([old.lights, new.lights])
    if new.symmetric:
        return Samples(columns, None, lights.copy(), lights, old.image_shape, old.light_shape, True)
    rows = np.concatenate([old.rows, new.rows], axis=0)
    pixels = np.concatenate([old.pixels, new.pixels])
    return Samples(columns, rows, pixels, lights, old.image_shape, old.light_shape, False)


def next_batch_lights(light_shape, current: Samples | None, count: int, *, seed: int = 0,
                      light_positions: np.ndarray | None = None) -> np.ndarray:
    """The lights of the next batch (Figure 3: "capture c' columns"), none already sampled.

    The paper's choice: uniformly on the light plane, continuing one scrambled Sobol sequence
    (:func:`relume.capture.sampling.next_lights`; farthest-point sampling for a light list).

    Parameters
    ----------
    light_shape : (Ly, Lx) or (L,)
    current : Samples or None
        What is already sampled.
    count : int
        ``c'``.
    seed : int, keyword-only
        The light sequence's scrambling.
    light_positions : ndarray of shape light_shape + (d,), optional
        For farthest-point selection in a light list.

    Returns
    -------
    ndarray of shape (count,), int64
    """
    taken = np.zeros(0, np.int64) if current is None else current.lights
    return next_lights(tuple(light_shape), count, taken=taken, seed=seed, light_positions=light_positions)


def next_batch_pixels(columns: np.ndarray, n_channels: int, current: Samples | None, count: int, *, seed: int = 0,
                      iteration: int = 1) -> np.ndarray:
    """The pixels of the next batch (Figure 3: "capture r' rows"), chosen once its columns are in.

    The paper's choice: k-means on the pixels' values under every light sampled so far, seeded
    with ``seed + iteration`` (:func:`relume.capture.sampling.kmeans_pixels`).

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        Every column sampled so far, the batch's included (row ``p·C + ch``).
    n_channels : int
    current : Samples or None
        What was sampled before the batch.
    count : int
        ``r'``.
    seed, iteration : keyword-only
        As for :func:`capture_batch`.

    Returns
    -------
    ndarray of shape (count,), int64
    """
    taken = np.zeros(0, np.int64) if current is None else current.pixels
    return kmeans_pixels(pixel_features(columns, n_channels), count, taken=taken, seed=seed + iteration)


def capture_batch(rig, current: Samples | None, *, rows: int, cols: int, seed: int = 0, iteration: int = 1,
                  symmetric: bool = False, light_positions: np.ndarray | None = None) -> Samples:
    """Capture one batch: ``cols`` new lights (:func:`next_batch_lights`), then ``rows`` new pixels
    chosen from all columns (:func:`next_batch_pixels`).

    Parameters
    ----------
    rig : Rig
    current : Samples or None
        What is already sampled (never sampled again).
    rows, cols : int, keyword-only
        ``r'`` pixels and ``c'`` lights to add (``rows`` is ignored for a symmetric rig).
    seed : int, keyword-only
        The light sequence's scrambling; k-means is seeded with ``seed + iteration``.
    iteration : int, keyword-only
    symmetric : bool, keyword-only
    light_positions : ndarray of shape light_shape + (d,), optional
        For farthest-point selection in a light list.

    Returns
    -------
    Samples
        ``current`` extended by the batch.
    """
    H, W, C = rig.image_shape
    light_shape = tuple(rig.light_shape)
    lights = next_batch_lights(light_shape, current, cols, seed=seed, light_positions=light_positions)
    images = np.asarray(rig.columns(lights), dtype=np.float32)
    require(images.shape == (len(lights), H, W, C),
            f"rig columns must have shape (k, H, W, C) = {(len(lights), H, W, C)}, got {images.shape}")
    new_columns = np.ascontiguousarray(images.reshape(len(lights), H * W * C).T)
    if symmetric:
        batch = Samples(new_columns, None, lights.copy(), lights, (H, W, C), light_shape, True)
        return merge_samples(current, batch)
    columns = new_columns if current is None else np.concatenate([current.columns, new_columns], axis=1)
    pixels = next_batch_pixels(columns, C, current, rows, seed=seed, iteration=iteration)
    n = int(np.prod(light_shape))
    measured = np.asarray(rig.rows(pixels), dtype=np.float32)
    require(measured.shape == (len(pixels), C) + light_shape,
            f"rig rows must have shape (k, C) + light_shape = {(len(pixels), C) + light_shape}, got {measured.shape}")
    batch = Samples(new_columns, np.ascontiguousarray(measured.reshape(len(pixels) * C, n)), pixels, lights,
                    (H, W, C), light_shape, False)
    return merge_samples(current, batch)


def sample_limits(rig, max_samples: int | None, *, symmetric: bool) -> tuple[int, int]:
    """The most pixels and lights the loop may sample: the budget, within the rig's size.

    At least one light and one pixel stay unsampled, so that eq 15's block ``B`` is not empty.

    Returns
    -------
    (max_rows, max_cols) : (int, int)
    """
    H, W, _ = rig.image_shape
    n = int(np.prod(rig.light_shape))
    max_cols = n - 1
    max_rows = H * W - 1
    if symmetric:
        max_rows = max_cols = min(max_rows, max_cols)
    if max_samples is not None:
        max_rows, max_cols = min(max_rows, int(max_samples)), min(max_cols, int(max_samples))
    return max_rows, max_cols


def next_batch_sizes(rows: int, cols: int, *, batch_rows: int, batch_cols: int, max_rows: int, max_cols: int,
                     symmetric: bool = False) -> tuple[int, int]:
    """``(r', c')``: pixels and lights the next batch adds to ``rows`` and ``cols``, trimmed to the limits."""
    add_cols = min(int(batch_cols), max_cols - cols)
    add_rows = 0 if symmetric else min(int(batch_rows), max_rows - rows)
    return add_rows, add_cols


def stop_reason(ratio: float, rows: int, cols: int, *, eps: float, max_rows: int, max_cols: int) -> str | None:
    """Why the loop stops after an iteration with these figures, or None to go on (Figure 3).

    Returns
    -------
    {"threshold", "max-samples"} or None
        ``"threshold"`` once ``e_r / min(r, c) < ε``; ``"max-samples"`` once ``r`` or ``c`` reaches
        its limit (:func:`sample_limits`).
    """
    if ratio < eps:
        return STOPPED_THRESHOLD
    if rows >= max_rows or cols >= max_cols:
        return STOPPED_MAX_SAMPLES
    return None


def iteration_record(samples: Samples, iteration: int, *, stop_gamma=DEFAULT_STOP_GAMMA, seed: int = 0,
                     align_rows: bool = True, started: float, capture_seconds: float = 0.0) -> Iteration:
    """The iteration's record once its batch is in: the stopping statistics of every sample so far.

    Parameters
    ----------
    samples : Samples
        Everything sampled, the batch included (rows not yet aligned).
    iteration : int
        1 for the first batch.
    stop_gamma, seed : keyword-only
        As for :func:`acquire`.
    align_rows : bool, keyword-only
        Scale the rows to the columns (:func:`aligned`) first.
    started : float, keyword-only
        ``time.perf_counter()`` at the iteration's start (its ``seconds`` run to now).
    capture_seconds : float, keyword-only
        The part spent capturing.

    Returns
    -------
    Iteration
    """
    stats = stopping_statistics(aligned(samples) if align_rows else samples, gamma=stop_gamma, seed=seed)
    return Iteration(iteration, len(samples.pixels), len(samples.lights), stats.gamma, stats.rank_factor,
                     stats.ratio, stats.rank_fA, time.perf_counter() - started, capture_seconds)


def acquire(rig, *, batch_rows: int = DEFAULT_BATCH, batch_cols: int = DEFAULT_BATCH, eps: float = DEFAULT_EPS,
            max_samples: int | None = None, seed: int = 0, stop_gamma=DEFAULT_STOP_GAMMA, gamma="auto",
            symmetric: bool = False, light_positions: np.ndarray | None = None,
            resume: AcquisitionState | None = None,
            on_iteration: Callable[[Iteration, AcquisitionState], None] | None = None,
            fit_model: bool = True, align_rows: bool = True) -> Acquisition:
    """Run the adaptive capture of Figure 3 on a rig, then reconstruct the matrix.

    Parameters
    ----------
    rig : Rig
        Any source of rows and columns (``image_shape``, ``light_shape``, ``columns``, ``rows``).
    batch_rows, batch_cols : int, keyword-only
        ``r'`` pixels and ``c'`` lights per batch (default 10 and 10, as the paper).
    eps : float, keyword-only
        ε of the stopping rule ``e_r / min(r, c) < ε`` (default 0.05, as the paper).
    max_samples : int, keyword-only, optional
        Budget: the loop stops once ``r`` or ``c`` reaches it (batches are trimmed to fit).
        Without it the rig's size bounds the loop (all but one light, all but one pixel).
    seed : int, keyword-only
        Seeds the light sequence, k-means and the held-out estimators.
    stop_gamma : {"paper", "auto"} or float, keyword-only
        The kernel of the stopping rule; the paper's estimator (eq 12-14) by default.
    gamma : {"auto", "paper"} or float, keyword-only
        The kernel of the final model (:func:`relume.core.method.kernel_nystrom`).
    symmetric : bool, keyword-only
        Sample columns only (``light_shape == (H, W)``, section 5.3).
    light_positions : ndarray of shape light_shape + (d,), optional
        Light positions for farthest-point selection in a light list ``(L,)``.
    resume : AcquisitionState, keyword-only, optional
        Continue a loop from a checkpoint (same rig, seed and batch sizes).
    on_iteration : callable (Iteration, AcquisitionState) -> None, keyword-only, optional
        Called after every iteration (progress lines, checkpoints).
    fit_model : bool, keyword-only
        Reconstruct the final model (False: only the samples and history).
    align_rows : bool, keyword-only
        Scale the rows per channel to the columns on ``A`` (:func:`row_scale`) before the stopping
        rule and the fit, as the paper does for its device; a no-op for a rig over one matrix.

    Returns
    -------
    Acquisition

    Raises
    ------
    InputError
        For a bad batch size, ε or budget, a symmetric rig whose ``light_shape`` is not ``(H, W)``,
        or a checkpoint that does not fit the rig.
    """
    require(int(batch_cols) >= 1, f"batch of lights (columns) must be >= 1, got {batch_cols}")
    require(symmetric or int(batch_rows) >= 1, f"batch of pixels (rows) must be >= 1, got {batch_rows}")
    require(np.isfinite(eps) and eps > 0, f"eps must be a finite number > 0, got {eps}")
    require(max_samples is None or int(max_samples) >= 1, f"max-samples must be >= 1, got {max_samples}")
    parse_gamma(stop_gamma), parse_gamma(gamma)
    H, W, C = rig.image_shape
    if symmetric:
        require(tuple(rig.light_shape) == (H, W),
                f"a symmetric rig must have light_shape == (H, W) = {(H, W)}, got {tuple(rig.light_shape)}")
    max_rows, max_cols = sample_limits(rig, max_samples, symmetric=symmetric)
    require(max_rows >= 1 and max_cols >= 1,
            f"rig must have at least 2 pixels and 2 lights to leave one unsampled, got image {(H, W)} and lights {tuple(rig.light_shape)}")
    state = resume or AcquisitionState()
    if state.samples is not None:
        check_resume(state, rig, symmetric=symmetric)
    limits = {"eps": eps, "max_rows": max_rows, "max_cols": max_cols}
    stopped = None
    if state.history:
        last = state.history[-1]
        stopped = stop_reason(last.ratio, last.rows, last.cols, **limits)
    while stopped is None:
        t0 = time.perf_counter()
        current = state.samples
        r = 0 if current is None else len(current.pixels)
        c = 0 if current is None else len(current.lights)
        add_rows, add_cols = next_batch_sizes(r, c, batch_rows=batch_rows, batch_cols=batch_cols, max_rows=max_rows,
                                              max_cols=max_cols, symmetric=symmetric)
        iteration = len(state.history) + 1
        capture_time = _CaptureClock(rig)
        samples = capture_batch(capture_time, current, rows=add_rows, cols=add_cols, seed=seed, iteration=iteration,
                                symmetric=symmetric, light_positions=light_positions)
        record = iteration_record(samples, iteration, stop_gamma=stop_gamma, seed=seed, align_rows=align_rows,
                                  started=t0, capture_seconds=capture_time.seconds)
        state = AcquisitionState(samples, state.history + (record,))
        if on_iteration is not None:
            on_iteration(record, state)
        stopped = stop_reason(record.ratio, record.rows, record.cols, **limits)
    final = aligned(state.samples) if align_rows else state.samples
    model = kernel_nystrom(final, gamma=gamma, seed=seed) if fit_model else None
    return Acquisition(final, state.history, stopped, model)


# ---- the target rule: stop on the error the user asked for (issue 16) -----------------------------

#: The target rule's defaults (``relume acquire`` without ``--eps``): stop once the held-out estimate
#: of eq 15 reaches 5 %, and at most 400 images (a budget cap where it never does).
DEFAULT_TARGET_ERROR = 0.05
DEFAULT_MAX_IMAGES = 400
#: Images per iteration of the target rule: 20, the paper's batch (10 rows and 10 columns).
DEFAULT_TARGET_BATCH = 20
#: "Stops improving": the best estimate of the last this-many iterations is not below
#: :data:`IMPROVEMENT` times the best before them. Three batches of 20 images are 60 images that
#: bought less than 1 %: the estimate has reached the noise floor of the data (frozen Monte Carlo
#: noise, or the interpolation's limit) and more images would not pay.
STALL_ITERATIONS = 3
IMPROVEMENT = 0.99

STOPPED_TARGET = "target-error"
STOPPED_MAX_IMAGES = "max-images"
STOPPED_NO_IMPROVEMENT = "no-improvement"

#: The target rule probes whether rows pay (:func:`relume.core.method.probe_rows`) from
#: :data:`relume.core.method.PROBE_MIN_LIGHTS` lights on, and again each time the lights have grown
#: by this factor since the last probe: the probe costs two kernel Nyström fits, and its answer
#: changes slowly with the budget.
PROBE_GROWTH = 1.25

#: Methods the target rule can force (``relume acquire --method``); ``default`` chooses.
TARGET_METHODS = ("default", "interpolation", "kernel-nystrom", "smooth-nystrom")


def target_stop(history, *, target_error: float, max_images: int, images: int, at_rig_limit: bool,
                stall: bool = True) -> str | None:
    """Why the target rule stops after the last iteration of ``history``, or None to go on.

    ``stall`` off: the estimate no longer improving is no reason to stop.

    Returns
    -------
    {"target-error", "max-images", "no-improvement", "max-samples"} or None
        In that order: the last estimate is at most ``target_error``; ``images`` reached
        ``max_images``; the best estimate of the last :data:`STALL_ITERATIONS` iterations is not
        below :data:`IMPROVEMENT` times the best before them; the rig has nothing left to sample.
    """
    est = [float("nan") if it.estimated_error is None else float(it.estimated_error) for it in history]
    if est and np.isfinite(est[-1]) and est[-1] <= target_error:
        return STOPPED_TARGET
    if images >= max_images:
        return STOPPED_MAX_IMAGES
    finite = [e if np.isfinite(e) else np.inf for e in est]
    if stall and len(finite) > STALL_ITERATIONS and np.isfinite(min(finite[:-STALL_ITERATIONS])):
        if min(finite[-STALL_ITERATIONS:]) > IMPROVEMENT * min(finite[:-STALL_ITERATIONS]):
            return STOPPED_NO_IMPROVEMENT
    if at_rig_limit:
        return STOPPED_MAX_SAMPLES
    return None


def _columns_only(current: Samples | None, new_columns: np.ndarray, lights: np.ndarray, image_shape, light_shape,
                  symmetric: bool) -> Samples:
    """``current`` extended by columns only (no new rows)."""
    n = int(np.prod(light_shape))
    if current is None:
        rows = None if symmetric else np.zeros((0, n), np.float32)
        pixels = lights.copy() if symmetric else np.zeros(0, np.int64)
        return Samples(new_columns, rows, pixels, lights, tuple(image_shape), tuple(light_shape), symmetric)
    batch = Samples(new_columns, None if symmetric else np.zeros((0, n), np.float32),
                    lights.copy() if symmetric else np.zeros(0, np.int64), lights, tuple(image_shape),
                    tuple(light_shape), symmetric)
    return merge_samples(current, batch)


def rows_refuted(samples: Samples | None, chosen: str | None, *, method: str) -> bool:
    """Whether the measured rows lost: a ``default`` capture holds rows and its model is interpolation.

    relume's default buys rows only after the columns-only probe (:func:`relume.core.method.probe_rows`)
    said they pay. If, with the rows the rig actually returned, relume's choice
    (:func:`relume.core.method.relume_default`, which keeps kernel Nyström unless interpolation's
    estimate is clearly lower) is interpolation, the rows did not pay, and the next batches go to
    columns. ``chosen`` is the last model's ``info["method"]``.
    """
    return (method == "default" and samples is not None and not samples.symmetric and len(samples.pixels) > 0
            and chosen == "interpolation")


def interpolation_ahead(model: Model, margin: float) -> bool:
    """Whether a :func:`relume.core.method.relume_default` model's interpolation candidate has an
    estimate below every row fit's by more than ``margin`` (a log ratio), from ``info["candidates"]``
    (:func:`relume.core.method.interpolation_beats_rows`)."""
    from ..core.method import ROW_METHODS, interpolation_beats_rows

    cand = {k: (np.inf if v is None else v) for k, v in (model.info.get("candidates") or {}).items()}
    if "interpolation" not in cand or not any(m in cand for m in ROW_METHODS):
        return False
    return interpolation_beats_rows(cand, margin=margin)


def fit_current(samples: Samples, coordinates: np.ndarray, *, method: str, gamma="auto", seed: int = 0,
                refuted: bool = False) -> Model | None:
    """The model the target rule would stop with now, and its held-out estimate (``info``), or None.

    ``interpolation`` (or no rows yet): the columns interpolated
    (:func:`relume.core.interpolation.interpolation_model`); ``kernel-nystrom``: the paper's method;
    ``smooth-nystrom``: the smoothed row fit (:func:`relume.core.smooth_nystrom.smooth_nystrom`);
    ``default``: :func:`relume.core.method.relume_default`, interpolation or a row fit by their estimates,
    or, once the measured rows are ``refuted`` (:func:`rows_refuted`), interpolation in kernel space
    (the rows kept as measured): rows that lost are not fitted again. None while too few lights are
    sampled to interpolate from.
    """
    from ..core.interpolation import interpolation_model
    from ..core.method import relume_default

    has_rows = samples.symmetric or len(samples.pixels) > 0
    if len(samples.lights) < coordinates.shape[1] + 1 and not (has_rows and method != "interpolation" and not refuted):
        return None
    if method == "kernel-nystrom" and has_rows:
        model = kernel_nystrom(samples, gamma=gamma, seed=seed)
        model.info["method"] = "kernel-nystrom"
        return model
    if method == "smooth-nystrom" and has_rows:
        from ..core.method import smooth_gammas
        from ..core.smooth_nystrom import smooth_nystrom

        return smooth_nystrom(samples, coordinates, seed=seed, gammas=smooth_gammas(gamma))
    if method == "interpolation" or not has_rows or (refuted and not samples.symmetric):
        rows = None if samples.symmetric or not len(samples.pixels) else samples.rows
        pixels = None if rows is None else samples.pixels
        model = interpolation_model(samples.columns, samples.lights, samples.image_shape, samples.light_shape, coordinates,
                                    rows=rows, pixels=pixels, seed=seed, gamma="auto" if method == "default" else "plain")
        model.info["method"] = "interpolation"
        return model
    return relume_default(samples, coordinates, gamma=gamma, seed=seed)


def acquire_to_target(rig, *, target_error: float = DEFAULT_TARGET_ERROR, max_images: int = DEFAULT_MAX_IMAGES,
                      batch: int = DEFAULT_TARGET_BATCH, method: str = "default", seed: int = 0, gamma="auto",
                      symmetric: bool = False, light_positions: np.ndarray | None = None,
                      resume: AcquisitionState | None = None,
                      on_iteration: Callable[[Iteration, AcquisitionState], None] | None = None,
                      align_rows: bool = True, stop_on_estimate: bool = True) -> Acquisition:
    """Capture until the held-out estimate of eq 15 reaches ``target_error`` (the target rule).

    Every iteration adds ``batch`` images, then fits the model it would stop with
    (:func:`fit_current`) and records its held-out estimate. Where the images go:

    - ``default``: columns (lights of the Sobol sequence) while the columns alone say rows do not
      pay (:func:`relume.core.method.probe_rows`, run once 16 lights are in); once they say rows
      pay, rows (pixels by k-means) until ``r = c``, then half rows and half columns (the
      paper's split). Every iteration's model is interpolation or a row fit (the smoothed one, or
      kernel Nyström), chosen by their held-out estimates (:func:`relume.core.method.relume_default`). The probe sees only
      the columns, so it cannot see how noisy the rig's rows are (a reciprocal render at a high
      light resolution has about one path per entry): once the measured rows are in and the
      choice still goes to interpolation, no more rows are bought (:func:`rows_refuted`), in
      this run or a resumed one.
    - ``interpolation``: columns only. ``kernel-nystrom``, ``smooth-nystrom``: half rows, half
      columns, from the start.
    - A symmetric rig: columns only (its rows are its columns); default chooses as above.

    It stops (:func:`target_stop`) when the estimate reaches ``target_error``, at ``max_images``
    (the last batch trimmed to fit), when the estimate stops improving (less than 1 % over the
    last three iterations), or when the rig has nothing left to sample. With ``stop_on_estimate``
    off only the last two stop it: ``relume evaluate --budget B`` runs this very loop to ``B``
    images, so that it measures what ``relume acquire --max-images B`` captures.

    Parameters
    ----------
    rig : Rig
    target_error : float in (0, 1), keyword-only
    max_images : int, keyword-only
    batch : int, keyword-only
        Images per iteration (at least 2).
    method : {"default", "interpolation", "kernel-nystrom", "smooth-nystrom"}, keyword-only
    seed, gamma, symmetric, light_positions, resume, on_iteration, align_rows : keyword-only
        As for :func:`acquire`.

    Returns
    -------
    Acquisition
        ``stopped`` one of ``"target-error"``, ``"max-images"``, ``"no-improvement"``,
        ``"max-samples"``; ``model.info["method"]`` the method chosen.
    """
    from ..core.interpolation import light_coordinates

    require(np.isfinite(target_error) and 0 < target_error < 1, f"target-error must be a number in (0, 1), got {target_error}")
    require(int(max_images) >= 2, f"max-images must be >= 2, got {max_images}")
    require(int(batch) >= 2, f"batch of images must be >= 2, got {batch}")
    require(method in TARGET_METHODS, f"method must be one of {', '.join(TARGET_METHODS)}, got {method!r}")
    parse_gamma(gamma)
    H, W, C = rig.image_shape
    light_shape = tuple(rig.light_shape)
    n = int(np.prod(light_shape))
    if symmetric:
        require(light_shape == (H, W), f"a symmetric rig must have light_shape == (H, W) = {(H, W)}, got {light_shape}")
    max_rows, max_cols = sample_limits(rig, None, symmetric=symmetric)
    require(max_cols >= 3, f"rig must have at least 4 lights for the target rule (interpolation needs 3), got {n}; use --eps")
    coordinates = light_coordinates(light_shape, light_positions)
    state = resume or AcquisitionState()
    if state.samples is not None:
        check_resume(state, rig, symmetric=symmetric)
    max_images = int(max_images)

    def images_of(s: Samples | None) -> int:
        if s is None:
            return 0
        return len(s.lights) if s.symmetric else len(s.lights) + len(s.pixels)

    def stop_of(s: Samples | None, history) -> str | None:
        if not history:
            return None
        r = 0 if s is None or s.symmetric else len(s.pixels)
        c = 0 if s is None else len(s.lights)
        # Columns exhausted: done unless rows are being spent (rows that did not pay are not bought now).
        full = c >= max_cols and (symmetric or method == "interpolation" or not rows_pay or r >= max_rows)
        return target_stop(history, target_error=target_error if stop_on_estimate else -1.0, max_images=max_images,
                           images=images_of(s), at_rig_limit=full, stall=stop_on_estimate)

    model = None
    probed, last_probe = 0, None  # the light count of the last probe, and its record
    last_method = state.history[-1].method if state.history else None
    refuted = rows_refuted(state.samples, last_method, method=method)  # a resumed capture keeps the verdict
    rows_pay = method in ("kernel-nystrom", "smooth-nystrom") or (state.samples is not None and not symmetric and len(state.samples.pixels) > 0
                                              and not refuted)
    stopped = stop_of(state.samples, state.history)
    while stopped is None:
        t0 = time.perf_counter()
        current = state.samples
        r = 0 if current is None or symmetric else len(current.pixels)
        c = 0 if current is None else len(current.lights)
        room = max_images - images_of(current)
        size = min(int(batch), room)
        if (method == "default" and not rows_pay and not refuted and not symmetric and current is not None
                and c >= PROBE_MIN_LIGHTS and c >= PROBE_GROWTH * probed):
            from ..core.method import probe_rows

            probe = probe_rows(current.columns, current.lights, (H, W, C), coordinates, gamma=gamma, seed=seed)
            rows_pay, probed, last_probe = probe.rows_pay, c, probe.record()
        if symmetric or not rows_pay:
            add_rows, add_cols = 0, size
        elif r < c and method == "default":
            add_rows, add_cols = size, 0
        else:
            add_rows, add_cols = size // 2, size - size // 2
        add_cols = min(add_cols, max_cols - c)
        add_rows = min(add_rows, max_rows - r)
        if add_rows == 0 and add_cols == 0:  # one kind is exhausted: spend the batch on the other
            add_cols = min(size, max_cols - c)
            add_rows = 0 if symmetric or not rows_pay else min(size - add_cols, max_rows - r)
        iteration = len(state.history) + 1
        clock = _CaptureClock(rig)
        samples = current
        if add_cols:
            lights = next_batch_lights(light_shape, current, add_cols, seed=seed, light_positions=light_positions)
            images = np.asarray(clock.columns(lights), dtype=np.float32)
            require(images.shape == (len(lights), H, W, C),
                    f"rig columns must have shape (k, H, W, C) = {(len(lights), H, W, C)}, got {images.shape}")
            samples = _columns_only(current, np.ascontiguousarray(images.reshape(len(lights), H * W * C).T), lights,
                                    (H, W, C), light_shape, symmetric)
        if add_rows:
            pixels = next_batch_pixels(samples.columns, C, samples if len(samples.pixels) else None, add_rows, seed=seed,
                                       iteration=iteration)
            measured = np.asarray(clock.rows(pixels), dtype=np.float32)
            require(measured.shape == (len(pixels), C) + light_shape,
                    f"rig rows must have shape (k, C) + light_shape = {(len(pixels), C) + light_shape}, got {measured.shape}")
            samples = Samples(samples.columns, np.concatenate([samples.rows, measured.reshape(len(pixels) * C, n)]),
                              np.concatenate([samples.pixels, pixels]), samples.lights, (H, W, C), light_shape, False)
        final = aligned(samples) if align_rows and not symmetric and len(samples.pixels) else samples
        model = fit_current(final, coordinates, method=method, gamma=gamma, seed=seed, refuted=refuted)
        est = None if model is None else float(model.info.get("estimated_error", float("nan")))
        record = Iteration(iteration, 0 if symmetric else len(samples.pixels), len(samples.lights),
                           float("nan") if model is None else float(model.gamma), float("nan"), float("nan"), 0,
                           time.perf_counter() - t0, clock.seconds, estimated_error=est,
                           method=None if model is None else str(model.info.get("method", method)))
        state = AcquisitionState(samples, state.history + (record,))
        if rows_refuted(samples, record.method, method=method):
            refuted, rows_pay = True, False
        if on_iteration is not None:
            on_iteration(record, state)
        stopped = stop_of(samples, state.history)
    final = aligned(state.samples) if align_rows and not symmetric and len(state.samples.pixels) else state.samples
    if model is None:  # resumed at a stop, or never fitted
        model = fit_current(final, coordinates, method=method, gamma=gamma, seed=seed, refuted=refuted)
    require(model is not None, f"the target rule needs at least {coordinates.shape[1] + 1} lights to interpolate from, "
                               f"got {len(final.lights)}; raise --max-images or use --eps")
    return Acquisition(final, state.history, stopped, model, probe=last_probe)


class _CaptureClock:
    """A rig wrapper that adds up the time spent in its ``columns`` and ``rows``."""

    def __init__(self, rig):
        self._rig = rig
        self.image_shape = tuple(rig.image_shape)
        self.light_shape = tuple(rig.light_shape)
        self.seconds = 0.0

    def columns(self, lights):
        t0 = time.perf_counter()
        try:
            return self._rig.columns(lights)
        finally:
            self.seconds += time.perf_counter() - t0

    def rows(self, pixels):
        t0 = time.perf_counter()
        try:
            return self._rig.rows(pixels)
        finally:
            self.seconds += time.perf_counter() - t0


def check_resume(state: AcquisitionState, rig, *, symmetric: bool) -> None:
    """Raise :class:`InputError` unless a checkpoint's samples fit the rig."""
    s = state.samples
    require(tuple(s.image_shape) == tuple(rig.image_shape) and tuple(s.light_shape) == tuple(rig.light_shape),
            f"checkpoint must match the rig's image {tuple(rig.image_shape)} and lights {tuple(rig.light_shape)}, "
            f"got image {tuple(s.image_shape)} and lights {tuple(s.light_shape)}")
    require(bool(s.symmetric) == bool(symmetric), f"checkpoint must have symmetric={symmetric}, got {s.symmetric}")
    require(len(state.history) >= 1 and state.history[-1].cols == len(s.lights),
            "checkpoint history must end at its samples' light count")


# ---- checkpoints ---------------------------------------------------------------------------

def save_checkpoint(path, state: AcquisitionState, *, settings: dict | None = None, force: bool = False) -> None:
    """Write the loop's state to ``path`` (``.npz``, marked ``relume_output = "checkpoint"``) through
    :func:`relume.io.atomic.publish`: temporary file, fsync, rename; a file that is not a relume
    checkpoint is refused unless ``force``.

    Parameters
    ----------
    path : str or PathLike
    state : AcquisitionState
        Must hold samples (after at least one iteration).
    settings : dict, optional
        The loop's settings (seed, batches, ...), checked on resume by the caller.
    """
    s = state.samples
    require(s is not None, "checkpoint needs at least one captured batch")
    p = Path(path)
    meta = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
        "image_shape": list(s.image_shape), "light_shape": list(s.light_shape), "symmetric": bool(s.symmetric),
        "history": [it.record() for it in state.history], "settings": settings or {},
    }
    arrays = {"columns": s.columns, "pixels": s.pixels, "lights": s.lights, "meta": np.asarray(json.dumps(meta)),
              "relume_output": marker_array("checkpoint")}
    if not s.symmetric:
        arrays["rows"] = s.rows
    with publish(p, "checkpoint", force=force, what="--checkpoint") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


#: The fields of an :class:`Iteration` record and the JSON types a checkpoint may hold for them.
_ITERATION_INTS = ("iteration", "rows", "cols", "rank_fA")
_ITERATION_FLOATS = ("gamma", "rank_factor", "ratio", "seconds", "capture_seconds")


def _iteration_from_record(record, k: int, where: str) -> Iteration:
    """An :class:`Iteration` from a checkpoint's history entry ``k`` (0-based), checked."""
    fields = set(_ITERATION_INTS + _ITERATION_FLOATS)
    optional = {}
    if isinstance(record, dict):  # the target rule's fields (acquire_to_target)
        record = dict(record)
        if "estimated_error" in record:
            v = record.pop("estimated_error")
            require(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)),
                    f"{where}: history entry {k + 1}: estimated_error must be a number, got {v!r}")
            optional["estimated_error"] = v
        if "method" in record:
            v = record.pop("method")
            require(isinstance(v, str) and len(v) <= 40, f"{where}: history entry {k + 1}: method must be a short string, got {str(v)[:40]!r}")
            optional["method"] = v
    require(isinstance(record, dict) and set(record) == fields,
            f"{where}: history entry {k + 1} must be an iteration record with fields {sorted(fields)}, got {str(record)[:120]}")
    for key in _ITERATION_INTS:
        require(is_int(record[key]) and record[key] >= 0, f"{where}: history entry {k + 1}: {key} must be an integer >= 0, got {record[key]!r}")
    for key in _ITERATION_FLOATS:
        v = record[key]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and (key in ("rank_factor", "ratio") or np.isfinite(v))
        require(ok, f"{where}: history entry {k + 1}: {key} must be a number, got {v!r}")
    require(record["iteration"] == k + 1, f"{where}: history entry {k + 1} must be iteration {k + 1}, got {record['iteration']}")
    return Iteration(**{key: record[key] for key in _ITERATION_INTS + _ITERATION_FLOATS}, **optional)


def load_checkpoint(path) -> tuple[AcquisitionState, dict]:
    """Read and validate a checkpoint written by :func:`save_checkpoint`.

    Checked: the file is an ``.npz`` holding ``meta``, ``columns``, ``pixels``, ``lights`` (and
    ``rows`` unless symmetric), each member's claimed size against memory before it is read; the
    meta JSON (bounded depth) has this format and version, shapes, a history of iteration records
    numbered 1, 2, ... whose last one counts the samples, and settings; the arrays have integer
    indices in range and distinct, float values finite and non-negative, consistent shapes
    (:meth:`Samples.validate`).

    Returns
    -------
    state : AcquisitionState
    settings : dict

    Raises
    ------
    InputError
        If the file is not a checkpoint of this version or is damaged.
    """
    from ..io.checks import check_int_list, parse_json, read_npz_member

    where = f"checkpoint {str(path)!r}"
    recover_before_read(path)
    require(Path(path).is_file(), f"{where} must be a file written by relume acquire --checkpoint")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("meta", "columns", "pixels", "lights") if k not in z.files]
            require(not missing, f"{where} must hold arrays meta, columns, pixels and lights, missing {missing}")
            a = {k: read_npz_member(z, k, where) for k in ("meta", "columns", "pixels", "lights", "rows") if k in z.files}
    except InputError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, OSError, EOFError, ValueError
        raise InputError(f"{where} must be an acquire checkpoint (.npz), could not read it ({exc})") from None
    require(a["meta"].ndim == 0 and a["meta"].dtype.kind in "US", f"{where}: meta must be a JSON string")
    meta = parse_json(str(a["meta"]), f"{where}: meta", constants=True)
    require(isinstance(meta, dict) and meta.get("format") == CHECKPOINT_FORMAT and is_int(meta.get("version"))
            and meta.get("version") == CHECKPOINT_VERSION,
            f"{where} must be {CHECKPOINT_FORMAT!r} version {CHECKPOINT_VERSION}, "
            f"got {meta.get('format') if isinstance(meta, dict) else meta!r} version {meta.get('version') if isinstance(meta, dict) else None!r}")
    image_shape = check_int_list(meta.get("image_shape"), f"{where}: image_shape", lengths=(3,))
    light_shape = check_int_list(meta.get("light_shape"), f"{where}: light_shape", lengths=(1, 2))
    symmetric = meta.get("symmetric")
    require(isinstance(symmetric, bool), f"{where}: symmetric must be true or false, got {symmetric!r}")
    require(isinstance(meta.get("history"), list) and meta["history"], f"{where}: history must be a non-empty list of iterations")
    require(isinstance(meta.get("settings", {}), dict), f"{where}: settings must be a JSON object")
    history = tuple(_iteration_from_record(it, k, where) for k, it in enumerate(meta["history"]))
    for name, kinds in (("columns", "f"), ("rows", "f"), ("pixels", "iu"), ("lights", "iu")):
        if name in a:
            require(a[name].dtype.kind in kinds, f"{where}: {name} must be {'floating point' if kinds == 'f' else 'integers'}, got dtype {a[name].dtype}")
    require(symmetric or "rows" in a, f"{where} must hold rows (it is not symmetric)")
    columns = np.asarray(a["columns"], dtype=np.float32)
    rows = None if symmetric else np.asarray(a["rows"], dtype=np.float32)
    pixels, lights = a["pixels"].astype(np.int64), a["lights"].astype(np.int64)
    try:
        # the target rule's captures start with columns alone (acquire_to_target)
        samples = Samples(columns, rows, pixels, lights, image_shape, light_shape, symmetric).validate(rows_required=False)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    last = history[-1]
    require(last.cols == len(lights) and (symmetric or last.rows == len(pixels)),
            f"{where}: its last iteration must count its samples (r={len(pixels)}, c={len(lights)}), got r={last.rows}, c={last.cols}")
    return AcquisitionState(samples, history), meta.get("settings", {})


def rig_identity(rig_spec: str, opened) -> dict:
    """What a checkpoint records to tell the rig it was made on from another of the same shape.

    A dataset: its content hash (:func:`relume.io.datasets.dataset_identity`); a scene: its spec and
    the renderer's parameters (scene, size, spp, seed, light plane); a capture session: its folder
    and settings; any other rig: its spec and description.
    """
    scheme, _, rest = str(rig_spec).partition(":")
    if scheme == "dataset":
        from ..io.datasets import dataset_identity

        return dataset_identity(rest)
    identity = {"kind": scheme, "spec": str(rig_spec), "description": opened.description}
    if scheme == "session":
        identity["path"] = str(Path(rest).resolve())
    return json.loads(json.dumps(identity, default=str))


def check_resume_settings(saved: dict, settings: dict, checkpoint) -> None:
    """Raise :class:`InputError` unless a checkpoint's settings are this run's.

    The rig's identity is compared without the dataset's path (a dataset moved or copied is the
    same dataset); the message names what differs. A checkpoint made before the sample choice
    was removed records ``selection``: ``"paper"`` is this run's choice, ``"volume"`` is refused.
    """
    where = f"checkpoint {str(checkpoint)!r}"
    if saved.get("selection") == "volume":
        raise InputError(f"{where} was made with the volume-maximising sample choice (--selection volume), which "
                         "relume no longer has; use another --checkpoint file")
    if saved.get("selection") == "paper":
        saved = {k: v for k, v in saved.items() if k != "selection"}

    def comparable(d: dict) -> dict:
        d = json.loads(json.dumps(d, default=str))
        rig = d.get("rig")
        if isinstance(rig, dict) and rig.get("kind") == "dataset":
            d["rig"] = {k: v for k, v in rig.items() if k != "path"}
        return d

    a, b = comparable(saved), comparable(settings)
    if a == b:
        return
    old, new = saved.get("rig"), settings.get("rig")
    if isinstance(new, dict) and comparable({"rig": old}) != comparable({"rig": new}):
        if new.get("kind") == "dataset" and isinstance(old, dict) and old.get("kind") == "dataset":
            raise InputError(f"{where} must resume on the dataset it was made on, {old.get('path')!r} (content "
                             f"{str(old.get('content'))[:12]}), got {new.get('path')!r} (content {new['content'][:12]}); "
                             "use another --checkpoint file")
        what = old.get("spec", old.get("path", old)) if isinstance(old, dict) else old
        raise InputError(f"{where} must resume on the rig it was made on, {str(what)[:120]!r}, got "
                         f"{str(new.get('spec', new.get('path')))[:120]!r}; use another --checkpoint file")
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    diffs = ", ".join(f"{k} {str(a.get(k))[:40]} (now {str(b.get(k))[:40]})" for k in keys)
    raise InputError(f"{where} must come from the same rig and settings, got {diffs}; use another --checkpoint file")
