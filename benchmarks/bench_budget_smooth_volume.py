"""Idea (issue 16): the smooth row fit on rows at volume-chosen pixels.

Usage::

    python benchmarks/bench_budget_smooth_volume.py DATASET [DATASET ...] [--budgets 300] [--seeds 0]

The smooth fit (:func:`relume.core.smooth_nystrom.smooth_nystrom`) learns every unsampled light's
coefficients from the sampled pixels' rows; pixels whose rows are farthest from each other's span
(pivoted QR on ``f(C)`` after the Sobol columns, ``volume_pixels`` of
``bench_budget_volume_oneshot.py``) might inform the coefficients better than random ones. Printed
per budget (r = c = B/2, the same Sobol columns): kernel Nyström and the smooth fit on random
pixels, and both on volume pixels; each cell eq 15 / whole matrix / common entries (eq 15 over the
entries none of the four measured, ``common_error`` of ``bench_budget_volume.py``). The machine:
2 cores, no GPU, shared with other jobs.

Measured (shadow, 48x36 px, 32x32 lights, 16 spp; 2 cores shared)::

    python benchmarks/bench_budget_smooth_volume.py data/shadow.npz --budgets 300 --seeds 0

    images seed |         KN random |     smooth random |     KN vol pixels | smooth vol pixels
       300    0 | 0.139/0.124/0.131 | 0.123/0.109/0.116 | 0.136/0.121/0.135 | 0.124/0.110/0.123  (56 s)

Not kept: on the common entries volume pixels are worse for both fits (the smooth fit 0.123
against 0.116 on random pixels).
"""

from __future__ import annotations

import sys
import time

from bench_budget_volume import common_error
from bench_budget_volume_oneshot import volume_pixels
from budget_experiment import (ROW_HEAD, budget_samples, dataset_line, experiment_parser, int_list, machine_line,
                               open_dataset, row_head, whole_error)
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.core.smooth_nystrom import smooth_nystrom


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0")
    a = ap.parse_args(argv)
    print(machine_line())
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        t0 = time.perf_counter()
        print(dataset_line(path, ds))
        print(f"{ROW_HEAD} | {'KN random':>17} | {'smooth random':>17} | {'KN vol pixels':>17} | {'smooth vol pixels':>17}")
        for B in int_list(a.budgets):
            for seed in int_list(a.seeds):
                sr = budget_samples(rig, ds, B, seed=seed)
                sv = volume_pixels(rig, sr.lights, len(sr.pixels), ds.image_shape, seed)
                models = [kernel_nystrom(sr, seed=seed), smooth_nystrom(sr, coords, seed=seed),
                          kernel_nystrom(sv, seed=seed), smooth_nystrom(sv, coords, seed=seed)]
                common = common_error(models, T)
                print(f"{row_head(B, seed)} | " + " | ".join(f"{model_relative_error(m, T):.3f}/{whole_error(m, T):.3f}/{e:.3f}"
                                                            for m, e in zip(models, common))
                      + f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
