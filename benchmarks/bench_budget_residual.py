"""Idea (issue 16): Nyström on the interpolation's residual, at equal images.

Usage::

    python benchmarks/bench_budget_residual.py DATASET [DATASET ...] [--budgets 300] [--row-shares 0.25,0.5] [--seeds 0,1]

The interpolation from ``c`` columns is ``C W`` (thin-plate spline weights ``W``,
:func:`relume.core.interpolation.interpolation_weights`). Its residual ``E = T - C W`` is known on
the ``r`` sampled rows (``E_R = R - A W``) and is zero at the sampled columns, so its columns are
stood in for by the leave-one-out residuals of the spline (Rippa's closed form: with ``B`` the
top-left ``c x c`` block of the inverse of the spline's system matrix, the residual of predicting
light ``i`` from the others is ``(C B)[:, i] / B[i, i]``). A generalized Nyström on that matrix,

    T ≈ C W + E_loo · (E_loo[rows])⁺_k · E_R,

uses the rows only to learn how the interpolation is wrong. The rank ``k`` (0 = plain
interpolation) is chosen by predicting held-out sampled rows' residuals (5 folds). The budget is
split ``r = share · B`` rows, ``c = B - r`` columns (Sobol lights, random pixels, as
``relume evaluate --budget``). Prints eq 15 for interpolation with all ``B`` images as columns,
kernel Nyström (r = c), and this method per share; the chosen k. The machine: 2 cores, no GPU, shared.
"""

from __future__ import annotations

import sys

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, float_list,
                               int_list, interpolation_baseline, keep_measured, machine_line, open_dataset, row_head,
                               sobol_lights)
from relume.core.interpolation import interpolation_weights
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error, relative_error
from relume.core.samples import Samples

#: Ranks tried for the residual's pseudoinverse (0: interpolation alone).
RANKS = (0, 1, 2, 4, 8, 16, 32, 64)
FOLDS = 5


def loo_residuals(columns: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Leave-one-out residuals of the thin-plate spline with a degree-1 term (Rippa 1999), ``(m, c)``."""
    c, d = points.shape
    r = np.linalg.norm(points[:, None] - points[None], axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        K = np.where(r > 0, r**2 * np.log(np.where(r > 0, r, 1.0)), 0.0)
    P = np.hstack([np.ones((c, 1)), points])
    M = np.block([[K, P], [P.T, np.zeros((d + 1, d + 1))]])
    B = np.linalg.inv(M)[:c, :c]
    return (np.asarray(columns, np.float64) @ B) / np.diag(B)[None, :]


def pinv_rank(X: np.ndarray, k: int) -> np.ndarray:
    U, s, Vt = np.linalg.svd(X, full_matrices=False)
    k = min(k, int(np.count_nonzero(s > 1e-12 * s[0])) if s.size and s[0] > 0 else 0)
    return (Vt[:k].T / s[:k]) @ U[:, :k].T


def residual_nystrom(s: Samples, coords, seed):
    """``(T̂ (m, n), chosen k)`` from the samples ``s``."""
    C, lights, R, pixels, Ch = s.columns, s.lights, s.rows, s.pixels, s.n_channels
    W = interpolation_weights(lights, np.arange(coords.shape[0]), coords)
    rows_idx = s.row_index
    A = C[rows_idx].astype(np.float64)
    E_R = R.astype(np.float64) - A @ W
    E_loo = loo_residuals(C, coords[lights])
    E_A = E_loo[rows_idx]
    free = np.ones(coords.shape[0], bool)
    free[lights] = False
    rng = np.random.default_rng(seed)
    folds = np.array_split(rng.permutation(len(pixels)), FOLDS)
    scores = np.zeros(len(RANKS))
    for held in folds:
        keep = np.setdiff1d(np.arange(len(pixels)), held)
        hk = (keep[:, None] * Ch + np.arange(Ch)).ravel()
        hh = (held[:, None] * Ch + np.arange(Ch)).ravel()
        for i, k in enumerate(RANKS):
            pred = 0.0 if k == 0 else E_A[hh] @ (pinv_rank(E_A[hk], k) @ E_R[hk][:, free])
            scores[i] += float(np.sum((E_R[hh][:, free] - pred) ** 2))
    k = RANKS[int(np.argmin(scores))]
    est = C.astype(np.float64) @ W
    if k:
        est += E_loo @ (pinv_rank(E_A, k) @ E_R)
    return keep_measured(np.maximum(est, 0.0), s), k


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    ap.add_argument("--row-shares", default="0.15,0.25,0.5")
    a = ap.parse_args(argv)
    print(machine_line())
    shares = float_list(a.row_shares)
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        n = T.shape[1]
        print(dataset_line(path, ds))
        print(f"{ROW_HEAD} {'interp':>8} {'kernel-N':>8} " + " ".join(f"{'res r=' + str(s):>12}" for s in shares)
              + "  best/better  (chosen k per share)")
        for B in budgets_below(a.budgets, n):
            ratios = []
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                ei = model_relative_error(interpolation_baseline(T, L, ds, coords), T)
                ek = model_relative_error(kernel_nystrom(budget_samples(rig, ds, B, seed=seed), seed=seed), T)
                errs, ks = [], []
                for share in shares:
                    s = budget_samples(rig, ds, B, seed=seed, row_share=share)
                    est, k = residual_nystrom(s, coords, seed)
                    errs.append(relative_error(T, est, sampled_rows=s.row_index, sampled_lights=s.lights))
                    ks.append(k)
                ratio = min(errs) / min(ei, ek)
                ratios.append(ratio)
                print(f"{row_head(B, seed)} {ei:>8.4f} {ek:>8.4f} " + " ".join(f"{e:>12.4f}" for e in errs)
                      + f"  {ratio:>11.3f}  {ks}", flush=True)
            print(f"{B:>6} mean best/better {np.mean(ratios):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
