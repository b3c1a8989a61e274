"""The held-out estimator's two requirements: ``--gamma auto`` against plain Nyström, and the estimate against the truth.

For each sample count: mean eq 15 error of ``kernel-nystrom --gamma auto`` against plain
``nystrom`` (requirement: ratio <= 1.02), and each trial's held-out ``estimated_error`` over its true
``relative_error`` (requirement: within [2/3, 1.5]); also the paper's estimator for comparison and
the time auto takes. Prints one line per count and, last, the worst ratio and the share of trials
whose estimate is inside [2/3, 1.5].

    python benchmarks/bench_estimators.py DATASET|synthetic [--sweep 50:150:10] [--trials 3] [--seed 0] [--paper]

    python benchmarks/bench_estimators.py DATASET --diagnose S:SEED:GAMMA

``--diagnose`` prints, for one sample set and γ, every cutoff's held-out error, true eq 15 error,
blow-up bound and largest reconstructed value over the largest sample.

``synthetic`` is ``relume.evaluation.synthetic.synthetic_transport`` at 36x48 px, 16x16 lights, rank 12, six
shadows and 2 % noise (seed 3).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from relume.evaluation.trials import evaluate_sweep, parse_sweep
from relume.io.datasets import Dataset, load_dataset
from relume.evaluation.synthetic import synthetic_transport

ESTIMATE_BOUNDS = (2.0 / 3.0, 1.5)
AUTO_OVER_NYSTROM = 1.02


def synthetic_dataset() -> Dataset:
    T = synthetic_transport(image_shape=(36, 48, 3), light_shape=(16, 16), rank=12, shadows=6, noise=0.02, seed=3)
    return Dataset(T=T, path="synthetic")


def diagnose(ds, spec: str) -> None:
    from relume.core.blow_up import blow_up_error
    from relume.core.holdout_scoring import HOLDOUT_FOLDS, best_score, holdout_scores
    from relume.core.linalg import Truncation
    from relume.core.metrics import model_relative_error
    from relume.core.method import fit
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples

    S, seed, gamma = spec.split(":")
    S, seed, gamma = int(S), int(seed), float(gamma)
    truth = ds.matrix()
    s = uniform_random_samples(MatrixRig(ds.T), S, seed=seed)
    scale = s.scale
    scores = holdout_scores(s, gamma, folds=HOLDOUT_FOLDS, seed=seed, scale=scale)
    chosen = best_score(scores)
    least = min(scores, key=lambda x: x.holdout_error)
    print(f"S={S} seed={seed} gamma={gamma}: truth max / largest sample {float(np.max(truth)) / scale:.3f}")
    print(f"{'cutoff':>8} {'held-out':>9} {'true':>8} {'blow-up':>8} {'max/sample':>10}")
    for x in scores:
        model = fit(s, gamma=gamma, truncation=Truncation("relative", x.cutoff))
        mark = (" <- rule" if x is chosen else "") + (" <- least" if x is least else "")
        print(f"{x.cutoff:>8g} {x.holdout_error:>9.4f} {model_relative_error(model, truth):>8.4f} "
              f"{blow_up_error(s, gamma, x.cutoff, scale):>8.4f} {float(model.matrix().max()) / scale:>10.2f}{mark}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--sweep", default="50:150:10")
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0, help="The first trial's seed (trials use seed, seed + 1, ...).")
    ap.add_argument("--paper", action="store_true", help="Also run --gamma paper.")
    ap.add_argument("--symmetric", action="store_true", help="A symmetric dataset (marble): columns only.")
    ap.add_argument("--json", dest="json_out", help="Write the raw results here.")
    ap.add_argument("--diagnose", metavar="S:SEED:GAMMA", help="Per-cutoff held-out, true and blow-up errors.")
    args = ap.parse_args()
    ds = synthetic_dataset() if args.dataset == "synthetic" else load_dataset(args.dataset)
    if args.diagnose:
        diagnose(ds, args.diagnose)
        return
    counts = parse_sweep(args.sweep)
    auto = evaluate_sweep(ds, counts, methods=["kernel-nystrom", "nystrom"], trials=args.trials, seed=args.seed,
                          symmetric=args.symmetric)["results"]
    paper = (evaluate_sweep(ds, counts, methods=["kernel-nystrom"], gamma="paper", trials=args.trials, seed=args.seed,
                            symmetric=args.symmetric)["results"]
             if args.paper else [])
    by = {(r["method"], r["samples"]): r for r in auto}
    print(f"{args.dataset}: {args.trials} trials per count, seeds {args.seed}-{args.seed + args.trials - 1}")
    print(f"{'S':>4} {'nystrom':>8} {'auto':>8} {'auto/N':>7} {'paper':>8} {'est/true auto':>16} {'est/true N':>16} {'gamma':>6} {'auto s':>7}")
    worst_ratio, ratios_all = 0.0, []
    for S in counts:
        a, n = by["kernel-nystrom", S], by["nystrom", S]
        ra = [t["estimated_error"] / t["relative_error"] for t in a["trials"]]
        rn = [t["estimated_error"] / t["relative_error"] for t in n["trials"]]
        ratios_all += ra + rn
        q = a["mean_relative_error"] / n["mean_relative_error"]
        worst_ratio = max(worst_ratio, q)
        p = next((r["mean_relative_error"] for r in paper if r["samples"] == S), float("nan"))
        print(f"{S:>4} {n['mean_relative_error']:>8.4f} {a['mean_relative_error']:>8.4f} {q:>7.3f} {p:>8.4f} "
              f"{min(ra):>7.3f}-{max(ra):<7.3f} {min(rn):>7.3f}-{max(rn):<7.3f} "
              f"{np.median([t['gamma'] for t in a['trials']]):>6.3f} {np.mean([t['seconds'] for t in a['trials']]):>7.2f}")
    inside = np.mean([(ESTIMATE_BOUNDS[0] <= x <= ESTIMATE_BOUNDS[1]) for x in ratios_all])
    print(f"worst auto/nystrom {worst_ratio:.3f} (requirement <= {AUTO_OVER_NYSTROM}); "
          f"estimate/true in [{min(ratios_all):.3f}, {max(ratios_all):.3f}], {100 * inside:.0f} % of trials inside [2/3, 1.5]")
    if args.json_out:
        with open(args.json_out, "w") as fh:
            json.dump({"auto": auto, "paper": paper}, fh)


if __name__ == "__main__":
    main()
