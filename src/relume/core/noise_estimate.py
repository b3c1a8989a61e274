"""The captures' noise, measured at no image cost, and held-out estimates of eq 15 against the clean transport.

Every held-out estimate (:mod:`relume.core.holdout`, the interpolation's and the smoothed fit's)
predicts *measured* entries, so it scores the captures' noise as error: with a held-out entry
``t + ν`` (clean value ``t``, noise ``ν`` independent of what predicted it), its expected squared
error is ``|t̂ - t|² + E ν²``. A rig that measures rows and columns measures the block ``A`` twice
(the sampled columns at the sampled pixels, the sampled rows at the sampled lights), and the two
measurements differ by their noise only: ``E |A_c - A_r|² = 2σ²`` per entry where the two are
independent. That gives the noise's share of the measured energy (:func:`block_noise`), and
removing it from a held-out score gives the error against the clean transport
(:func:`noise_free_error`). Where the two measurements share their noise (a dataset's simulated
captures, one render for rows, columns and truth) they are equal, the noise measured is 0, and the
estimate is the held-out one unchanged.

The interval is the folds': the delete-one-fold jackknife's standard error of the pooled held-out
error (:func:`fold_standard_error`), with the noise estimate's own (over the sampled pixels),
carried through :func:`noise_free_error` (:func:`noise_aware_estimate`).

References
----------
Wang et al. 2009, equation 15 (the error estimated). Quenouille 1949, Tukey 1958 (the jackknife);
Efron and Tibshirani 1993, *An Introduction to the Bootstrap*, ch. 11 (its standard error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The interval's coverage: two-sided 90 %, ``z = 1.645`` standard errors each side
#: (docs/validation.md, "The noise-aware estimate").
INTERVAL_LEVEL = 0.90
INTERVAL_Z = 1.6448536269514722


@dataclass(frozen=True)
class BlockNoise:
    """The captures' noise measured on the block ``A``, measured twice (:func:`block_noise`).

    Attributes
    ----------
    relative : float
        ``ρ``: one measurement's noise energy over the clean energy of ``A``, ``Σ σ² / Σ t²`` (eq
        15's ratio, squared). 0 where the two measurements agree.
    standard_error : float
        ``ρ``'s standard error, the jackknife's over the sampled pixels.
    entries : int
        Entries of ``A`` compared.
    noise_energy, clean_energy : float
        ``Σ σ²`` (half the two measurements' squared difference) and ``Σ t²`` (their inner product)
        over ``A``: ``relative`` is their ratio.
    """

    relative: float
    standard_error: float
    entries: int
    noise_energy: float = 0.0
    clean_energy: float = 0.0

    @property
    def noise(self) -> float:
        """``sqrt(ρ)``: one capture's relative noise against the clean transport (eq 15's measure)."""
        return float(np.sqrt(max(self.relative, 0.0)))


def block_noise(columns_A: np.ndarray, rows_A: np.ndarray) -> BlockNoise:
    """The noise of a capture from its two measurements of ``A``.

    Parameters
    ----------
    columns_A : ndarray of shape (p, c)
        ``A`` as the columns measured it (the sampled columns at the sampled rows), one group of
        rows per sampled pixel when ``p = r·C`` (the jackknife leaves out one row at a time).
    rows_A : ndarray of shape (p, c)
        ``A`` as the rows measured it, on the columns' scale (:func:`relume.capture.sample_sets.aligned`).

    Returns
    -------
    BlockNoise
        ``ρ = (Σ |A_c - A_r|² / 2) / Σ A_c A_r``: half the difference's energy is one measurement's
        noise (the two independent, of equal variance), and ``E[A_c A_r] = t²`` (the noise
        independent) is the clean energy. 0 when the measurements agree or ``A`` is empty.

    Notes
    -----
    .. math:: \\hat\\rho = \\frac{\\tfrac12 \\sum (A_c - A_r)^2}{\\sum A_c A_r}
    """
    a = np.asarray(columns_A, dtype=np.float64)
    b = np.asarray(rows_A, dtype=np.float64)
    if a.size == 0 or a.shape != b.shape:
        return BlockNoise(0.0, 0.0, 0)
    a = a.reshape(a.shape[0], -1)
    b = b.reshape(b.shape[0], -1)
    d = 0.5 * np.sum((a - b) ** 2, axis=1)  # per row of A
    t = np.sum(a * b, axis=1)
    D, T = float(d.sum()), float(t.sum())
    if D == 0.0 or T <= 0.0:
        return BlockNoise(0.0, 0.0, int(a.size), 0.0, max(T, 0.0))
    rho = D / T
    p = d.size
    if p < 2:
        return BlockNoise(rho, float("inf"), int(a.size), D, T)
    with np.errstate(divide="ignore", invalid="ignore"):
        loo = (D - d) / (T - t)  # each row of A left out
    loo = loo[np.isfinite(loo)]
    se = float(np.sqrt((p - 1) / p * np.sum((loo - loo.mean()) ** 2))) if loo.size == p else float("inf")
    return BlockNoise(float(rho), se, int(a.size), D, T)


def split_block_noise(noise: BlockNoise, against_columns: float, against_rows: float) -> tuple[BlockNoise, BlockNoise]:
    """The columns' and the rows' own noise, from a prediction of ``A`` that saw neither measurement.

    Parameters
    ----------
    noise : BlockNoise
        :func:`block_noise` of the two measurements (their mean noise).
    against_columns, against_rows : float
        ``S_c = Σ |P - A_c|²`` and ``S_r = Σ |P - A_r|²`` over ``A``'s entries, for predictions ``P``
        independent of both measurements' noise (held-out ones: each entry predicted from the
        other lights' columns).

    Returns
    -------
    (BlockNoise, BlockNoise)
        The columns' then the rows'. ``E S_c - E S_r = Σ σ_c² - Σ σ_r²`` and ``E Σ|A_c - A_r|² =
        Σ σ_c² + Σ σ_r²``, so ``Σ σ_c² = N + (S_c - S_r) / 2`` and ``Σ σ_r² = N - (S_c - S_r) / 2``
        with ``N`` :attr:`BlockNoise.noise_energy`, each kept in ``[0, 2N]``; standard errors scaled
        with the share.
    """
    N, T = noise.noise_energy, noise.clean_energy
    if N <= 0 or T <= 0 or not (np.isfinite(against_columns) and np.isfinite(against_rows)):
        return noise, noise
    half = 0.5 * (float(against_columns) - float(against_rows))
    out = []
    for share in (float(np.clip(N + half, 0.0, 2 * N)), float(np.clip(N - half, 0.0, 2 * N))):
        out.append(BlockNoise(share / T, noise.standard_error * share / N, noise.entries, share, T))
    return out[0], out[1]


def overlap_corrected_se(standard_error: float, folds: int) -> float:
    """A K-fold standard error corrected for the overlap of the folds' training sets.

    The folds' scores are not independent: every two folds' predictions were fitted to captures
    sharing ``(K-2)/(K-1)`` of their samples, so their spread understates the variance of the
    pooled score. Nadeau and Bengio's correction (2003, "Inference for the generalization error",
    the corrected resampled t-test; Bouckaert and Frank 2004 for K-fold) scales the naive variance
    ``σ²/K`` to ``(1/K + n_test/n_train) σ²``; with K folds ``n_test/n_train = 1/(K-1)``.

    Parameters
    ----------
    standard_error : float
        The naive standard error over the folds (the jackknife's, :func:`fold_standard_error`).
    folds : int
        ``K``.

    Returns
    -------
    float
        ``standard_error · sqrt(1 + K/(K-1))`` (1.45x at 10 folds, 1.53x at 4); unchanged for ``K < 2``.
    """
    K = int(folds)
    if K < 2 or not np.isfinite(standard_error):
        return float(standard_error)
    return float(standard_error * np.sqrt(1.0 + K / (K - 1.0)))


def fold_standard_error(squared_error: np.ndarray, squared_truth: np.ndarray, *, overlap: bool = False) -> float:
    """The delete-one-fold jackknife standard error of a pooled held-out error.

    Parameters
    ----------
    squared_error, squared_truth : ndarray of shape (K, S)
        Per fold and side, the sums of squared error and of squared truth (one side: ``(K, 1)``).
        The error is ``h = sqrt(mean_s Σ_k E_ks / Σ_k T_ks)`` (eq 15's ratio per side, the sides'
        mean square, as :attr:`relume.core.holdout_scoring.HoldoutScore.holdout_error`).
    overlap : bool, keyword-only
        Correct it for the folds' overlapping training sets (:func:`overlap_corrected_se`): the
        standard error an interval on the estimate needs. Off for comparing scores of the same folds.

    Returns
    -------
    float
        ``sqrt((K-1)/K Σ_k (h_(k) - h̄)²)`` with ``h_(k)`` the error without fold ``k``; inf with
        fewer than 2 folds or a fold that holds a side's whole truth.
    """
    E = np.atleast_2d(np.asarray(squared_error, dtype=np.float64))
    T = np.atleast_2d(np.asarray(squared_truth, dtype=np.float64))
    K = E.shape[0]
    if K < 2 or E.shape != T.shape:
        return float("inf")
    keep = T.sum(axis=0) > 0
    if not keep.any():
        return 0.0
    E, T = E[:, keep], T[:, keep]
    rest_T = T.sum(axis=0)[None, :] - T
    if np.any(rest_T <= 0):
        return float("inf")
    h = np.sqrt(np.mean((E.sum(axis=0)[None, :] - E) / rest_T, axis=1))  # (K,)
    se = float(np.sqrt((K - 1) / K * np.sum((h - h.mean()) ** 2)))
    return overlap_corrected_se(se, K) if overlap else se


def noise_free_error(measured: float, relative_noise: float) -> float:
    """Eq 15's error against the clean transport from a held-out error against noisy entries.

    Parameters
    ----------
    measured : float
        ``e``: a held-out relative error whose targets carry the noise (``e² = Σ|t̂ - t - ν|² / Σ|t + ν|²``).
    relative_noise : float
        ``ρ`` of :func:`block_noise`.

    Returns
    -------
    float
        ``sqrt(max((1 + ρ) e² - ρ, 0))``: with ``E Σν² = ρ Σt²`` the targets' energy is ``(1 + ρ)``
        times the clean one and their squared error the clean one plus ``ρ Σt²``. ``e`` itself
        where ``ρ <= 0`` or ``e`` is not finite.

    Notes
    -----
    .. math:: \\epsilon^2 = (1 + \\rho)\\, e^2 - \\rho
    """
    e = float(measured)
    rho = float(relative_noise)
    if not np.isfinite(e) or not np.isfinite(rho) or rho <= 0:
        return e
    return float(np.sqrt(max((1.0 + rho) * e * e - rho, 0.0)))


@dataclass(frozen=True)
class NoiseAwareEstimate:
    """A held-out estimate of eq 15 against the clean transport, with the captures' noise and an interval.

    Attributes
    ----------
    error : float
        ``estimated_error``: eq 15 against the clean transport (:func:`noise_free_error`).
    noise : float
        ``estimated_noise``: one capture's relative noise, ``sqrt(ρ)`` (:attr:`BlockNoise.noise`).
    holdout : float
        The held-out estimate against the measured entries (eq 15 as today's estimator gives it).
    interval : (float, float)
        :data:`INTERVAL_LEVEL` interval on ``error`` from the folds' and the noise's standard errors.
    standard_error : float
        ``error``'s standard error.
    """

    error: float
    noise: float
    holdout: float
    interval: tuple
    standard_error: float

    def record(self) -> dict:
        """The estimate as a model records it (:meth:`relume.core.nystrom.Model.with_info`: the fields
        ``estimated_error``, ``estimated_noise``, ``estimated_error_interval``, the rest into ``info``;
        JSON values, None for non-finite)."""
        fin = lambda x: float(x) if np.isfinite(x) else None  # noqa: E731
        return {"estimated_error": fin(self.error), "estimated_noise": fin(self.noise), "holdout_error": fin(self.holdout),
                "estimated_error_interval": [fin(self.interval[0]), fin(self.interval[1])],
                "estimated_error_se": fin(self.standard_error)}


def noise_aware_estimate(holdout: float, relative_se: float, noise: BlockNoise, *, z: float = INTERVAL_Z) -> NoiseAwareEstimate:
    """:func:`noise_free_error` of a held-out estimate, with its interval.

    Parameters
    ----------
    holdout : float
        ``e``: the held-out estimate of eq 15 against the measured entries (extrapolated where the
        estimator extrapolates).
    relative_se : float
        ``se(e) / e`` from the folds (:func:`fold_standard_error` over the pooled error).
    noise : BlockNoise
    z : float, keyword-only
        Standard errors each side (:data:`INTERVAL_Z`: 90 %).

    Returns
    -------
    NoiseAwareEstimate
        ``e`` unchanged where ``e² < ρ / (1 + ρ)``: a held-out score below what the noise alone
        gives has predictions that carry the targets' noise, and did not see it. The interval on
        ``ε² = (1 + ρ) e² - ρ`` is ``ε² ± z·se(ε²)`` with
        ``se(ε²)² = ((1 + ρ)·2e²·se_rel)² + ((e² - 1)·se(ρ))²`` (the delta method, the two
        independent), clipped at 0, then its square root.
    """
    e = float(holdout)
    rho = max(float(noise.relative), 0.0)
    reported = noise.noise
    if np.isfinite(e) and e * e < rho / (1.0 + rho):  # below the noise alone: the score did not see it
        rho = 0.0
        noise = BlockNoise(0.0, 0.0, noise.entries)
    eps = noise_free_error(e, rho)
    if not np.isfinite(e):
        return NoiseAwareEstimate(e, reported, e, (float("nan"), float("nan")), float("nan"))
    rse = float(relative_se) if np.isfinite(relative_se) else float("inf")
    se_rho = float(noise.standard_error) if rho > 0 else 0.0
    var2 = ((1.0 + rho) * 2.0 * e * e * rse) ** 2 + ((e * e - 1.0) * se_rho) ** 2
    se2 = float(np.sqrt(var2)) if np.isfinite(var2) else float("inf")
    lo2, hi2 = eps * eps - z * se2, eps * eps + z * se2
    lo = float(np.sqrt(max(lo2, 0.0)))
    hi = float(np.sqrt(hi2)) if np.isfinite(hi2) else float("inf")
    se = se2 / (2.0 * eps) if eps > 0 and np.isfinite(se2) else (float(np.sqrt(se2)) if np.isfinite(se2) else float("inf"))
    return NoiseAwareEstimate(eps, reported, e, (lo, hi), float(se))


def samples_block_noise(columns: np.ndarray, rows: np.ndarray | None, pixels: np.ndarray, lights: np.ndarray,
                        n_channels: int) -> BlockNoise:
    """:func:`block_noise` of a capture's arrays: ``A_c = C[sampled rows]``, ``A_r = R[:, lights]``.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    rows : ndarray of shape (r·C, n) or None
        None or empty (columns only, or a symmetric capture whose rows are its columns): no second
        measurement, noise 0.
    pixels : ndarray of shape (r,), int
    lights : ndarray of shape (c,), int
    n_channels : int
    """
    pixels = np.asarray(pixels, dtype=np.int64)
    if rows is None or pixels.size == 0 or np.asarray(rows).shape[0] == 0:
        return BlockNoise(0.0, 0.0, 0)
    idx = (pixels[:, None] * int(n_channels) + np.arange(int(n_channels))).ravel()
    return block_noise(np.asarray(columns)[idx], np.asarray(rows)[:, np.asarray(lights, dtype=np.int64)])


def with_noise_estimate(info: dict, holdout: float, relative_se: float, noise: BlockNoise,
                        reported: BlockNoise | None = None) -> dict:
    """``info`` (a model's record, for :meth:`relume.core.nystrom.Model.with_info`) with
    :func:`noise_aware_estimate`'s record: ``estimated_error`` against the clean transport,
    ``estimated_noise`` (``reported``'s, default ``noise``'s), ``holdout_error`` (against the
    measured entries), the interval ``estimated_error_interval`` and ``estimated_error_se``. Returned for chaining."""
    info.update(noise_aware_estimate(holdout, relative_se, noise).record())
    if reported is not None:
        info["estimated_noise"] = reported.noise
    return info


#: Bounds on the exponent ``a`` of ``error ∝ S^-a`` through two fold counts (docs/validation.md#the-estimators-constants).
EXTRAPOLATION_EXPONENT_BOUNDS = (0.0, 1.0)


def power_law_error(near: float, far: float, near_fraction: float, far_fraction: float) -> float:
    """:func:`relume.core.holdout.extrapolated_error` on two held-out errors given as numbers.

    Parameters
    ----------
    near, far : float
        Held-out errors of captures ``near_fraction`` and ``far_fraction`` of the full size,
        ``far_fraction < near_fraction <= 1``.

    Returns
    -------
    float
        ``near · near_fraction^a``, ``a`` the exponent through the two clipped to
        :data:`EXTRAPOLATION_EXPONENT_BOUNDS`; ``near`` itself if either is not finite and positive.
    """
    if not (np.isfinite(near) and np.isfinite(far) and near > 0 and far > 0):
        return float(near)
    a = np.log(far / near) / np.log(near_fraction / far_fraction)
    a = float(np.clip(a, *EXTRAPOLATION_EXPONENT_BOUNDS))
    return float(near * near_fraction**a)


def with_full_capture_estimate(record: dict, far_holdout: float | None, relative_se: float, noise: BlockNoise,
                               near_fraction: float, far_fraction: float) -> dict:
    """``record`` (:func:`with_noise_estimate`'s) with its estimate read at the full capture size.

    A held-out error is that of a capture ``near_fraction`` the size. The noise-free errors at
    ``near_fraction`` (the record's) and at ``far_fraction`` (``far_holdout``, the same fit scored
    with fewer folds, its noise removed alike) are read through a power law at the full size
    (:func:`power_law_error`, as kernel Nyström's estimate is extrapolated):
    the noise does not shrink with more samples, so it is removed before, not extrapolated.
    ``estimated_error`` and its interval are scaled by the factor (at most 1), and the record
    keeps ``comparison_error`` (the estimate before: what :func:`relume.core.method.relume_default`
    compares, its margins measured on it) and ``extrapolation_factor``. Returned for chaining.

    Parameters
    ----------
    record : dict
    far_holdout : float or None
        None (no second fold count: tiny captures) leaves the factor 1.
    relative_se : float
    noise : BlockNoise
    near_fraction, far_fraction : float
        ``1 - 1/K`` of the two fold counts, ``far_fraction < near_fraction < 1``.
    """
    near = record.get("estimated_error")
    record["comparison_error"] = near
    factor = 1.0
    if far_holdout is not None and near is not None and near > 0 and far_fraction < near_fraction:
        far = noise_aware_estimate(far_holdout, relative_se, noise).error
        if np.isfinite(far) and far > 0:
            factor = min(1.0, power_law_error(near, far, near_fraction, far_fraction) / near)
    record["extrapolation_factor"] = factor
    if near is not None:
        record["estimated_error"] = near * factor
    interval = record.get("estimated_error_interval")
    if interval is not None:
        record["estimated_error_interval"] = [None if v is None else v * factor for v in interval]
    return record


def side_noise_free_error(measured: float, noise: BlockNoise) -> float:
    """:func:`noise_free_error` of one side's held-out error, unchanged where it is below what the
    noise alone gives (``e² < ρ / (1 + ρ)``: its predictions carry that noise, so its score cannot have seen it)."""
    e, rho = float(measured), max(float(noise.relative), 0.0)
    if not np.isfinite(e) or rho <= 0 or e * e < rho / (1.0 + rho):
        return e
    return noise_free_error(e, rho)


def pooled_noise(errors, weights, noises) -> BlockNoise:
    """The noise a pooled held-out error carries, from its sides' own (each side's targets are one measurement).

    Parameters
    ----------
    errors : sequence of float
        Each side's held-out relative error ``e_s`` against the measured entries.
    weights : sequence of float
        Each side's weight in the pooled error ``e² = Σ w_s e_s² / Σ w_s`` (equal for kernel
        Nyström's sides; the sides' measured energies for a pooled sum).
    noises : sequence of BlockNoise
        The noise of each side's targets (:class:`CaptureNoise`'s ``rows``, ``columns``).

    Returns
    -------
    BlockNoise
        ``ρ_eff`` with ``(1 + ρ_eff) e² - ρ_eff = ε²``, ``ε²`` the sides' clean errors
        (:func:`side_noise_free_error`) pooled with their clean energies' weights ``w_s / (1 + ρ_s)``
        (equal weights stay equal), so :func:`noise_aware_estimate` removes from the pooled estimate
        what each side's noise put in it; its standard error the sides' largest relative one.
    """
    e = np.asarray(errors, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if e.size == 0 or not np.all(np.isfinite(e)) or np.sum(w) <= 0:
        return BlockNoise(0.0, 0.0, 0)
    eps = np.array([side_noise_free_error(x, n) for x, n in zip(e, noises)])
    rho = np.array([max(n.relative, 0.0) for n in noises])
    equal = np.allclose(w, w[0])
    wc = w if equal else w / (1.0 + rho)
    h2 = float(np.sum(w * e**2) / np.sum(w))
    eps2 = float(np.sum(wc * eps**2) / np.sum(wc))
    if h2 >= 1.0 or eps2 >= h2:
        return BlockNoise(0.0, 0.0, max(n.entries for n in noises))
    rho_eff = (h2 - eps2) / (1.0 - h2)
    rel = max((n.standard_error / n.relative for n in noises if n.relative > 0), default=0.0)
    return BlockNoise(float(rho_eff), float(rho_eff * rel), max(n.entries for n in noises))


@dataclass(frozen=True)
class CaptureNoise:
    """A capture's noise as its held-out estimates see it (:func:`capture_noise`).

    Attributes
    ----------
    columns, rows : BlockNoise
        Each measurement's own noise (:func:`split_block_noise`).
    mean : BlockNoise
        Their mean, :func:`block_noise`'s: what a held-out estimate that weighs a rows side and a
        columns side equally sees (kernel Nyström's, the smoothed fit's).
    shared : bool
        The columns' held-out predictions carry their noise (it is alike from light to light, as a
        renderer's with one seed for every image): a held-out score then cannot see the noise, and
        nothing is removed from it.
    """

    columns: BlockNoise
    rows: BlockNoise
    mean: BlockNoise
    shared: bool

    def for_sides(self, errors, weights) -> BlockNoise:
        """The noise to remove from a held-out estimate pooled over a rows side and a columns side
        (:func:`pooled_noise`; ``errors`` and ``weights`` in that order): none where :attr:`shared`."""
        if self.shared or self.mean.relative <= 0:
            return BlockNoise(0.0, 0.0, self.mean.entries)
        return pooled_noise(errors, weights, (self.rows, self.columns))

    @property
    def for_columns(self) -> BlockNoise:
        """The noise to remove from a columns-only held-out estimate (interpolation's): :attr:`columns`, none where :attr:`shared`."""
        return BlockNoise(0.0, 0.0, self.mean.entries) if self.shared else self.columns


#: Folds of the sampled lights that :func:`capture_noise` predicts ``A``'s columns in.
NOISE_FOLDS = 5


def capture_noise(columns: np.ndarray, rows: np.ndarray | None, pixels: np.ndarray, lights: np.ndarray, n_channels: int,
                  predict, *, seed: int = 0, folds: int = NOISE_FOLDS, min_kept: int = 3,
                  column_noise: np.ndarray | None = None) -> CaptureNoise:
    """The captures' noise, each measurement's, at no image cost: ``A`` measured twice, and predicted.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    rows : ndarray of shape (r·C, n) or None
        On the columns' scale (:func:`relume.capture.sample_sets.aligned`); None or empty: no noise measured.
    pixels, lights : ndarray of shape (r,) and (c,), int
    n_channels : int
    predict : callable
        ``predict(columns, sampled, targets)``: the columns ``(p, k)`` of lights ``sampled`` predicted
        at lights ``targets``, ``(p, t)`` (interpolation over the light plane,
        :func:`relume.core.interpolation.interpolate_lights` with the lights' coordinates).
    seed, folds : int, keyword-only
        The folds of sampled lights whose columns at the sampled pixels are predicted from the rest.
    min_kept : int, keyword-only
        The fewest lights ``predict`` predicts from (``d + 1`` for interpolation in ``d`` dimensions).
    column_noise : ndarray of shape (m, c), keyword-only, optional
        Each column entry's noise variance, where the rig measured it
        (:attr:`relume.core.samples.Samples.column_noise`).

    Returns
    -------
    CaptureNoise
        :func:`block_noise` of the two measurements, split (:func:`split_block_noise`) by
        held-out interpolation of ``A_c`` (each fold of lights from the others, at the sampled
        pixels only: ``r·C x c`` entries), scored against both measurements. ``shared`` where the
        predictions are closer to the columns than noise independent between lights allows
        (``Σ σ_c² <= 0`` before it is clipped). With ``column_noise`` the columns' noise is read
        from it where the held-out scores read the columns, at the unsampled pixels
        (:func:`measured_column_noise`), and the rows' is what is left of the two measurements'
        difference at ``A`` (:func:`rows_noise_given_columns`); a capture without rows then has
        its columns' noise too.
    """
    from .samples import sampled_rows

    pixels = np.asarray(pixels, dtype=np.int64)
    lights = np.asarray(lights, dtype=np.int64)
    none = BlockNoise(0.0, 0.0, 0)
    has_rows = not (rows is None or pixels.size == 0 or np.asarray(rows).shape[0] == 0)
    idx = sampled_rows(pixels, int(n_channels)) if has_rows else np.zeros(0, np.int64)
    if column_noise is not None:
        cols = measured_column_noise(columns, column_noise, idx)
        if not has_rows:
            return CaptureNoise(cols, none, cols, False)
        mean = block_noise(np.asarray(columns, dtype=np.float64)[idx], np.asarray(rows, dtype=np.float64)[:, lights])
        at_A = float(np.sum(np.asarray(column_noise, dtype=np.float64)[idx]))
        return CaptureNoise(cols, rows_noise_given_columns(mean, at_A), mean, False)
    if not has_rows:
        return CaptureNoise(none, none, none, False)
    Ac = np.asarray(columns, dtype=np.float64)[idx]
    Ar = np.asarray(rows, dtype=np.float64)[:, lights]
    mean = block_noise(Ac, Ar)
    c = lights.size
    if mean.relative <= 0 or c < min_kept + 1:
        return CaptureNoise(mean, mean, mean, False)
    rng = np.random.default_rng([seed, 5])
    s_c = np.zeros(Ac.shape[0])  # per row of A
    s_r = np.zeros(Ac.shape[0])
    for held in np.array_split(rng.permutation(c), max(2, min(folds, c))):
        keep = np.setdiff1d(np.arange(c), held)
        if keep.size < min_kept:
            continue
        P = np.asarray(predict(Ac[:, keep], lights[keep], lights[held]), dtype=np.float64)
        s_c += np.sum((P - Ac[:, held]) ** 2, axis=1)
        s_r += np.sum((P - Ar[:, held]) ** 2, axis=1)
    S_c, S_r = float(s_c.sum()), float(s_r.sum())
    cols, rws = split_block_noise(mean, S_c, S_r)
    se_c, se_r = split_standard_errors(Ac, Ar, s_c, s_r)
    cols = BlockNoise(cols.relative, max(cols.standard_error, se_c), cols.entries, cols.noise_energy, cols.clean_energy)
    rws = BlockNoise(rws.relative, max(rws.standard_error, se_r), rws.entries, rws.noise_energy, rws.clean_energy)
    shared = bool(mean.noise_energy + 0.5 * (S_c - S_r) <= 0.0)
    return CaptureNoise(cols, rws, mean, shared)


#: Rows of the columns per pass of :func:`measured_column_noise` (65536 x 150 float64 is 75 MiB).
NOISE_BLOCK_ROWS = 1 << 16


def measured_column_noise(columns: np.ndarray, column_noise: np.ndarray, sampled: np.ndarray) -> BlockNoise:
    """The columns' noise where the held-out scores read them, from each entry's measured variance.

    Parameters
    ----------
    columns : ndarray of shape (m, c)
        The measured columns ``C``.
    column_noise : ndarray of shape (m, c)
        Each entry's noise variance ``v_ij`` (:attr:`relume.core.samples.Samples.column_noise`).
    sampled : ndarray of int
        Rows of ``C`` left out: the sampled pixels' (``A``'s), which the held-out columns are not
        scored at.

    Returns
    -------
    BlockNoise
        ``ρ_c = Σ v / (Σ C² - Σ v)`` over the other rows and every column: the noise energy over the
        clean energy (``E C² = t² + v``), with the jackknife's standard error over the columns (a
        firefly is one entry of one column). Every held-out light is one fold's, so the columns
        side of the held-out score reads exactly these entries (:mod:`relume.core.holdout_scoring`),
        and so does interpolation's (:func:`relume.core.interpolation.interpolation_holdout_sums`
        leaves out the sampled pixels' rows; a capture without rows has none). 0 where nothing
        was measured.
    """
    C = np.asarray(columns)
    V = np.asarray(column_noise)
    m, c = C.shape
    keep = np.ones(m, bool)
    keep[np.asarray(sampled, dtype=np.int64)] = False
    n_j = np.zeros(c)  # per column: noise energy, measured energy
    e_j = np.zeros(c)
    for lo in range(0, m, NOISE_BLOCK_ROWS):
        rows = np.flatnonzero(keep[lo:lo + NOISE_BLOCK_ROWS]) + lo
        block = np.asarray(C[rows], dtype=np.float64)
        n_j += np.sum(np.asarray(V[rows], dtype=np.float64), axis=0)
        e_j += np.einsum("ij,ij->j", block, block)
    N, E = float(n_j.sum()), float(e_j.sum())
    entries = int(keep.sum()) * c
    T = E - N
    if N <= 0 or T <= 0:
        return BlockNoise(0.0, 0.0, entries, max(N, 0.0), max(T, 0.0))
    if c < 2:
        return BlockNoise(N / T, float("inf"), entries, N, T)
    with np.errstate(divide="ignore", invalid="ignore"):
        loo = (N - n_j) / (T - (e_j - n_j))
    se = float(np.sqrt((c - 1) / c * np.sum((loo - loo.mean()) ** 2))) if np.all(np.isfinite(loo)) else float("inf")
    return BlockNoise(N / T, se, entries, N, T)


def rows_noise_given_columns(mean: BlockNoise, columns_at_A: float) -> BlockNoise:
    """The rows' own noise at ``A`` once the columns' is measured there.

    Parameters
    ----------
    mean : BlockNoise
        :func:`block_noise` of the two measurements of ``A``: ``E Σ|A_c - A_r|² / 2 = (Σ σ_c² + Σ σ_r²) / 2``.
    columns_at_A : float
        ``Σ σ_c²`` over ``A``'s entries, measured (:attr:`relume.core.samples.Samples.column_noise` at the sampled rows).

    Returns
    -------
    BlockNoise
        ``Σ σ_r² = 2 N - Σ σ_c²``, kept in ``[0, 2N]``, over ``A``'s clean energy; its standard error
        :func:`block_noise`'s scaled with the share, as :func:`split_block_noise` scales it.
    """
    N, T = mean.noise_energy, mean.clean_energy
    if N <= 0 or T <= 0:
        return mean
    share = float(np.clip(2.0 * N - float(columns_at_A), 0.0, 2.0 * N))
    return BlockNoise(share / T, mean.standard_error * share / N, mean.entries, share, T)


def split_standard_errors(columns_A: np.ndarray, rows_A: np.ndarray, against_columns: np.ndarray,
                          against_rows: np.ndarray) -> tuple[float, float]:
    """The jackknife standard errors over ``A``'s rows of the columns' and the rows' noise shares (:func:`split_block_noise`).

    Parameters
    ----------
    columns_A, rows_A : ndarray of shape (p, c)
        ``A`` as the columns and the rows measured it.
    against_columns, against_rows : ndarray of shape (p,)
        Per row of ``A``, ``Σ |P - A_c|²`` and ``Σ |P - A_r|²`` (:func:`capture_noise`'s held-out predictions).

    Returns
    -------
    (float, float)
        The standard errors of ``ρ_c = (N + (S_c - S_r)/2) / T`` and ``ρ_r = (N - (S_c - S_r)/2) / T``,
        each row of ``A`` left out in turn: they carry the split's own sampling error (the
        difference ``S_c - S_r`` of two noisy sums), which scaling :func:`block_noise`'s standard
        error with the shares does not; inf with fewer than 2 rows.
    """
    a = np.asarray(columns_A, dtype=np.float64).reshape(len(columns_A), -1)
    b = np.asarray(rows_A, dtype=np.float64).reshape(len(rows_A), -1)
    p = a.shape[0]
    if p < 2:
        return float("inf"), float("inf")
    d = 0.5 * np.sum((a - b) ** 2, axis=1)
    t = np.sum(a * b, axis=1)
    h = 0.5 * (np.asarray(against_columns, dtype=np.float64) - np.asarray(against_rows, dtype=np.float64))
    rest_T = t.sum() - t
    if np.any(rest_T <= 0):
        return float("inf"), float("inf")
    N, H = d.sum() - d, h.sum() - h
    out = []
    for share in (np.clip(N + H, 0.0, 2 * N), np.clip(N - H, 0.0, 2 * N)):
        loo = share / rest_T
        out.append(float(np.sqrt((p - 1) / p * np.sum((loo - loo.mean()) ** 2))))
    return out[0], out[1]
