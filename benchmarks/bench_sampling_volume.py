"""Sample choice: uniform random (section 5.1), the paper's (uniform lights, k-means pixels) and
volume-maximising (pivoted QR on the kernel-mapped f(R), f(C)), in batches of 10 like Figure 3.

For each strategy and sample count: eq 15 error of kernel Nyström (``--gamma auto``), the error
over the whole matrix (sampled entries exact; eq 15 leaves out the sampled rows, so a strategy
that samples the hardest pixels would flatter itself on eq 15 alone), its held-out estimate over
the true error, and the best any method could do with those lights (the projection of the
missing columns onto the span of the sampled ones, all pixels known).

    python benchmarks/bench_sampling_volume.py DATASET [--counts 50,100,150] [--seeds 2]
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.acquire import capture_batch
from relume.baselines import projection_error
from relume.kernel import kernel_map, sample_scale
from relume.method import kernel_nystrom
from relume.metrics import model_relative_error
from relume.rigs import MatrixRig
from relume.sampling import take_samples, uniform_random_samples
from relume.store import load_dataset
from relume.volume_sampling import next_lights_by_volume, next_pixels_by_volume

BATCH = 10


def volume_step(rig, s, gamma: float):
    """Add BATCH lights then BATCH pixels chosen by volume on the current kernel-mapped samples."""
    scale = sample_scale(s.columns, s.rows)
    lights = np.sort(np.concatenate([s.lights, next_lights_by_volume(kernel_map(s.rows, gamma, scale, dtype=np.float64), s.lights, BATCH)]))
    with_lights = take_samples(rig, s.pixels, lights)
    fC = kernel_map(with_lights.columns, gamma, scale, dtype=np.float64)
    pixels = np.sort(np.concatenate([s.pixels, next_pixels_by_volume(fC, s.n_channels, s.pixels, BATCH)]))
    return take_samples(rig, pixels, lights)


def run(rig, truth, counts, strategy: str, seed: int):
    out = {}
    top = max(counts)
    if strategy == "random":
        for S in counts:
            out[S] = uniform_random_samples(rig, S, seed=seed)
        return out
    s = uniform_random_samples(rig, BATCH, seed=seed) if strategy == "volume" else None
    if strategy == "paper":
        s = capture_batch(rig, None, rows=BATCH, cols=BATCH, seed=seed, iteration=1)
    it = 1
    gamma = 1.0
    while len(s.lights) < top:
        it += 1
        if strategy == "paper":
            s = capture_batch(rig, s, rows=BATCH, cols=BATCH, seed=seed, iteration=it)  # s extended
        else:
            gamma = kernel_nystrom(s, gamma="auto", seed=seed).gamma
            s = volume_step(rig, s, gamma)
        if len(s.lights) in counts:
            out[len(s.lights)] = s
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--counts", default="50,100,150")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    rig, truth = MatrixRig(ds.T), ds.matrix()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{args.dataset}: mean over {args.seeds} seeds")
    print(f"{'strategy':>8} {'S':>4} {'error':>8} {'whole':>8} {'est/true':>14} {'projection':>10} {'gamma':>6}")
    for strategy in ("random", "paper", "volume"):
        per = {S: [] for S in counts}
        for seed in range(args.seeds):
            for S, s in run(rig, truth, counts, strategy, seed).items():
                model = kernel_nystrom(s, gamma="auto", seed=seed)
                e = model_relative_error(model, truth)
                full = float(np.linalg.norm(model.matrix() - truth) / np.linalg.norm(truth))
                per[S].append((e, model.info["estimated_error"] / e, projection_error(truth, s.lights, s.row_index), model.gamma, full))
        for S in counts:
            a = np.array(per[S])
            print(f"{strategy:>8} {S:>4} {a[:, 0].mean():>8.4f} {a[:, 4].mean():>8.4f} {a[:, 1].min():>6.3f}-{a[:, 1].max():<7.3f} {a[:, 2].mean():>10.4f} {np.median(a[:, 3]):>6.3f}", flush=True)


if __name__ == "__main__":
    main()
