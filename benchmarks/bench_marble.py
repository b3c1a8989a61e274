"""Marble (section 5.3): symmetry within noise, and reconstruction from sampled columns only.

Renders every column of the virtual ``marble`` twice, with seeds 0 and 1 (A and B), and reports:

- the energy on the diagonal (a laser spot seen by its own pixel) and one render's noise;
- the asymmetry ``||A - Aᵀ|| / ||A||`` against the noise (A and Aᵀ are two estimates of one matrix);
- for each count S: symmetric kernel Nyström (``gamma="auto"``) and plain Nyström from S random
  columns of A, compared with render B over the columns not sampled. An independent render is
  the fair truth: a reconstruction as good as the matrix itself scores B's own noise, and one as
  good as a second full render scores ``||A - B|| / ||B||`` on those columns (printed beside it).

    .venv/bin/python benchmarks/bench_marble.py --size 16x12 --spp 1024 --counts 20,40,60,100

Columns cost about 2.2 µs per sample per pixel here (one core): 16x12 px at 1024 spp is about
70 s per render of all 192 columns.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from relume.core.method import kernel_nystrom
from relume.capture.rigs import MatrixRig
from relume.capture.rigs.mitsuba import MitsubaRig
from relume.capture.sampling import uniform_random_samples
from relume.sizes import parse_size


def render(size, spp: int, seed: int, spot_depth: float | None = None) -> tuple[np.ndarray, float]:
    """All columns as a transport array ``(H, W, C, H, W)`` and the seconds per column.

    ``spot_depth`` renders a variant of the scene with the laser spot at that depth (an experiment:
    1e-4 is the earlier marble, its patch just under the surface)."""
    if spot_depth is not None:
        from dataclasses import replace

        from relume.scenes.library import SCENES

        SCENES["marble"] = replace(SCENES["marble"], spot_depth=float(spot_depth))
    rig = MitsubaRig("marble", size=size, spp=spp, seed=seed)
    rig.columns([0])  # load and compile
    t0 = time.perf_counter()
    cols = rig.columns(np.arange(rig.n_lights))  # (n, H, W, C)
    seconds = (time.perf_counter() - t0) / rig.n_lights
    return np.moveaxis(cols, 0, -1).reshape(rig.image_shape + tuple(rig.light_shape)), seconds


def relative(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="16x12", help="WxH: the image, and so the spots")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--counts", default="20,40,60,100")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--save", help="write the two renders here (.npz: A, B as (H, W, C, H, W))")
    ap.add_argument("--load", help="read the two renders from a --save file instead of rendering")
    ap.add_argument("--spot-depth", type=float, help="render with the laser spot at this depth (1e-4: the earlier marble)")
    args = ap.parse_args()
    W, H = parse_size(args.size, "size")
    if args.load:  # renders saved by --save (or any two seeds' (H, W, C, H, W) renders)
        with np.load(args.load) as z:
            TA, TB, sec = z["A"], z["B"], float("nan")
        require_shape = (H, W, 3, H, W)
        if TA.shape != require_shape or TB.shape != require_shape:
            raise SystemExit(f"--load {args.load}: A and B must have shape {require_shape}, got {TA.shape}, {TB.shape}")
    else:
        (TA, sec), (TB, _) = (render((W, H), args.spp, seed, args.spot_depth) for seed in (0, 1))
    if args.save:
        np.savez(args.save, A=TA, B=TB)
    C, n = TA.shape[2], H * W
    MA, MB = TA.reshape(n * C, n), TB.reshape(n * C, n)
    per_channel = [TA[:, :, ch].reshape(n, n) for ch in range(C)]
    diag = sum(float(np.sum(np.diag(M) ** 2)) for M in per_channel) / float(np.sum(MA.astype(np.float64) ** 2))
    noise = float(np.linalg.norm(MA - MB) / (np.sqrt(2) * np.linalg.norm((MA + MB) / 2)))
    asym = float(np.sqrt(sum(np.sum((M - M.T) ** 2) for M in per_channel) / np.sum(MA.astype(np.float64) ** 2)))
    result = {"size": [W, H], "spp": args.spp, "seconds_per_column": sec, "diagonal_energy_share": diag,
              "noise_one_render": noise, "asymmetry": asym, "asymmetry_bound_2sqrt2_noise": 2 * np.sqrt(2) * noise,
              "reconstruction": []}
    print(f"marble {W}x{H} px, spp {args.spp}: {sec:.3f} s/column, diagonal {diag:.3f} of the energy, "
          f"noise {noise:.3f}, asymmetry {asym:.3f} (bound 2√2·noise = {2 * np.sqrt(2) * noise:.3f})", flush=True)
    print(f"{'S':>4} {'kernel vs B':>12} {'Nyström vs B':>13} {'A vs B':>8} {'γ (median)':>10}  (unsampled columns)")
    for S in [int(s) for s in args.counts.split(",")]:
        rows = []
        for trial in range(args.trials):
            s = uniform_random_samples(MatrixRig(TA), S, seed=trial, symmetric=True)
            free = np.setdiff1d(np.arange(n), s.lights)
            kn = kernel_nystrom(s, gamma="auto", seed=trial)
            ny = kernel_nystrom(s, gamma=1.0, seed=trial)
            rows.append((relative(kn.matrix()[:, free], MB[:, free]), relative(ny.matrix()[:, free], MB[:, free]),
                         relative(MA[:, free], MB[:, free]), kn.gamma))
        a = np.array(rows)
        rec = {"samples": S, "kernel_vs_B": float(a[:, 0].mean()), "nystrom_vs_B": float(a[:, 1].mean()),
               "render_A_vs_B": float(a[:, 2].mean()), "gamma": float(np.median(a[:, 3]))}
        result["reconstruction"].append(rec)
        print(f"{S:>4} {rec['kernel_vs_B']:>12.4f} {rec['nystrom_vs_B']:>13.4f} {rec['render_A_vs_B']:>8.4f} {rec['gamma']:>10.3f}", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
