"""Do the held-out estimate's cell weights help, and does the way the two sides are combined? (issue 7)

For each dataset, count and seed: kernel Nyström (``--gamma auto``) and plain Nyström on uniform
random samples, fitted with the library's estimator. At the γ and cutoff each chose, the two held-out
sides (10 and 5 folds) are scored again with cell weights flattened to λ = 0 (unweighted), 1/2 (the
default, :data:`relume.core.holdout.CELL_WEIGHT_POWER`) and 1, and combined as the library does (root mean
square), by their mean, geometric mean, or one side alone; each is extrapolated and combined with the
blow-up term like ``estimated_error``. Prints, per variant, the range of estimate / true error, the
share of trials inside [2/3, 1.5] and the standard deviation of the log ratio.

    .venv/bin/python benchmarks/bench_cell_weights.py data/interreflection.npz [data/general.npz ...] \\
        [--counts 50,70,90,110,130,150] [--seeds 0,1,2]
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.core import holdout as H
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset

POWERS = (0.0, 0.5, 1.0)
COMBINATIONS = {
    "rms": lambda s: float(np.sqrt(np.mean(np.square(s)))),
    "mean": lambda s: float(np.mean(s)),
    "geometric": lambda s: float(np.exp(np.mean(np.log(s)))),
    "rows only": lambda s: s[0],
    "columns only": lambda s: s[-1],
}


def side_errors(samples, gamma, cutoff, folds, seed, scale, power):
    """The two sides' held-out errors with cell weights flattened to ``power``."""
    original = H.cell_weights
    H.cell_weights = lambda *a, **k: original(*a, **{**k, "power": power})
    try:
        return H.holdout_scores(samples, gamma, cutoffs=(cutoff,), folds=folds, seed=seed, scale=scale)[0].side_errors
    finally:
        H.cell_weights = original


def trial_ratios(samples, model, truth, seed) -> dict:
    """estimate / true for every (power, combination)."""
    gamma, cutoff = model.gamma, float(model.truncation.split(":")[1])
    scale = samples.scale
    true = model_relative_error(model, truth)
    blow = H.blow_up_error(samples, gamma, cutoff, scale)
    near, far = H.fraction_kept(samples, H.HOLDOUT_FOLDS), H.fraction_kept(samples, H.EXTRAPOLATION_FOLDS)
    out = {}
    for power in POWERS:
        s10 = side_errors(samples, gamma, cutoff, H.HOLDOUT_FOLDS, seed, scale, power)
        s5 = side_errors(samples, gamma, cutoff, H.EXTRAPOLATION_FOLDS, seed, scale, power)
        for name, combine in COMBINATIONS.items():
            a = H.HoldoutScore(cutoff, (combine(s10) ** 2,), (1.0,), 1)
            b = H.HoldoutScore(cutoff, (combine(s5) ** 2,), (1.0,), 1)
            out[power, name] = H._combined(H.extrapolated_error(a, b, near, far), blow) / true
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--counts", default="50,70,90,110,130,150")
    ap.add_argument("--seeds", default="0,1,2")
    args = ap.parse_args()
    counts = [int(x) for x in args.counts.split(",")]
    seeds = [int(x) for x in args.seeds.split(",")]
    for path in args.datasets:
        ds = load_dataset(path)
        rig, truth = MatrixRig(ds.T), ds.matrix()
        ratios: dict = {}
        for S in counts:
            for seed in seeds:
                s = uniform_random_samples(rig, S, seed=seed)
                for gamma in ("auto", 1.0):
                    for key, value in trial_ratios(s, kernel_nystrom(s, gamma=gamma, seed=seed), truth, seed).items():
                        ratios.setdefault(key, []).append(value)
            print(f"{path}: S = {S} done", flush=True)
        trials = len(next(iter(ratios.values())))
        print(f"{path}: {trials} trials (counts {args.counts}, seeds {args.seeds}, auto and Nyström)")
        print(f"{'λ':>4} {'combination':>13} {'estimate / true':>16} {'inside':>7} {'log sd':>7}")
        for (power, name), values in ratios.items():
            q = np.array(values)
            inside = np.mean((q >= 2 / 3) & (q <= 1.5))
            print(f"{power:>4} {name:>13} {q.min():>7.3f}-{q.max():<8.3f} {100 * inside:>6.1f}% {np.std(np.log(q)):>7.3f}")


if __name__ == "__main__":
    main()
