"""Validation as in the paper's section 5.1: simulated capture on a known matrix, eq 15 error,
rank of f(A) at 95 % energy, sweeps over the sample count, and the evaluation record (docs/architecture.md, "Data contracts").

Every trial samples S pixels and S lights uniformly at random (seeded); every method of a sweep
sees the same samples for the same seed, so their errors compare pair by pair.

References
----------
Wang et al. 2009, section 5.1 (the validation), equation 15 (the error) and equation 12 (e_r).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, check_int, check_seed, require
from ..core.kernel import kernel_map, rank_factor
from ..core.linalg import DEFAULT_TRUNCATION, Truncation
from ..core.complete_fit import model_over_lights
from ..core.interpolation import interpolation_model
from ..core.method import (kernel_nystrom, parse_gamma, relume_default, smooth_gammas)
from ..core.metrics import model_relative_error, rank_at_energy, relative_error
from ..core.rti_fits import RTI_METHODS, rti_model
from ..core.smooth_nystrom import smooth_nystrom
from ..capture.target_loop import acquire_to_target
from ..capture.pattern_capture import PATTERN_METHODS, capture_patterns
from ..capture.rigs import MatrixRig
from ..capture.rigs.base import column_noise_of
from ..capture.sampling import take_samples, uniform_random_samples
from ..io.datasets import Dataset
from .light_holdout import light_directions

#: Methods a trial can evaluate. ``interpolation`` is the baseline of Figure 11e
#: (:func:`relume.evaluation.baselines.interpolate_lights`): it uses the sampled lights' images only.
METHODS = ("kernel-nystrom", "nystrom", "interpolation")

#: The most sample counts a sweep may hold. Every count is at least one reconstruction, and S is at
#: most min(pixels, lights) - 1 anyway: 1000 counts is 1000 reconstructions a trial, hours on the
#: paper's datasets, while ``--sweep 5:1000000000:1`` would otherwise build a list of 10^9 counts
#: before anything is checked.
MAX_SWEEP_COUNTS = 1000
#: The most trials per count (``--trials``): each is a simulated capture and a reconstruction.
MAX_TRIALS = 1000

#: The adaptive rule's threshold ε on ``e_r / min(r, c)`` (section 4, "experimentally set ... 0.05").
ADAPTIVE_EPSILON = 0.05


@dataclass(frozen=True)
class Trial:
    """One simulated capture and reconstruction.

    Attributes
    ----------
    seed : int
    relative_error : float
        Eq 15 against the truth.
    gamma : float
        The kernel exponent used (1 for Nyström, NaN for interpolation).
    rank_fA : int
        Rank of ``f(A)`` at 95 % energy (section 5.1).
    seconds : float
        Wall time of the reconstruction (kernel estimate included).
    estimated_error : float
        The held-out estimate of eq 15 made without the truth (:mod:`relume.core.holdout`).
    truncation : str
        The pseudoinverse rule used.
    rank_factor : float
        ``e_r`` of ``f(A)`` (eq 12); the adaptive rule stops once ``e_r / min(r, c) < ε``.
    images : int
        Images the capture took, r + c.
    clipped_entries : int
        Unsampled entries of the reconstruction the bound clipped
        (:func:`relume.core.kernel.reconstruction_bound`; 0 for interpolation).
    """

    seed: int
    relative_error: float
    gamma: float
    rank_fA: int
    seconds: float
    estimated_error: float
    truncation: str
    rank_factor: float = float("nan")
    images: int = 0
    clipped_entries: int = 0

    def record(self) -> dict:
        return {
            "seed": self.seed,
            "relative_error": self.relative_error,
            "gamma": self.gamma,
            "rank_fA": self.rank_fA,
            "seconds": self.seconds,
            "estimated_error": self.estimated_error,
            "truncation": self.truncation,
            "rank_factor": self.rank_factor,
            "images": self.images,
            "clipped_entries": self.clipped_entries,
        }


def light_coordinates_of(dataset_or_shape, light_positions=None) -> np.ndarray:
    """Light coordinates for the interpolation baseline (see :func:`relume.evaluation.baselines.light_coordinates`)."""
    from .baselines import light_coordinates

    if isinstance(dataset_or_shape, Dataset):
        return light_coordinates(dataset_or_shape.light_shape, dataset_or_shape.light_positions)
    return light_coordinates(tuple(dataset_or_shape), light_positions)


def run_trial(rig, truth: np.ndarray, samples: int, *, method: str, gamma, seed: int,
              truncation: Truncation = DEFAULT_TRUNCATION, symmetric: bool = False,
              coordinates: np.ndarray | None = None) -> Trial:
    """Sample S pixels and S lights at random (seeded), reconstruct, measure eq 15.

    Parameters
    ----------
    rig : Rig over the full matrix
    truth : ndarray of shape (m, n)
    samples : int
    method : {"kernel-nystrom", "nystrom", "interpolation"}
    gamma : {"auto", "paper"} or float
        Ignored for ``nystrom`` (γ = 1) and ``interpolation``.
    coordinates : ndarray of shape (n, d), optional
        Light coordinates for ``interpolation`` (default: the grid indices).
    """
    require(method in METHODS, f"method must be one of {METHODS}, got {method!r}")
    s = uniform_random_samples(rig, samples, seed=seed, symmetric=symmetric)
    images = len(s.lights) if symmetric else len(s.lights) + len(s.pixels)
    if method == "interpolation":
        from .baselines import interpolation_holdout_error, interpolation_matrix

        coords = light_coordinates_of(rig.light_shape) if coordinates is None else coordinates
        t0 = time.perf_counter()
        estimate = interpolation_matrix(s.columns, s.lights, coords)
        seconds = time.perf_counter() - t0
        return Trial(
            seed=seed,
            relative_error=relative_error(truth, estimate, sampled_rows=s.row_index, sampled_lights=s.lights),
            gamma=float("nan"), rank_fA=0, seconds=seconds,
            estimated_error=interpolation_holdout_error(s.columns, s.lights, coords, seed=seed),
            truncation="", images=len(s.lights),
        )
    t0 = time.perf_counter()
    model = kernel_nystrom(s, gamma=1.0 if method == "nystrom" else gamma, truncation=truncation, seed=seed)
    seconds = time.perf_counter() - t0
    fA = kernel_map(s.columns[s.row_index], model.gamma, model.scale, dtype=np.float64)
    error = model_relative_error(model, truth)  # makes every block once: counts what the bound clipped
    return Trial(
        seed=seed,
        relative_error=error,
        gamma=model.gamma,
        rank_fA=rank_at_energy(fA),
        seconds=seconds,
        estimated_error=float("nan") if model.estimated_error is None else float(model.estimated_error),
        truncation=model.truncation,
        rank_factor=rank_factor(fA),
        images=images,
        clipped_entries=model.clipped_entries,
    )


def dataset_name(dataset: Dataset) -> str:
    return str(Path(dataset.path).name if dataset.path else "<memory>")


def sample_limit(dataset: Dataset) -> int:
    """The largest S a simulated capture of this dataset allows (one light must stay unsampled)."""
    H, W, _ = dataset.image_shape
    return min(H * W, int(np.prod(dataset.light_shape))) - 1


def parse_sweep(text: str) -> list[int]:
    """``START:STOP:STEP`` (STOP inclusive) or a single count, as a list of sample counts.

    Raises
    ------
    InputError
        Unless START, STOP, STEP are integers with 1 <= START <= STOP and STEP >= 1, giving at most
        :data:`MAX_SWEEP_COUNTS` counts (checked before the list is made).
    """
    parts = str(text).split(":")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    require(len(values) in (1, 3), f"sweep must be START:STOP:STEP (integers, STOP inclusive) or one count, got {text!r}")
    if len(values) == 1:
        values = [values[0], values[0], 1]
    start, stop, step = values
    require(start >= 1 and stop >= start and step >= 1, f"sweep must have 1 <= START <= STOP and STEP >= 1, got {text!r}")
    count = (stop - start) // step + 1
    require(count <= MAX_SWEEP_COUNTS, f"sweep must hold at most {MAX_SWEEP_COUNTS} sample counts, got {count} in {text!r}")
    return list(range(start, stop + 1, step))


def parse_methods(text: str, allowed=METHODS) -> list[str]:
    """A comma list of methods (among ``allowed``: :data:`METHODS`, or :data:`BUDGET_METHODS` for a budget)."""
    allowed = tuple(allowed)
    methods = [m.strip() for m in str(text).split(",") if m.strip()]
    require(bool(methods), f"method must be a comma list of {allowed}, got {text!r}")
    for m in methods:
        require(m in allowed, f"method must be one of {allowed}, got {m!r}")
    require(len(set(methods)) == len(methods), f"method must not repeat a method, got {text!r}")
    return methods


def summarise(dataset: Dataset, method: str, samples: int, trials: list[Trial]) -> dict:
    """The evaluation record (docs/architecture.md, "Data contracts") for one method at one sample count."""
    return {
        "dataset": dataset_name(dataset),
        "method": method,
        "samples": int(samples),
        "trials": [t.record() for t in trials],
        "mean_relative_error": float(np.mean([t.relative_error for t in trials])),
    }


def evaluate_dataset(dataset: Dataset, samples: int, *, method: str = "kernel-nystrom", gamma="auto",
                     trials: int = 1, seed: int = 0, truncation: Truncation = DEFAULT_TRUNCATION,
                     symmetric: bool = False, progress=None) -> dict:
    """The evaluation record (docs/architecture.md, "Data contracts") for one method at one sample count.

    Returns
    -------
    dict
        ``{"dataset", "method", "samples", "trials": [...], "mean_relative_error"}``.
    """
    result = evaluate_sweep(dataset, [samples], methods=[method], gamma=gamma, trials=trials, seed=seed,
                            truncation=truncation, symmetric=symmetric,
                            progress=None if progress is None else (lambda S, m, k, n, t: progress(k, n, t)))
    return result["results"][0]


def evaluate_sweep(dataset: Dataset, counts, *, methods=("kernel-nystrom",), gamma="auto", trials: int = 1,
                   seed: int = 0, truncation: Truncation = DEFAULT_TRUNCATION, symmetric: bool = False,
                   progress=None) -> dict:
    """Evaluation records for every sample count and method (section 5.1's experiment).

    Parameters
    ----------
    dataset : Dataset
    counts : sequence of int
        Sample counts S.
    methods : sequence of str, keyword-only
        Among :data:`METHODS`.
    trials : int, keyword-only
        Trials per count, seeds ``seed, seed + 1, ...``; the same seeds (so the same samples)
        for every method.
    progress : callable (S, method, k, trials, Trial), optional

    Returns
    -------
    dict
        ``{"dataset", "results": [record, ...]}``, one record per (count, method), counts outer.
    """
    trials = check_int(trials, "trials", 1, MAX_TRIALS)
    seed = check_seed(seed, "seed", count=trials)
    counts = [int(S) for S in counts]
    require(len(counts) <= MAX_SWEEP_COUNTS, f"sweep must hold at most {MAX_SWEEP_COUNTS} sample counts, got {len(counts)}")
    require(bool(counts), "sweep must hold at least one sample count")
    limit = sample_limit(dataset)
    require(max(counts) <= limit and min(counts) >= 1,
            f"samples must be >= 1 and < min(pixels, lights) = {limit + 1} for this dataset, got {max(counts)}")
    methods = list(methods)
    for m in methods:
        require(m in METHODS, f"method must be one of {METHODS}, got {m!r}")
    if symmetric:
        H, W, _ = dataset.image_shape
        require(tuple(dataset.light_shape) == (H, W),
                f"--symmetric needs light_shape == (H, W) = {(H, W)}, got {dataset.light_shape}")
    gamma = parse_gamma(gamma)
    rig = MatrixRig(dataset.T)
    truth = dataset.matrix()
    coords = light_coordinates_of(dataset) if "interpolation" in methods else None
    results = []
    for S in counts:
        for m in methods:
            done = []
            for k in range(trials):
                done.append(run_trial(rig, truth, S, method=m, gamma=gamma, seed=seed + k, truncation=truncation,
                                      symmetric=symmetric, coordinates=coords))
                if progress is not None:
                    progress(S, m, k + 1, trials, done[-1])
            results.append(summarise(dataset, m, S, done))
    return {"dataset": dataset_name(dataset), "results": results}


def adaptive_stop(records: list[dict], *, epsilon: float = ADAPTIVE_EPSILON) -> int | None:
    """The smallest sample count whose mean ``e_r / min(r, c)`` is below ε (the adaptive rule), or None.

    Parameters
    ----------
    records : list of evaluation records of one method (trials carry ``rank_factor``)
    """
    for rec in sorted(records, key=lambda r: r["samples"]):
        ratios = [t["rank_factor"] / rec["samples"] for t in rec["trials"] if np.isfinite(t.get("rank_factor", np.nan))]
        if ratios and float(np.mean(ratios)) < epsilon:
            return int(rec["samples"])
    return None


# ---- equal images: every method gets the same number of images (issue 16) --------------------------

#: Methods of a budget evaluation: ``interpolation`` spends every image on a column, ``nystrom``
#: and ``kernel-nystrom`` split them between rows and columns (:func:`budget_split`),
#: ``kernel-interpolation`` interpolates in kernel space (every image a column, γ by its held-out
#: estimate, :func:`relume.core.interpolation.interpolation_model`), ``default``
#: is relume's default (:func:`run_budget_trial`), which chooses from the samples alone.
#: ``smooth-nystrom`` (:func:`relume.core.smooth_nystrom.smooth_nystrom`, at most 4096 lights) is
#: opt-in: 0.87-0.91x kernel Nyström on the shadow scene, interpolation's fallback elsewhere, and its
#: held-out estimate is optimistic on caustic (docs/ideas.md).
#: ``ptm``, ``hsh2``, ``hsh3`` and ``rbf`` are the fits RTI users know (:mod:`relume.core.rti_fits`),
#: every image a column, on a list of light directions.
#: ``arnoldi``, ``compressive`` and ``hadamard`` capture under light patterns (:mod:`relume.capture.pattern_capture`).
BUDGET_METHODS = ("interpolation", "kernel-interpolation", "kernel-nystrom", "nystrom", "default", "smooth-nystrom") + RTI_METHODS + PATTERN_METHODS

#: Methods a budget evaluation runs when none is named.
BUDGET_DEFAULT_METHODS = ("interpolation", "kernel-nystrom", "default")


def budget_split(images: int) -> tuple[int, int]:
    """``(r, c)``: the Nyström methods' split of an image budget, the paper's (r = c, section 5's batches).

    The columns get the odd image. The generalized Nyström allows ``r != c``; the equal split is
    the paper's, and on the rendered scenes no other share of rows did better at equal images
    (docs/ideas.md).
    """
    images = int(images)
    r = images // 2
    return r, images - r


def budget_lights(light_shape, count: int, *, seed: int, light_positions=None) -> np.ndarray:
    """The first ``count`` lights of ``relume acquire``'s sequence (scrambled Sobol on a grid), in capture order.

    Every method of a budget trial takes its lights from the same sequence, so a larger budget's
    lights extend a smaller one's (:func:`relume.capture.sampling.next_lights`).
    """
    from ..capture.sampling import next_lights

    return next_lights(tuple(light_shape), int(count), seed=seed, light_positions=light_positions)


def budget_pixels(image_shape, count: int, *, seed: int) -> np.ndarray:
    """``count`` pixels uniformly at random (seeded), sorted: the rows of a budget trial."""
    H, W, _ = image_shape
    rng = np.random.default_rng([int(seed), 16])
    return np.sort(rng.choice(H * W, size=int(count), replace=False))


def budget_limit(dataset: Dataset) -> int:
    """The largest image budget a simulated capture of this dataset allows: all lights but one.

    With ``n`` images brute force captures every column (error 0); interpolation then has nothing to
    predict, and a Nyström split keeps at least one light unsampled up to ``n - 1`` images.
    """
    return int(np.prod(dataset.light_shape)) - 1


def parse_budgets(text: str) -> list[int]:
    """``IMAGES[,IMAGES...]`` or ``START:STOP:STEP`` (STOP inclusive), as a sorted list of image budgets.

    Raises
    ------
    InputError
        Unless every budget is an integer >= 1 and there are at most :data:`MAX_SWEEP_COUNTS`.
    """
    text = str(text).strip()
    if ":" in text:
        return parse_sweep(text)
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    require(bool(values) and all(v >= 1 for v in values),
            f"budget must be IMAGES[,IMAGES...] (integers >= 1) or START:STOP:STEP, got {text!r}")
    require(len(values) <= MAX_SWEEP_COUNTS, f"budget must hold at most {MAX_SWEEP_COUNTS} counts, got {len(values)}")
    return sorted(set(values))


@dataclass(frozen=True)
class BudgetTrial:
    """One simulated capture of a fixed number of images and its reconstruction.

    Attributes
    ----------
    seed : int
    images : int
        Images the capture took, ``rows + cols``.
    rows, cols : int
        Pixels (each one image of its responses to every light) and lights sampled.
    method : str
        The reconstruction used: the method itself, or what ``default`` chose.
    relative_error : float
        Eq 15 against the truth over every entry the capture did not measure.
    estimated_error : float
        The held-out estimate made without the truth (the chosen method's).
    gamma : float
        The kernel exponent (1 for interpolation).
    seconds : float
        Wall time of choosing and reconstructing.
    probe : dict or None
        ``default`` only: the columns-only comparison that decided where the second half of the
        images went (:func:`relume.core.method.probe_rows`).
    partial : dict or None
        Scored against a partial truth (``score`` of :func:`run_budget_trial`): eq 15 over its
        entries with the bootstrap interval (:func:`relume.core.metrics.partial_relative_error`).
    image_scores : dict or None
        PSNR and SSIM of the unsampled lights' images on 8-bit sRGB
        (:func:`relume.evaluation.light_holdout.image_scores`), where ``score`` gave them.
    estimate : dict or None
        The noise-aware estimate's other parts, where the model has them
        (:func:`relume.core.noise_estimate.noise_aware_estimate`): ``estimated_noise``,
        ``holdout_error`` (against the measured entries), ``estimated_error_interval``.
    """

    seed: int
    images: int
    rows: int
    cols: int
    method: str
    relative_error: float
    estimated_error: float
    gamma: float
    seconds: float
    probe: dict | None = None
    partial: dict | None = None
    image_scores: dict | None = None
    estimate: dict | None = None

    def record(self) -> dict:
        extra = ({"relative_error_interval": self.partial["relative_error_interval"], "partial_truth": self.partial}
                 if self.partial is not None else {})
        if self.image_scores is not None:
            extra.update(psnr=self.image_scores["psnr"], ssim=self.image_scores["ssim"])
        if self.estimate is not None:
            extra.update(self.estimate)
        return {"seed": self.seed, "images": self.images, "rows": self.rows, "cols": self.cols, "method": self.method,
                "relative_error": self.relative_error, "estimated_error": self.estimated_error, "gamma": self.gamma,
                "seconds": self.seconds, "probe": self.probe, **extra}


def run_budget_trial(rig, truth: np.ndarray, images: int, *, method: str, gamma="auto", seed: int = 0,
                     truncation: Truncation = DEFAULT_TRUNCATION, coordinates: np.ndarray,
                     light_positions=None, score=None, symmetric: bool = False, rows: bool = True) -> BudgetTrial:
    """Spend ``images`` images the way ``method`` does, reconstruct, measure eq 15.

    - ``interpolation``: every image a column, at the first ``images`` lights of the Sobol sequence
      (:func:`budget_lights`), interpolated over the plane
      (:func:`relume.core.interpolation.interpolation_model`, its own held-out estimate).
    - ``kernel-nystrom``, ``nystrom``: :func:`budget_split` into ``r`` rows (random pixels,
      :func:`budget_pixels`) and ``c`` columns (the first ``c`` lights of the same sequence).
    - ``kernel-interpolation``: as ``interpolation``, in kernel space (γ by its held-out estimate).
    - ``smooth-nystrom``: ``kernel-nystrom``'s samples, coefficients fit to the rows, pulled toward
      the interpolation weights and smooth over the light plane
      (:func:`relume.core.smooth_nystrom.smooth_nystrom`).
    - ``default`` (relume's): the loop of ``relume acquire`` itself
      (:func:`relume.capture.target_loop.acquire_to_target` with ``max_images=images``, run to ``images``
      images whatever its estimates say): columns until the columns alone say rows pay
      (:func:`relume.core.method.probe_rows`), then rows, refuted once the measured rows lose to
      interpolation (:func:`relume.capture.target_loop.rows_refuted`), and the choice of
      :func:`relume.core.method.relume_default` (at the end among every candidate, refuted rows
      included). So this measures, image for image, what a user's
      ``relume acquire --max-images`` captures and fits. It never sees the truth.
    - ``ptm``, ``hsh2``, ``hsh3``, ``rbf``: every image a column at the first ``images`` lights of the
      sequence, the RTI fit over their directions (:func:`relume.core.rti_fits.rti_model`; a list of
      unit light directions only).
    - ``rows`` off (a capture without a dual setup): ``default`` is relume's default on columns alone:
      on a list of light directions, what ``relume fit`` makes of the captured lights
      (:func:`relume.core.complete_fit.model_over_lights`: the least held-out error among the
      interpolations and the RTI fits); otherwise interpolation in kernel space with the γ its
      held-out estimate prefers.
    - ``arnoldi``, ``compressive``, ``hadamard``: every image under a light pattern (``arnoldi``
      also under pixel patterns, the dual setup; Lanczos on light patterns alone if ``symmetric``),
      :func:`relume.capture.pattern_capture.capture_patterns`; the trial's ``images`` is what the
      capture took, signed patterns at their optical cost.
    - ``symmetric`` (a symmetric rig, lights = pixels): every image is a column that doubles as a
      row by reciprocity, so every method captures the first ``images`` lights of the sequence;
      the Nyström methods reconstruct with the symmetric Nyström (S samples from S images),
      ``smooth-nystrom`` fits the same S columns to their reciprocal rows, the
      interpolations use the same columns, and ``default`` chooses between its row fit and
      (kernel-space) interpolation by their estimates (:func:`relume.core.method.relume_default`;
      no probe: the images are the same whichever wins).

    Parameters
    ----------
    rig : Rig over the full matrix
    truth : ndarray of shape (m, n)
    images : int
    method : one of :data:`BUDGET_METHODS`
    coordinates : ndarray of shape (n, d), keyword-only
        Light coordinates (:func:`relume.core.interpolation.light_coordinates`).
    score : callable (Model) -> dict, keyword-only, optional
        Scores the reconstruction instead of eq 15 against ``truth`` (then unused, may be None):
        a dict with ``relative_error`` and ``relative_error_interval``, kept as the trial's
        ``partial`` (:func:`relume.evaluation.rig_budget.evaluate_budgets_on_rig`), and optionally
        ``psnr`` and ``ssim``, kept as its ``image_scores``.
    rows : bool, keyword-only
        Whether the rig can capture rows; without, only the methods that use lights alone run.

    Returns
    -------
    BudgetTrial
    """
    require(method in BUDGET_METHODS, f"method must be one of {BUDGET_METHODS}, got {method!r}")
    require(rows or method not in ("kernel-nystrom", "nystrom", "smooth-nystrom"),
            f"method {method!r} captures rows, and this rig has none (no dual setup)")
    require(not (symmetric and method in RTI_METHODS), f"method {method!r} is for a list of light directions, not a symmetric rig")
    H, W, C = rig.image_shape
    light_shape = tuple(rig.light_shape)
    images = int(images)
    r, c = budget_split(images)
    t0 = time.perf_counter()
    probe = None

    def columns_at(lights):
        images_ = np.asarray(rig.columns(lights), dtype=np.float32)
        return np.ascontiguousarray(images_.reshape(len(lights), H * W * C).T)

    def interpolate(lights, kernel="plain"):
        model = interpolation_model(columns_at(lights), lights, (H, W, C), light_shape, coordinates, seed=seed, gamma=kernel,
                                    column_noise=None if symmetric else column_noise_of(rig, lights))
        return model.with_info(method="interpolation" if kernel == "plain" else "kernel-interpolation")

    if method in PATTERN_METHODS:  # every image under a light pattern (arnoldi: and pixel patterns)
        model = capture_patterns(rig, method, images, symmetric=symmetric, seed=seed)
    elif symmetric:
        lights = budget_lights(light_shape, images, seed=seed, light_positions=light_positions)
        if method in ("interpolation", "kernel-interpolation"):
            model = interpolate(lights, "plain" if method == "interpolation" else "auto")
        else:
            s = take_samples(rig, lights, lights, symmetric=True)
            if method == "default":
                model = relume_default(s, coordinates, gamma=gamma, seed=seed)
            elif method == "smooth-nystrom":  # the same S images, their rows by reciprocity
                model = smooth_nystrom(s, coordinates, seed=seed, gammas=smooth_gammas(gamma))
            else:
                model = kernel_nystrom(s, gamma=1.0 if method == "nystrom" else gamma, truncation=truncation,
                                       seed=seed).with_info(method=method)
    elif method in ("interpolation", "kernel-interpolation"):
        model = interpolate(budget_lights(light_shape, images, seed=seed, light_positions=light_positions),
                            "plain" if method == "interpolation" else "auto")
    elif method in ("kernel-nystrom", "nystrom", "smooth-nystrom"):
        s = take_samples(rig, budget_pixels((H, W, C), r, seed=seed),
                         budget_lights(light_shape, c, seed=seed, light_positions=light_positions))
        if method == "smooth-nystrom":
            model = smooth_nystrom(s, coordinates, seed=seed, gammas=smooth_gammas(gamma))
        else:
            model = kernel_nystrom(s, gamma=1.0 if method == "nystrom" else gamma, truncation=truncation, seed=seed)
        model = model.with_info(method=method)
    elif method in RTI_METHODS:
        lights = budget_lights(light_shape, images, seed=seed, light_positions=light_positions)
        model = rti_model(method, columns_at(lights), lights, (H, W, C),
                          light_directions(light_shape, light_positions, what=f"method {method!r}"))
    elif not rows and _directions_or_none(light_shape, light_positions) is not None:  # relume fit's choice
        lights = budget_lights(light_shape, images, seed=seed, light_positions=light_positions)
        model = model_over_lights(columns_at(lights), lights, (H, W, C), light_shape, coordinates,
                                  _directions_or_none(light_shape, light_positions), seed=seed)
    elif not rows:  # relume's default on columns alone: what relume_default fits to a capture without rows
        model = interpolate(budget_lights(light_shape, images, seed=seed, light_positions=light_positions), "auto")
        model = model.with_info(method="interpolation" if model.gamma == 1.0 else "kernel-interpolation")
    else:  # relume's default: the very loop `relume acquire --max-images B` runs, to B images
        acquisition = acquire_to_target(rig, max_images=images, method="default", seed=seed, gamma=gamma,
                                        light_positions=light_positions, stop_on_estimate=False)
        model, probe = acquisition.model, acquisition.probe
    seconds = time.perf_counter() - t0
    partial = None if score is None else dict(score(model))
    error = model_relative_error(model, truth) if partial is None else float(partial["relative_error"])
    images = (images if model.images is None else model.images) if method in PATTERN_METHODS else images  # what it took
    return BudgetTrial(seed=seed, images=images, rows=len(model.pixels), cols=len(model.lights),
                       method=model.method or method, relative_error=error,
                       estimated_error=float("nan") if model.estimated_error is None else float(model.estimated_error),
                       gamma=float(model.gamma), seconds=seconds, probe=probe, partial=partial,
                       image_scores=None if partial is None or "psnr" not in partial else
                       {"psnr": float(partial["psnr"]), "ssim": float(partial["ssim"])},
                       estimate=_estimate_record(model))


def _directions_or_none(light_shape, light_positions) -> np.ndarray | None:
    """The unit light directions of a light list (:func:`light_directions`), or None when the lights are not directions."""
    try:
        return light_directions(light_shape, light_positions)
    except InputError:
        return None


#: The parts of a noise-aware estimate a budget trial records (:attr:`BudgetTrial.estimate`).
ESTIMATE_KEYS = ("estimated_noise", "holdout_error", "estimated_error_interval")


def _estimate_record(model) -> dict | None:
    """The noise-aware estimate's :data:`ESTIMATE_KEYS` of a model that has one (its ``info["holdout_error"]``), else None."""
    if "holdout_error" not in model.info:
        return None
    interval = model.estimated_error_interval
    values = {"estimated_noise": model.estimated_noise, "holdout_error": model.info["holdout_error"],
              "estimated_error_interval": None if interval is None else list(interval)}
    return {k: values[k] for k in ESTIMATE_KEYS}


def images_for_error(records: list[dict], target: float) -> int | None:
    """The smallest budget whose mean error is at most ``target`` among one method's records, or None."""
    for rec in sorted(records, key=lambda r: r["images"]):
        if rec["mean_relative_error"] <= target:
            return int(rec["images"])
    return None


#: The errors ``relume evaluate --budget`` answers the user's question for ("how many images for
#: 10 % eq 15 error, and for 5 %?"): the target rule's default (5 %) and twice it.
ERROR_TARGETS = (0.10, 0.05)


def images_to_reach(records: list[dict], targets=ERROR_TARGETS) -> dict[str, dict]:
    """Per method, the fewest budgets run whose mean eq 15 error reaches each target
    (:func:`images_for_error`), and its lowest mean error with the budget that gave it.

    Parameters
    ----------
    records : list of dict
        Equal-images records (``method``, ``images``, ``mean_relative_error``), any methods mixed.
    targets : sequence of float
        Errors to reach, e.g. ``(0.10, 0.05)``.

    Returns
    -------
    dict of str -> dict
        In the records' order of methods: ``{"images": {target: int or None}, "lowest_error": float,
        "lowest_at": int}``; ``None`` where no budget run reached the target ("not reached within
        the budgets": more images may or may not reach it).
    """
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["method"], []).append(r)
    out = {}
    for m, recs in by.items():
        best = min(recs, key=lambda r: (r["mean_relative_error"], r["images"]))
        out[m] = {"images": {float(t): images_for_error(recs, float(t)) for t in targets},
                  "lowest_error": float(best["mean_relative_error"]), "lowest_at": int(best["images"])}
    return out
