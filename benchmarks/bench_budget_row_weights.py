"""Idea (issue 16, c): weights that keep bright pixels from dominating kernel Nyström's fit.

Usage::

    python benchmarks/bench_budget_row_weights.py DATASET [DATASET ...] [--budgets 300] [--seeds 0,1] [--powers 0.5,1]

Nyström's coefficients ``Q = f(A)⁺ f(R)`` (eq 5, 8) are a least-squares fit of every unsampled
light's row values by the sampled lights', pooled over the sampled pixels, so the brightest pixels
set ``Q`` and dim pixels (most of an image) get the coefficients that fit the bright ones. Here each
sampled pixel's rows and the matching rows of ``C`` are divided by ``w_p = (||R_p|| / mean_p ||R_p||)^p``
(its C channel rows' norm over every light; ``p = 0`` is the paper's unweighted fit, ``p = 1``
gives every pixel the same weight) before :func:`relume.core.method.kernel_nystrom` (γ and the
truncation by its held-out estimate), and multiplied back after. Since ``f(x/w) = f(x)/w^γ``, this
is kernel Nyström with a row-weighted least squares for ``Q``; unsampled pixels' rows of ``C``
are left as they are, so the reconstruction of the unsampled entries is ``f⁻¹(f(C) Q_w)``.

Samples are ``relume evaluate --budget``'s (r = c = B/2, random pixels, Sobol lights). Prints eq 15
of interpolation (all B images as columns), kernel Nyström, and the weighted fit per power, with
its held-out estimate over eq 15. The machine: 2 cores, no GPU, shared with other jobs.

Measured (seed 0; 48x36 px, 32x32 lights, 16 spp renders, ``relume scene render NAME --lights 32x32
--size 48x36 --spp 16``; dev.npz 16x16 lights; 2 cores shared with four other jobs, load 6-11)::

    dataset          images  interp  kernel-N  p=0.5 (γ, est/eq15)   p=1 (γ, est/eq15)
    shadow              300  0.1949    0.1395  0.1384 (0.80, 1.16)   0.1386 (0.80, 1.18)
    interreflection     300  0.3996    0.3851  0.3851 (0.17, 0.68)   0.3852 (0.17, 0.64)
    dev.npz             100  0.0896    0.1215  0.1210 (0.67, 0.93)   0.1222 (0.63, 0.97)
    dev.npz             200  0.0889    0.1024  0.1079 (0.53, 1.07)   0.1034 (0.49, 1.13)

Not kept: 0.99-1.05x kernel Nyström's error. With the held-out truncation the weighted and
unweighted fits keep nearly the same subspace of ``f(A)``; where Nyström loses to interpolation
(dev.npz) it loses for want of columns, which no weighting of the rows supplies.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, float_list,
                               int_list, interpolation_baseline, keep_measured, machine_line, open_dataset, row_head,
                               sobol_lights)
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error, relative_error
from relume.core.samples import Samples


def weighted_kernel_nystrom(s: Samples, power: float, seed: int):
    """``(T̂ (m, n), model)``: kernel Nyström on rows divided by ``w_p``, multiplied back."""
    Ch = s.n_channels
    rows = s.rows.astype(np.float64).reshape(len(s.pixels), Ch, -1)
    norm = np.sqrt(np.sum(rows**2, axis=(1, 2)))
    w = (np.maximum(norm, 1e-12 * norm.max()) / norm.mean()) ** power        # (r,)
    wr = np.repeat(w, Ch)                                                      # (r·C,)
    ridx = s.row_index
    cols = s.columns.astype(np.float64).copy()
    cols[ridx] /= wr[:, None]
    ws = Samples(cols.astype(np.float32), (s.rows / wr[:, None]).astype(np.float32), s.pixels, s.lights,
                 s.image_shape, s.light_shape, False)
    model = kernel_nystrom(ws, seed=seed)
    return keep_measured(model.matrix().astype(np.float64), s), model


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    ap.add_argument("--powers", default="0.5,1")
    a = ap.parse_args(argv)
    print(machine_line())
    powers = float_list(a.powers)
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        n = T.shape[1]
        t0 = time.perf_counter()
        print(dataset_line(path, ds))
        print(f"{ROW_HEAD} {'interp':>8} {'kernel-N':>8} " + " ".join(f"{'p=' + str(p):>16}" for p in powers)
              + "   (each: eq 15 γ est/eq15)")
        for B in budgets_below(a.budgets, n):
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                ei = model_relative_error(interpolation_baseline(T, L, ds, coords), T)
                s = budget_samples(rig, ds, B, seed=seed)
                ek = model_relative_error(kernel_nystrom(s, seed=seed), T)
                cells = []
                for p in powers:
                    est, m = weighted_kernel_nystrom(s, p, seed)
                    e = relative_error(T, est, sampled_rows=s.row_index, sampled_lights=s.lights)
                    cells.append(f"{e:.4f} {m.gamma:.2f} {m.info.get('estimated_error', np.nan) / e:.2f}")
                print(f"{row_head(B, seed)} {ei:>8.4f} {ek:>8.4f} " + " ".join(f"{x:>16}" for x in cells), flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
