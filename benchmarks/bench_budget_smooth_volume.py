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

import argparse
import os
import sys
import time

import numpy as np

from bench_budget_volume import common_error, whole_error
from bench_budget_volume_oneshot import volume_pixels
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples
from relume.core.interpolation import light_coordinates
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.core.smooth_nystrom import smooth_nystrom
from relume.evaluation.trials import budget_lights, budget_pixels, budget_split
from relume.io.datasets import load_dataset


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--budgets", default="300")
    ap.add_argument("--seeds", default="0")
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs")
    for path in a.datasets:
        ds = load_dataset(path)
        T = ds.matrix()
        rig = MatrixRig(ds.T)
        coords = light_coordinates(ds.light_shape, ds.light_positions)
        t0 = time.perf_counter()
        print(f"\n{path}: image {ds.image_shape}, lights {ds.light_shape}")
        print(f"{'images':>6} {'seed':>4} | {'KN random':>17} | {'smooth random':>17} | {'KN vol pixels':>17} | {'smooth vol pixels':>17}")
        for B in (int(x) for x in a.budgets.split(",")):
            for seed in (int(x) for x in a.seeds.split(",")):
                r, c = budget_split(B)
                L = budget_lights(ds.light_shape, c, seed=seed, light_positions=ds.light_positions)
                sr = take_samples(rig, budget_pixels(ds.image_shape, r, seed=seed), L)
                sv = volume_pixels(rig, L, r, ds.image_shape, seed)
                models = [kernel_nystrom(sr, seed=seed), smooth_nystrom(sr, coords, seed=seed),
                          kernel_nystrom(sv, seed=seed), smooth_nystrom(sv, coords, seed=seed)]
                common = common_error(models, T)
                print(f"{B:>6} {seed:>4} | " + " | ".join(f"{model_relative_error(m, T):.3f}/{whole_error(m, T):.3f}/{e:.3f}"
                                                          for m, e in zip(models, common))
                      + f"  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
