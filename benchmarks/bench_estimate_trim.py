"""Would a fold-trimmed pooling make the held-out estimate of eq 15 more reliable? (issue 7)

For each count and seed: kernel Nyström with ``gamma="auto"`` on uniform random samples, its
``estimated_error`` over the true eq 15 error, and the same estimate with each side's pooled
held-out error replaced by the pooling over the folds without the best and the worst fold
(``estimate × trimmed / pooled``, at the chosen γ and cutoff, 10 folds). An experiment, not a
mode of the library: the answer was no (docs/validation.md).

    .venv/bin/python benchmarks/bench_estimate_trim.py data/interreflection.npz data/shadow.npz ... [--outlier 4]
"""

from __future__ import annotations

import numpy as np

from relume.core import holdout as H
from relume.io.datasets import load_dataset
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error


def per_fold(s, gamma, cutoff, seed, folds=10):
    """(sides, folds) squared error and truth at one cutoff, as holdout_scores pools them."""
    out_se, out_st = [], []

    class Acc(H._Accumulator):  # records each fold's contribution (the library pools them)
        def merge(self, sides, scored):
            se0, st0 = self.se.copy(), self.st.copy()
            super().merge(sides, scored)
            out_se.append((self.se - se0)[:, 0].copy()); out_st.append((self.st - st0).copy())
    orig = H._Accumulator
    H._Accumulator = Acc
    try:
        H.holdout_scores(s, gamma, cutoffs=(cutoff,), folds=folds, seed=seed)
    finally:
        H._Accumulator = orig
    return np.array(out_se).T, np.array(out_st).T   # (sides, folds)

def side_err(se, st, trim, outlier=0.0):
    errs = []
    for a, b in zip(se, st):
        if b.sum() <= 0: continue
        if trim and len(a) >= 4:
            r = a / np.maximum(b, 1e-300)
            keep = r <= outlier * np.median(r) if outlier else np.argsort(r)[1:-1]
            a, b = a[keep], b[keep]
        errs.append(np.sqrt(a.sum() / b.sum()))
    return float(np.sqrt(np.mean(np.square(errs))))


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--outlier", type=float, default=0.0,
                    help="instead of the best and worst fold, drop only folds above this multiple of the median fold")
    args = ap.parse_args()
    for path in args.datasets:
        ds = load_dataset(path)
        rig, truth = MatrixRig(ds.T), ds.matrix()
        rows = []
        for S in (50, 75, 100, 125, 150):
            for seed in (0, 1):
                s = uniform_random_samples(rig, S, seed=seed)
                m = kernel_nystrom(s, seed=seed)
                cutoff = float(m.truncation.split(":")[1])
                se, st = per_fold(s, m.gamma, cutoff, seed)
                pooled, trimmed = side_err(se, st, False), side_err(se, st, True, args.outlier)
                est, true = m.info["estimated_error"], model_relative_error(m, truth)
                rows.append((S, seed, est / true, est * trimmed / pooled / true))
        a = np.array(rows)
        print(f"{path}: est/true current {a[:, 2].min():.3f}-{a[:, 2].max():.3f}  "
              f"trimmed {a[:, 3].min():.3f}-{a[:, 3].max():.3f}", flush=True)
        for r in rows:
            print(f"    S={r[0]} seed={r[1]} current {r[2]:.3f} trimmed {r[3]:.3f}")


if __name__ == "__main__":
    main()
