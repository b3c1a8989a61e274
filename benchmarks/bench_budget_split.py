"""Idea (issue 16): the row/column split of kernel Nyström at equal images.

Usage::

    python benchmarks/bench_budget_split.py DATASET [DATASET ...] [--budgets 300] [--shares 0.15,0.25,0.33,0.5] [--seeds 0,1]

For each budget B and share s: r = round(s·B) rows (random pixels) and c = B - r columns (the
Sobol lights of ``relume acquire``), kernel Nyström with ``--gamma auto``; beside it interpolation
with all B images as columns. Prints eq 15 and the held-out estimate per share. The generalized
Nyström allows r != c; this measures whether another split than the paper's r = c pays. The
machine: 2 cores, no GPU, shared with other jobs.
"""

from __future__ import annotations

import sys

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, float_list,
                               int_list, interpolation_baseline, machine_line, open_dataset, row_head, sobol_lights)
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    ap.add_argument("--shares", default="0.15,0.25,0.33,0.5")
    a = ap.parse_args(argv)
    print(machine_line())
    shares = float_list(a.shares)
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        n = T.shape[1]
        print(dataset_line(path, ds))
        print(f"{ROW_HEAD} {'interp':>8} " + " ".join(f"{'r/B=' + str(s) + ' (est)':>20}" for s in shares))
        for B in budgets_below(a.budgets, n):
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                ei = model_relative_error(interpolation_baseline(T, L, ds, coords), T)
                cells = []
                for s in shares:
                    m = kernel_nystrom(budget_samples(rig, ds, B, seed=seed, row_share=s), seed=seed)
                    cells.append(f"{model_relative_error(m, T):.4f} ({m.info.get('estimated_error', np.nan):.4f})")
                print(f"{row_head(B, seed)} {ei:>8.4f} " + " ".join(f"{c:>20}" for c in cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
