"""The target rule of ``relume acquire`` (issue 16): capture until the held-out estimate of eq 15
reaches the error the user asked for, and its row policy (when rows are bought, when they are refuted).

Every iteration adds a batch of images, fits the model it would stop with (:func:`fit_current`)
and records its held-out estimate; :func:`target_stop` says when to stop. Where the images go is
the row policy: columns while the columns-only probe (:func:`relume.core.method.probe_rows`) says
rows do not pay, rows once it says they do, and no more rows once the measured ones lose to
interpolation (:func:`rows_refuted`); the capture still ends on the best fit of everything it
holds, rows included. ``relume evaluate --budget`` runs this very loop, so that it
measures what ``relume acquire`` captures. The steps (lights, pixels, limits) are the paper's loop's
(:mod:`relume.capture.paper_loop`).

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, Figure 3 and equation 15.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

import numpy as np

from ..errors import require
from ..core.method import PROBE_MIN_LIGHTS, kernel_nystrom, parse_gamma
from ..core.nystrom import Model
from ..core.samples import Samples
from .checkpoint import AcquisitionState, Iteration, check_resume
from ..core.multiplexing import MIN_CHECK_IMAGES
from .pattern_default import arnoldi_to_target, hadamard_to_target, has_dual, needs_check, run_check
from .paper_loop import STOPPED_MAX_SAMPLES, Acquisition, CaptureClock, next_batch_lights, next_batch_pixels, sample_limits
from .rigs.base import column_noise_of
from .sample_sets import aligned, merge_samples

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
#: The target is below one capture's measured noise and the estimate's trend says it is not
#: reached within the images allowed: below what the noise allows (:func:`noise_floor` says where).
STOPPED_NOISE_FLOOR = "noise-floor"
#: Iterations the trend of :func:`projected_images` is fitted to (the last ones).
TREND_ITERATIONS = 4
#: The one-sided level at which the noise-floor stop reads the trend: it stops only where even the
#: steepest exponent the trend's points allow at this level (Student's t over their residuals, the
#: held-out estimates being noisy from one iteration to the next) does not reach the target in time.
TREND_LEVEL = 0.95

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
    {"target-error", "max-images", "noise-floor", "no-improvement", "max-samples"} or None
        In that order: the last estimate is at most ``target_error``; ``images`` reached
        ``max_images``; ``"noise-floor"``: the target is below one capture's measured noise
        (``estimated_noise``) and the trend of the estimates (:func:`projected_images`, at its
        steepest at :data:`TREND_LEVEL`) does not reach it within ``max_images``, or they stall; ``"no-improvement"``: the best estimate of
        the last :data:`STALL_ITERATIONS` iterations is not below :data:`IMPROVEMENT` times the
        best before them; the rig has nothing left to sample.
    """
    est = [float("nan") if it.estimated_error is None else float(it.estimated_error) for it in history]
    if est and np.isfinite(est[-1]) and est[-1] <= target_error:
        return STOPPED_TARGET
    if images >= max_images:
        return STOPPED_MAX_IMAGES
    noise = getattr(history[-1], "estimated_noise", None)
    noisy = stall and noise is not None and np.isfinite(noise) and noise > target_error
    extra = max(0, images - _images(history[-1]))  # images beside the samples (the default's multiplexing check)
    if (noisy and len(history) >= TREND_ITERATIONS
            and projected_images(history, target_error, level=TREND_LEVEL)[0] + extra > max_images):
        return STOPPED_NOISE_FLOOR
    if stall and estimates_stalled(est):
        return STOPPED_NOISE_FLOOR if noisy else STOPPED_NO_IMPROVEMENT
    if at_rig_limit:
        return STOPPED_MAX_SAMPLES
    return None


def _images(it) -> int:
    return int(it.rows) + int(it.cols)


def estimates_stalled(estimates) -> bool:
    """"Stops improving", on a list of estimates (one per iteration, None or NaN where an iteration
    has none): the best of the last :data:`STALL_ITERATIONS` is not below :data:`IMPROVEMENT` times
    the best before them (and some iteration before them has an estimate)."""
    finite = [float(e) if e is not None and np.isfinite(e) else np.inf for e in estimates]
    if len(finite) <= STALL_ITERATIONS or not np.isfinite(min(finite[:-STALL_ITERATIONS])):
        return False
    return min(finite[-STALL_ITERATIONS:]) > IMPROVEMENT * min(finite[:-STALL_ITERATIONS])


def projected_images(history, target_error: float, *, level: float | None = None) -> tuple[float, float]:
    """Where the estimates' trend reaches ``target_error``: a power law ``e ∝ S^-a`` through the last
    :data:`TREND_ITERATIONS` iterations' estimates against their images ``S`` (least squares in logs;
    the estimator's own model of a capture's growth, :func:`relume.core.holdout.extrapolated_error`).

    Parameters
    ----------
    history : sequence of Iteration
    target_error : float
    level : float in (0, 1), keyword-only, optional
        Read the trend at its steepest at this one-sided level instead of at its fit: ``a`` plus
        Student's ``t`` quantile (``len - 2`` degrees of freedom) times the slope's standard error
        from the residuals. The estimates of successive iterations are noisy (an estimate may rise
        as images are added), and a fit through four of them says little about where they go;
        ``(nan, nan)`` with fewer than 3 points (no residual to measure that by).

    Returns
    -------
    (float, float)
        The images at which the trend reaches the target (inf where it does not fall), and the
        exponent ``a``; ``(nan, nan)`` with fewer than 2 finite estimates.
    """
    pts = [(_images(it), float(it.estimated_error)) for it in history[-TREND_ITERATIONS:]
           if it.estimated_error is not None and np.isfinite(it.estimated_error) and it.estimated_error > 0 and _images(it) > 0]
    if len(pts) < 2 or len({p for p, _ in pts}) < 2:
        return float("nan"), float("nan")
    x, y = np.log([p for p, _ in pts]), np.log([e for _, e in pts])
    slope, intercept = np.polyfit(x, y, 1)
    a = -float(slope)
    if level is not None:
        from scipy.stats import t as student_t

        if len(pts) < 3:
            return float("nan"), float("nan")
        residuals = y - (slope * x + intercept)
        se = float(np.sqrt(np.sum(residuals**2) / (len(pts) - 2) / np.sum((x - x.mean()) ** 2)))
        a += float(student_t.ppf(level, len(pts) - 2)) * se
    if a <= 0:
        return float("inf"), a
    S, e = pts[-1]
    return float(S * (e / target_error) ** (1.0 / a)), a


def noise_floor(history, max_images: int | None = None) -> float | None:
    """The error the captures' noise leaves within ``max_images``: the estimates' trend
    (:func:`projected_images`) read there, never above the least estimate of eq 15 against the
    clean transport in ``history``; that least estimate without ``max_images`` or a trend.
    None if no estimate is finite."""
    est = [float(it.estimated_error) for it in history if it.estimated_error is not None and np.isfinite(it.estimated_error)]
    if not est:
        return None
    least = min(est)
    if max_images is None:
        return least
    _, a = projected_images(history, least)
    last = history[-1]
    if not np.isfinite(a) or a <= 0 or last.estimated_error is None or not np.isfinite(last.estimated_error):
        return least
    return float(min(least, last.estimated_error * (max_images / _images(last)) ** (-a)))


def _columns_only(current: Samples | None, new_columns: np.ndarray, lights: np.ndarray, image_shape, light_shape,
                  symmetric: bool, column_noise: np.ndarray | None = None) -> Samples:
    """``current`` extended by columns only (no new rows); ``column_noise`` ``(m, k)``: the new columns' noise, if measured."""
    n = int(np.prod(light_shape))
    noise = None if symmetric else column_noise
    batch = Samples(new_columns, None if symmetric else np.zeros((0, n), np.float32),
                    lights.copy() if symmetric else np.zeros(0, np.int64), lights, tuple(image_shape),
                    tuple(light_shape), symmetric, column_noise=noise)
    return batch if current is None else merge_samples(current, batch)


def rows_refuted(samples: Samples | None, chosen: str | None, *, method: str) -> bool:
    """Whether the measured rows lost: a ``default`` capture holds rows and its model is interpolation.

    relume's default buys rows only after the columns-only probe (:func:`relume.core.method.probe_rows`)
    said they pay. If, with the rows the rig actually returned, relume's choice
    (:func:`relume.core.method.relume_default`, which keeps kernel Nyström unless interpolation's
    estimate is clearly lower) is interpolation, the rows did not pay, and the next batches go to
    columns. ``chosen`` is the last model's ``method``.
    """
    return (method == "default" and samples is not None and not samples.symmetric and len(samples.pixels) > 0
            and chosen == "interpolation")


def interpolation_ahead(model: Model, margin: float) -> bool:
    """Whether a :func:`relume.core.method.relume_default` model's interpolation candidate has an
    estimate below every row fit's by more than ``margin`` (a log ratio), from its ``candidates``
    (:func:`relume.core.method.interpolation_beats_rows`)."""
    from ..core.method import ROW_METHODS, interpolation_beats_rows

    cand = {k: (np.inf if v is None else v) for k, v in model.candidates.items()}
    if "interpolation" not in cand or not any(m in cand for m in ROW_METHODS):
        return False
    return interpolation_beats_rows(cand, margin=margin)


def fit_current(samples: Samples, coordinates: np.ndarray, *, method: str, gamma="auto", seed: int = 0,
                refuted: bool = False) -> Model | None:
    """The model the target rule would stop with now, and its held-out estimate (``estimated_error``), or None.

    ``interpolation`` (or no rows yet): the columns interpolated
    (:func:`relume.core.interpolation.interpolation_model`); ``kernel-nystrom``: the paper's method;
    ``smooth-nystrom``: the smoothed row fit (:func:`relume.core.smooth_nystrom.smooth_nystrom`);
    ``default``: :func:`relume.core.method.relume_default`, interpolation or a row fit by their estimates,
    or, once the measured rows are ``refuted`` (:func:`rows_refuted`), interpolation in kernel space
    (the rows kept as measured): rows that lost are not fitted again while the capture goes on
    (:func:`acquire_to_target` fits them once more at its end). None while too few lights are
    sampled to interpolate from.
    """
    from ..core.interpolation import interpolation_model
    from ..core.method import relume_default

    has_rows = samples.symmetric or len(samples.pixels) > 0
    if len(samples.lights) < coordinates.shape[1] + 1 and not (has_rows and method != "interpolation" and not refuted):
        return None
    if method == "kernel-nystrom" and has_rows:
        return kernel_nystrom(samples, gamma=gamma, seed=seed).with_info(method="kernel-nystrom")
    if method == "smooth-nystrom" and has_rows:
        from ..core.method import smooth_gammas
        from ..core.smooth_nystrom import smooth_nystrom

        return smooth_nystrom(samples, coordinates, seed=seed, gammas=smooth_gammas(gamma))
    if method == "interpolation" or not has_rows or (refuted and not samples.symmetric):
        rows = None if samples.symmetric or not len(samples.pixels) else samples.rows
        pixels = None if rows is None else samples.pixels
        return interpolation_model(samples.columns, samples.lights, samples.image_shape, samples.light_shape, coordinates,
                                   rows=rows, pixels=pixels, seed=seed, gamma="auto" if method == "default" else "plain",
                                   column_noise=samples.column_noise)
    return relume_default(samples, coordinates, gamma=gamma, seed=seed)


def acquire_to_target(rig, *, target_error: float = DEFAULT_TARGET_ERROR, max_images: int = DEFAULT_MAX_IMAGES,
                      batch: int = DEFAULT_TARGET_BATCH, method: str = "default", seed: int = 0, gamma="auto",
                      symmetric: bool = False, light_positions: np.ndarray | None = None,
                      resume: AcquisitionState | None = None,
                      on_iteration: Callable[[Iteration, AcquisitionState], None] | None = None,
                      align_rows: bool = True, stop_on_estimate: bool = True,
                      progress: Callable[[str], None] | None = None) -> Acquisition:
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
      this run or a resumed one, and the iterations after fit interpolation alone; the model the
      capture ends with is :func:`relume.core.method.relume_default`'s choice among every
      candidate on all it holds (with the columns added since, the refuted rows' fit can win),
      unless the capture stopped on the target and that choice's estimate does not reach it.
    - ``interpolation``: columns only. ``kernel-nystrom``, ``smooth-nystrom``: half rows, half
      columns, from the start.
    - A symmetric rig: columns only (its rows are its columns); default chooses as above.
    - ``default`` on a rig that shows light patterns and does not declare its noise
      (:func:`relume.capture.pattern_default.needs_check`): before the first batch, the multiplexing
      check (two columns, the first of the capture, and four pattern images, counted); where it
      says multiplexing gains, the capture goes on under light patterns (not resumable): optical
      Arnoldi where the rig has the dual setup (:func:`relume.capture.pattern_default.arnoldi_to_target`),
      else Hadamard patterns (:func:`relume.capture.pattern_default.hadamard_to_target`), scored on
      probes every batch until the target; else as above.

    It stops (:func:`target_stop`) when the estimate reaches ``target_error``, at ``max_images``
    (the last batch trimmed to fit), when the estimate stops improving (less than 1 % over the
    last three iterations: ``"noise-floor"`` where the captures' noise is measured, the target
    below what it allows, :func:`noise_floor`), or when the rig has nothing left to sample. The
    estimate is against the clean transport (:mod:`relume.core.noise_estimate`: the noise measured
    on the block ``A``, which the rows and the columns both measure, removed from the held-out
    scores), so the rule stops on the error of the transport, not of the noisy images. With ``stop_on_estimate``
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
        As for :func:`relume.capture.paper_loop.acquire`.
    progress : callable (str) -> None, optional, keyword-only
        The multiplexing check's line (where the default runs it) and a line per step of a pattern
        capture the default chose (``on_iteration`` reports the column/row iterations).

    Returns
    -------
    Acquisition
        ``stopped`` one of ``"target-error"``, ``"max-images"``, ``"noise-floor"``, ``"no-improvement"``,
        ``"max-samples"``; ``model.method`` the method chosen.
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
        extra = 0 if state.pattern_check is None else int(state.pattern_check["images"])
        if s is None:
            return extra
        return extra + (len(s.lights) if s.symmetric else len(s.lights) + len(s.pixels))

    def stop_of(s: Samples | None, history) -> str | None:
        if not history:
            return None
        r = 0 if s is None or s.symmetric else len(s.pixels)
        c = 0 if s is None else len(s.lights)
        # Columns exhausted: done unless rows are being spent (rows that did not pay are not bought now).
        full = c >= max_cols and (symmetric or method == "interpolation" or not rows_pay or r >= max_rows)
        return target_stop(history, target_error=target_error if stop_on_estimate else -1.0, max_images=max_images,
                           images=images_of(s), at_rig_limit=full, stall=stop_on_estimate)

    if (method == "default" and state.samples is None and max_images >= MIN_CHECK_IMAGES
            and needs_check(rig, symmetric=symmetric)):
        lights = next_batch_lights(light_shape, None, 2, seed=seed, light_positions=light_positions)
        checked = run_check(rig, lights, seed=seed)
        two = _columns_only(None, checked.columns, checked.lights, (H, W, C), light_shape, symmetric)
        # optical Arnoldi, the best pattern method measured, where the rig has its dual setup; else Hadamard
        dual = has_dual(rig)
        if progress is not None:
            c = checked.check
            then = ("capturing columns and rows" if not c.multiplex
                    else "capturing under optical Arnoldi's patterns" if dual else "capturing under Hadamard patterns")
            progress(f"multiplexing check: noise {c.bright_noise:.3g} under half the lights, {c.dim_noise:.3g} under "
                     f"one or two; gain {c.gain:.3g}: {then}")
        if checked.check.multiplex:
            to_target = arnoldi_to_target if dual else hadamard_to_target
            pattern_model, history, stopped = to_target(rig, checked, max_images=max_images, target_error=target_error,
                                                        batch=batch, seed=seed, stop_on_estimate=stop_on_estimate,
                                                        progress=progress, stall=estimates_stalled)
            return Acquisition(two, history, stopped, pattern_model, extra_images=int(pattern_model.images) - 2)
        state = AcquisitionState(two, (), checked.check.record())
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
        clock = CaptureClock(rig)
        samples = current
        if add_cols:
            lights = next_batch_lights(light_shape, current, add_cols, seed=seed, light_positions=light_positions)
            images = np.asarray(clock.columns(lights), dtype=np.float32)
            require(images.shape == (len(lights), H, W, C),
                    f"rig columns must have shape (k, H, W, C) = {(len(lights), H, W, C)}, got {images.shape}")
            samples = _columns_only(current, np.ascontiguousarray(images.reshape(len(lights), H * W * C).T), lights,
                                    (H, W, C), light_shape, symmetric, column_noise_of(clock, lights))
        if add_rows:
            pixels = next_batch_pixels(samples.columns, C, samples if len(samples.pixels) else None, add_rows, seed=seed,
                                       iteration=iteration)
            measured = np.asarray(clock.rows(pixels), dtype=np.float32)
            require(measured.shape == (len(pixels), C) + light_shape,
                    f"rig rows must have shape (k, C) + light_shape = {(len(pixels), C) + light_shape}, got {measured.shape}")
            samples = replace(samples, rows=np.concatenate([samples.rows, measured.reshape(len(pixels) * C, n)]),
                              pixels=np.concatenate([samples.pixels, pixels]))
        final = aligned(samples) if align_rows and not symmetric and len(samples.pixels) else samples
        model = fit_current(final, coordinates, method=method, gamma=gamma, seed=seed, refuted=refuted)
        est = None if model is None else float("nan" if model.estimated_error is None else model.estimated_error)
        noise = None if model is None else model.estimated_noise
        record = Iteration(iteration, 0 if symmetric else len(samples.pixels), len(samples.lights),
                           float("nan") if model is None else float(model.gamma), float("nan"), float("nan"), 0,
                           time.perf_counter() - t0, clock.seconds, estimated_error=est,
                           method=None if model is None else (model.method or method), estimated_noise=noise)
        state = AcquisitionState(samples, state.history + (record,), state.pattern_check)
        if rows_refuted(samples, record.method, method=method):
            refuted, rows_pay = True, False
        if on_iteration is not None:
            on_iteration(record, state)
        stopped = stop_of(samples, state.history)
    final = aligned(state.samples) if align_rows and not symmetric and len(state.samples.pixels) else state.samples
    if refuted and not symmetric:
        # Rows refuted earlier stopped more rows from being bought, not the fits of those already in:
        # with the columns added since, a row fit may now predict better (caustic and general scenes).
        # A capture stopped on the target keeps the model that reached it unless the choice also does.
        from ..core.method import relume_default

        chosen = relume_default(final, coordinates, gamma=gamma, seed=seed)
        chosen_est = np.inf if chosen.estimated_error is None else float(chosen.estimated_error)
        if not (stopped == STOPPED_TARGET and model is not None and not chosen_est <= target_error):
            model = chosen
    elif model is None:  # resumed at a stop, or never fitted
        model = fit_current(final, coordinates, method=method, gamma=gamma, seed=seed, refuted=refuted)
    require(model is not None, f"the target rule needs at least {coordinates.shape[1] + 1} lights to interpolate from, "
                               f"got {len(final.lights)}; raise --max-images or use --eps")
    extra = 0
    if state.pattern_check is not None:
        model, extra = model.with_info(multiplexing=state.pattern_check), int(state.pattern_check["images"])
    return Acquisition(final, state.history, stopped, model, probe=last_probe, extra_images=extra)
