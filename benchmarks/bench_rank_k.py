"""The rank-k form of Q on rendered data: the rank the held-out truncation keeps, and how close
the rank-k blocks are to the direct product ``f(C) Q`` (issue 6).

For each dataset and count S: kernel Nyström (``gamma="auto"``) on uniform random samples, its
rank k against c = S, and ``||K_rank-k - K_direct|| / ||K_direct||`` over the whole matrix.

    .venv/bin/python benchmarks/bench_rank_k.py data/shadow.npz data/interreflection.npz [--counts 50,150]

(datasets rendered by ``relume scene render NAME -o data/NAME.npz``). Prints one line per dataset and
count: S, the rank k kept, whether the model relights in the rank-k form, and the relative difference.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from relume.core.method import kernel_nystrom
from relume.core.nystrom import rank_k_factors
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--counts", default="50,150")
    args = ap.parse_args()
    print(f"{'dataset':>40} {'S':>4} {'k':>4} {'rank-k form':>11} {'relative difference':>19}")
    for path in args.datasets:
        rig = MatrixRig(load_dataset(path).T)
        for S in (int(c) for c in args.counts.split(",")):
            model = kernel_nystrom(uniform_random_samples(rig, S, seed=0), seed=0)
            direct = replace(model, rank=0)  # rank unknown: the engine uses f(C) Q
            K, D = model.matrix(), direct.matrix()
            diff = float(np.linalg.norm(K - D) / np.linalg.norm(D))
            rank_k_form = model.factors is not None or rank_k_factors(model.coefficients, model.rank) is not None
            print(f"{path:>40} {S:>4} {model.rank:>4} {str(rank_k_form):>11} {diff:>19.2e}")


if __name__ == "__main__":
    main()
