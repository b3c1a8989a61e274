"""Held-out scoring: the samples split into paired folds, each fold's held-out entries predicted
from the rest and scored against them (eq 15 on held-out entries), at every candidate cutoff.

The samples are split into ``K`` folds of sampled pixels and ``K`` folds of sampled lights, paired.
Holding out pixel fold ``i`` *and* light fold ``i`` leaves a smaller capture of the same shape
(``r' = r - r/K`` pixels, ``c' = c - c/K`` lights, the same aspect ``r/c``). Every measured entry
that this smaller capture did not see is an entry of its block ``B`` (eq 15): the held-out pixels'
rows at every light it did not sample, and the held-out lights' columns at every unsampled pixel.
Predicting them (:mod:`relume.core.fold_prediction`) and pooling the squared errors over the folds
estimates eq 15's error of a capture of ``(1 - 1/K)`` the size. Keeping the aspect matters:
Nyström's error peaks where ``r = c`` (the pseudoinverse is worst conditioned there), so a hold-out
that drops only pixels or only lights predicts from a better-conditioned ``A`` than the capture
has, and is optimistic.

The held-out pixels and lights are the sampled ones, and eq 15 sums over the unsampled ones, so
each held-out pixel (light) is weighted by the share of the image (light plane) it stands for: the
size of its nearest-neighbour cell among the sampled pixels (lights), flattened to its square root
(:func:`~relume.core.subsampling.cell_weights`). Without it, a draw that happened to sample several
lights on the edge of the light plane, where the transport is extrapolated and hardest to predict,
scores them at their count in the draw instead of their share of the plane, and overstates the error.

The entries scored are random subsets of the unsampled ones (:mod:`relume.core.subsampling`); the
split, the subsets and the targets are made once (:func:`holdout_plan`) and scored at any γ
(:func:`score_plan`). The estimator built on these scores is :mod:`relume.core.holdout`.

References
----------
Wang et al. 2009, equation 15 (the error estimated).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import require
from .fold_prediction import FoldSide, fold_target, prediction_factors, reduced_svd, retained_ranks, score_ranks
from .kernel import kernel_map
from .linalg import HOLDOUT_CUTOFFS
from .metrics import ratio_error
from .samples import Samples
from .subsampling import HOLDOUT_LIGHTS, HOLDOUT_ROWS, cell_weights, draw_subset, draw_units, ratio_standard_error

#: Default folds: each holds out a tenth of the samples (docs/validation.md#the-estimators-constants).
HOLDOUT_FOLDS = 10

#: Which measurement of the block ``A`` (sampled pixels x sampled lights) a fold's reduced fit and
#: its held-out pixels read (:func:`holdout_plan`): the rows' (``R[:, lights]``, what the γ search
#: scores) or the columns' (``C[sampled rows]``, what the reconstruction reads). A rig measures ``A``
#: twice, each with its own noise; a dataset's simulated captures once (the two are equal).
HOLDOUT_DESIGNS = ("rows", "columns")

#: Held-out errors within this fraction of the least count as equal (docs/validation.md#the-estimators-constants).
CUTOFF_TOLERANCE = 0.02

#: Streams of the random subsets (with the seed): their own, so the fold split is the same
#: whatever subsets are drawn, and a subset computation scores the folds of the full one. (Stream
#: 1 draws the cells' points; :mod:`relume.core.blow_up` draws from stream 4.)
_ROWS_STREAM, _LIGHTS_STREAM = 2, 3


@dataclass(frozen=True)
class HoldoutScore:
    """Held-out prediction errors for one (γ, cutoff).

    Attributes
    ----------
    cutoff : float
        The relative pseudoinverse cutoff.
    squared_error, squared_truth : tuple of float
        Sums over the predicted entries of each side, weighted by the held-out pixel's or light's
        cell weight (:func:`~relume.core.subsampling.cell_weights`): held-out pixels' rows (at the
        lights the reduced capture did not sample), then held-out lights' columns (at the unsampled
        pixels). One side only for symmetric samples.
    entries : int
    extrapolated : float or None
        The error extrapolated to the full capture (:func:`~relume.core.holdout.extrapolated_error`), if computed.
    units : tuple of ndarray of shape (u, 2), or None
        Per side, each held-out unit's (weighted squared error, weighted squared truth): the
        held-out pixels on the rows side, the held-out lights on the columns side (and the
        held-out points of symmetric samples). Recorded by ``holdout_scores(..., units=True)``.
    standard_errors : tuple of float, or None
        Per side, the standard error of its relative error that scoring a random subset of the
        unsampled lights (rows side) or rows (columns side) leaves (:func:`~relume.core.subsampling.ratio_standard_error`):
        0 where every one was scored.
    fold_sums : (ndarray of shape (K, sides), ndarray of shape (K, sides)), or None
        Per fold, each side's sums of squared error and of squared truth: what the folds' spread
        (:attr:`fold_standard_error`) is computed from.
    """

    cutoff: float
    squared_error: tuple
    squared_truth: tuple
    entries: int
    extrapolated: float | None = None
    units: tuple | None = None
    standard_errors: tuple | None = None
    fold_sums: tuple | None = None

    @property
    def fold_standard_error(self) -> float:
        """The standard error of :attr:`holdout_error` from its folds' spread (the delete-one-fold
        jackknife, :func:`~relume.core.noise_estimate.fold_standard_error`); inf where not recorded."""
        from .noise_estimate import fold_standard_error

        if self.fold_sums is None:
            return float("inf")
        return fold_standard_error(*self.fold_sums)

    @property
    def side_errors(self) -> tuple[float, ...]:
        """The relative error of each side's predictions."""
        return tuple(ratio_error(e, t) for e, t in zip(self.squared_error, self.squared_truth) if t > 0)

    @property
    def holdout_error(self) -> float:
        """The root mean square of the sides' relative errors (a capture of ``1 - 1/K`` the size).

        Eq 15's block pairs unsampled pixels with unsampled lights. The rows side sees exactly the
        unsampled lights, through the sampled pixels; the columns side exactly the unsampled
        pixels, through the sampled lights. Each stands in for the block with the sampling noise of
        the other, so they are weighted equally (pooling the sums would let the columns side, with
        far more entries, outweigh the rows side whatever its noise).
        """
        sides = self.side_errors
        if not sides:
            return 0.0
        return float(np.sqrt(np.mean(np.square(sides))))

    @property
    def standard_error(self) -> float:
        """The standard error of :attr:`holdout_error` from the subsets scored (0 if none).

        ``h = sqrt(mean_i e_i²)`` over ``S`` sides, so ``dh = Σ_i e_i de_i / (S h)``; the sides'
        subsets are drawn independently.
        """
        if self.standard_errors is None:
            return 0.0
        pairs = [(ratio_error(e, t), se) for e, t, se in zip(self.squared_error, self.squared_truth, self.standard_errors) if t > 0]
        h = self.holdout_error
        if not pairs or not np.isfinite(h):
            return float("inf") if pairs else 0.0
        if h == 0:
            return float(np.sqrt(np.mean([se**2 for _, se in pairs])))
        return float(np.sqrt(sum((e * se) ** 2 for e, se in pairs)) / (len(pairs) * h))

    @property
    def relative_error(self) -> float:
        """The estimate of eq 15: extrapolated to the full capture where computed, else :attr:`holdout_error`."""
        return self.holdout_error if self.extrapolated is None else self.extrapolated


def _split(count: int, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    return np.array_split(rng.permutation(count), k)


def fold_count(samples: Samples, folds: int) -> int:
    """The folds actually used: at least 2, at most the number of sampled pixels or lights."""
    r, c = len(samples.pixels), len(samples.lights)
    return int(max(2, min(folds, r, c)))


class _Accumulator:
    """Sums of squared error and truth per cutoff over the folds."""

    def __init__(self, cutoffs, gamma, scale, sides: int, units: bool = False, subsets=None):
        self.cutoffs = np.asarray(cutoffs, dtype=np.float64)
        self.gamma, self.scale = gamma, scale
        self.se = np.zeros((sides, len(cutoffs)))
        self.st = np.zeros(sides)
        self.entries = 0
        # Per side, (drawn, population) of the units drawn at random, and their per-unit sums
        # over the folds (error per cutoff, truth): what the standard error is computed from.
        self.subsets = list(subsets) if subsets is not None else [(0, 0)] * sides
        self.sub_e = [np.zeros((n, len(cutoffs))) for n, _ in self.subsets]
        self.sub_t = [np.zeros(n) for n, _ in self.subsets]
        # Per cutoff and side, the per-unit sums of each fold (lists of (u, 2) arrays).
        self.units = [[[] for _ in range(sides)] for _ in cutoffs] if units else None
        self.fold_e: list[np.ndarray] = []  # per fold, (sides, cutoffs) squared errors
        self.fold_t: list[np.ndarray] = []  # per fold, (sides,) squared truths

    def score(self, fA: np.ndarray, sides) -> list:
        """One fold's scores: per side, :func:`~relume.core.fold_prediction.score_ranks` of its predictions from ``f(A')`` ``(p, q)`` (one SVD for every cutoff)."""
        s, Vt = reduced_svd(fA, float(self.cutoffs.min()) if self.cutoffs.size else 0.0)
        ks = retained_ranks(s, self.cutoffs)
        kmax = int(ks.max()) if ks.size else 0
        Ut = (Vt[:kmax] @ fA.T) / s[:kmax, None]  # U_kᵀ = Σ_k⁻¹ V_kᵀ f(A')ᵀ
        out = []
        for side in sides:
            if side.target.truth.size == 0:
                out.append(None)
                continue
            P, Z = prediction_factors(side, Ut, s, Vt, kmax)
            out.append(score_ranks(P, Z, ks, side.target, self.gamma, self.scale, units=self.units is not None))
        return out

    def merge(self, sides, scored) -> None:
        """Add one fold's scores (:meth:`score`) to the sums, in fold order."""
        fe, ft = np.zeros_like(self.se), np.zeros_like(self.st)
        self.fold_e.append(fe)
        self.fold_t.append(ft)
        for i, (side, result) in enumerate(zip(sides, scored)):
            if result is None:
                continue
            error, drawn, per_unit = result
            target = side.target
            self.st[i] += target.squared_truth
            self.entries += target.truth.size
            self.se[i] += error
            fe[i] += error
            ft[i] += target.squared_truth
            if drawn is not None:
                count = target.drawn[1]
                self.sub_t[i][:count] += target.drawn_truth
                self.sub_e[i][:count] += drawn
            if self.units is not None:
                for j, u in enumerate(per_unit):
                    self.units[j][i].append(u)

    def scores(self) -> list[HoldoutScore]:
        st = tuple(float(x) for x in self.st)
        units = [None] * len(self.cutoffs) if self.units is None else [
            tuple(np.concatenate(side) if side else np.zeros((0, 2)) for side in per_cutoff) for per_cutoff in self.units]
        errors = [tuple(_side_standard_error(self.se[side, i], self.st[side], self.sub_e[side][:, i], self.sub_t[side], population)
                        for side, (_, population) in enumerate(self.subsets)) for i in range(len(self.cutoffs))]
        folds_t = np.array(self.fold_t).reshape(-1, len(self.st))
        folds_e = np.array(self.fold_e).reshape(-1, len(self.st), len(self.cutoffs))
        return [HoldoutScore(float(c), tuple(float(x) for x in self.se[:, i]), st, self.entries, units=units[i],
                             standard_errors=errors[i], fold_sums=(folds_e[:, :, i], folds_t))
                for i, c in enumerate(self.cutoffs)]


def _side_standard_error(E: float, T: float, a: np.ndarray, b: np.ndarray, population: int) -> float:
    """The standard error of a side's relative error ``sqrt(E / T)``: half the ratio's relative one."""
    se_ratio = ratio_standard_error(E, T, a, b, population)
    if se_ratio == 0.0 or T <= 0:
        return 0.0
    ratio = E / T
    if not np.isfinite(se_ratio) or not np.isfinite(ratio):
        return float("inf")
    return float(se_ratio / (2.0 * np.sqrt(ratio))) if ratio > 0 else float(np.sqrt(se_ratio))


def holdout_scores(samples: Samples, gamma: float, *, cutoffs=HOLDOUT_CUTOFFS, folds: int = HOLDOUT_FOLDS,
                   seed: int = 0, scale: float | None = None, units: bool = False,
                   rows: int | None = HOLDOUT_ROWS, lights: int | None = HOLDOUT_LIGHTS, plan: "HoldoutPlan | None" = None,
                   design: str = "rows") -> list[HoldoutScore]:
    """Predict held-out sampled rows and columns from the rest, for each relative cutoff.

    Parameters
    ----------
    samples : Samples
    gamma : float
    cutoffs : sequence of float, keyword-only
        Relative pseudoinverse cutoffs to score.
    folds : int, keyword-only
        ``K``: each fold holds out ``1/K`` of the sampled pixels and of the sampled lights.
    seed : int, keyword-only
        Seeds the fold split and, each from its own stream, the subsets of rows and lights scored.
    scale : float, keyword-only, optional
        The kernel's normalisation (default: the largest sample).
    units : bool, keyword-only
        Also record each held-out pixel's and light's sums (:attr:`HoldoutScore.units`).
    rows, lights : int or None, keyword-only
        How many unsampled rows score the held-out lights' columns, and how many unsampled lights
        the held-out pixels' rows (:data:`~relume.core.subsampling.HOLDOUT_ROWS`, :data:`~relume.core.subsampling.HOLDOUT_LIGHTS`, set by
        :data:`~relume.core.subsampling.SUBSET_PRECISION`); None scores every one. The cost is then independent of ``m``
        and ``n``: about ``K · (r·C · lights + rows · c/K) · |cutoffs|`` entries.
    plan : HoldoutPlan, keyword-only, optional
        :func:`holdout_plan` of these samples with these ``folds``, ``seed``, ``scale``, ``rows``
        and ``lights`` (which it then overrides): a search over γ makes it once and scores every
        γ with it.
    design : {"rows", "columns"}, keyword-only
        Which measurement of the block ``A`` each fold's reduced ``f(A')`` and its held-out pixels'
        entries at the kept lights are read from (:data:`HOLDOUT_DESIGNS`); ignored with ``plan``.

    Returns
    -------
    list of HoldoutScore, one per cutoff (``extrapolated`` unset), with the subsets' standard errors
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small products: threads only contend (and bits stay fixed)
        if plan is None:
            plan = holdout_plan(samples, folds=folds, seed=seed, scale=scale, rows=rows, lights=lights, design=design)
        return score_plan(plan, gamma, cutoffs=cutoffs, units=units)


@dataclass(frozen=True)
class HoldoutPlan:
    """What :func:`holdout_scores` scores, the same for every γ: the fold split, the subsets and the targets.

    Attributes
    ----------
    scale : float
        The kernel's normalisation.
    symmetric : bool
    sources : dict of str to ndarray
        The measured blocks the kernel maps (float32, value units).
    folds : list of dict
        Per fold (and channel, for symmetric samples), the index arrays into ``sources`` and the
        :class:`~relume.core.fold_prediction.FoldTarget` of each side.
    subsets : list of (int, int or None)
        Per side, the units drawn and the population they were drawn from (:class:`_Accumulator`).
    """

    scale: float
    symmetric: bool
    sources: dict
    folds: list
    subsets: list


def holdout_plan(samples: Samples, *, folds: int = HOLDOUT_FOLDS, seed: int = 0, scale: float | None = None,
                 rows: int | None = HOLDOUT_ROWS, lights: int | None = HOLDOUT_LIGHTS, design: str = "rows") -> HoldoutPlan:
    """The γ-independent part of :func:`holdout_scores` (same parameters): fold split, subsets, targets.

    ``design="columns"`` reads each fold's reduced ``f(A')`` and its held-out pixels' entries at the
    kept lights from ``A`` as the columns measured it, ``C[sampled rows]``, as
    :func:`relume.core.nystrom.nystrom_fit` and an unsampled pixel's reconstruction read them;
    ``"rows"`` (the γ search's) from ``R[:, lights]``. The right factors (the rows at the lights
    predicted) and the targets are the same either way. Symmetric samples measure ``A`` once.
    """
    require(design in HOLDOUT_DESIGNS, f"design must be one of {HOLDOUT_DESIGNS}, got {design!r}")
    rng = np.random.default_rng(seed)  # the fold split only
    row_rng = np.random.default_rng([seed, _ROWS_STREAM])
    light_rng = np.random.default_rng([seed, _LIGHTS_STREAM])
    scale = samples.scale if scale is None else scale
    Cn = samples.n_channels
    K = fold_count(samples, folds)

    if samples.symmetric:
        # Holding out a point removes both its column and (by symmetry) its row: the reduced
        # capture keeps the square shape of the full one.
        pts = samples.pixels
        c = len(pts)
        HW = samples.m // Cn
        mask = np.ones(HW, bool)
        mask[pts] = False
        free = np.flatnonzero(mask)
        targets = draw_subset(free, None if rows is None else max(1, rows // Cn), row_rng)
        point_w = cell_weights(pts, samples.image_shape[:2], np.random.default_rng([seed, 1]))
        entries = []
        for held in _split(c, K, rng):
            rest = np.setdiff1d(np.arange(c), held)
            drawn = (0, targets.size)
            for ch in range(Cn):
                C_ch = samples.columns[ch::Cn]  # (HW, c)
                A = C_ch[pts[rest]][:, rest]
                left = np.concatenate([C_ch[targets][:, rest], C_ch[pts[held]][:, rest]])
                truth = np.concatenate([C_ch[targets][:, held], C_ch[pts[held]][:, held]])
                entries.append({"A": 0.5 * (A + A.T), "left": left, "right": C_ch[pts[rest]][:, held],
                                "target": fold_target(truth, np.ones(len(left)), point_w[held], 0, drawn, scale)})
        return HoldoutPlan(scale, True, {}, entries, [(targets.size, free.size)])

    R = samples.measured_rows()
    r, c = len(samples.pixels), len(samples.lights)
    light_mask = np.ones(samples.n, bool)
    light_mask[samples.lights] = False
    free_lights = np.flatnonzero(light_mask)
    light_subset, light_weight, lights_drawn = draw_units(free_lights, samples.light_energy, lights, light_rng)
    row_mask = np.ones(samples.m, bool)
    row_mask[samples.row_index] = False
    free_rows = np.flatnonzero(row_mask)
    unsampled_rows, row_weight, rows_drawn = draw_units(free_rows, samples.row_energy, rows, row_rng)
    subsets = [(light_subset.size, None if lights_drawn else light_subset.size),
               (unsampled_rows.size, None if rows_drawn else unsampled_rows.size)]
    R_lit = R[:, samples.lights]  # (rC, c): A as the rows measured it; column j is light lights[j]
    R_sub = R[:, light_subset]  # (rC, N): the rows at the drawn unsampled lights
    C_unsampled = samples.columns[unsampled_rows]
    cell_rng = np.random.default_rng([seed, 1])  # its own stream: the fold split stays that of the seed
    pixel_w = np.repeat(cell_weights(samples.pixels, samples.image_shape[:2], cell_rng), Cn)  # (rC,)
    light_w = cell_weights(samples.lights, samples.light_shape, cell_rng)  # (c,)
    entries = []
    for held_px, held_l in zip(_split(r, K, rng), _split(c, K, rng)):
        keep_px = np.setdiff1d(np.arange(r), held_px)
        keep_l = np.setdiff1d(np.arange(c), held_l)
        keep_rows = (keep_px[:, None] * Cn + np.arange(Cn)).ravel()
        held_rows = (held_px[:, None] * Cn + np.arange(Cn)).ravel()
        # The lights the reduced capture did not sample: the drawn unsampled ones, then its held-out ones.
        unseen_weight = np.concatenate([light_weight, np.ones(held_l.size)])
        entries.append({
            "keep_rows": keep_rows, "held_rows": held_rows, "keep_l": keep_l, "held_l": held_l,
            # held-out pixels' rows at the unseen lights
            "rows_side": fold_target(np.concatenate([R_sub[held_rows], R_lit[held_rows][:, held_l]], axis=1),
                                 pixel_w[held_rows], unseen_weight, Cn, (1, light_subset.size), scale),
            # held-out lights' columns at the unsampled pixels
            "columns_side": fold_target(C_unsampled[:, held_l], row_weight, light_w[held_l], 0, (0, unsampled_rows.size), scale),
        })
    sources = {"R_lit": R_lit, "R_sub": R_sub, "C_unsampled": C_unsampled}
    if design == "columns":
        sources["A_columns"] = samples.columns[samples.row_index]  # (rC, c): A as the columns measured it
    return HoldoutPlan(scale, False, sources, entries, subsets)


def score_plan(plan: HoldoutPlan, gamma, *, cutoffs, units, ceiling: float | None = None):
    """Score a :func:`holdout_plan` at one γ: what :func:`holdout_scores` returns, from its plan.

    Parameters
    ----------
    plan : HoldoutPlan
    gamma : float
    cutoffs : sequence of float, keyword-only
        Relative pseudoinverse cutoffs to score.
    units : bool, keyword-only
        Also record each held-out pixel's and light's sums (:attr:`HoldoutScore.units`).
    ceiling : float, keyword-only, optional
        Stop as soon as the folds scored prove every cutoff's held-out error above it
        (:func:`holdout_error_bound`): how the γ search drops grid points that cannot be its best.

    Returns
    -------
    list of HoldoutScore
        Without ``ceiling``: one per cutoff (``extrapolated`` unset).
    tuple
        With ``ceiling``: ``(None, bound)`` once the bound exceeds it, else ``(scores, least held-out
        error)`` after every fold.

    Notes
    -----
    The folds' products are small: callers limit BLAS to one thread (as :func:`holdout_scores`
    does), so threads do not contend and the sums are the same bits on every machine.
    """
    f = lambda x: kernel_map(x, gamma, plan.scale, dtype=np.float64)  # noqa: E731
    if plan.symmetric:
        acc = _Accumulator(cutoffs, gamma, plan.scale, sides=1, units=units, subsets=plan.subsets)
        jobs = [(f(e["A"]), [FoldSide(f(e["left"]), None, (f(e["right"]),), None, e["target"])]) for e in plan.folds]
    else:
        acc = _Accumulator(cutoffs, gamma, plan.scale, sides=2, units=units, subsets=plan.subsets)
        fA = f(plan.sources["R_lit"])
        fA_fit = f(plan.sources["A_columns"]) if "A_columns" in plan.sources else fA  # the design's A
        fR_sub = f(plan.sources["R_sub"])
        fC_unsampled = f(plan.sources["C_unsampled"])
        jobs = []
        for e in plan.folds:
            keep_rows, held_rows, keep_l, held_l = e["keep_rows"], e["held_rows"], e["keep_l"], e["held_l"]
            fA_held_l = fA[:, held_l]
            jobs.append((fA_fit[keep_rows][:, keep_l], [
                # held-out pixels' rows at the unseen lights
                FoldSide(fA_fit[held_rows][:, keep_l], None, (fR_sub, fA_held_l), keep_rows, e["rows_side"]),
                # held-out lights' columns at the unsampled pixels
                FoldSide(fC_unsampled, keep_l, (fA_held_l,), keep_rows, e["columns_side"]),
            ]))
    if ceiling is not None:
        truth = np.zeros(len(acc.st))  # each side's squared truth over every fold (known before any is scored)
        for _, sides in jobs:
            for i, side in enumerate(sides):
                if side.target.truth.size:
                    truth[i] += side.target.squared_truth
        for fA_reduced, sides in jobs:
            acc.merge(sides, acc.score(fA_reduced, sides))
            bound = holdout_error_bound(acc.se, truth)
            if bound > ceiling:
                return None, bound
        scores = acc.scores()
        return scores, best_score(scores).holdout_error
    scored = [acc.score(*job) for job in jobs]  # in fold order: the sums' order is fixed
    for (_, sides), result in zip(jobs, scored):  # in fold order, whatever the threads: the same sums
        acc.merge(sides, result)
    return acc.scores()


def holdout_error_bound(squared_error: np.ndarray, squared_truth: np.ndarray) -> float:
    """A lower bound on the held-out error of :func:`best_score` from the folds scored so far.

    Parameters
    ----------
    squared_error : ndarray of shape (sides, cutoffs)
        The sums of squared error over the folds scored so far (each fold only adds to them).
    squared_truth : ndarray of shape (sides,)
        The sums of squared truth over every fold (they do not depend on γ: known beforehand).

    Returns
    -------
    float
        ``min_c sqrt(mean_s E_sc / T_s)`` over the sides with ``T_s > 0``: each cutoff's
        :attr:`HoldoutScore.holdout_error` once every fold is scored is at least its term, and the
        error :func:`best_score` returns is at least the least of them.
    """
    keep = np.asarray(squared_truth) > 0
    if not keep.any():
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        ratios = np.asarray(squared_error)[keep] / np.asarray(squared_truth)[keep][:, None]
        return float(np.sqrt(np.min(np.mean(ratios, axis=0))))


def best_score(scores: list[HoldoutScore], *, tolerance: float = CUTOFF_TOLERANCE) -> HoldoutScore:
    """The largest cutoff whose held-out error is within ``1 + tolerance`` of the least one.

    Cross-validation's "one standard error" rule: among cutoffs that predict the held-out samples
    about equally well, the larger one inverts fewer small singular values, and so is the less
    likely to blow up at the unsampled entries, which the held-out ones cannot show.
    """
    least = min(s.holdout_error for s in scores)
    ok = [s for s in scores if s.holdout_error <= least * (1.0 + tolerance)]
    return max(ok, key=lambda s: s.cutoff)
