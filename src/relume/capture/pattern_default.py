"""relume's default on a rig that shows light patterns: measure whether multiplexing pays, then
capture under light patterns (optical Arnoldi, or Hadamard) or go on with columns and rows.

Which wins is decided by the camera's noise, not by the scene (docs/validation.md, "The field's
other methods at equal images"): where an image's noise does not grow with its light (a camera at
a fixed exposure) a pattern method beat every column/row method on every scene measured; where it
grows with the light (photon noise, a render's Monte Carlo noise) every pattern method lost on
every scene. So before its first batch the default measures that noise
(:func:`relume.core.multiplexing.multiplexing_check`: four pattern images and the two columns its
capture starts with) and:

- where multiplexing gains (``G > 1``) and the rig has the dual setup, captures with optical Arnoldi
  (:mod:`relume.core.arnoldi`, its signed patterns at the full range: the best method measured
  under such noise, docs/validation.md), scored every batch on random probe patterns with the
  probes' measured noise removed (:func:`relume.capture.pattern_capture.pattern_probe_estimate`)
  until the estimate reaches the target or the images run out (:func:`arnoldi_to_target`);
- where it gains without the dual setup, the first Walsh patterns in sequency order
  (:mod:`relume.core.hadamard`), a batch at a time, scored the same way (:func:`hadamard_to_target`);
- otherwise goes on with columns and rows (:func:`relume.capture.target_loop.acquire_to_target`),
  the check's two columns its first, its four pattern images counted.

A rig that knows its noise says so (``pattern_noise``, :data:`DECLARED_NOISE`) and is not checked:
a dataset's products are exact (``"none"``), the virtual rig's renders carry Monte Carlo noise a
share of each image (``"proportional"``): neither gains from multiplexing.

References
----------
Schechner, Nayar, Belhumeur, "A theory of multiplexed illumination", ICCV 2003.
Ward, "Compressed sensing with cross validation", IEEE Trans. Inf. Theory 55(12), 2009 (probes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import require
from ..core.hadamard import HadamardPatterns, full_pattern_count, hadamard_model, hadamard_patterns
from ..core.multiplexing import CHECK_PATTERNS, MultiplexingCheck, check_patterns, multiplexing_check
from ..core.pattern_models import probe_count, probe_patterns
from .checkpoint import Iteration
from .pattern_capture import hadamard_probe_estimate

#: What a rig may declare of its images' noise (``rig.pattern_noise``): ``"none"``, exact products
#: (a stored transport); ``"proportional"``, noise a share of each image's brightness (Monte Carlo
#: renders). Either way multiplexing cannot gain, and the default does not spend images to check.
DECLARED_NOISE = ("none", "proportional")


def declared_noise(rig) -> str | None:
    """The rig's ``pattern_noise`` if it declares one of :data:`DECLARED_NOISE`, else None (measure it)."""
    value = getattr(rig, "pattern_noise", None)
    return value if value in DECLARED_NOISE else None


def needs_check(rig, *, symmetric: bool) -> bool:
    """Whether the default checks multiplexing on ``rig``: it shows light patterns, its noise is not
    declared, and it is not symmetric (whose columns are also its rows: the check's logic is the same,
    but relume's symmetric rigs are renders, declared)."""
    return shows_patterns(rig) and declared_noise(rig) is None and not symmetric


def shows_patterns(rig) -> bool:
    """Whether ``rig`` images light patterns: its ``patterns``, or a wrapper's ``shows_patterns``
    (:class:`relume.evaluation.rig_budget.CachingRig` has a ``patterns`` that asks the rig it wraps)."""
    if hasattr(rig, "shows_patterns"):
        return bool(rig.shows_patterns)
    return callable(getattr(rig, "patterns", None))


@dataclass(frozen=True)
class CheckImages:
    """What the check captured, kept for the capture that follows.

    Attributes
    ----------
    check : MultiplexingCheck
    lights : ndarray of shape (2,), int64
        The two single lights.
    columns : ndarray of shape (m, 2), float32
        Their images (flat): the first columns of a column/row capture.
    patterns : ndarray of shape (4,) + light_shape
        :func:`relume.core.multiplexing.check_patterns`.
    images : ndarray of shape (4, m), float32
        The rig's images under them (the first probe is ``patterns[0]``; ``images[2]`` the all-on).
    """

    check: MultiplexingCheck
    lights: np.ndarray
    columns: np.ndarray
    patterns: np.ndarray
    images: np.ndarray


def run_check(rig, lights: np.ndarray, *, seed: int = 0) -> CheckImages:
    """Capture the two columns ``lights`` and the check's four patterns, and measure (module docstring).

    Parameters
    ----------
    rig : PatternRig
    lights : array of int, shape (2,)
        The first two lights the column/row capture would take (its Sobol lights).
    seed : int, keyword-only
        The probe pattern's draw (:func:`relume.core.pattern_models.probe_patterns`, the first probe).
    """
    H, W, C = (int(s) for s in rig.image_shape)
    light_shape = tuple(int(s) for s in rig.light_shape)
    m = H * W * C
    lights = np.asarray(lights, dtype=np.int64)
    patterns = check_patterns(light_shape, lights, probe_patterns(light_shape, 1, seed=seed)[0])
    cols = np.asarray(rig.columns(lights), dtype=np.float32).reshape(2, m)
    images = np.asarray(rig.patterns(patterns), dtype=np.float32).reshape(4, m)
    check = multiplexing_check(images, cols, int(np.prod(light_shape)))
    return CheckImages(check, lights, np.ascontiguousarray(cols.T), patterns, images)


def hadamard_room(max_images: int) -> tuple[int, int]:
    """``(walsh, probes)``: Walsh patterns and probes within ``max_images`` after the check.

    The check's six images (two columns, four patterns) are spent; its all-on image is the first
    Walsh pattern and its half-on probe the first probe, so ``walsh + probes = max_images - 4``.
    The probes are :func:`relume.core.pattern_models.probe_count` of the images, at every step of
    :func:`hadamard_to_target` (a capture that stops early has spent fewer).
    """
    h = probe_count(max_images)
    return int(max_images) - CHECK_PATTERNS - h, h


def has_dual(rig) -> bool:
    """Whether ``rig`` has the dual setup (pixel patterns) that optical Arnoldi needs on a general
    transport: its ``pixel_patterns``, or a wrapper's ``shows_pixel_patterns``."""
    if hasattr(rig, "shows_pixel_patterns"):
        return bool(rig.shows_pixel_patterns)
    return callable(getattr(rig, "pixel_patterns", None))


def arnoldi_to_target(rig, checked: CheckImages, *, max_images: int, target_error: float, batch: int, seed: int = 0,
                      stop_on_estimate: bool = True, progress: Callable[[str], None] | None = None,
                      stall: Callable[[list], bool] | None = None):
    """Optical Arnoldi with the images the check left, scored on random probes every ``batch`` images
    until the estimate reaches the target (or the images run out).

    Parameters
    ----------
    rig : DualPatternRig
    checked : CheckImages
        Its half-on probe is the first probe.
    max_images : int
        Every image, the check's six and the probes included; the probes are
        :func:`relume.core.pattern_models.probe_count` of the images so far at each step.
    target_error, batch, seed, stop_on_estimate, progress, stall
        As for :func:`hadamard_to_target`.

    Returns
    -------
    model : Model
        ``estimated_error`` against the clean transport (the probes' measured noise removed),
        ``estimated_error_interval``, ``images`` (every image taken), ``info["multiplexing"]``,
        ``info["holdout_error"]``. Where a model of fewer Krylov steps scores better on every probe
        than the last (later steps that follow the noise, past the transport's effective rank), that one.
    history : tuple of Iteration
        One per ``batch`` images (``method`` ``"arnoldi"``).
    stopped : {"target-error", "max-images", "no-improvement"}
        ``"no-improvement"``: ``stall`` said the estimates stopped improving.
    """
    from ..core.arnoldi import arnoldi_model
    from .pattern_capture import pattern_probe_estimate

    H, W, C = (int(s) for s in rig.image_shape)
    light_shape = tuple(int(s) for s in rig.light_shape)
    m, n = H * W * C, int(np.prod(light_shape))
    max_images = int(max_images)
    h_max = probe_count(max_images)
    budget = max_images - 2 - CHECK_PATTERNS - (h_max - 1)
    require(budget >= 2, f"max-images must leave at least 2 images for arnoldi after the check's {2 + CHECK_PATTERNS} "
                         f"images and {h_max - 1} more probes, got {max_images}")
    probes = probe_patterns(light_shape, h_max, seed=seed)
    probe_images = np.empty((h_max, m), np.float64)
    probe_images[0] = checked.images[0]
    variance = float(checked.check.bright_noise) ** 2
    state = {"h": 1, "history": [], "last": None, "best": None, "why": None, "t0": time.perf_counter()}

    def score(model, final: bool):
        images = 2 + CHECK_PATTERNS + int(model.images)
        h_new = h_max if final else min(h_max, max(state["h"], probe_count(images + state["h"] - 1)))
        if h_new > state["h"]:
            h = state["h"]
            probe_images[h:h_new] = np.asarray(rig.patterns(probes[h:h_new]), dtype=np.float64).reshape(h_new - h, m)
            state["h"] = h_new
        h = state["h"]
        all_on = np.asarray(model.columns[:, 0], dtype=np.float64) * np.sqrt(float(n))  # its first pattern is 1 / √n
        est, interval = pattern_probe_estimate(model, probes[:h], probe_images[:h], all_on=all_on, noise_variance=variance)
        images += h - 1
        now = time.perf_counter()
        state["history"].append(Iteration(len(state["history"]) + 1, 0, 2, 1.0, float("nan"), float("nan"), 0,
                                          now - state["t0"], now - state["t0"], estimated_error=est, method="arnoldi"))
        state["t0"] = now
        state["last"] = (model, est, interval, images)
        if not final and (state["best"] is None or est < state["best"][1]):
            state["best"] = (model, est)
        if progress is not None:
            progress(f"iteration {len(state['history'])}: optical Arnoldi, {model.info['light_patterns']} light and "
                     f"{model.info['pixel_patterns']} pixel patterns + {h} probes ({images} images), estimated error {est:.4g}")
        if stop_on_estimate and est <= target_error:
            state["why"] = "target-error"
        elif stop_on_estimate and stall is not None and stall([it.estimated_error for it in state["history"]]):
            state["why"] = "no-improvement"
        return state["why"] is not None

    def stop(model) -> bool:
        return score(model, final=False)

    model = arnoldi_model(lambda X: np.asarray(rig.patterns(X.reshape((-1,) + light_shape)), dtype=np.float64).reshape(len(X), m),
                          (H, W, C), light_shape, budget,
                          adjoint=lambda Y: np.asarray(rig.pixel_patterns(Y.reshape(-1, H, W)), dtype=np.float64).reshape(len(Y), C, -1),
                          every=int(batch), stop=stop, levels=getattr(rig, "pattern_levels", None))
    last = state["last"]
    if last is not None and last[0] is model:
        stopped = state["why"]
    else:  # ran to its budget: scored once more, with every probe
        score(model, final=True)
        stopped = "target-error" if state["why"] == "target-error" else "max-images"
    best = state["best"]
    if stopped != "target-error" and best is not None and best[1] < state["last"][1]:
        # Later Krylov steps can follow the noise (past the transport's effective rank): keep the
        # steps' model the probes score best, rescored on every probe, with every image counted.
        h, earlier = state["h"], best[0]
        all_on = np.asarray(earlier.columns[:, 0], dtype=np.float64) * np.sqrt(float(n))
        est, interval = pattern_probe_estimate(earlier, probes[:h], probe_images[:h], all_on=all_on,
                                               noise_variance=variance)
        if est < state["last"][1]:
            state["last"] = (earlier, est, interval, state["last"][3])
    model, est, interval, images = state["last"]
    all_on = np.asarray(model.columns[:, 0], dtype=np.float64) * np.sqrt(float(n))
    raw = pattern_probe_estimate(model, probes[:state["h"]], probe_images[:state["h"]], all_on=all_on)[0]
    model = model.with_info(estimated_error=est, estimated_error_interval=interval, images=images, holdout_error=raw,
                            estimate=f"{state['h']} random probe patterns, their measured noise removed", probes=state["h"],
                            multiplexing=checked.check.record())
    return model, tuple(state["history"]), stopped


def hadamard_to_target(rig, checked: CheckImages, *, max_images: int, target_error: float, batch: int,
                       seed: int = 0, stop_on_estimate: bool = True,
                       progress: Callable[[str], None] | None = None, stall: Callable[[list], bool] | None = None):
    """Capture under Walsh patterns, a batch at a time, until the probes' estimate reaches the target.

    Parameters
    ----------
    rig : PatternRig
    checked : CheckImages
        The check's images (its all-on image and first probe are reused).
    max_images : int
        Every image of the capture, the check's six included.
    target_error : float
        Stop once the estimate of eq 15 is at most this (with ``stop_on_estimate``).
    batch : int
        Walsh patterns per iteration.
    seed : int
        The probes' draw.
    stop_on_estimate : bool
        Off: run to ``max_images`` (``relume evaluate --budget``).
    progress : callable (str) -> None, optional
    stall : callable (list of float) -> bool, optional
        Whether the estimates so far (one per batch) stopped improving: the target rule's
        (:func:`relume.capture.target_loop.estimates_stalled`); ``"no-improvement"`` then.

    Returns
    -------
    model : Model
        The multiplexed estimate (:func:`relume.core.hadamard.hadamard_model`) with
        ``estimated_error``, ``estimated_error_interval`` (the probes' jackknife) and ``images``
        ``max_images`` or fewer; ``info["multiplexing"]`` the check's record, ``info["holdout_error"]``
        the probes' score with their noise left in (against the noisy images, as a held-out score is).
    history : tuple of Iteration
        One per batch (``rows`` 0, ``cols`` the check's 2 lights, ``method`` ``"hadamard"``).
    stopped : {"target-error", "max-images", "no-improvement"}
    """
    H, W, C = (int(s) for s in rig.image_shape)
    light_shape = tuple(int(s) for s in rig.light_shape)
    m = H * W * C
    max_images = int(max_images)
    walsh_max, h_max = hadamard_room(max_images)
    walsh_max = min(walsh_max, full_pattern_count(light_shape))
    require(walsh_max >= 2, f"max-images must leave at least 2 Walsh patterns after the check's {2 + CHECK_PATTERNS} "
                            f"images and {h_max - 1} more probes, got {max_images}")
    hp = hadamard_patterns(light_shape, walsh_max)
    probes = probe_patterns(light_shape, h_max, seed=seed)  # a prefix of one draw, as the capture grows
    probe_images = np.empty((h_max, m), np.float64)
    probe_images[0] = checked.images[0]
    M = np.empty((m, walsh_max), np.float32)
    M[:, 0] = checked.images[2]  # the all-on image: Walsh pattern 0
    variance = float(checked.check.bright_noise) ** 2
    k, h, history, stopped, model = 1, 1, [], None, None

    def taken(k: int, h: int) -> int:
        return 2 + CHECK_PATTERNS + (h - 1) + (k - 1)

    while stopped is None:
        t0 = time.perf_counter()
        total = min(max_images, taken(k, h) + int(batch))
        h_new = min(h_max, max(h, probe_count(total)))  # probes keep their share of the images so far
        k_new = min(walsh_max, k + max(total - taken(k, h_new), 1))
        tc = time.perf_counter()
        if h_new > h:
            probe_images[h:h_new] = np.asarray(rig.patterns(probes[h:h_new]), dtype=np.float64).reshape(h_new - h, m)
        M[:, k:k_new] = np.asarray(rig.patterns(hp.patterns[k:k_new].reshape((-1,) + light_shape)),
                                   dtype=np.float32).reshape(k_new - k, m).T
        capture = time.perf_counter() - tc
        k, h = k_new, h_new
        sub = HadamardPatterns(walsh=hp.walsh[:k], patterns=hp.patterns[:k], padded=hp.padded)
        model = hadamard_model(M[:, :k], sub, (H, W, C), light_shape)
        est, interval = hadamard_probe_estimate(model, probes[:h], probe_images[:h], noise_variance=variance)
        images = taken(k, h)
        history.append(Iteration(len(history) + 1, 0, 2, 1.0, float("nan"), float("nan"), 0, time.perf_counter() - t0,
                                 capture, estimated_error=est, method="hadamard"))
        if progress is not None:
            progress(f"iteration {len(history)}: {k} Walsh patterns + {h} probes ({images} images), "
                     f"estimated error {est:.4g} (hadamard; multiplexing gain {checked.check.gain:.3g})")
        if stop_on_estimate and est <= target_error:
            stopped = "target-error"
        elif k >= walsh_max or images >= max_images:
            stopped = "max-images"
        elif stop_on_estimate and stall is not None and stall([it.estimated_error for it in history]):
            stopped = "no-improvement"
    raw = hadamard_probe_estimate(model, probes[:h], probe_images[:h])[0]  # the probes' noise left in
    model = model.with_info(estimated_error=est, estimated_error_interval=interval, images=images, holdout_error=raw,
                            estimate=f"{h} random probe patterns, their measured noise removed",
                            probes=h, multiplexing=checked.check.record())
    return model, tuple(history), stopped
