"""Idea (issue 16, b): coefficients fit to the rows, pulled toward interpolation and smooth over the light plane.

Usage::

    python benchmarks/bench_budget_smooth_rows.py DATASET [DATASET ...] [--budgets 300] [--seeds 0,1] [--row-shares 0.25,0.5]

The method is :func:`relume.core.smooth_nystrom.smooth_nystrom`. Every unsampled light ``j``'s image is a combination ``f(C) q_j`` of the sampled columns in kernel
space (eq 8, ``f(x) = (x/scale)^γ``), as in Nyström (``q_j = f(A)⁺ f(R)_j``, eq 5) and in
interpolation in kernel space (``q_j = w_j``, the thin-plate spline's weights). Here the
coefficients ``Q = [q_1 ... q_n]`` (c x n) minimise

    ||f(A) Q - f(R)||² + λ ||Q - W||² + μ tr(Q Lap Qᵀ),

the rows' fit, a pull toward the interpolation weights, and smoothness over the light plane
(``Lap``: the 4-neighbour graph Laplacian of the light grid: neighbouring lights get similar
coefficients). The normal equations ``(f(A)ᵀf(A) + λI) Q + μ Q Lap = f(A)ᵀf(R) + λW`` are a
Sylvester equation, solved in the eigenbases of ``f(A)ᵀf(A)`` and ``Lap``. ``γ, λ, μ`` are chosen
by predicting held-out sampled rows (5 folds of pixels) at the unsampled lights, in value space.
λ → ∞ is kernel-space interpolation from the ``c`` columns; λ = μ = 0 is kernel Nyström without
truncation.

Samples are ``relume evaluate --budget``'s (Sobol lights, random pixels), with ``r = share · B``
rows and ``c = B - r`` columns. Prints eq 15 for interpolation and kernel-space interpolation with
all ``B`` images as columns, kernel Nyström (r = c), this method per share, the chosen (γ, λ, μ)
and its held-out estimate over eq 15. The machine: 2 cores, no GPU, shared with other jobs.

Measured (48x36 px, 32x32 lights, 16 spp renders ``relume scene render NAME --lights 32x32 --size
48x36 --spp 16``, dev.npz at 16x16 lights; the default grids of :mod:`relume.core.smooth_nystrom`
unless named; 2 cores shared with four other jobs, load 6-12)::

    python benchmarks/bench_budget_smooth_rows.py data/shadow.npz --budgets 200,300,400 --seeds 0,1 --row-shares 0.5

    dataset          images seed  interp  k-interp  kernel-N  smooth (share)   /better  (γ, λ, μ; est/eq15)
    shadow              200    0  0.2246   0.2246    0.1636   0.1490 (0.5)     0.911   (0.75, 0.01, 0.01; 1.14)
    shadow              300    0  0.1949   0.1949    0.1395   0.1229 (0.5)     0.881   (0.75, 0.01, 0.01; 1.22)
    shadow              300    1  0.1955   0.1955    0.1397   0.1236 (0.5)     0.885   (0.75, 0.01, 0.01; 1.14)
    shadow              400    0  0.1679   0.1679    0.1233   0.1077 (0.5)     0.874   (0.75, 0.003, 0.003; 1.06)
    shadow              200    1  0.2244   0.2244    0.1661   0.1516 (0.5)     0.913   (0.75, 0.003, 0.01; 0.98)
    shadow              400    1  0.1643   0.1643    0.1226   0.1061 (0.5)     0.865   (0.75, 0.003, 0.003; 1.12)
    interreflection     300    0  0.3996   0.3757    0.3851   0.3774 (0.25)    0.980   (0.5, 0.01, 0.01; 1.06)
    caustic             300    0  1.0961   0.9178    0.8997   0.9706 (0.5)     1.079   (0.5, 1000, 0.1; 0.74)
    general             300    0  1.2375   0.9754    0.9749   0.9700 (0.5)     0.995   (0.5, 0.01, 0.1; 1.00)
    dev.npz             100    0  0.0896   0.0840    0.1215   0.0911 (0.25)    1.016   (0.5, 1000, 0; 0.55)
    dev.npz             200    0  0.0889   0.0808    0.1024   0.0833 (0.25)    0.938   (0.5, 1000, 0.1; 0.74)

    interreflection, 16x16 lights, 128 spp (relume scene render interreflection --lights 16x16 --size 48x36 --spp 128),
    --budgets 100,200 --seeds 0,1 --row-shares 0.25,0.5: smooth r=0.25 0.1170, 0.1241 (100) and 0.1057, 0.1041 (200)
    against k-interp 0.1120, 0.1139 and 0.1106, 0.0926; 0.92-0.98x the better of interp and kernel-N

    ablation, shadow at 300, seed 0, share 0.5 (--gammas 1,0.5,0.25 unless named):
    the pull alone (--mus 0)                           0.1288  0.924
    the smoothness alone (--lambdas 0.0001)            0.1300  0.932
    both, the coarse grid (λ 1e-3..1e3, μ 0..1)        0.1253  0.899
    both, the default grids (γ 1, 0.75, 0.5)           0.1229  0.881
    the share of rows (default grids): r = 0.35 B 0.1243 (0.891), 0.5 B 0.1229 (0.881), 0.65 B 0.1364 (0.978)
    --projection (the best combination of the c sampled columns, every pixel known: eq 15's block):
    r = 0.35 B: 0.1243 against the bound 0.0701; r = 0.5 B: 0.1229 against 0.0833
    the prior's power (--laplacian-power p, μ grid 0..0.3; p = 1 is smooth_nystrom): p = 2 0.1242 (0.891),
    p = 0.5 0.1216 (0.872; seed 1: 0.1219, 0.873), p = 0.25 0.1214 (0.870)

    against an independent render (--truth data/shadow-seed1.npz, relume scene render ... --seed 1), 300, seed 0:
    interp 0.2955, kernel Nyström 0.2718, smooth 0.2637 (0.970x)

Kept as :mod:`relume.core.smooth_nystrom` (0.87-0.91x kernel Nyström on shadow, the one scene where
rows pay; a prior on a fractional power of the Laplacian adds about 1 %); not the 0.8x of the goal, and on the smooth scenes it falls back to interpolation from
its columns (λ = 1000), which costs it the images spent on rows.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, float_list,
                               int_list, interpolation_baseline, keep_measured, machine_line, open_dataset, row_head,
                               sobol_lights, truth_matrix)
from relume.core.interpolation import interpolation_weights
from relume.core.kernel import kernel_map
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error, relative_error
from relume.core.smooth_nystrom import (SMOOTH_GAMMAS, SMOOTH_LAMBDAS, SMOOTH_MUS, CoefficientSolver, column_block,
                                        light_graph_laplacian, select_smooth, smooth_nystrom)
from relume.evaluation.baselines import projection_error


def smooth_power(s, coords, seed, power, **grids):
    """The smooth fit with the prior ``μ tr(Q L^power Qᵀ)`` (power 1: :func:`smooth_nystrom`); ``(estimate, γ, λ, μ, held-out)``."""
    lam_L, U = np.linalg.eigh(light_graph_laplacian(coords))
    eig = (np.maximum(lam_L, 0.0) ** power, U)
    W = interpolation_weights(s.lights, np.arange(s.n), coords)
    ch = select_smooth(s, coords, eig, seed=seed, **grids)
    fR = kernel_map(np.asarray(s.rows, np.float64), ch.gamma, s.scale, dtype=np.float64)
    fA = fR[:, s.lights] if ch.design == "rows" else kernel_map(column_block(s), ch.gamma, s.scale, dtype=np.float64)
    Q = CoefficientSolver(fA, fR, W, eig).coefficients(ch.lam, ch.mu)
    fC = kernel_map(np.asarray(s.columns, np.float64), ch.gamma, s.scale, dtype=np.float64)
    return keep_measured(s.scale * np.clip(fC @ Q, 0, None) ** (1 / ch.gamma), s), ch


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    ap.add_argument("--row-shares", default="0.25,0.5")
    ap.add_argument("--gammas", default=",".join(map(str, SMOOTH_GAMMAS)))
    ap.add_argument("--lambdas", default=",".join(map(str, SMOOTH_LAMBDAS)), help="λ grid, multiples of ||f(A)||²_F / c")
    ap.add_argument("--mus", default=",".join(map(str, SMOOTH_MUS)), help="μ grid, the same unit")
    ap.add_argument("--projection", action="store_true",
                    help="also print the projection bound per share: the best combination of its c columns, every pixel known")
    ap.add_argument("--laplacian-power", type=float, default=1.0, help="the prior μ tr(Q L^p Qᵀ); 1 is smooth_nystrom's")
    ap.add_argument("--truth", default=None, help="evaluate against this dataset instead (an independent render of the same scene)")
    a = ap.parse_args(argv)
    print(machine_line())
    shares = float_list(a.row_shares)
    grids = {k: tuple(float(x) for x in getattr(a, k).split(",")) for k in ("gammas", "lambdas", "mus")}
    print(f"grids: {grids}")
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        E = truth_matrix(a.truth, T)
        n = T.shape[1]
        t0 = time.perf_counter()
        print(dataset_line(path, ds) + (f", truth {a.truth}" if a.truth else ""))
        print(f"{ROW_HEAD} {'interp':>8} {'k-interp':>8} {'kernel-N':>8} "
              + " ".join(f"{'smooth r=' + str(s):>14}" for s in shares) + "  best/better  (γ, λ, μ; est/eq15) per share")
        for B in budgets_below(a.budgets, n):
            ratios = []
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                ei = model_relative_error(interpolation_baseline(T, L, ds, coords), E)
                eki = model_relative_error(interpolation_baseline(T, L, ds, coords, gamma="auto", seed=seed), E)
                ek = model_relative_error(kernel_nystrom(budget_samples(rig, ds, B, seed=seed), seed=seed), E)
                errs, notes = [], []
                for share in shares:
                    smp_s = budget_samples(rig, ds, B, seed=seed, row_share=share)
                    Lc = smp_s.lights
                    if a.laplacian_power == 1.0:
                        m = smooth_nystrom(smp_s, coords, seed=seed, **grids)
                        e = model_relative_error(m, E)
                        g_, l_, u_, h_ = m.gamma, m.info["lambda"], m.info["mu"], m.info["estimated_error"]
                    else:
                        est, ch = smooth_power(smp_s, coords, seed, a.laplacian_power, **grids)
                        e = relative_error(E, est, sampled_rows=smp_s.row_index, sampled_lights=Lc)
                        g_, l_, u_, h_ = ch.gamma, ch.lam, ch.mu, ch.holdout_error
                    errs.append(e)
                    notes.append(f"({g_:g}, {l_:g}, {u_:g}; {h_ / e:.2f}"
                                 + (f"; projection {projection_error(E, Lc, smp_s.row_index):.4f})" if a.projection else ")"))
                ratio = min(errs) / min(ei, ek)
                ratios.append(ratio)
                print(f"{row_head(B, seed)} {ei:>8.4f} {eki:>8.4f} {ek:>8.4f} " + " ".join(f"{e:>14.4f}" for e in errs)
                      + f"  {ratio:>11.3f}  " + " ".join(notes), flush=True)
            print(f"{B:>6} mean best/better {np.mean(ratios):.3f}  ({time.perf_counter() - t0:.0f} s so far)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
