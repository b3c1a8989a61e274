"""The blow-up check: the part of eq 15's error that implausibly bright reconstructed entries make,
seen without truth (:func:`blow_up_estimate`).

Held-out samples cannot show a blow-up at a few unsampled entries, where ``f⁻¹ = x^{1/γ}``
magnifies an overshoot of ``f(C) Q``; the reconstruction itself can. The check reconstructs only
the pairs of unsampled rows and lights whose norms allow a blow-up, and the energy it compares
them with on a random grid of them (:mod:`relume.core.subsampling`), so its cost does not grow with
``m x n``. The held-out estimator (:mod:`relume.core.holdout`) adds it to its estimate.

References
----------
Wang et al. 2009, equations 8 (the reconstruction checked) and 15 (the error it adds to).
"""

from __future__ import annotations

import numpy as np

from .kernel import inverse_kernel_map, kernel_map
from .linalg import FLOAT64_FLOOR, Truncation
from .metrics import ratio_error
from .samples import Samples
from .subsampling import draw_units, ratio_standard_error

#: Reconstructed values above this multiple of the largest sample count as blow-ups (docs/validation.md#the-estimators-constants).
PLAUSIBLE_FACTOR = 2.0

#: Rows and lights of the grid whose energy :func:`blow_up_estimate` reads (docs/validation.md#the-estimators-constants).
BLOW_UP_ROWS = 1024
BLOW_UP_LIGHTS = 1024

#: Candidate pairs reconstructed all when there are at most this many, 4 million (docs/validation.md#the-estimators-constants).
BLOW_UP_CANDIDATES = 1 << 22

#: Candidate pairs drawn uniformly where there are more (docs/validation.md#the-estimators-constants).
BLOW_UP_PAIRS = 1 << 18

#: The stream of the grid and the pairs drawn (with the seed): the held-out scoring draws from
#: streams 1-3 (:mod:`relume.core.holdout_scoring`).
_BLOW_UP_STREAM = 4


def _blow_up_groups(samples: Samples, gamma: float, cutoff: float, scale: float):
    """Per group of rows sharing a ``Q`` (one, or one per channel for symmetric samples): its
    channel (None for all rows), the factors ``P = V_k Σ_k⁻¹`` ``(c, k)`` and ``U_kᵀ`` ``(k, p)`` of ``f(A)⁺``,
    and its measured rows ``R_g`` ``(p, n)``: a reconstructed entry is ``f(C_i) P · U_kᵀ f(R_g)_j``."""
    Cn = samples.n_channels
    R = samples.measured_rows()
    if samples.symmetric:
        for ch in range(Cn):
            A_ch = samples.columns[samples.pixels * Cn + ch].astype(np.float64)
            U, sv, Vt = _truncated_svd(kernel_map(0.5 * (A_ch + A_ch.T), gamma, scale, dtype=np.float64), cutoff)
            yield ch, Vt.T / sv, U.T, R[ch::Cn]
    else:
        U, sv, Vt = _truncated_svd(kernel_map(samples.intersection, gamma, scale, dtype=np.float64), cutoff)
        yield None, Vt.T / sv, U.T, R


def _truncated_svd(fA: np.ndarray, cutoff: float):
    """The singular triplets of ``f(A)`` that :func:`~relume.core.linalg.truncated_pinv` inverts at a relative cutoff."""
    U, sv, Vt = np.linalg.svd(fA, full_matrices=False)
    if sv.size == 0 or sv[0] <= 0:
        return U[:, :0], sv[:0], Vt[:0]
    k = Truncation("relative", cutoff).kept(sv, fA.shape)
    k = max(1, min(k, sv.size, int(np.count_nonzero(sv > FLOAT64_FLOOR * sv[0]))))
    return U[:, :k], sv[:k], Vt[:k]


def _value(K: np.ndarray, gamma: float, scale: float) -> np.ndarray:
    """``f⁻¹`` of kernel-space values, clamped to the models' bound (:meth:`~relume.core.nystrom.Model.block`), float64."""
    from .kernel import reconstruction_bound

    return inverse_kernel_map(np.asarray(K, dtype=np.float64), gamma, scale, bound=reconstruction_bound(scale))


def blow_up_estimate(samples: Samples, gamma: float, cutoff: float, scale: float, *, seed: int = 0,
                     rows: int | None = BLOW_UP_ROWS, lights: int | None = BLOW_UP_LIGHTS) -> tuple[float, float]:
    """The part of eq 15's error that implausibly bright reconstructed entries make, seen without truth.

    Held-out samples cannot show a blow-up at a few unsampled entries (where ``f⁻¹ = x^{1/γ}``
    magnifies an overshoot of ``f(C) Q``), but the reconstruction itself can: every unsampled entry
    above ``b = PLAUSIBLE_FACTOR · scale`` is wrong by at least its excess over ``b`` (if the
    truth is at most ``b``). Entries are reconstructed as :meth:`relume.core.nystrom.Model.block`
    does (eq 8, clamped to the model's bound), never the whole block:

    - the excess (numerator) where it can occur: with ``f(A)⁺ = V_k Σ_k⁻¹ U_kᵀ``, an entry is
      ``a_i · b_j`` with ``a_i = f(C_i) V_k Σ_k⁻¹`` and ``b_j = U_kᵀ f(R_j)``, so it exceeds
      ``f(b)`` only where ``|a_i| |b_j| > f(b)`` (Cauchy-Schwarz). The norms of every unsampled row
      and light cost ``O(m c + n c r)``; the pairs they allow are counted, and reconstructed all if
      at most :data:`BLOW_UP_CANDIDATES`, else :data:`BLOW_UP_PAIRS` of them drawn uniformly. So a
      blow-up confined to a few entries is found, which no uniform subset would;
    - the energy (denominator) on a grid of ``rows`` unsampled rows by ``lights`` unsampled lights,
      drawn by :func:`~relume.core.subsampling.draw_units`.

    Parameters
    ----------
    samples : Samples
    gamma, cutoff, scale : float
        The kernel exponent, the relative pseudoinverse cutoff and the kernel's normalisation.
    seed : int, keyword-only
        Seeds the grid and any draw of pairs (their own stream).
    rows, lights : int or None, keyword-only
        The grid's size (:data:`BLOW_UP_ROWS`, :data:`BLOW_UP_LIGHTS`). With both None every
        entry of eq 15's block is reconstructed (the reference computation, ``m x n`` work).

    Returns
    -------
    value : float
        ``sqrt(Σ max(x - b, 0)² / Σ min(x, b)²)`` over eq 15's block of the reconstruction ``x``.
        The numerator is a lower bound on those entries' squared error; the denominator stands in
        for the block's unknown energy, so the ratio is an estimate, not a bound.
    standard_error : float
        Of ``value`` from the draws (:func:`~relume.core.subsampling.ratio_standard_error` over the grid's rows and over its
        lights for the denominator, the drawn pairs' spread for the numerator where drawn), combined
        in relative terms; 0 where nothing was drawn or no excess was found.
    """
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng([seed, _BLOW_UP_STREAM])
    light_mask = np.ones(samples.n, bool)
    light_mask[samples.lights] = False
    row_mask = np.ones(samples.m, bool)
    row_mask[samples.row_index] = False
    free_rows, free_lights = np.flatnonzero(row_mask), np.flatnonzero(light_mask)
    row_energy = np.ones(samples.m) if samples.symmetric else samples.row_energy
    light_energy = np.ones(samples.n) if samples.symmetric else samples.light_energy
    grid_rows, row_w, rows_drawn = draw_units(free_rows, row_energy, rows, rng)
    grid_lights, light_w, lights_drawn = draw_units(free_lights, light_energy, lights, rng)
    if grid_rows.size == 0 or grid_lights.size == 0:
        return 0.0, 0.0
    bound = PLAUSIBLE_FACTOR * scale
    kb = float(PLAUSIBLE_FACTOR) ** gamma  # f(b) in the kernel's units
    with threadpool_limits(limits=1, user_api="blas"):
        groups = list(_blow_up_groups(samples, gamma, cutoff, scale))
        # The grid: energy (and, where it is the whole block, the excess too). Where it is drawn, it
        # gives the energy of the pairs that cannot blow up only; the candidate pairs' energy is
        # summed with their excess (a blow-up's rows and lights need not be bright in C and R, so
        # a grid drawn by energy would miss them in the denominator as in the numerator).
        census = not (rows_drawn or lights_drawn)
        X = np.zeros((grid_rows.size, grid_lights.size))
        possible = np.zeros(X.shape, bool)
        for ch, P, Ut, Rg in groups:
            mine = np.ones(grid_rows.size, bool) if ch is None else grid_rows % samples.n_channels == ch
            if P.shape[1] and mine.any():
                left = kernel_map(samples.columns[grid_rows[mine]], gamma, scale, dtype=np.float64) @ P
                right = Ut @ kernel_map(Rg[:, grid_lights], gamma, scale, dtype=np.float64)
                X[mine] = _value(left @ right, gamma, scale)
                possible[mine] = np.outer(np.linalg.norm(left, axis=1), np.linalg.norm(right, axis=0)) > kb
        w = np.outer(row_w, light_w)
        if census:
            E = float(np.sum(w * np.maximum(X - bound, 0.0) ** 2))
            T = float(np.sum(w * np.minimum(X, bound) ** 2))
            se_E = se_T = 0.0
        else:
            energy = np.where(possible, 0.0, w * np.minimum(X, bound) ** 2)
            T = float(energy.sum())
            se_T = float(np.hypot(ratio_standard_error(T, 1.0, energy.sum(1), np.zeros(grid_rows.size), None),
                                  ratio_standard_error(T, 1.0, energy.sum(0), np.zeros(grid_lights.size), None)))
            E = se_E = 0.0
            for ch, P, Ut, Rg in groups:
                g_rows = free_rows if ch is None else free_rows[free_rows % samples.n_channels == ch]
                e, se, t, se_t = _excess_where_possible(samples, g_rows, free_lights, P, Ut, Rg, gamma, scale, kb, rng)
                E, se_E = E + e, float(np.hypot(se_E, se))
                T, se_T = T + t, float(np.hypot(se_T, se_t))
    value = ratio_error(E, T)
    if E == 0 or not np.isfinite(value) or T <= 0:
        return value, 0.0
    rel = np.hypot(se_E / E, se_T / T)  # of the ratio E / T
    return value, float(value * rel / 2.0)


def _excess_where_possible(samples, rows, lights, P, Ut, Rg, gamma, scale, kb, rng) -> tuple[float, float, float, float]:
    """``Σ max(x - b, 0)²`` and ``Σ min(x, b)²`` over the pairs of ``rows`` x ``lights`` whose norms
    allow ``K > f(b)``, each with its standard error (0 where every such pair was reconstructed)."""
    if P.shape[1] == 0 or rows.size == 0 or lights.size == 0:
        return 0.0, 0.0, 0.0, 0.0
    bound = PLAUSIBLE_FACTOR * scale
    step = 1 << 14
    a_norm = np.empty(rows.size)
    # a_i for every row kept where that is small (at most 2^24 values), else made again where needed
    A_all = np.empty((rows.size, P.shape[1])) if rows.size * P.shape[1] <= 1 << 24 else None
    for lo in range(0, rows.size, step):
        a = kernel_map(samples.columns[rows[lo:lo + step]], gamma, scale, dtype=np.float64) @ P
        a_norm[lo:lo + step] = np.sqrt(np.einsum("ij,ij->i", a, a))
        if A_all is not None:
            A_all[lo:lo + step] = a

    def a_of(positions):
        if A_all is not None:
            return A_all[positions]
        return kernel_map(samples.columns[rows[positions]], gamma, scale, dtype=np.float64) @ P
    B = np.empty((Ut.shape[0], lights.size))  # b_j for every unsampled light, (k, n - c): kept
    for lo in range(0, lights.size, step):
        B[:, lo:lo + step] = Ut @ kernel_map(Rg[:, lights[lo:lo + step]], gamma, scale, dtype=np.float64)
    b_norm = np.sqrt(np.einsum("ij,ij->j", B, B))
    by_b = np.argsort(-b_norm, kind="stable")  # lights by norm, largest first
    b_sorted = b_norm[by_b]
    with np.errstate(divide="ignore"):
        need = np.where(a_norm > 0, kb / a_norm, np.inf)
    # Lights whose norm exceeds each row's need: a prefix of the sorted order.
    counts = np.searchsorted(-b_sorted, -need, side="left")
    total = int(counts.sum())
    if total == 0:
        return 0.0, 0.0, 0.0, 0.0

    if total <= BLOW_UP_CANDIDATES:
        E = T = 0.0
        order = np.argsort(-counts, kind="stable")
        order = order[counts[order] > 0]
        for lo in range(0, order.size, 256):
            chunk = order[lo:lo + 256]
            width = int(counts[chunk[0]])
            x = _value(a_of(chunk) @ B[:, by_b[:width]], gamma, scale)
            x[np.arange(width)[None, :] >= counts[chunk][:, None]] = 0.0  # pairs the norms rule out
            E += float(np.sum(np.maximum(x - bound, 0.0) ** 2))
            T += float(np.sum(np.minimum(x, bound) ** 2))
        return E, 0.0, T, 0.0
    # Too many: draw pairs uniformly among them (a row by its count, then one of its lights).
    N = BLOW_UP_PAIRS
    r_pick = rng.choice(rows.size, N, replace=True, p=counts / total)
    l_pick = by_b[np.floor(rng.random(N) * counts[r_pick]).astype(np.int64)]
    x = np.empty(N)
    for lo in range(0, N, step):
        x[lo:lo + step] = _value(np.einsum("ij,ji->i", a_of(r_pick[lo:lo + step]), B[:, l_pick[lo:lo + step]]), gamma, scale)
    y, z = np.maximum(x - bound, 0.0) ** 2, np.minimum(x, bound) ** 2
    root = np.sqrt(N)
    return float(total * y.mean()), float(total * y.std(ddof=1) / root), float(total * z.mean()), float(total * z.std(ddof=1) / root)


def blow_up_error(samples: Samples, gamma: float, cutoff: float, scale: float, *, seed: int = 0,
                  rows: int | None = BLOW_UP_ROWS, lights: int | None = BLOW_UP_LIGHTS) -> float:
    """The value of :func:`blow_up_estimate` (without its standard error)."""
    return blow_up_estimate(samples, gamma, cutoff, scale, seed=seed, rows=rows, lights=lights)[0]
