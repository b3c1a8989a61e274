"""Idea (issue 16, b transposed): the smooth row fit on the transposed matrix: coefficients per pixel, smooth over the image plane.

Usage::

    python benchmarks/bench_budget_smooth_pixels.py DATASET [DATASET ...] [--budgets 300] [--seeds 0] [--truth OTHER]

:func:`relume.core.smooth_nystrom.smooth_nystrom` writes every light's kernel-mapped image as a
combination of the sampled columns, with coefficients fit to the sampled rows, pulled toward the
interpolation weights over the light plane and smooth over it. Nyström's reconstruction
``C A⁺ R`` (eq 5) reads the same the other way round: every pixel's row as a combination of the
sampled rows, with coefficients fit to the sampled columns. This benchmark runs the same function
on each channel's transposed matrix ``T_chᵀ`` (lights x pixels): its "lights" are the image's
pixels (coordinates on the image grid), so each unsampled pixel's coefficients are pulled toward
a thin-plate spline over the image plane from the sampled pixels and made similar to its four
neighbours'. Printed: kernel Nyström, the light-side smooth fit, this pixel-side fit, and the mean
of the two smooth fits (eq 15 over the same entries: all use ``relume evaluate --budget``'s
samples, r = c = B/2). The machine: 2 cores, no GPU, shared with other jobs.

Measured (shadow, 48x36 px, 32x32 lights, 16 spp, ``relume scene render shadow --lights 32x32 --size
48x36 --spp 16``; 2 cores shared, load 4-7)::

    python benchmarks/bench_budget_smooth_pixels.py data/shadow.npz --budgets 300 --seeds 0

    images seed kernel-N light-side pixel-side     mean  mean/KN
       300    0   0.1395     0.1229     0.1307   0.1228  0.881  (138 s)

Not kept: the pixel side (0.94x kernel Nyström) is behind the light side (0.88x), and their mean
is no better than the light side alone.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, dataset_line, experiment_parser, int_list, machine_line,
                               open_dataset, row_head, truth_matrix)
from relume.core.interpolation import light_coordinates
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error, relative_error
from relume.core.samples import Samples
from relume.core.smooth_nystrom import smooth_nystrom


def pixel_side(s: Samples, seed: int) -> np.ndarray:
    """The smooth fit on each channel's transposed matrix, as the full estimate ``(m, n)``."""
    H, W, Ch = s.image_shape
    Ly, Lx = s.light_shape
    n = s.n
    coords = light_coordinates((H, W))
    out = np.empty((H * W * Ch, n), np.float64)
    rows = s.rows.reshape(len(s.pixels), Ch, n)
    for ch in range(Ch):
        Cch = s.columns[ch::Ch]                                  # (H·W, c): the channel's sampled columns
        t = Samples(np.ascontiguousarray(rows[:, ch].T), np.ascontiguousarray(Cch.T), s.lights, s.pixels,
                    (Ly, Lx, 1), (H, W), False)
        out[ch::Ch] = smooth_nystrom(t, coords, seed=seed).matrix().T
    return out


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0")
    ap.add_argument("--truth", default=None)
    a = ap.parse_args(argv)
    print(machine_line())
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        E = truth_matrix(a.truth, T)
        t0 = time.perf_counter()
        print(dataset_line(path, ds))
        print(f"{ROW_HEAD} {'kernel-N':>8} {'light-side':>10} {'pixel-side':>10} {'mean':>8}  mean/KN")
        for B in int_list(a.budgets):
            for seed in int_list(a.seeds):
                s = budget_samples(rig, ds, B, seed=seed)
                ek = model_relative_error(kernel_nystrom(s, seed=seed), E)
                light = smooth_nystrom(s, coords, seed=seed).matrix().astype(np.float64)
                pix = pixel_side(s, seed)
                errs = [relative_error(E, X, sampled_rows=s.row_index, sampled_lights=s.lights)
                        for X in (light, pix, (light + pix) / 2)]
                print(f"{row_head(B, seed)} {ek:>8.4f} {errs[0]:>10.4f} {errs[1]:>10.4f} {errs[2]:>8.4f}  {errs[2] / ek:.3f}"
                      f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
