"""Idea (issue 16): interpolation in kernel space, at equal images (every image a column).

Usage::

    python benchmarks/bench_budget_kernel_interp.py DATASET [DATASET ...] [--budgets 300] [--seeds 0,1]

The light transport kernel ``f(x) = (x / scale)^γ`` (eq 8) flattens the sharp edges of shadows and
highlights along the light plane; interpolating ``f(C)`` over the plane and mapping back,
``T ≈ f⁻¹(interp(f(C)))``, may blur them less than interpolating ``C``. γ is chosen among
:data:`GAMMAS` by the interpolation's own held-out estimate (10 folds of the sampled lights,
:func:`relume.core.interpolation.interpolation_holdout_error` on ``f(C)``, scored back in radiance).
Prints eq 15 for plain interpolation (γ = 1), the kernel-space interpolation at each γ, the chosen γ
and its error. The machine: 2 cores, no GPU, shared with other jobs.
"""

from __future__ import annotations

import sys

import numpy as np

from budget_experiment import (ROW_HEAD, budgets_below, experiment_parser, int_list, machine_line, open_dataset,
                               row_head, sobol_lights)
from relume.core.interpolation import interpolate_lights
from relume.core.metrics import relative_error

GAMMAS = (1.0, 0.5, 0.25, 0.125)


def kernel_interpolation(C, lights, targets, coords, gamma, scale):
    pred = interpolate_lights((C / scale) ** gamma, lights, targets, coords)
    return scale * np.maximum(pred.astype(np.float64), 0.0) ** (1.0 / gamma)


def holdout(C, lights, coords, gamma, scale, seed, folds=10):
    rng = np.random.default_rng(seed)
    se = st = 0.0
    for held in np.array_split(rng.permutation(len(lights)), folds):
        keep = np.setdiff1d(np.arange(len(lights)), held)
        pred = kernel_interpolation(C[:, keep], lights[keep], lights[held], coords, gamma, scale)
        se += float(np.sum((pred - C[:, held]) ** 2))
        st += float(np.sum(C[:, held].astype(np.float64) ** 2))
    return float(np.sqrt(se / st))


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    a = ap.parse_args(argv)
    print(machine_line())
    for path in a.datasets:
        ds, T, _, coords = open_dataset(path)
        n = T.shape[1]
        print(f"\n{path}: lights {ds.light_shape}")
        print(f"{ROW_HEAD} " + " ".join(f"{'gamma ' + str(g):>10}" for g in GAMMAS) + "  chosen  error  chosen/plain")
        for B in budgets_below(a.budgets, n):
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                C = T[:, L].astype(np.float64)
                scale = float(C.max())
                targets = np.setdiff1d(np.arange(n), L)
                errs, ests = [], []
                for g in GAMMAS:
                    est = np.empty(T.shape, np.float64)
                    est[:, L] = C
                    est[:, targets] = kernel_interpolation(C, L, targets, coords, g, scale)
                    errs.append(relative_error(T, est, sampled_lights=L))
                    ests.append(holdout(C, L, coords, g, scale, seed))
                i = int(np.argmin(ests))
                print(f"{row_head(B, seed)} " + " ".join(f"{e:>10.4f}" for e in errs)
                      + f"  {GAMMAS[i]:>6} {errs[i]:.4f} {errs[i] / errs[0]:>12.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
