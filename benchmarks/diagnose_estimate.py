"""Why one trial's held-out estimate is far from its true error (issue 7): the figures behind
docs/validation.md's interreflection paragraph.

For one draw (uniform random samples, S and seed) and the γ and cutoff that ``auto`` chose there:

1. the held-out error of each side (held-out pixels' rows, held-out lights' columns) for several
   fold counts and fold splits;
2. the true eq 15 error of reduced captures of the same draw (S - S/10 pixels and lights), and of
   other draws at nearby counts: is the error curve steep there?
3. the spread of the per-light error over the unsampled lights of the full capture (heavy tail?);
4. with ``--lights N``: the N held-out lights that make most of the columns side's squared error
   (each held out alone, every sampled pixel kept), with their place on the light plane.

``--gamma`` and ``--cutoff`` replace auto's choice (to look at the draw as another estimator saw it).

    .venv/bin/python benchmarks/diagnose_estimate.py data/interreflection.npz --samples 50 --seed 0
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.core import holdout as H
from relume.core.kernel import inverse_kernel_map, kernel_map
from relume.core.linalg import Truncation, truncated_pinv
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.core.samples import sampled_rows
from relume.capture.sampling import take_samples, uniform_random_samples
from relume.io.datasets import load_dataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--samples", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gamma", type=float, help="γ to diagnose (default: auto's)")
    ap.add_argument("--cutoff", type=float, help="relative pseudoinverse cutoff (default: auto's)")
    ap.add_argument("--lights", type=int, default=0, help="list the N held-out lights with the most error")
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    rig, truth = MatrixRig(ds.T), ds.matrix()
    S, seed = args.samples, args.seed
    s = uniform_random_samples(rig, S, seed=seed)
    model = kernel_nystrom(s, seed=seed)
    gamma, cutoff = model.gamma, float(model.truncation.split(":")[1])
    print(f"S={S} seed={seed}: auto γ={gamma:.4g} cutoff={cutoff:g} estimate {model.info['estimated_error']:.3f} "
          f"true {model_relative_error(model, truth):.3f} "
          f"(ratio {model.info['estimated_error'] / model_relative_error(model, truth):.2f})")
    if args.gamma is not None or args.cutoff is not None:
        gamma = gamma if args.gamma is None else args.gamma
        cutoff = cutoff if args.cutoff is None else args.cutoff
        model = fit(s, gamma=gamma, truncation=Truncation("relative", cutoff))
        print(f"   diagnosing γ={gamma:.4g} cutoff={cutoff:g} instead: true {model_relative_error(model, truth):.3f}")

    scale = s.scale
    print("1. held-out error per side [rows, columns] and combined, by fold count and fold split:")
    for folds in (5, 10, 25, S):
        runs = []
        for split in range(3):
            score = H.holdout_scores(s, gamma, cutoffs=(cutoff,), folds=folds, seed=split, scale=scale)[0]
            runs.append("[" + ", ".join(f"{e:.3f}" for e in score.side_errors) + f"] {score.holdout_error:.3f}")
        print(f"   {folds:>3} folds: " + "; ".join(runs))

    truncation = Truncation("relative", cutoff)
    rng = np.random.default_rng(1)
    keep = S - S // 10
    reduced = []
    for _ in range(6):
        sub = take_samples(rig, np.sort(rng.choice(s.pixels, keep, replace=False)), np.sort(rng.choice(s.lights, keep, replace=False)))
        reduced.append(model_relative_error(fit(sub, gamma=gamma, truncation=truncation), truth))
    print(f"2. true eq 15 of {keep}-sample subsets of this draw: " + ", ".join(f"{e:.3f}" for e in reduced))
    for count in (keep, S, S + S // 10):
        errs = [model_relative_error(fit(uniform_random_samples(rig, count, seed=d), gamma=gamma, truncation=truncation), truth)
                for d in range(4)]
        print(f"   other draws at S={count}: " + ", ".join(f"{e:.3f}" for e in errs))

    M = model.matrix()
    free_lights = np.setdiff1d(np.arange(model.n), s.lights)
    free_rows = np.setdiff1d(np.arange(model.m), sampled_rows(s.pixels, model.n_channels))
    E = (M - truth)[free_rows][:, free_lights].astype(np.float64)
    Tt = truth[free_rows][:, free_lights].astype(np.float64)
    per_light = np.sqrt((E**2).sum(0) / np.maximum((Tt**2).sum(0), 1e-300))
    q = np.percentile(per_light, [10, 50, 90, 99])
    print("3. per-light error over the unsampled lights, percentiles 10/50/90/99: " + " / ".join(f"{v:.3f}" for v in q))
    if args.lights:
        hardest_held_out_lights(s, gamma, cutoff, scale, free_rows, args.lights)


def hardest_held_out_lights(s, gamma, cutoff, scale, free_rows, count) -> None:
    """Section 4: leave-one-light-out predictions of the sampled lights' columns at the unsampled pixels."""
    fA = kernel_map(s.columns[s.row_index], gamma, scale, dtype=np.float64)
    fC = kernel_map(s.columns[free_rows], gamma, scale, dtype=np.float64)
    errs, energy = [], []
    for i in range(len(s.lights)):
        keep = np.delete(np.arange(len(s.lights)), i)
        pinv, _ = truncated_pinv(fA[:, keep], Truncation("relative", cutoff))
        pred = inverse_kernel_map(fC[:, keep] @ (pinv @ fA[:, i]), gamma, scale)
        t = s.columns[free_rows][:, i].astype(np.float64)
        errs.append(float(np.sum((pred - t) ** 2)))
        energy.append(float(np.sum(t**2)))
    errs, energy = np.array(errs), np.array(energy)
    print(f"4. the {count} held-out lights with the most error (one at a time, all pixels kept; columns side "
          f"{np.sqrt(errs.sum() / energy.sum()):.3f}):")
    for i in np.argsort(errs)[::-1][:count]:
        place = np.unravel_index(s.lights[i], s.light_shape)
        print(f"   light {s.lights[i]} at {tuple(int(x) for x in place)}: {errs[i] / errs.sum():.1%} of the squared error, "
              f"its own error {np.sqrt(errs[i] / energy[i]):.3f}, {energy[i] / energy.sum():.1%} of the energy")
    print(f"   together {np.sort(errs)[::-1][:count].sum() / errs.sum():.1%} of the squared error")


if __name__ == "__main__":
    main()
