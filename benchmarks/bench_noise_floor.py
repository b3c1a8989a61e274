"""The noise floor of a rendered truth: eq 15 that even a perfect reconstruction scores against it.

Usage::

    python benchmarks/bench_noise_floor.py DATASET|PARTIAL_TRUTH [...] [--lights 32] [--seed-offset 1] [--json OUT]

A rendered dataset ``T`` is the light transport plus the Monte Carlo noise of its spp. For ``K``
of its lights (drawn uniformly, :func:`relume.scenes.ground_truth.draw_test_set` with seed 0) the
columns are rendered again with the same scene, size, lights and spp but another sampler seed
(the dataset's seed plus ``--seed-offset``), giving ``T2``. The two noises are independent with
the same variance, so ``||T - T2|| / (sqrt(2) ||T||)`` over those columns is the relative size of
one render's noise: the eq 15 (Wang et al. 2009) a reconstruction of the noise-free transport
would score against ``T``, which no method can beat on unsampled entries by more than the noise
it happens to share with ``T`` (one sampler seed for every column makes the noise of nearby
lights alike). Prints the floor with a bootstrap 95 % interval over the K lights (2000 resamples)
and the render time. Datasets without a render description (not rendered by ``relume scene
render``) are skipped with a note. A partial truth (``relume scene render --test-lights K``) is
rendered again at its own first ``--lights`` test lights.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from relume.io.datasets import PartialTruth, load_truth
from relume.scenes.ground_truth import RenderJob, draw_test_set

#: Bootstrap resamples of the K lights for the interval.
RESAMPLES = 2000


def render_key(dataset) -> dict | None:
    """The ``relume scene render`` job stored in the dataset's description (a partial truth's is
    the renderer's own description), or None."""
    try:
        d = json.loads(dataset.description)
        d = dict(d.get("render", d))
    except (ValueError, TypeError, AttributeError):
        return None
    d.setdefault("lights", list(dataset.light_shape)[::-1])  # a partial truth's: LX x LY
    return d if {"scene", "size", "spp", "seed"} <= d.keys() else None


def noise_floor(T1: np.ndarray, T2: np.ndarray, *, seed: int = 0) -> tuple[float, float, float]:
    """``||T1 - T2|| / (sqrt(2) ||T1||)`` over columns ``(m, K)``, with a bootstrap 95 % interval over the columns."""
    e = np.sum((T1 - T2) ** 2, axis=0)
    t = np.sum(T1**2, axis=0)
    floor = float(np.sqrt(e.sum() / (2 * t.sum())))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, e.size, size=(RESAMPLES, e.size))
    boot = np.sqrt(e[idx].sum(1) / (2 * np.maximum(t[idx].sum(1), 1e-300)))
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return floor, float(lo), float(hi)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--lights", type=int, default=32, help="K columns rendered again (default 32).")
    ap.add_argument("--seed-offset", type=int, default=1, help="The second render's seed is the dataset's plus this.")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs (timings indicative only)")
    out = {}
    for path in a.datasets:
        ds = load_truth(path)
        key = render_key(ds)
        if key is None:
            print(f"{path}: no render description (not made by relume scene render): skipped")
            continue
        from relume.scenes.library import get_scene, scene_version

        def job_with(seed):
            return RenderJob(key["scene"], tuple(key["size"]), tuple(key["lights"]), int(key["spp"]), int(seed),
                             bool(key.get("independent_noise", False)))

        def render(job, lights):
            r = job.renderer()
            return np.stack([np.asarray(r.column(int(j)), dtype=np.float64).reshape(-1) for j in lights], axis=1)

        H, W, C = ds.image_shape
        if isinstance(ds, PartialTruth):  # its test lights, the first K of them
            lights = ds.lights[: a.lights]
            T1 = np.asarray(ds.columns[..., : lights.size], dtype=np.float64).reshape(-1, lights.size)
        else:
            lights, _ = draw_test_set(ds.n_lights, H * W, min(a.lights, ds.n_lights), 0, seed=0)
            T1 = np.asarray(ds.matrix()[:, lights], dtype=np.float64)
        if key.get("scene_version") != scene_version(get_scene(key["scene"])):
            # The scene's source changed since this render: go on only if its own seed reproduces the columns.
            again = render(job_with(key["seed"]), lights[:4])
            diff = float(np.max(np.abs(again - T1[:, :4])) / max(float(np.max(np.abs(T1[:, :4]))), 1e-30))
            if diff > 1e-4:
                print(f"{path}: rendered from an older version of scene {key['scene']!r} that the current one does not "
                      f"reproduce (max relative difference {diff:.2g} at seed {key['seed']}): skipped (render it again)")
                continue
            print(f"{path}: older scene version, reproduced at seed {key['seed']} (max relative difference {diff:.1g})")
        job = job_with(int(key["seed"]) + a.seed_offset)
        t0 = time.perf_counter()
        T2 = render(job, lights)
        seconds = time.perf_counter() - t0
        floor, lo, hi = noise_floor(T1, T2)
        out[path] = {"scene": key["scene"], "spp": key["spp"], "seed": key["seed"], "second_seed": job.seed,
                     "lights": lights.tolist(), "noise_floor": floor, "interval": [lo, hi], "render_seconds": seconds}
        print(f"{path}: {key['scene']} {key['size'][0]}x{key['size'][1]} px, lights {tuple(ds.light_shape)}, "
              f"{key['spp']} spp, seeds {key['seed']} and {job.seed}: noise floor {floor:.3f} "
              f"(95 % {lo:.3f}-{hi:.3f}) over {lights.size} columns ({seconds:.0f} s to render them)")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
