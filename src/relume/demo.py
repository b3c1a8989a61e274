"""``make demo``: the main job on a built-in scene.

Until the virtual rig lands this runs on a synthetic transport matrix: a power-law transformed
low-rank matrix with sharp shadows (:func:`relume.synthetic.synthetic_transport`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .evaluate import evaluate_dataset
from .store import Dataset
from .synthetic import synthetic_transport


def run_demo(out: str) -> None:
    """Simulate captures at several sample counts, print the error table on stdout."""
    Path(out).mkdir(parents=True, exist_ok=True)
    T = synthetic_transport(image_shape=(48, 64, 3), light_shape=(16, 16), rank=12, gamma0=0.4, shadows=6, seed=3)
    ds = Dataset(T=T, description="synthetic: x^(1/0.4) of a rank-12 matrix with 6 sharp shadows", path="synthetic")
    print(f"dataset: {ds.description}, T {T.shape}", file=sys.stderr)
    print(f"{'samples':>8} {'nystrom':>9} {'kernel':>9} {'gamma':>7} {'estimate':>9}")
    for S in (20, 40, 60, 80):
        n = evaluate_dataset(ds, S, method="nystrom", trials=2)
        k = evaluate_dataset(ds, S, method="kernel-nystrom", trials=2)
        g = np.mean([t["gamma"] for t in k["trials"]])
        est = np.mean([t["estimated_error"] for t in k["trials"]])
        print(f"{S:>8} {n['mean_relative_error']:>9.4f} {k['mean_relative_error']:>9.4f} {g:>7.3f} {est:>9.4f}", flush=True)
