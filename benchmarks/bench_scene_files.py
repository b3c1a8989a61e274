"""Scene files on the virtual rig (issue 15): speed, rows by reciprocity against columns, eq 15 of acquire.

For each Mitsuba 3 scene file under ``benchmarks/scenes/`` (``plane=auto``) at the lights and size
given:

1. the ground truth, every column, rendered with ``relume scene render FILE`` (cached in ``--out``);
2. seconds per column and per row (after one warm-up render each, so compiling is not counted);
3. the ``bench_scenes.py`` check: rows rendered by reciprocity (the laser at the sensor's pinhole,
   the dual camera over the diffuser) for ``--rows`` random pixels against the same rows cut from
   the ground truth, relative error against twice the combined noise of both sides (each side's
   noise from a second render with another seed: the rows again, and ``--noise-lights`` random
   columns, enough to measure the columns' noise on those pixels);
4. eq 15 of ``relume acquire --rig scene:FILE,... --batch S --max-samples S`` (S rows + S columns)
   against the ground truth, and, to tell the rows' noise from the scene's difficulty, of the same
   acquire on ``dataset:TRUTH`` (rows cut from the ground truth's columns instead of rendered).

    .venv/bin/python benchmarks/bench_scene_files.py --lights 32x32 --size 64x48 --spp 16

Timings are wall-clock on whatever else the machine is doing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from relume.capture.rigs.mitsuba import MitsubaRig
from relume.io.datasets import load_dataset
from relume.sizes import parse_size

HERE = Path(__file__).resolve().parent
SCENES = ("cornell_box", "textured_gold", "glass")
RELUME = str(Path(sys.executable).with_name("relume"))


def relative_noise(a, b) -> float:
    return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))


def bench(name, lights, size, spp, n_rows, n_noise, samples, out: Path) -> dict:
    path = HERE / "scenes" / f"{name}.xml"
    L, S = f"{lights[0]}x{lights[1]}", f"{size[0]}x{size[1]}"
    gt = out / f"{name}_{L}_{S}_{spp}.npz"
    t0 = time.perf_counter()
    subprocess.run([RELUME, "scene", "render", str(path), "--lights", L, "--size", S, "--spp", str(spp), "-o", str(gt)],
                   check=True, stdout=subprocess.DEVNULL)
    render_s = time.perf_counter() - t0
    rigs = [MitsubaRig.from_file(path, size=size, lights=lights, spp=spp, seed=s) for s in (0, 1)]
    H, W, C = rigs[0].image_shape
    n = rigs[0].n_lights
    ds = load_dataset(str(gt))
    T = ds.matrix().reshape(H, W, C, n)  # (H, W, C, n), rendered with seed 0
    rng = np.random.default_rng(0)
    pixels = rng.choice(H * W, size=n_rows, replace=False)
    noise_lights = np.sort(rng.choice(n, size=n_noise, replace=False))

    rigs[0].columns([0])  # warm-up: load and compile
    t = time.perf_counter()
    cols0 = rigs[0].columns(noise_lights)
    sec_col = (time.perf_counter() - t) / n_noise
    cols1 = rigs[1].columns(noise_lights)
    rigs[0].rows(pixels[:1])
    t = time.perf_counter()
    R0 = rigs[0].rows(pixels)
    sec_row = (time.perf_counter() - t) / n_rows
    R1 = rigs[1].rows(pixels)

    full = T[pixels // W, pixels % W]  # (k, C, n)
    R0, R1 = R0.reshape(full.shape), R1.reshape(full.shape)
    y, x = pixels // W, pixels % W
    c0 = np.moveaxis(cols0[:, y, x], 0, -1)  # (k, C, n_noise)
    c1 = np.moveaxis(cols1[:, y, x], 0, -1)
    frozen = float(np.abs(c0 - full[..., noise_lights]).max() / max(np.abs(full).max(), 1e-30))
    row_noise, col_noise = relative_noise(R0, R1), relative_noise(c0, c1)
    err = float(np.linalg.norm(R0 - full) / np.linalg.norm(full))
    bound = 2 * float(np.hypot(row_noise, col_noise))

    model = out / f"{name}_model.zarr"
    spec = f"scene:{path},lights={L},size={S},spp={spp}"
    t = time.perf_counter()
    res = subprocess.run([RELUME, "acquire", "--rig", spec, "--truth", str(gt), "--batch", str(samples), "--max-samples",
                          str(samples), "-o", str(model), "--force", "--json"], check=True, capture_output=True, text=True)
    acquire_s = time.perf_counter() - t
    record = json.loads(res.stdout)
    res = subprocess.run([RELUME, "acquire", "--rig", f"dataset:{gt}", "--truth", str(gt), "--batch", str(samples),
                          "--max-samples", str(samples), "-o", str(out / f"{name}_dataset_model.zarr"), "--force", "--json"],
                         check=True, capture_output=True, text=True)
    cut = json.loads(res.stdout)
    return {"scene": name, "file": str(path.relative_to(HERE.parent)), "image": [W, H], "lights": list(lights), "spp": spp,
            "plane": rigs[0].renderer.spec.place_plane.describe(size),
            "column_estimator": rigs[0].renderer.spec.column_estimator,
            "seconds_per_column": sec_col, "seconds_per_row": sec_row, "ground_truth_seconds": render_s,
            "row_error": err, "row_bound_2sigma": bound, "rows_agree": bool(err <= bound), "row_noise": row_noise,
            "column_noise": col_noise, "ratio_sum_rows_over_columns": float(R0.sum() / full.sum()),
            "frozen_noise_check": frozen,
            "acquire": {k: record[k] for k in ("rows", "cols", "images", "gamma", "relative_error", "stopped")},
            "acquire_seconds": acquire_s,
            "acquire_rows_cut_from_truth": {k: cut[k] for k in ("rows", "cols", "gamma", "relative_error", "stopped")}}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lights", default="32x32")
    ap.add_argument("--size", default="64x48")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--rows", type=int, default=8, help="pixels whose reciprocal rows are checked")
    ap.add_argument("--noise-lights", type=int, default=64, help="columns rendered again (seed 1) for their noise")
    ap.add_argument("--samples", type=int, default=100, help="rows and columns of relume acquire")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--out", default="data/bench_scene_files", help="ground truth and models (git-ignored)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    lights, size = parse_size(args.lights, "lights"), parse_size(args.size, "size")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"lights {args.lights}, size {args.size}, spp {args.spp}, rows checked {args.rows}, acquire {args.samples} + "
          f"{args.samples}; {os.cpu_count()} CPU cores, no GPU; timings on a machine shared with other jobs", flush=True)
    print(f"{'scene':<14} {'s/col':>6} {'s/row':>6} {'row err':>8} {'2σ bound':>9} {'agree':>6} {'sum ratio':>9} "
          f"{'eq15 (acquire)':>15} {'eq15 (rows cut)':>15}", flush=True)
    results = []
    for name in args.scenes.split(","):
        r = bench(name, lights, size, args.spp, args.rows, args.noise_lights, args.samples, out)
        results.append(r)
        a = r["acquire"]
        print(f"{name:<14} {r['seconds_per_column']:>6.2f} {r['seconds_per_row']:>6.2f} {r['row_error']:>8.3f} "
              f"{r['row_bound_2sigma']:>9.3f} {str(r['rows_agree']):>6} {r['ratio_sum_rows_over_columns']:>9.3f} "
              f"{a['relative_error']:>8.4f} ({a['rows']}+{a['cols']}) "
              f"{r['acquire_rows_cut_from_truth']['relative_error']:>8.4f}", flush=True)
        print(f"    {r['plane']}", flush=True)
    if args.json:
        json.dump(results, sys.stdout)
        print()


if __name__ == "__main__":
    main()
