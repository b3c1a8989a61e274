"""Sample choice: uniform random (section 5.1), the paper's (uniform lights, k-means pixels) and
volume-maximising (pivoted QR on the kernel-mapped f(R), f(C)), in batches of 10 like Figure 3.

For each strategy and sample count: eq 15 error of kernel Nyström (``--gamma auto``), the error
over the whole matrix (sampled entries exact; eq 15 leaves out the sampled rows, so a strategy
that samples the hardest pixels would flatter itself on eq 15 alone), its held-out estimate over
the true error, and the best any method could do with those lights (the projection of the
missing columns onto the span of the sampled ones, all pixels known).

    python benchmarks/bench_sampling_volume.py DATASET [--counts 50,100,150] [--seeds 2] [--symmetric]

The paper and volume rows run :func:`relume.capture.loop.acquire` itself (``relume acquire --selection
paper|volume``), with the stopping rule's γ (``--stop-gamma``, default the paper's) as the volume
choice's kernel.
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.capture.loop import acquire
from relume.evaluation.baselines import projection_error
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset

BATCH = 10


def run(rig, counts, strategy: str, seed: int, stop_gamma="paper", symmetric: bool = False):
    """Samples at each count: uniform random draws, or the acquisition loop of ``relume acquire``
    (batches of BATCH lights and pixels, never stopping early) with ``--selection paper|volume``."""
    if strategy == "random":
        return {S: uniform_random_samples(rig, S, seed=seed, symmetric=symmetric) for S in counts}
    out = {}

    def keep(it, state):
        if it.cols in counts:
            out[it.cols] = state.samples

    acquire(rig, batch_rows=BATCH, batch_cols=BATCH, eps=1e-12, max_samples=max(counts), seed=seed,
            stop_gamma=stop_gamma, fit_model=False, selection=strategy, on_iteration=keep, symmetric=symmetric)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--counts", default="50,100,150")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--stop-gamma", default="paper", help="the loop's stopping-rule kernel, also the volume choice's f")
    ap.add_argument("--symmetric", action="store_true", help="a symmetric dataset (marble): columns only")
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    rig, truth = MatrixRig(ds.T), ds.matrix()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{args.dataset}: mean over {args.seeds} seeds")
    print(f"{'strategy':>8} {'S':>4} {'error':>8} {'whole':>8} {'est/true':>14} {'projection':>10} {'gamma':>6}")
    for strategy in ("random", "paper", "volume"):
        per = {S: [] for S in counts}
        for seed in range(args.seeds):
            for S, s in run(rig, counts, strategy, seed, args.stop_gamma, args.symmetric).items():
                model = kernel_nystrom(s, gamma="auto", seed=seed)
                e = model_relative_error(model, truth)
                full = float(np.linalg.norm(model.matrix() - truth) / np.linalg.norm(truth))
                per[S].append((e, model.info["estimated_error"] / e, projection_error(truth, s.lights, s.row_index), model.gamma, full))
        for S in counts:
            a = np.array(per[S])
            print(f"{strategy:>8} {S:>4} {a[:, 0].mean():>8.4f} {a[:, 4].mean():>8.4f} {a[:, 1].min():>6.3f}-{a[:, 1].max():<7.3f} {a[:, 2].mean():>10.4f} {np.median(a[:, 3]):>6.3f}", flush=True)


if __name__ == "__main__":
    main()
