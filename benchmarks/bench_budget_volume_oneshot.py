"""Idea (issue 16, a'): which half of the volume choice pays at equal images, chosen in one shot.

Usage::

    python benchmarks/bench_budget_volume_oneshot.py DATASET [DATASET ...] [--budgets 200,300,400] [--seeds 0,1] [--truth OTHER]

``bench_budget_volume.py`` runs the whole loop of ``relume acquire --selection volume`` (lights
and pixels both by pivoted QR, batch by batch). Here the two choices are taken apart, and made at
once rather than in batches, on the samples of ``relume evaluate --budget`` (r = c = B/2):

- ``vol pixels``: the c Sobol columns first (as relume's default captures them), then a tenth of
  the r pixels at random (their rows give the paper's γ, eq 12-14, on ``A``), then the other
  pixels by pivoted QR on ``f(C)``'s pixel rows (:func:`relume.capture.volume_sampling.next_pixels_by_volume`);
- ``vol lights``: the r random pixels' rows and the first tenth of the c Sobol lights, then the
  other lights by pivoted QR on ``f(R)`` (:func:`relume.capture.volume_sampling.next_lights_by_volume`);

each reconstructed by :func:`relume.core.method.kernel_nystrom` (γ and truncation by its held-out
estimate). Beside them interpolation with all B images as columns and kernel Nyström with random
pixels. Each cell: eq 15 / error over the whole matrix (sampled entries as measured); last the
held-out estimate over eq 15 of ``vol pixels``. The machine: 2 cores, no GPU, shared with other jobs.

Measured (seed 0, 300 images; renders as in ``bench_budget_volume.py``; 2 cores shared, load 6-12)::

    python benchmarks/bench_budget_volume_oneshot.py data/interreflection.npz data/shadow.npz --budgets 300 --seeds 0

    dataset          interp         KN random      vol pixels     vol lights     est/eq15 (vol pixels)
    interreflection  0.3996/0.3410  0.3851/0.3443  0.3725/0.3299  0.3334/0.2893  0.86
    shadow           0.1949/0.1639  0.1395/0.1238  0.1364/0.1208  0.1447/0.1287  1.34

Not kept: each half alone is worth 0.85-0.98x (whole matrix) where the loop of both is worth
0.40x on interreflection (``bench_budget_volume.py``): the loop's gain comes from alternating,
lights picked where sampled rows spike and pixels where those lights' columns do; and that gain
is the measured spike pixels, not the entries left to predict.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budgets_below, dataset_line, experiment_parser, int_list,
                               interpolation_baseline, machine_line, open_dataset, row_head, sobol_lights, truth_matrix,
                               whole_error)
from relume.capture.sampling import take_samples
from relume.capture.volume_sampling import next_lights_by_volume, next_pixels_by_volume
from relume.core.kernel import kernel_map
from relume.core.method import estimate_gamma, kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.evaluation.trials import budget_pixels, budget_split

#: Share of the rows (or columns) taken the plain way before the volume choice: enough rows for the
#: paper's γ estimate on ``A`` (and the first Sobol lights as the span the QR starts from).
SEED_SHARE = 0.1


def volume_pixels(rig, lights, r, image_shape, seed):
    """Samples: ``lights`` as columns, ``r`` pixels (a tenth random, the rest by pivoted QR on f(C))."""
    r0 = max(2, int(round(SEED_SHARE * r)))
    P0 = budget_pixels(image_shape, r0, seed=seed)
    s0 = take_samples(rig, P0, lights)
    g = estimate_gamma(s0, "paper").gamma
    fC = kernel_map(s0.columns, g, s0.scale)
    P = np.sort(np.concatenate([P0, next_pixels_by_volume(fC, image_shape[2], P0, r - r0)]))
    return take_samples(rig, P, lights)


def volume_lights(rig, lights_seq, c, pixels, seed):
    """Samples: ``pixels`` as rows, ``c`` lights (the first tenth of the Sobol sequence, the rest by pivoted QR on f(R))."""
    c0 = max(4, int(round(SEED_SHARE * c)))
    L0 = lights_seq[:c0]
    s0 = take_samples(rig, pixels, L0)
    g = estimate_gamma(s0, "paper").gamma
    fR = kernel_map(s0.rows, g, s0.scale)
    L = np.concatenate([L0, next_lights_by_volume(fR, L0, c - c0)])
    return take_samples(rig, pixels, L)


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="200,300,400", seeds="0,1")
    ap.add_argument("--truth", default=None, help="score against this dataset instead (an independent render of the same scene)")
    a = ap.parse_args(argv)
    print(machine_line())
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        E = truth_matrix(a.truth, T)
        n = T.shape[1]
        t0 = time.perf_counter()
        print(dataset_line(path, ds) + (f", scored against {a.truth}" if a.truth else ""))
        print(f"{ROW_HEAD} | {'interp':>15} | {'KN random':>15} | {'vol pixels':>15} | {'vol lights':>15} | "
              f"{'est/eq15':>8} {'volpix/better':>13}", flush=True)
        summary = {}
        for B in budgets_below(a.budgets, n):
            for seed in int_list(a.seeds):
                r, c = budget_split(B)
                L = sobol_lights(ds, B, seed=seed)
                P = budget_pixels(ds.image_shape, r, seed=seed)
                mi = interpolation_baseline(T, L, ds, coords)
                models = [mi, kernel_nystrom(take_samples(rig, P, L[:c]), seed=seed),
                          kernel_nystrom(volume_pixels(rig, L[:c], r, ds.image_shape, seed), seed=seed),
                          kernel_nystrom(volume_lights(rig, L, c, P, seed), seed=seed)]
                row = [(model_relative_error(m, E), whole_error(m, E)) for m in models]
                est = models[2].info["estimated_error"] / row[2][0]
                ratio = row[2][1] / min(row[0][1], row[1][1])
                summary.setdefault(B, []).append([x for pair in row for x in pair] + [est, ratio])
                print(f"{row_head(B, seed)} | " + " | ".join(f"{e:.4f}/{w:.4f}" for e, w in row) + f" | {est:>8.3f} {ratio:>13.3f}", flush=True)
        for B, v in summary.items():
            m = np.mean(v, axis=0)
            print(f"{B:>6} mean | " + " | ".join(f"{m[2*i]:.4f}/{m[2*i+1]:.4f}" for i in range(4)) + f" | {m[8]:>8.3f} {m[9]:>13.3f}")
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
