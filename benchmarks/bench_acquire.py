"""Where the paper's stopping rule stops, and what the error is there and beyond; k-means speed.

Usage::

    .venv/bin/python benchmarks/bench_acquire.py [DATASET ...] [--max-samples 150] [--kmeans]

For each dataset (default: two synthetic ones), the loop of
Figure 3 runs with the paper's rule (batches of 10 + 10, ε = 0.05) and is then continued to
``--max-samples`` with the rule switched off, and at every iteration the model is fitted with the
paper's γ (eq 12-14) and with the held-out γ ("auto") at the stopping point; eq 15 is measured
against the full matrix. Prints one JSON object per dataset on stdout and a table on stderr.

``--capture DATASET...`` runs a capture session on a simulated physical rig over each dataset
(:mod:`relume.capture.rigs.simulator`) and compares its eq 15 error with acquiring the dataset directly
with the same counts.

``--kmeans`` (alone: only this) times the pixel selection on a million pixels (10 and 150 sampled lights, 3 channels),
against a reference in the same process: one float32 product of the pixel features with 150
centres (the assignment step k-means repeats).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from relume.capture.paper_loop import acquire
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.capture.rigs import MatrixRig
from relume.capture.rigs.registry import open_rig
from relume.io.datasets import load_dataset
from relume.evaluation.synthetic import synthetic_transport

def datasets(paths):
    if not paths:
        yield "synthetic(rank 8, gamma0 0.25)", synthetic_transport(seed=0), False
        yield "synthetic(rank 8, 4 shadows)", synthetic_transport(shadows=4, seed=1), False
    for p in paths:
        yield p, np.asarray(load_dataset(p).T), open_rig(f"dataset:{p}").symmetric


def study(name, T, symmetric, *, max_samples, seed=0):
    rig = MatrixRig(T)
    truth = T.reshape(-1, rig.n_lights)
    t0 = time.perf_counter()
    stop = acquire(rig, seed=seed, gamma="paper", symmetric=symmetric)
    stop_seconds = time.perf_counter() - t0
    auto = kernel_nystrom(stop.samples, gamma="auto", seed=seed)
    longer = acquire(rig, seed=seed, eps=1e-9, max_samples=max_samples, symmetric=symmetric, fit_model=False)
    curve = []
    for it in longer.history:
        s = subset(longer.samples, it.rows, it.cols)
        model = kernel_nystrom(s, gamma="paper", seed=seed)
        curve.append({"rows": it.rows, "cols": it.cols, "ratio": it.ratio, "rank_fA": it.rank_fA,
                      "relative_error_paper_gamma": model_relative_error(model, truth)})
    return {
        "dataset": name, "shape": list(T.shape), "symmetric": symmetric,
        "stopped": stop.stopped, "rows": stop.rows, "cols": stop.cols, "images": stop.images,
        "iterations": len(stop.history), "ratio": stop.history[-1].ratio, "stop_gamma": stop.history[-1].gamma,
        "relative_error_paper_gamma": model_relative_error(stop.model, truth),
        "relative_error_auto_gamma": model_relative_error(auto, truth), "auto_gamma": auto.gamma,
        "loop_seconds": stop_seconds, "curve": curve,
    }


def subset(samples, r, c):
    """The first r pixels and c lights of a loop's samples (the loop appends batch after batch)."""
    from relume.core.samples import Samples

    C = samples.n_channels
    if samples.symmetric:
        return Samples(samples.columns[:, :c], None, samples.lights[:c].copy(), samples.lights[:c],
                       samples.image_shape, samples.light_shape, True)
    return Samples(samples.columns[:, :c], samples.rows[: r * C], samples.pixels[:r], samples.lights[:c],
                   samples.image_shape, samples.light_shape, False)


def bench_kmeans():
    from relume.capture.sampling import kmeans_pixels

    rng = np.random.default_rng(0)
    out = []
    for lights, taken in ((10, 0), (150, 140)):
        X = rng.random((1_000_000, 3 * lights), dtype=np.float32)
        centres = rng.random((150, 3 * lights), dtype=np.float32)
        t0 = time.perf_counter()
        _ = X @ centres.T
        ref = time.perf_counter() - t0
        t0 = time.perf_counter()
        got = kmeans_pixels(X, 10, taken=np.arange(taken), seed=0)
        sec = time.perf_counter() - t0
        assert np.unique(got).size == 10
        out.append({"pixels": 1_000_000, "features": 3 * lights, "clusters": taken + 10, "seconds": sec,
                    "reference_matmul_seconds": ref, "ratio": sec / ref})
    return out


def simulated_capture(path, *, seed=0):
    """A capture session on a simulated physical rig over a dataset, against acquiring the dataset."""
    import tempfile

    from relume.core.metrics import model_relative_error
    from relume.io.models import load_model
    from relume.capture.rigs.calibration import save_calibration
    from relume.capture.rigs.session import init_session
    from relume.capture.rigs.session_steps import finish, ingest, plan
    from relume.capture.rigs.simulator import SimulatedCapture

    T = np.asarray(load_dataset(path).T)
    H, W, C, Ly, Lx = T.shape
    sim = SimulatedCapture(T, seed=seed)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        save_calibration(tmp / "cal.npz", sim.calibration())
        session = init_session(tmp / "s", image=(W, H), lights=(Lx, Ly), calibration=str(tmp / "cal.npz"), seed=seed)
        while True:
            step, folder = plan(session)
            if folder is None:
                break
            sim.capture(folder)
            ingest(session, folder)
        rec = finish(session, tmp / "m.zarr", gamma="paper")
        truth = T.reshape(-1, Lx * Ly)
        s = session.samples()
        col_err = np.median(np.abs(s.columns / np.maximum(truth[:, s.lights], 1e-30) - 1)[truth[:, s.lights] > 0.05 * truth.max()])
        row_err = np.median(np.abs(s.rows / np.maximum(truth[s.row_index], 1e-30) - 1)[truth[s.row_index] > 0.05 * truth.max()])
        error = model_relative_error(load_model(tmp / "m.zarr"), truth)
    direct = acquire(MatrixRig(T), gamma="paper", seed=seed, max_samples=rec["cols"], eps=1e-9)
    return {"dataset": str(path), "stopped": rec["stopped"], "rows": rec["rows"], "cols": rec["cols"],
            "relative_error_session": error, "relative_error_dataset": model_relative_error(direct.model, truth),
            "median_column_deviation": float(col_err), "median_row_deviation": float(row_err)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="*")
    ap.add_argument("--max-samples", type=int, default=150)
    ap.add_argument("--kmeans", action="store_true")
    ap.add_argument("--capture", action="store_true", help="a simulated physical capture session per dataset instead")
    args = ap.parse_args(argv)
    if args.capture:
        for path in args.datasets:
            rec = simulated_capture(path)
            print(json.dumps(rec), flush=True)
            print(f"simulated capture of {path}: stopped ({rec['stopped']}) at r={rec['rows']} c={rec['cols']}; eq 15 "
                  f"{rec['relative_error_session']:.4f} vs {rec['relative_error_dataset']:.4f} acquiring the dataset; "
                  f"median deviation columns {rec['median_column_deviation']:.4f} rows {rec['median_row_deviation']:.4f}",
                  file=sys.stderr, flush=True)
        return
    studies = [] if (args.kmeans and not args.datasets) else datasets(args.datasets)
    for name, T, symmetric in studies:
        rec = study(name, T, symmetric, max_samples=args.max_samples)
        print(json.dumps(rec), flush=True)
        print(f"{name}: stops ({rec['stopped']}) at r={rec['rows']} c={rec['cols']} images={rec['images']} "
              f"e_r/min={rec['ratio']:.4f} error(paper gamma {rec['stop_gamma']:.3g})={rec['relative_error_paper_gamma']:.4f} "
              f"error(auto gamma {rec['auto_gamma']:.3g})={rec['relative_error_auto_gamma']:.4f}; "
              f"curve: " + ", ".join(f"{p['cols']}:{p['relative_error_paper_gamma']:.3f}" for p in rec["curve"]),
              file=sys.stderr, flush=True)
    if args.kmeans:
        for rec in bench_kmeans():
            print(json.dumps({"kmeans": rec}), flush=True)
            print(f"k-means pixel selection: {rec['pixels']} pixels x {rec['features']} features, {rec['clusters']} clusters: "
                  f"{rec['seconds']:.2f} s ({rec['ratio']:.1f}x one {rec['pixels']}x{rec['features']}x150 float32 product)",
                  file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
