"""Would a bootstrap over the held-out pixels and lights give an honest interval around the estimate? (issue 7)

For each dataset, count and seed: kernel Nyström (``--gamma auto``) and plain Nyström on uniform
random samples; at the γ and cutoff each chose, the held-out scoring is repeated with each unit's
sums recorded (``holdout_scores(..., units=True)``), the held-out error is bootstrapped over the
units (sides independently), and the quantiles are scaled by ``estimated_error / holdout_error``.
Prints how often the interval holds the true eq 15 error and its median width (high / low). An
experiment, not a feature: the answer was no (the intervals are too narrow, docs/validation.md).

    .venv/bin/python benchmarks/bench_estimate_interval.py data/interreflection.npz ... [--counts 50,75,100,125,150] [--seeds 0,1]
"""

from __future__ import annotations

import argparse

import numpy as np

from relume.core import holdout as H
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.capture.rigs import MatrixRig
from relume.core.samples import Samples
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset

#: The interval's nominal coverage: the 5th to the 95th percentile of the bootstrap.
ESTIMATE_INTERVAL_LEVEL = 0.9

#: Bootstrap resamples of the held-out units.
ESTIMATE_INTERVAL_DRAWS = 2000


def bootstrap_interval(units, *, level: float = ESTIMATE_INTERVAL_LEVEL, draws: int = ESTIMATE_INTERVAL_DRAWS,
                       seed: int = 0) -> tuple[float, float]:
    """A percentile bootstrap interval of the held-out error over its held-out units.

    Parameters
    ----------
    units : tuple of ndarray of shape (u, 2)
        Per side, each held-out unit's (squared error, squared truth) (:attr:`relume.core.holdout.HoldoutScore.units`).
        A unit held out in several folds appears once per fold.

    Returns
    -------
    (low, high) : float
        The ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of :attr:`relume.core.holdout.HoldoutScore.holdout_error`
        (root mean square of the sides' relative errors) when each side's units are drawn again
        with replacement, the sides independently.

    Notes
    -----
    The spread it measures is one part of the estimate's: which S pixels and S lights were sampled,
    when per-pixel and per-light errors are heavy-tailed. It misses the fold split's (which pixel
    fold is paired with which light fold) and any bias.
    """
    rng = np.random.default_rng(seed)
    sides = [np.asarray(u, dtype=np.float64) for u in units if len(u) and np.sum(u[:, 1]) > 0]
    if not sides:
        return 0.0, 0.0
    squares = np.zeros(draws)
    for u in sides:
        pick = rng.integers(0, len(u), size=(draws, len(u)))
        e, t = u[pick, 0].sum(1), u[pick, 1].sum(1)
        squares += np.divide(e, t, out=np.full(draws, np.inf), where=t > 0)
    errors = np.sqrt(squares / len(sides))
    low, high = np.quantile(errors, [(1 - level) / 2, (1 + level) / 2])
    return float(low), float(high)


def estimate_interval(samples: Samples, gamma: float, cutoff: float, estimate: float, *, folds: int = H.HOLDOUT_FOLDS,
                      seed: int = 0, level: float = ESTIMATE_INTERVAL_LEVEL) -> tuple[float, float]:
    """An interval around a held-out ``estimate`` of eq 15, from the spread of its held-out units.

    Scores ``(gamma, cutoff)`` once more with the same folds and seed as the estimate, bootstraps the
    held-out error over its units (:func:`bootstrap_interval`) and scales the quantiles by
    ``estimate / holdout_error``, so the interval carries the estimate's extrapolation and blow-up
    term.

    Returns
    -------
    (low, high) : float
    """
    scale = samples.scale
    score = H.holdout_scores(samples, gamma, cutoffs=(cutoff,), folds=folds, seed=seed, scale=scale, units=True)[0]
    base = score.holdout_error
    low, high = bootstrap_interval(score.units, level=level, seed=seed)
    if not (np.isfinite(base) and base > 0 and np.isfinite(estimate)):
        return float(estimate), float(estimate)
    return float(estimate * low / base), float(estimate * high / base)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--counts", default="50,75,100,125,150")
    ap.add_argument("--seeds", default="0,1")
    args = ap.parse_args()
    for path in args.datasets:
        ds = load_dataset(path)
        rig, truth = MatrixRig(ds.T), ds.matrix()
        held, widths = [], []
        for S in (int(x) for x in args.counts.split(",")):
            for seed in (int(x) for x in args.seeds.split(",")):
                s = uniform_random_samples(rig, S, seed=seed)
                for gamma in ("auto", 1.0):
                    model = kernel_nystrom(s, gamma=gamma, seed=seed)
                    cutoff = float(model.truncation.split(":")[1])
                    low, high = estimate_interval(s, model.gamma, cutoff, model.info["estimated_error"], seed=seed)
                    true = model_relative_error(model, truth)
                    held.append(low <= true <= high)
                    widths.append(high / low)
        print(f"{path}: the {100 * ESTIMATE_INTERVAL_LEVEL:.0f} % interval holds the true error in "
              f"{100 * np.mean(held):.0f} % of {len(held)} trials (auto and Nyström); median high / low "
              f"{np.median(widths):.2f}", flush=True)


if __name__ == "__main__":
    main()
