"""Which pseudoinverse truncation rule reconstructs best? (engine issue, item 1)

Simulated capture (section 5.1: S random pixels and lights) on a dataset, for plain Nyström (γ = 1)
and kernel Nyström (γ from the paper's estimator and γ = 0.5), with each candidate rule; prints the
mean relative error (eq 15) over trials. Also checks a noise-free low-rank synthetic matrix.

    python benchmarks/truncation.py [DATASET] [--trials K]
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.core.kernel import estimate_gamma_paper
from relume.core.linalg import Truncation
from relume.core.metrics import model_relative_error
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset

RULES = [Truncation("relative", v) for v in (1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1)] + [
    Truncation("energy", v) for v in (0.999, 0.9999, 0.99999)
] + [Truncation("noise", v) for v in (0.5, 1.0, 2.0)] + [Truncation("holdout", 10)]


def table(rig, truth, counts, trials, label):
    print(f"\n{label}: mean relative error (eq 15) over {trials} trials")
    header = f"{'rule':>16} " + " ".join(f"{m}@{S:<4}" for m in ("N", "KNp", "KN.5") for S in counts)
    print(header)
    results = {}
    for rule in RULES:
        errs = []
        for mode in ("N", "KNp", "KN.5"):
            for S in counts:
                e = []
                for t in range(trials):
                    s = uniform_random_samples(rig, S, seed=t)
                    if mode == "N":
                        g = 1.0
                    elif mode == "KN.5":
                        g = 0.5
                    else:
                        g = estimate_gamma_paper(s.intersection, scale=s.scale).gamma
                    e.append(model_relative_error(fit(s, gamma=g, truncation=rule), truth))
                errs.append(float(np.mean(e)))
        results[str(rule)] = errs
        print(f"{str(rule):>16} " + " ".join(f"{x:8.4f}" for x in errs))
    return results


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset", nargs="?", default="../shared/data/dev.npz")
    ap.add_argument("--trials", type=int, default=3)
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    table(MatrixRig(ds.T), ds.matrix(), (40, 70, 100, 150), args.trials, f"rendered: {args.dataset}")
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (24 * 32 * 3, 8)) @ rng.uniform(0, 1, (8, 256))
    T = ((X / X.max()) ** 4).astype(np.float32).reshape(24, 32, 3, 16, 16)
    table(MatrixRig(T), T.reshape(24 * 32 * 3, -1), (20, 40, 80), args.trials, "noise-free synthetic X^(1/0.25), X rank 8")


if __name__ == "__main__":
    main()
