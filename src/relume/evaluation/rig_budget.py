"""Equal images, one driver for rigs and datasets: every budget method captures its columns and rows
on demand and is scored against a ground truth.

:func:`evaluate_budgets_on_rig` renders on a rig (``relume evaluate --rig scene:NAME,... --truth
truth.npz --budget B``); against a partial truth (test lights and test pixels only: at the paper's
1024x768 lights a full truth is 786432 renders) eq 15 is measured over the entries it holds, with its
bootstrap interval (:func:`relume.core.metrics.model_partial_error`). :func:`evaluate_budgets` is the
same driver on a dataset: the dataset as a matrix rig, scored against all of itself. The methods and
budgets of one run ask for the same lights and pixels again (every method takes its lights from one
Sobol sequence and its pixels from one seeded draw, :func:`relume.evaluation.trials.budget_lights`,
``budget_pixels``), so the rig is wrapped in a :class:`CachingRig` that renders each image once per run.

References
----------
Wang et al. 2009, section 5.1 (the validation) and equation 15 (the error).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import check_int, check_seed, require
from ..core.linalg import DEFAULT_TRUNCATION, Truncation
from ..core.method import parse_gamma
from ..capture.rigs.base import check_light_indices, check_patterns, check_pixel_indices, column_noise_of
from ..io.datasets import Dataset, PartialTruth
from .light_holdout import COLUMN_METHODS, check_column_methods, has_rows, image_scores, is_direction_list
from .trials import (BUDGET_DEFAULT_METHODS, BUDGET_METHODS, MAX_TRIALS, budget_lights, budget_split, dataset_name,
                     light_coordinates_of, run_budget_trial)

#: Budgets below this many images leave too few lights for the held-out estimates.
MIN_BUDGET = 8


@dataclass
class CachingRig:
    """A rig that renders each column and row once and answers repeated requests from memory.

    Parameters
    ----------
    rig : Rig
        Any rig (:class:`relume.capture.rigs.base.Rig`).

    Attributes
    ----------
    asked_columns, asked_rows, asked_patterns : int
        Images requested (one per index or pattern per call, repeats included); light and pixel
        patterns (:meth:`patterns`, :meth:`pixel_patterns`) are cached by their bytes.
    rendering_seconds : float
        Wall time spent in the wrapped rig.

    Notes
    -----
    The cache holds every image it rendered: a column is ``H·W·C`` float32, a row ``C·n``
    (9.4 MB at 1024x768 lights and C = 3), so a run of budget B holds about ``B`` columns and
    ``B / 2`` rows.
    """

    rig: object
    asked_columns: int = 0
    asked_rows: int = 0
    rendering_seconds: float = 0.0
    asked_patterns: int = 0
    _columns: dict = field(default_factory=dict, repr=False)
    _rows: dict = field(default_factory=dict, repr=False)
    _patterns: dict = field(default_factory=dict, repr=False)
    _pixel_patterns: dict = field(default_factory=dict, repr=False)
    _noise: dict = field(default_factory=dict, repr=False)

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return tuple(self.rig.image_shape)

    @property
    def pattern_noise(self) -> str | None:
        """The wrapped rig's declared noise (:func:`relume.capture.pattern_default.declared_noise`)."""
        return getattr(self.rig, "pattern_noise", None)

    @property
    def shows_patterns(self) -> bool:
        """Whether the wrapped rig images light patterns (this one's :meth:`patterns` asks it)."""
        return callable(getattr(self.rig, "patterns", None))

    @property
    def shows_pixel_patterns(self) -> bool:
        """Whether the wrapped rig has the dual setup (this one's :meth:`pixel_patterns` asks it)."""
        return callable(getattr(self.rig, "pixel_patterns", None))

    @property
    def light_shape(self) -> tuple[int, ...]:
        return tuple(self.rig.light_shape)

    @property
    def rendered_columns(self) -> int:
        """Distinct columns rendered."""
        return len(self._columns)

    @property
    def rendered_rows(self) -> int:
        """Distinct rows rendered."""
        return len(self._rows)

    def _fetch(self, idx: np.ndarray, cache: dict, render) -> np.ndarray:
        missing = [int(i) for i in dict.fromkeys(idx.tolist()) if int(i) not in cache]
        if missing:
            t0 = time.perf_counter()
            images = np.asarray(render(np.asarray(missing, dtype=np.int64)), dtype=np.float32)
            self.rendering_seconds += time.perf_counter() - t0
            for i, image in zip(missing, images):
                cache[i] = image
        return np.stack([cache[int(i)] for i in idx]) if idx.size else None

    def columns(self, lights) -> np.ndarray:
        """Images under single lights, ``(k, H, W, C)`` float32 (each rendered once)."""
        idx = check_light_indices(lights, int(np.prod(self.light_shape)))
        self.asked_columns += int(idx.size)
        out = self._fetch(idx, self._columns, self._render_columns)
        return np.zeros((0,) + self.image_shape, np.float32) if out is None else out

    def _render_columns(self, lights: np.ndarray) -> np.ndarray:
        images = self.rig.columns(lights)
        noise = column_noise_of(self.rig, lights)  # (m, k) or None
        if noise is not None:
            for j, variance in zip(lights, noise.T):
                self._noise[int(j)] = variance.reshape(self.image_shape)
        return images

    def column_noise(self, lights) -> np.ndarray | None:
        """The wrapped rig's noise variance of each held column (its ``column_noise``), ``(k, H, W, C)``,
        or None where it did not measure one of them."""
        idx = check_light_indices(lights, int(np.prod(self.light_shape)))
        if any(int(j) not in self._noise for j in idx):
            return None
        return np.stack([self._noise[int(j)] for j in idx]) if idx.size else np.zeros((0,) + self.image_shape, np.float32)

    def rows(self, pixels) -> np.ndarray:
        """Responses of single pixels to every light, ``(k, C) + light_shape`` float32 (each rendered once)."""
        H, W, C = self.image_shape
        idx = check_pixel_indices(pixels, H * W)
        self.asked_rows += int(idx.size)
        out = self._fetch(idx, self._rows, self.rig.rows)
        return np.zeros((0, C) + self.light_shape, np.float32) if out is None else out

    def patterns(self, X) -> np.ndarray:
        """Images under light patterns, ``(k, H, W, C)`` float32 (each distinct pattern rendered once).

        Raises
        ------
        InputError
            If the wrapped rig cannot show patterns (no ``patterns``).
        """
        require(callable(getattr(self.rig, "patterns", None)), f"rig {type(self.rig).__name__} cannot show light patterns")
        X = check_patterns(X, self.light_shape)
        self.asked_patterns += int(X.shape[0])
        out = self._fetch_patterns(X, self._patterns, self.rig.patterns)
        return np.zeros((0,) + self.image_shape, np.float32) if out is None else out

    def pixel_patterns(self, Y) -> np.ndarray:
        """The light plane under pixel patterns, ``(k, C) + light_shape`` float32 (the dual setup; each rendered once).

        Raises
        ------
        InputError
            If the wrapped rig has no dual setup (no ``pixel_patterns``).
        """
        require(callable(getattr(self.rig, "pixel_patterns", None)), f"rig {type(self.rig).__name__} has no dual setup (pixel patterns)")
        H, W, C = self.image_shape
        Y = check_patterns(Y, (H, W), name="pixel patterns")
        self.asked_patterns += int(Y.shape[0])
        out = self._fetch_patterns(Y, self._pixel_patterns, self.rig.pixel_patterns)
        return np.zeros((0, C) + self.light_shape, np.float32) if out is None else out

    def _fetch_patterns(self, X: np.ndarray, cache: dict, render) -> np.ndarray | None:
        keys = [hashlib.sha1(x.tobytes()).hexdigest() for x in X]
        missing = [i for i, key in enumerate(keys) if key not in cache and key not in keys[:i]]
        if missing:
            t0 = time.perf_counter()
            images = np.asarray(render(X[missing]), dtype=np.float32)
            self.rendering_seconds += time.perf_counter() - t0
            for i, image in zip(missing, images):
                cache[keys[i]] = image
        return np.stack([cache[key] for key in keys]) if keys else None

    def images(self) -> tuple[dict, dict]:
        """Every image held: ``({light: (H, W, C)}, {pixel: (C,) + light_shape})``, float32 (new dicts, the same arrays)."""
        return dict(self._columns), dict(self._rows)

    def noise(self) -> dict:
        """Every column's noise variance held (:meth:`column_noise`): ``{light: (H, W, C)}`` (a new dict)."""
        return dict(self._noise)

    def preload(self, columns: dict | None = None, rows: dict | None = None, noise: dict | None = None) -> None:
        """Hold images rendered before (by :meth:`images` of a rig with the same settings), so they are not rendered again.

        Parameters
        ----------
        columns : dict of int to ndarray of shape (H, W, C), optional
        rows : dict of int to ndarray of shape (C,) + light_shape, optional
        noise : dict of int to ndarray of shape (H, W, C), optional
            The columns' noise variances (:meth:`noise`).
        """
        H, W, C = self.image_shape
        n = int(np.prod(self.light_shape))
        for what, images, shape, count, store in (("column", columns, (H, W, C), n, self._columns),
                                                  ("row", rows, (C,) + self.light_shape, H * W, self._rows),
                                                  ("column noise", noise, (H, W, C), n, self._noise)):
            for i, image in (images or {}).items():
                image = np.asarray(image, dtype=np.float32)
                require(0 <= int(i) < count and image.shape == shape,
                        f"preloaded {what} {i} must have an index in [0, {count}) and shape {shape}, got shape {image.shape}")
                store[int(i)] = image

    def record(self) -> dict:
        """``{"columns", "rows", "patterns", "images", "asked", "seconds"}``: distinct images rendered, requests, time."""
        patterns = len(self._patterns) + len(self._pixel_patterns)
        return {"columns": self.rendered_columns, "rows": self.rendered_rows, "patterns": patterns,
                "images": self.rendered_columns + self.rendered_rows + patterns,
                "asked": self.asked_columns + self.asked_rows + self.asked_patterns, "seconds": float(self.rendering_seconds)}


def truth_summary(truth, path: str) -> dict:
    """What the JSON and the report say about the truth: ``{"path", "partial", "test_lights", "test_pixels"}``."""
    if isinstance(truth, PartialTruth):
        return {"path": str(path), "partial": True, "test_lights": int(truth.lights.size), "test_pixels": int(truth.pixels.size)}
    return {"path": str(path), "partial": False, "test_lights": int(np.prod(truth.light_shape)),
            "test_pixels": int(np.prod(truth.image_shape[:2]))}


def figure_light(truth, light_shape, budgets, *, seed: int, light_positions=None) -> int | None:
    """The light the report's images show: the first test light (every light, for a full truth)
    that no method of the first trial sampled at the largest budget, or None if there is none.

    Every method's lights are a prefix of the same Sobol sequence (:func:`budget_lights`), at most
    the largest budget long, so this light is unsampled by all of them.
    """
    n = int(np.prod(light_shape))
    candidates = truth.lights if isinstance(truth, PartialTruth) else np.arange(n)
    used = budget_lights(light_shape, min(max(budgets), n), seed=seed, light_positions=light_positions)
    free = candidates[~np.isin(candidates, used)]
    return int(free[0]) if free.size else None


def truth_image(truth, light: int) -> np.ndarray:
    """The truth's image ``(H, W, C)`` under ``light`` (a test light of a partial truth)."""
    if isinstance(truth, PartialTruth):
        k = int(np.searchsorted(truth.lights, light))
        return np.asarray(truth.columns[..., k], dtype=np.float32)
    H, W, C = truth.image_shape
    return np.asarray(truth.matrix()[:, light], dtype=np.float32).reshape(H, W, C)


def _prepare_rig_evaluation(rig, truth, gamma, light_shape, light_positions):
    """What an evaluation on a rig starts from: ``(gamma, partial, rig, coordinates, matrix)``.

    ``gamma`` parsed (:func:`relume.core.method.parse_gamma`); ``partial``, whether ``truth`` is a
    :class:`~relume.io.datasets.PartialTruth`; the rig in a :class:`CachingRig` (each image rendered
    once); the lights' coordinates ``(n, d)``; the full truth's matrix ``(m, n)`` (None for a partial one).

    Raises
    ------
    InputError
        Unless ``truth`` is a PartialTruth or a Dataset.
    """
    gamma = parse_gamma(gamma)
    partial = isinstance(truth, PartialTruth)
    require(partial or isinstance(truth, Dataset), f"truth must be a PartialTruth or a Dataset, got {type(truth).__name__}")
    cached = rig if isinstance(rig, CachingRig) else CachingRig(rig)
    coords = light_coordinates_of(light_shape, light_positions)
    matrix = None if partial else truth.matrix()
    return gamma, partial, cached, coords, matrix


@dataclass(frozen=True)
class RigEvaluation:
    """What :func:`evaluate_budgets_on_rig` gives.

    Attributes
    ----------
    result : dict
        The JSON-able records (the ``results.json`` of the report).
    images : dict of str -> ndarray of shape (H, W, C), float32
        Method -> its reconstruction under ``result["figure_light"]`` at the largest budget in
        the first trial, and ``"truth"`` -> the truth's image there (a test light's column);
        empty when every test light was sampled.
    """

    result: dict
    images: dict


def evaluate_budgets_on_rig(rig, truth, budgets, *, methods=BUDGET_DEFAULT_METHODS, gamma="auto", trials: int = 1,
                            seed: int = 0, truncation: Truncation = DEFAULT_TRUNCATION, light_positions=None,
                            name: str = "<rig>", truth_path: str = "<memory>", progress=None,
                            symmetric: bool = False, rows: bool = True, image_metrics: bool = False) -> dict:
    """Equal images on a rig: every method and budget captures by rendering, scored against ``truth``.

    Parameters
    ----------
    rig : Rig
        Columns and rows rendered on demand; wrapped in a :class:`CachingRig` so that the same
        light or pixel is rendered once in the run.
    truth : PartialTruth or Dataset
        A partial truth: eq 15 over its entries with a bootstrap interval
        (:func:`relume.core.metrics.model_partial_error`); a dataset: eq 15 over every entry.
        Checked against the rig by the caller (:func:`relume.capture.acquisition.check_truth_for_rig`).
    budgets : sequence of int
        Image budgets, each in [8, n - 1] with ``budget // 2 < H·W``.
    methods : sequence of str, keyword-only
        Among :data:`relume.evaluation.trials.BUDGET_METHODS`.
    trials, seed, gamma, truncation : keyword-only
        As for :func:`evaluate_budgets` (trial k has seed ``seed + k``).
    light_positions : ndarray of shape light_shape + (3,), optional, keyword-only
        The rig's light positions (interpolation's coordinates and the Sobol lights' grid).
    name, truth_path : str, keyword-only
        The rig spec and the truth's path, for the record.
    progress : callable (images, method, k, trials, BudgetTrial), optional
    symmetric : bool, keyword-only
        A symmetric rig (lights = pixels, ``scene:marble``): every image is a column and, by
        reciprocity, a row (:func:`relume.evaluation.trials.run_budget_trial`'s ``symmetric``).
    rows : bool, keyword-only
        Whether the rig captures rows; without (an imported dome), only the methods that use
        lights alone run (:data:`relume.evaluation.light_holdout.COLUMN_METHODS`).
    image_metrics : bool, keyword-only
        Against a full truth, also score the unsampled lights' images in PSNR and SSIM on 8-bit
        sRGB (:func:`relume.evaluation.light_holdout.image_scores`): trials carry ``psnr`` and
        ``ssim``, records ``mean_psnr`` and ``mean_ssim``.

    Returns
    -------
    RigEvaluation
        ``result``: ``{"dataset" (the rig spec), "rig", "truth" (:func:`truth_summary`), "budget": True,
        "brute_force_images", "rendered" (:meth:`CachingRig.record`), "figure_light",
        "results": [record, ...]}``; one record per (budget, method), budgets outer, as
        a dataset's (a trial's ``seconds`` without the
        renders it waited for, which ``rendered["seconds"]`` counts), and against a partial truth each
        trial carries ``relative_error_interval`` and ``partial_truth``, each record
        ``relative_error_interval`` (the union of its trials' intervals; one trial: its interval).
        ``images``: the report's images (:class:`RigEvaluation`).
    """
    from ..core.metrics import model_partial_error, model_relative_error

    trials = check_int(trials, "trials", 1, MAX_TRIALS)
    seed = check_seed(seed, "seed", count=trials)
    budgets = sorted({int(b) for b in budgets})
    require(bool(budgets), "budget must hold at least one image count")
    H, W, C = rig.image_shape
    light_shape = tuple(rig.light_shape)
    n = int(np.prod(light_shape))
    limit = n - 1
    require(min(budgets) >= MIN_BUDGET and max(budgets) <= limit,
            f"budget must be >= {MIN_BUDGET} and <= {limit} images (all lights but one) for this rig, "
            f"got {min(budgets)}-{max(budgets)}")
    require(max(budgets) // 2 <= H * W - 1, f"budget must leave one pixel unsampled ({H * W} pixels), got {max(budgets)}")
    methods = list(methods)
    for m in methods:
        require(m in BUDGET_METHODS, f"method must be one of {BUDGET_METHODS}, got {m!r}")
    require(len(set(methods)) == len(methods), f"method must not repeat a method, got {methods}")
    if not rows:
        others = [m for m in methods if m not in COLUMN_METHODS]
        require(not others, f"method must use lights alone on a rig without rows ({', '.join(COLUMN_METHODS)}), "
                            f"got {', '.join(others)}")
    gamma, partial, cached, coords, matrix = _prepare_rig_evaluation(rig, truth, gamma, light_shape, light_positions)
    light = figure_light(truth, light_shape, budgets, seed=seed, light_positions=light_positions)
    images: dict = {}
    results = []
    for B in budgets:
        for m in methods:
            done = []
            for k in range(trials):
                keep = light is not None and B == budgets[-1] and k == 0

                def score(model, keep=keep, m=m):
                    if keep:
                        images[m] = model.columns_at([light])[0]
                    if partial:
                        return model_partial_error(model, truth)
                    out = {"relative_error": model_relative_error(model, matrix)}
                    if image_metrics:
                        out.update(held_out_image_scores(model, matrix))
                    return out

                before = cached.rendering_seconds
                t = run_budget_trial(cached, matrix, B, method=m, gamma=gamma, seed=seed + k, truncation=truncation,
                                     coordinates=coords, light_positions=light_positions, score=score,
                                     symmetric=symmetric, rows=rows)
                # the trial's seconds are its fit: the renders it waited for are the run's ("rendered")
                t = replace(t, seconds=max(t.seconds - (cached.rendering_seconds - before), 0.0),
                            partial=t.partial if partial else None)  # a full truth: eq 15, no interval
                done.append(t)
                if progress is not None:
                    progress(B, m, k + 1, trials, t)
            rec = {"dataset": name, "method": m, "images": B, "trials": [t.record() for t in done],
                   "mean_relative_error": float(np.mean([t.relative_error for t in done])),
                   "mean_estimated_error": float(np.mean([t.estimated_error for t in done]))}
            if image_metrics and not partial:
                rec["mean_psnr"] = float(np.mean([t.image_scores["psnr"] for t in done]))
                rec["mean_ssim"] = float(np.mean([t.image_scores["ssim"] for t in done]))
            if partial:
                rec["relative_error_interval"] = [float(min(t.partial["relative_error_interval"][0] for t in done)),
                                                  float(max(t.partial["relative_error_interval"][1] for t in done))]
            results.append(rec)
    if light is not None and images:
        images["truth"] = truth_image(truth, light)
    result = {"dataset": name, "rig": name, "truth": truth_summary(truth, truth_path), "budget": True,
              "brute_force_images": n, "rendered": cached.record(), "figure_light": light,
              "split": {str(B): list(budget_split(B)) for B in budgets}, "results": results}
    return RigEvaluation(result, images)


def held_out_image_scores(model, matrix: np.ndarray) -> dict:
    """PSNR and SSIM (8-bit sRGB, :func:`relume.evaluation.light_holdout.image_scores`) of a
    model's images under every light it did not sample, against the full truth ``(m, n)``."""
    H, W, C = model.image_shape
    held = np.setdiff1d(np.arange(model.n), model.lights)
    truth = np.ascontiguousarray(np.asarray(matrix)[:, held].T).reshape((held.size, H, W, C))
    return image_scores(truth, model.columns_at(held))


def evaluate_budgets(dataset: Dataset, budgets, *, methods=BUDGET_DEFAULT_METHODS, gamma="auto", trials: int = 1,
                     seed: int = 0, truncation: Truncation = DEFAULT_TRUNCATION, progress=None,
                     symmetric: bool = False) -> dict:
    """Equal images on a dataset: the dataset as a rig (:class:`~relume.capture.rigs.MatrixRig`),
    scored against itself (eq 15 over every entry), by :func:`evaluate_budgets_on_rig`.

    One driver for datasets and rigs: the same budgets' checks, trials, seeds and records.
    ``symmetric``: a symmetric dataset (``light_shape == (H, W)``), every image a column and a row.
    A dataset without a dual setup (description ``"rows": false``, :func:`relume.evaluation.light_holdout.has_rows`)
    runs only the methods that use lights alone; one whose lights are unit directions (an
    imported capture) is also scored in PSNR and SSIM on 8-bit sRGB (``image_metrics``).

    Returns
    -------
    dict
        ``{"dataset", "budget": True, "brute_force_images", "results": [record, ...]}`` with one
        record ``{"dataset", "method", "images", "trials", "mean_relative_error",
        "mean_estimated_error"}`` per (budget, method), budgets outer (ascending).
        ``brute_force_images`` is ``n``: every column captured, error 0.
    """
    from ..capture.rigs import MatrixRig

    H, W, _ = dataset.image_shape
    if symmetric:
        require(tuple(dataset.light_shape) == (H, W),
                f"--symmetric needs light_shape == (H, W) = {(H, W)}, got {dataset.light_shape}")
    name = dataset_name(dataset)
    check_column_methods(dataset, methods)
    out = evaluate_budgets_on_rig(MatrixRig(dataset.T), dataset, budgets, methods=methods, gamma=gamma, trials=trials,
                                  seed=seed, truncation=truncation, light_positions=dataset.light_positions, name=name,
                                  truth_path=name, progress=progress, symmetric=symmetric, rows=has_rows(dataset),
                                  image_metrics=is_direction_list(dataset)).result
    return {"dataset": name, "budget": True, "brute_force_images": out["brute_force_images"], "results": out["results"]}


def evaluate_sweep_on_rig(rig, truth, counts, *, methods=("kernel-nystrom",), gamma="auto", trials: int = 1, seed: int = 0,
                          truncation: Truncation = DEFAULT_TRUNCATION, light_positions=None, name: str = "<rig>",
                          truth_path: str = "<memory>", progress=None) -> RigEvaluation:
    """Section 5.1's sweep on a rig: S pixels and S lights at random, rendered, scored against ``truth``.

    The captures are :func:`relume.evaluation.trials.run_trial`'s (the same seeded draw of pixels
    and lights, :func:`relume.capture.sampling.uniform_random_samples`); ``interpolation`` renders
    only its S columns and is the plain spline as a model
    (:func:`relume.core.interpolation.interpolation_model`), so nothing of size m x n is made.

    Parameters
    ----------
    rig, truth, trials, seed, gamma, truncation, light_positions, name, truth_path
        As :func:`evaluate_budgets_on_rig`.
    counts : sequence of int
        Sample counts S, each in [1, min(H·W, n) - 1].
    methods : sequence of str, keyword-only
        Among :data:`relume.evaluation.trials.METHODS`.
    progress : callable (S, method, k, trials, record), optional

    Returns
    -------
    RigEvaluation
        ``result``: ``{"dataset", "rig", "truth", "rendered", "figure_light", "results"}``, one
        record ``{"dataset", "method", "samples", "images", "trials", "mean_relative_error"}``
        per (count, method), counts outer; trials as :class:`relume.evaluation.trials.Trial`'s
        records (``seconds`` without rendering), against a partial truth with
        ``relative_error_interval`` and ``partial_truth``, and the record with
        ``relative_error_interval`` (the union over trials). ``images``: as
        :func:`evaluate_budgets_on_rig`'s, at the largest count.
    """
    from ..capture.sampling import random_indices, take_samples
    from ..core.interpolation import interpolation_model
    from ..core.kernel import kernel_map, rank_factor
    from ..core.method import kernel_nystrom
    from ..core.metrics import model_partial_error, model_relative_error, rank_at_energy
    from .trials import MAX_SWEEP_COUNTS, METHODS, Trial

    trials = check_int(trials, "trials", 1, MAX_TRIALS)
    seed = check_seed(seed, "seed", count=trials)
    counts = sorted({int(S) for S in counts})
    require(bool(counts) and len(counts) <= MAX_SWEEP_COUNTS, f"sweep must hold 1 to {MAX_SWEEP_COUNTS} sample counts, got {len(counts)}")
    H, W, C = rig.image_shape
    light_shape = tuple(rig.light_shape)
    n = int(np.prod(light_shape))
    limit = min(H * W, n) - 1
    require(min(counts) >= 1 and max(counts) <= limit,
            f"samples must be >= 1 and < min(pixels, lights) = {limit + 1} for this rig, got {max(counts)}")
    methods = list(methods)
    for m in methods:
        require(m in METHODS, f"method must be one of {METHODS}, got {m!r}")
    gamma, partial, cached, coords, matrix = _prepare_rig_evaluation(rig, truth, gamma, light_shape, light_positions)
    # the figure light: a test light no draw of the first trial sampled at the largest count
    drawn = random_indices(counts[-1], n, np.random.default_rng(seed), "samples")
    candidates = truth.lights if partial else np.arange(n)
    free = candidates[~np.isin(candidates, drawn)]
    light = int(free[0]) if free.size else None
    images: dict = {}
    results = []
    for S in counts:
        for m in methods:
            done = []
            for k in range(trials):
                before = cached.rendering_seconds
                t0 = time.perf_counter()
                if m == "interpolation":
                    lights = random_indices(S, n, np.random.default_rng(seed + k), "samples")
                    cols = cached.columns(lights).reshape(S, H * W * C).T
                    model = interpolation_model(np.ascontiguousarray(cols), lights, (H, W, C), light_shape, coords, seed=seed + k,
                                                column_noise=column_noise_of(cached, lights))
                    fA, used = None, S
                else:
                    rng = np.random.default_rng(seed + k)
                    lights = random_indices(S, n, rng, "samples")
                    s = take_samples(cached, random_indices(S, H * W, rng, "samples"), lights)
                    model = kernel_nystrom(s, gamma=1.0 if m == "nystrom" else gamma, truncation=truncation, seed=seed + k)
                    fA, used = kernel_map(s.columns[s.row_index], model.gamma, model.scale, dtype=np.float64), 2 * S
                seconds = time.perf_counter() - t0 - (cached.rendering_seconds - before)
                if light is not None and S == counts[-1] and k == 0:
                    images[m] = model.columns_at([light])[0]
                score = model_partial_error(model, truth) if partial else None
                error = score["relative_error"] if partial else model_relative_error(model, matrix)
                t = Trial(seed=seed + k, relative_error=float(error), gamma=float(model.gamma) if fA is not None else float("nan"),
                          rank_fA=rank_at_energy(fA) if fA is not None else 0, seconds=max(seconds, 0.0),
                          estimated_error=float("nan") if model.estimated_error is None else float(model.estimated_error),
                          truncation=model.truncation if fA is not None else "",
                          rank_factor=rank_factor(fA) if fA is not None else float("nan"), images=used,
                          clipped_entries=model.clipped_entries if fA is not None else 0)
                rec = t.record()
                if partial:
                    rec.update(relative_error_interval=score["relative_error_interval"], partial_truth=score)
                done.append(rec)
                if progress is not None:
                    progress(S, m, k + 1, trials, rec)
            out = {"dataset": name, "method": m, "samples": S, "images": done[0]["images"], "trials": done,
                   "mean_relative_error": float(np.mean([t["relative_error"] for t in done])),
                   "mean_estimated_error": float(np.mean([t["estimated_error"] for t in done]))}
            if partial:
                out["relative_error_interval"] = [float(min(t["relative_error_interval"][0] for t in done)),
                                                  float(max(t["relative_error_interval"][1] for t in done))]
            results.append(out)
    if light is not None and images:
        images["truth"] = truth_image(truth, light)
    result = {"dataset": name, "rig": name, "truth": truth_summary(truth, truth_path), "brute_force_images": n,
              "rendered": cached.record(), "figure_light": light, "results": results}
    return RigEvaluation(result, images)
