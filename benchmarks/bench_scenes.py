"""Per-scene figures of the virtual rig (issues 3 and 4).

For each built-in scene, at the size given: seconds per column and per row (after one warm-up
render each, so Mitsuba's kernel compilation is not counted), the noise level (relative RMS
difference of two full renders with different seeds, divided by √2: one render's noise), the
share of the matrix's energy (sum of squares) in its brightest 0.1 % of entries, the rank of the
full matrix at 95 % energy (section 5.1), and the agreement of rows by reciprocity with rows cut
from the brute-force columns (relative error, against twice the combined noise of both sides).

    .venv/bin/python benchmarks/bench_scenes.py --size 24x18 --lights 12x12 --spp 32

Timings are wall-clock on whatever else the machine is doing; compare scenes within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from relume.core.metrics import rank_at_energy
from relume.capture.rigs.mitsuba import MitsubaRig
from relume.scenes import SCENES
from relume.sizes import parse_size

#: Fraction of the entries whose share of the energy is reported (the issue's 0.1 %).
TOP_FRACTION = 0.001


def relative_noise(a, b) -> float:
    return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))


def top_energy_share(M: np.ndarray, fraction: float = TOP_FRACTION) -> float:
    e = np.sort((M.astype(np.float64) ** 2).ravel())[::-1]
    k = max(1, int(np.ceil(fraction * e.size)))
    return float(e[:k].sum() / e.sum())


def bench_scene(name, size, lights, spp, n_rows, seed=0) -> dict:
    rigs = [MitsubaRig(name, size=size, lights=lights, spp=spp, seed=s) for s in (seed, seed + 1)]
    n = rigs[0].n_lights
    H, W, C = rigs[0].image_shape
    rigs[0].columns([0])  # warm-up: load and compile
    t0 = time.perf_counter()
    T0 = rigs[0].columns(np.arange(n))
    sec_col = (time.perf_counter() - t0) / n
    T1 = rigs[1].columns(np.arange(n))
    mats = [np.moveaxis(T, 0, -1).reshape(H * W * C, n) for T in (T0, T1)]
    pixels = np.random.default_rng(seed).choice(H * W, size=n_rows, replace=False)
    rigs[0].rows(pixels[:1])  # warm-up
    t0 = time.perf_counter()
    R0 = rigs[0].rows(pixels)
    sec_row = (time.perf_counter() - t0) / n_rows
    R1 = rigs[1].rows(pixels)
    full = [M.reshape(H, W, C, n)[pixels // W, pixels % W] for M in mats]  # (k, C, n)
    R0, R1 = R0.reshape(full[0].shape), R1.reshape(full[0].shape)
    row_noise, col_rows_noise = relative_noise(R0, R1), relative_noise(*full)
    err = float(np.linalg.norm(R0 - full[0]) / np.linalg.norm(full[0]))
    bound = 2 * float(np.hypot(row_noise, col_rows_noise))
    return {"scene": name, "image": [W, H], "light_shape": list(rigs[0].light_shape), "spp": spp,
            "seconds_per_column": sec_col, "seconds_per_row": sec_row, "noise": relative_noise(*mats),
            "top_0.1%_energy_share": top_energy_share(mats[0]), "rank_95": rank_at_energy(mats[0]),
            "row_error": err, "row_bound_2sigma": bound, "rows_agree": bool(err <= bound),
            "row_noise": row_noise, "ratio_sum_rows_over_brute": float(R0.sum() / full[0].sum())}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="24x18")
    ap.add_argument("--lights", default="12x12")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--rows", type=int, default=8, help="pixels whose reciprocal rows are checked")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    size, lights = parse_size(args.size, "size"), parse_size(args.lights, "lights")
    results = []
    print(f"size {args.size}, lights {args.lights} (marble: the pixels), spp {args.spp}, rows checked {args.rows}")
    print(f"{'scene':<16} {'s/col':>7} {'s/row':>7} {'noise':>7} {'top0.1%':>8} {'rank95':>7} {'row err':>8} {'2σ bound':>9} {'sum ratio':>9}")
    for name in args.scenes.split(","):
        r = bench_scene(name, size, lights, args.spp, args.rows)
        results.append(r)
        print(f"{name:<16} {r['seconds_per_column']:>7.3f} {r['seconds_per_row']:>7.3f} {r['noise']:>7.3f} "
              f"{r['top_0.1%_energy_share']:>8.3f} {r['rank_95']:>7d} {r['row_error']:>8.3f} {r['row_bound_2sigma']:>9.3f} "
              f"{r['ratio_sum_rows_over_brute']:>9.3f}", flush=True)
    if args.json:
        json.dump(results, sys.stdout)
        print()


if __name__ == "__main__":
    main()
