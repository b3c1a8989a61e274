"""How noisy and how costly a rendered row is against a column, at several paths per row entry.

Usage::

    python benchmarks/bench_row_noise.py [--scenes shadow,interreflection,general,caustic]
        [--row-spp default,256,1024] [--pixels 16] [--spp 64] [--json OUT]

A column (the image under one light dot, 48x36 px at ``--spp``) and a row (one pixel's response
to the 32x32 light dots, rendered in the dual scene: the laser at the camera, the dual camera
behind the diffuser, ``relume.scenes.renderer.SceneRenderer.row``) are two Monte Carlo estimates
of entries of the same matrix. This prints, per scene and per row setting, eq 15's ratio (Wang et
al. 2009) of each against the clean partial truth of ``bench_clean_truth.py`` (48 test lights at
4096 spp, seed 7; ``data/clean/``): the rows of ``--pixels`` pixels at random, at the test lights,
and the columns of 8 test lights at the same pixels; and the seconds per image, each rendered
with a seed per image, each scene loaded before it is timed. ``default`` is the rig's own choice: as many paths per row as a column
traces (``relume.scenes.renderer.dual_spp``). A row whose entries are noisier than the columns'
brings its noise into every reconstructed column of kernel Nyström and of the smoothed row fit.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_truth import open_clean_rig  # noqa: E402

from relume.capture.rigs.registry import open_rig  # noqa: E402
from relume.core.samples import sampled_rows  # noqa: E402
from relume.scenes.renderer import dual_spp  # noqa: E402


def relative(a: np.ndarray, b: np.ndarray) -> float:
    """``||a - b|| / ||b||``."""
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="shadow,interreflection,general,caustic")
    ap.add_argument("--row-spp", default="default,256,1024")
    ap.add_argument("--pixels", type=int, default=16)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, no GPU; columns at {a.spp} spp, a seed per image; "
          f"against the 4096-spp clean truths")
    out = {}
    for scene in a.scenes.split(","):
        spec, opened, _, truth, _ = open_clean_rig(scene, spp=a.spp, independent_noise=True)
        rig = opened.rig
        H, W, C = rig.image_shape
        T = np.asarray(truth.column_matrix(), dtype=np.float64)  # (H·W·C, K)
        pixels = np.sort(np.random.default_rng(0).choice(H * W, a.pixels, replace=False))
        flat = sampled_rows(pixels, C)
        K = np.asarray(truth.lights)
        rig.columns(K[8:9])  # the column scene loaded once, not timed
        t0 = time.perf_counter()
        cols = np.asarray(rig.columns(K[:8]), dtype=np.float64).reshape(8, -1).T
        col_s = (time.perf_counter() - t0) / 8
        rec = {"columns": {"noise": relative(cols[flat], T[flat, :8]), "seconds_per_image": col_s,
                           "noise_all_pixels": relative(cols, T[:, :8])}, "rows": {}}
        print(f"{scene}: columns at {a.spp} spp: eq 15 against the truth {rec['columns']['noise']:.3f} at the "
              f"{a.pixels} pixels ({rec['columns']['noise_all_pixels']:.3f} over the image), {col_s:.2f} s each", flush=True)
        for setting in a.row_spp.split(","):
            row_spp = None if setting == "default" else int(setting)
            paths = dual_spp(a.spp, rig.image_shape, rig.light_shape) if row_spp is None else row_spp
            rrig = rig if row_spp is None else open_rig(spec + f",row_spp={row_spp}").rig
            rrig.rows(pixels[:1])  # the dual scene loaded once, not timed
            t0 = time.perf_counter()
            rows = np.asarray(rrig.rows(pixels), dtype=np.float64).reshape(a.pixels * C, -1)
            row_s = (time.perf_counter() - t0) / a.pixels
            noise = relative(rows[:, K], T[flat])
            rec["rows"][setting] = {"paths_per_entry": paths, "noise": noise, "seconds_per_image": row_s}
            print(f"{scene}: rows at {paths} paths per entry ({setting}): eq 15 against the truth {noise:.3f} "
                  f"({noise / rec['columns']['noise']:.2f}x the columns'), {row_s:.2f} s each "
                  f"({row_s / col_s:.2f}x a column)", flush=True)
        out[scene] = rec
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
