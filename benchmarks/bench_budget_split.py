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

import argparse
import os
import sys

import numpy as np

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples
from relume.core.interpolation import interpolation_model, light_coordinates
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.evaluation.trials import budget_lights, budget_pixels
from relume.io.datasets import load_dataset


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--budgets", default="300")
    ap.add_argument("--shares", default="0.15,0.25,0.33,0.5")
    ap.add_argument("--seeds", default="0,1")
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs")
    shares = [float(x) for x in a.shares.split(",")]
    for path in a.datasets:
        ds = load_dataset(path)
        T = ds.matrix()
        rig = MatrixRig(ds.T)
        n = T.shape[1]
        coords = light_coordinates(ds.light_shape, ds.light_positions)
        print(f"\n{path}: image {ds.image_shape}, lights {ds.light_shape}")
        print(f"{'images':>6} {'seed':>4} {'interp':>8} " + " ".join(f"{'r/B=' + str(s) + ' (est)':>20}" for s in shares))
        for B in (int(x) for x in a.budgets.split(",")):
            if B >= n:
                continue
            for seed in (int(x) for x in a.seeds.split(",")):
                L = budget_lights(ds.light_shape, B, seed=seed, light_positions=ds.light_positions)
                ei = model_relative_error(interpolation_model(T[:, L], L, ds.image_shape, ds.light_shape, coords,
                                                              estimate=False), T)
                cells = []
                for s in shares:
                    r = int(round(s * B))
                    m = kernel_nystrom(take_samples(rig, budget_pixels(ds.image_shape, r, seed=seed), L[:B - r]), seed=seed)
                    cells.append(f"{model_relative_error(m, T):.4f} ({m.info.get('estimated_error', np.nan):.4f})")
                print(f"{B:>6} {seed:>4} {ei:>8.4f} " + " ".join(f"{c:>20}" for c in cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
