"""``make demo``: the main job on the built-in ``shadow`` scene.

1. Ground truth: every column of ``shadow`` (fine occluders, the scene the paper found hardest) at
   a small size, rendered by the virtual rig and cached under ``data/`` (git-ignored), so a second
   run skips it. An interrupted first run resumes.
2. Simulated capture (section 5.1): S random pixels (rows) and S random lights (columns) taken from
   the ground truth, reconstructed by plain Nyström and by the kernel Nyström method
   (:func:`relume.evaluation.trials.evaluate_dataset`); the eq 15 error table goes to stdout.
3. Relighting: a model from S samples (:func:`relume.core.method.kernel_nystrom`) relights the scene
   under a light it never sampled and under a spread of lights; PNGs of ground truth,
   reconstruction and error (x4) side by side go to the output folder.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from .trials import evaluate_dataset
from ..core.method import kernel_nystrom
from ..capture.rigs import MatrixRig
from ..capture.sampling import uniform_random_samples
from ..io.datasets import load_dataset

#: The demo's ground truth: small enough for a few minutes on 2 cores, large enough to show shadows.
SCENE = "shadow"
SIZE = (48, 36)  # W x H pixels
LIGHTS = (16, 16)  # Lx x Ly
SPP = 32
SAMPLE_COUNTS = (16, 32, 48, 64)
TRIALS = 2
#: Samples of the model whose relit images are written.
RELIGHT_SAMPLES = 48
CACHE_DIR = Path("data")


def ground_truth_path() -> Path:
    W, H = SIZE
    Lx, Ly = LIGHTS
    return CACHE_DIR / f"demo-{SCENE}-{W}x{H}-{Lx}x{Ly}-spp{SPP}.npz"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def make_ground_truth() -> Path:
    """Render (or reuse) the demo's ground truth; return its path."""
    from ..scenes.ground_truth import RenderJob, progress_bar, render_ground_truth

    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    path = ground_truth_path()
    job = RenderJob(SCENE, SIZE, LIGHTS, SPP, seed=0)
    t0 = time.perf_counter()
    update, stop = progress_bar(f"ground truth {SCENE}")
    try:
        report = render_ground_truth(path, job, progress=update)
    finally:
        stop()
    if report.cached:
        _log(f"ground truth: {path} (cached)")
    else:
        _log(f"ground truth: {path}, {report.rendered} columns rendered in {time.perf_counter() - t0:.1f} s")
    return path


def relit_examples(ds, samples: int, seed: int = 0) -> dict:
    """Ground truth and reconstruction under an unsampled light and under a spread of lights."""
    rig = MatrixRig(ds.T)
    s = uniform_random_samples(rig, samples, seed=seed)
    model = kernel_nystrom(s, seed=seed)
    n = ds.n_lights
    unsampled = np.setdiff1d(np.arange(n), s.lights)
    T = ds.matrix()
    # a light near the grid's centre that was not sampled; and every 7th light at once (soft light)
    centre = (LIGHTS[1] // 2) * LIGHTS[0] + LIGHTS[0] // 2
    single = int(unsampled[np.argmin(np.abs(unsampled - centre))])
    L = np.zeros((n, 2), np.float32)
    L[single, 0] = 1.0
    L[::7, 1] = 1.0
    truth = T @ L
    estimate = model.relight_flat(L)
    shape = ds.image_shape
    return {"single": single, "gamma": model.gamma,
            "truth": [truth[:, k].reshape(shape) for k in range(2)],
            "estimate": [estimate[:, k].reshape(shape) for k in range(2)]}


def run_demo(out: str) -> None:
    """Ground truth, error table on stdout, relit PNGs in ``out``."""
    from ..scenes.preview import side_by_side, write_png
    from ..scenes.renderer import SceneRenderer

    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    ds = load_dataset(make_ground_truth())
    H, W, C = ds.image_shape
    _log(f"dataset: {SCENE}, T {tuple(ds.T.shape)} (H, W, C, Ly, Lx), {SPP} spp, frozen noise")
    print(f"{SCENE}: {W}x{H} px, {LIGHTS[0]}x{LIGHTS[1]} lights; eq 15 relative error, mean of {TRIALS} trials")
    print(f"{'samples':>8} {'nystrom':>9} {'kernel':>9} {'gamma':>7} {'estimate':>9}")
    for S in SAMPLE_COUNTS:
        n = evaluate_dataset(ds, S, method="nystrom", trials=TRIALS)
        k = evaluate_dataset(ds, S, method="kernel-nystrom", trials=TRIALS)
        g = np.mean([t["gamma"] for t in k["trials"]])
        est = np.mean([t["estimated_error"] for t in k["trials"]])
        print(f"{S:>8} {n['mean_relative_error']:>9.4f} {k['mean_relative_error']:>9.4f} {g:>7.3f} {est:>9.4f}", flush=True)

    r = relit_examples(ds, RELIGHT_SAMPLES)
    for k, name in enumerate(("relit_single_light", "relit_spread_lights")):
        truth, est = r["truth"][k], np.maximum(r["estimate"][k], 0)
        white = float(np.percentile(truth, 99.5)) or 1.0
        err = np.abs(est - truth) * 4
        path = outdir / f"{name}.png"
        write_png(path, side_by_side([truth, est, err], whites=[white] * 3), scale=4)
        rel = float(np.linalg.norm(est - truth) / np.linalg.norm(truth))
        print(f"{name}: ground truth | kernel Nyström from {RELIGHT_SAMPLES} rows+columns | error x4 -> {path} "
              f"(relative error {rel:.4f})")
    preview = SceneRenderer(SCENE, size=SIZE, lights=LIGHTS, spp=SPP).preview()
    write_png(outdir / "scene.png", side_by_side(list(preview)), scale=4)
    print(f"scene: all lights | centre light -> {outdir / 'scene.png'}")
