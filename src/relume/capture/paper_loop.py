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

The loop is resumable: :class:`~relume.capture.checkpoint.AcquisitionState` (the samples so far and
the history) can be saved after every iteration with :func:`relume.capture.checkpoint.save_checkpoint`
and passed back as ``resume`` (:mod:`relume.capture.checkpoint`). The target rule, ``relume acquire``'s
default, is the other loop over these steps (:mod:`relume.capture.target_loop`); the sample algebra
both use is :mod:`relume.capture.sample_sets` (docs/acquisition.md, "What is built").

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, Figure 3 and equation 12.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import require
from ..core.kernel import kernel_map
from ..core.method import estimate_gamma, kernel_nystrom, parse_gamma
from ..core.metrics import rank_at_energy
from ..core.nystrom import Model
from ..core.samples import Samples
from .checkpoint import AcquisitionState, Iteration, check_resume
from .rigs.base import column_noise_of
from .sample_sets import aligned, merge_samples
from .sampling import kmeans_pixels, next_lights, pixel_features

#: The paper's batch sizes and threshold (section 5: "we capture a batch of 10 rows and 10 columns
#: in each adaptive capture step and experimentally set the threshold as ε = 0.05").
DEFAULT_BATCH = 10
DEFAULT_EPS = 0.05

#: The stopping rule's kernel: the paper's own estimator (eq 12-14), whose f the rule's e_r is defined on.
DEFAULT_STOP_GAMMA = "paper"

STOPPED_THRESHOLD = "threshold"
STOPPED_MAX_SAMPLES = "max-samples"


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
    #: Images taken beyond the samples (the default's multiplexing check on a pattern rig, or the
    #: pattern capture it chose: :mod:`relume.capture.pattern_default`).
    extra_images: int = 0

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
        return (self.rows + self.cols if not self.samples.symmetric else self.cols) + int(self.extra_images)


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
                    (H, W, C), light_shape, False, column_noise=column_noise_of(rig, lights))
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
        Scale the rows to the columns (:func:`relume.capture.sample_sets.aligned`) first.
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
        Scale the rows per channel to the columns on ``A`` (:func:`relume.capture.sample_sets.row_scale`) before the stopping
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
    parse_gamma(stop_gamma, "stop-gamma"), parse_gamma(gamma)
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
        capture_time = CaptureClock(rig)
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


class CaptureClock:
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

    def column_noise(self, lights):
        """The wrapped rig's measure of its last columns' noise, if it has one (:func:`~relume.capture.rigs.base.column_noise_of`)."""
        measure = getattr(self._rig, "column_noise", None)
        return measure(lights) if callable(measure) else None

    def rows(self, pixels):
        t0 = time.perf_counter()
        try:
            return self._rig.rows(pixels)
        finally:
            self.seconds += time.perf_counter() - t0
