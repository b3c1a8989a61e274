"""Does denoising the captured columns help at equal images against a clean truth? (not kept)

Usage::

    python benchmarks/bench_clean_denoise.py [--scenes shadow,interreflection] [--spp 64]
        [--independent-noise] [--budget 300] [--seed 0]

Runs on the captures ``bench_clean_truth.py`` rendered and kept (run it first, with the same
``--spp`` and noise), against the same 4096-spp partial truths. At one budget and trial seed it
scores interpolation of ``B`` columns, kernel Nyström and ``smooth-nystrom`` of ``B/2 + B/2``, each
as captured and with its columns replaced by a truncated SVD of them: the singular values kept are
those above the Gavish-Donoho threshold for unknown noise (``ω(β) · median σ``, Gavish and Donoho
2014, "The optimal hard threshold for singular values is 4/√3"), and half of it. With noise
independent from image to image, a low-rank projection removes the part of each column's noise
that the others do not share; if the methods' errors were mostly that noise, this would lower them.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_truth import add_trial_arguments, open_clean_rig, trial_samples  # noqa: E402

from relume.core.interpolation import interpolation_model  # noqa: E402
from relume.core.method import kernel_nystrom  # noqa: E402
from relume.core.metrics import model_partial_error  # noqa: E402
from relume.core.smooth_nystrom import smooth_nystrom  # noqa: E402
from relume.evaluation.trials import budget_lights  # noqa: E402


def gavish_donoho_omega(beta: float) -> float:
    """ω(β) of the optimal hard threshold for an ``m x n`` matrix with unknown noise, ``β = min/max`` (their eq 5)."""
    return 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43


def denoised(M: np.ndarray, factor: float = 1.0) -> tuple[np.ndarray, int]:
    """``M`` ``(m, c)`` truncated at ``factor`` times the Gavish-Donoho threshold, clamped at 0; and the rank kept."""
    U, S, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64), full_matrices=False)
    tau = factor * gavish_donoho_omega(min(M.shape) / max(M.shape)) * float(np.median(S))
    k = int(np.sum(S > tau))
    return np.maximum((U[:, :k] * S[:k]) @ Vt[:k], 0.0).astype(np.float32), k


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_trial_arguments(ap, scenes="shadow,interreflection")
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU; captures at {a.spp} spp, "
          f"{'independent' if a.independent_noise else 'one seed'}; {a.budget} images, trial seed {a.seed}")
    for scene in a.scenes.split(","):
        _, opened, cached, truth, _ = open_clean_rig(scene, spp=a.spp, independent_noise=a.independent_noise)
        H, W, C = opened.rig.image_shape
        shape = tuple(opened.rig.light_shape)
        rendered = cached.rendered_columns + cached.rendered_rows
        lights = budget_lights(shape, a.budget, seed=a.seed, light_positions=opened.light_positions)
        columns = np.ascontiguousarray(np.asarray(cached.columns(lights), np.float32).reshape(len(lights), -1).T)
        s, coords = trial_samples(cached, opened, a.budget, seed=a.seed)

        def score(model):
            return model_partial_error(model, truth)["relative_error"]

        for factor in (None, 1.0, 0.5):
            if factor is None:
                cols, small, tag = columns, s, "as captured"
            else:
                cols, k = denoised(columns, factor)
                small_cols, k_small = denoised(s.columns, factor)
                small, tag = replace(s, columns=small_cols), f"SVD at {factor:g}x G-D (rank {k} / {k_small})"
            interp = score(interpolation_model(cols, lights, (H, W, C), shape, coords, seed=a.seed))
            kn = score(kernel_nystrom(small, gamma="auto", seed=a.seed))
            sm = score(smooth_nystrom(small, coords, seed=a.seed))
            print(f"{scene:>16} {tag:<34} interpolation {interp:.4f}  kernel Nyström {kn:.4f}  smooth-nystrom {sm:.4f}")
        if cached.rendered_columns + cached.rendered_rows > rendered:
            print(f"{scene}: {cached.rendered_columns + cached.rendered_rows - rendered} images were not in the cache "
                  "(rendered now, not kept): run bench_clean_truth.py with the same settings first")
    return 0


if __name__ == "__main__":
    sys.exit(main())
