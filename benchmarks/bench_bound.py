"""The bound on reconstructed values (issue 13, item 3): the figures behind ``RECONSTRUCTION_MARGIN``.

    .venv/bin/python benchmarks/bench_bound.py ratio DATASET... [--samples 10,20,40,80] [--seeds 20]
    .venv/bin/python benchmarks/bench_bound.py cost [--repeat 7]
    .venv/bin/python benchmarks/bench_bound.py error DATASET... [--samples 20,40] [--seeds 3]
        [--truncation holdout:10,relative:1e-6] [--margins inf,2,4,8] [--gamma auto]

``ratio``: for uniformly random samples (:func:`relume.capture.sampling.uniform_random_samples`), the
largest entry of the whole matrix over ``t_max``, the largest measured entry of C and R: how far
above every sample the truth can lie, so how much room the bound must leave.

``cost``: CPU time of every block of a bench_relight-sized model (m = 256·192·3, n = 64·64, rank-k
form) on one thread, bounded against the same model with ``margin = inf`` (the clamp alone, as
before the bound), alternating, best of 7: the bound's price on the hot path.

``error``: eq 15 of the same reconstruction clamped at ``margin · t_max`` for each margin (``inf``:
unbounded), and the unsampled entries each bound clips, with the largest reconstructed value over
``t_max``. Each line is one JSON record on stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np


def ratios(path: str, counts: list[int], seeds: int) -> dict:
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.io.datasets import load_dataset

    ds = load_dataset(path)
    rig, T = MatrixRig(ds.T), ds.matrix()
    top = float(T.max())
    out = {}
    for S in counts:
        if S >= min(ds.image_shape[0] * ds.image_shape[1], T.shape[1]):
            continue
        r = []
        for seed in range(seeds):
            s = uniform_random_samples(rig, S, seed=seed)
            r.append(top / max(float(s.columns.max()), float(s.measured_rows().max())))
        out[str(S)] = {"max": max(r), "median": float(np.median(r))}
    return {"part": "ratio", "dataset": path, "seeds": seeds, "whole_max_over_t_max": out}


def errors(path: str, counts: list[int], seeds: int, truncations: list[str], margins: list[float], gamma="auto") -> list[dict]:
    from relume.core.linalg import Truncation
    from relume.core.method import kernel_nystrom
    from relume.core.metrics import model_relative_error
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.io.datasets import load_dataset

    ds = load_dataset(path)
    rig, T = MatrixRig(ds.T), ds.matrix()
    records = []
    for S in counts:
        for rule in truncations:
            for seed in range(seeds):
                s = uniform_random_samples(rig, S, seed=seed)
                model = kernel_nystrom(s, gamma=gamma, truncation=Truncation.parse(rule), seed=seed)
                rec = {"part": "error", "dataset": path, "samples": S, "truncation": rule, "seed": seed,
                       "gamma": model.gamma, "rank": model.rank}
                for margin in margins:
                    m = replace(model, margin=margin, info={})
                    err = model_relative_error(m, T)
                    rec[f"margin_{margin:g}"] = {"relative_error": err, "clipped_entries": m.clipped_entries}
                rec["max_over_t_max"] = float(replace(model, margin=float("inf")).matrix().max() / model.scale)
                records.append(rec)
                print(json.dumps(rec), flush=True)
    return records


def cost(repeat: int) -> dict:
    import time

    from threadpoolctl import threadpool_limits

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from bench_relight import make_model

    model = make_model((192, 256, 3), (64, 64), samples=150, gamma=0.4)
    free = replace(model, margin=float("inf"))
    bounds = [(a, min(a + 256, model.m)) for a in range(0, model.m, 256)]

    def run(m) -> float:
        t = time.process_time()
        for a, b in bounds:
            m.block(a, b)
        return time.process_time() - t

    with threadpool_limits(limits=1):
        run(model), run(free)
        tb, tf = [], []
        for _ in range(repeat):
            tb.append(run(model))
            tf.append(run(free))
    return {"part": "cost", "m": model.m, "n": model.n, "rank": model.rank, "blocks": len(bounds),
            "bounded_cpu_s": min(tb), "unbounded_cpu_s": min(tf), "ratio": min(tb) / min(tf),
            "clipped_entries": model.clipped_entries}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=["ratio", "error", "cost"])
    p.add_argument("datasets", nargs="*")
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--samples", default=None, help="Comma list of S.")
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--truncation", default="holdout:10,relative:1e-6")
    p.add_argument("--margins", default="inf,2,4,8")
    p.add_argument("--gamma", default="auto", help="auto, paper or a number (error).")
    args = p.parse_args()
    if args.part == "cost":
        print(json.dumps(cost(args.repeat)))
        return
    if args.part == "ratio":
        counts = [int(v) for v in (args.samples or "10,20,40,80").split(",")]
        for path in args.datasets:
            print(json.dumps(ratios(path, counts, args.seeds or 20)), flush=True)
        return
    counts = [int(v) for v in (args.samples or "20,40").split(",")]
    margins = [float(v) for v in args.margins.split(",")]
    for path in args.datasets:
        gamma = args.gamma if args.gamma in ("auto", "paper") else float(args.gamma)
        errors(path, counts, args.seeds or 3, args.truncation.split(","), margins, gamma)
    print("done", file=sys.stderr)


if __name__ == "__main__":
    main()
