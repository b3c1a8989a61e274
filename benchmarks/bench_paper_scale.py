"""The paper's scale on the virtual rig: 1024x768 lights (issue 17, items 2-4).

``speed``: seconds per column and per row at several light resolutions (64x48 px by default),
after one warm-up render of each (Mitsuba's kernel compilation not counted), locally and with
``--dask local:2`` (two worker processes, one thread each: throughput = renders / wall time).
Also the noise of one render (relative RMS difference of two renders with different seeds,
divided by √2) of the centre column and of one row, as the dots shrink (each dot keeps unit power).

    python benchmarks/bench_paper_scale.py speed --lights 32x32,128x128,512x384,1024x768 [--dask local:2]

``coverage``: how often the 95 % bootstrap interval of eq 15 over K random test lights holds the
full eq 15, on a full dataset (32x32 lights), for models from S samples.

    python benchmarks/bench_paper_scale.py coverage data/shadow-32.npz --test-lights 50,100,200 --trials 200

``paper``: the README row: acquire on the rig at 1024x768 lights, fit, relight one light, eq 15
with its interval against K test lights, interpolation with the same number of images, brute force.

    python benchmarks/bench_paper_scale.py paper --scenes shadow,caustic,interreflection --test-lights 200

Timings are wall-clock on whatever else the machine is doing; the output says how loaded it was.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from relume.capture.rigs.mitsuba import MitsubaRig
from relume.sizes import parse_size


def machine_line() -> str:
    load = os.getloadavg()
    return (f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
            f"({'shared with other jobs' if load[0] > 1.5 else 'quiet'})")


def relative_noise(a, b) -> float:
    return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def speed(args) -> list[dict]:
    from relume.scenes.ground_truth import RenderJob, render_columns, render_rows

    size = parse_size(args.size, "size")
    out = []
    for text in args.lights.split(","):
        lights = parse_size(text, "lights")
        rig = MitsubaRig(args.scene, size=size, lights=lights, spp=args.spp, seed=0)
        other = MitsubaRig(args.scene, size=size, lights=lights, spp=args.spp, seed=1)
        n = rig.n_lights
        H, W, _ = rig.image_shape
        rng = np.random.default_rng(0)
        js = rng.choice(n, args.count, replace=False)
        ps = rng.choice(H * W, args.count, replace=False)
        rig.columns([0]), rig.rows([0])  # warm-up: load and compile
        _, tc = _timed(rig.columns, js)
        _, tr = _timed(rig.rows, ps)
        Lx, Ly = lights
        centre = (Ly // 2) * Lx + Lx // 2
        col_noise = relative_noise(rig.columns([centre])[0], other.columns([centre])[0])
        p = (H // 2) * W + W // 2
        row_noise = relative_noise(rig.rows([p])[0], other.rows([p])[0])
        rec = {"lights": f"{Lx}x{Ly}", "n": n, "dot_side": rig.renderer.plane.cell, "row_spp": int(np.ceil(args.spp * H * W / n)),
               "s_per_column": tc / args.count, "s_per_row": tr / args.count, "column_noise": col_noise, "row_noise": row_noise}
        if args.dask:
            from relume.cluster import dask_client

            job = RenderJob(args.scene, size, lights, args.spp, 0)
            with dask_client(args.dask) as client:
                workers = len(client.scheduler_info()["workers"])
                client.run(render_columns, job, [0])  # warm-up on every worker
                client.run(render_rows, job, [0])
                t0 = time.perf_counter()
                client.gather([client.submit(render_columns, job, b.tolist(), pure=False) for b in np.array_split(js, 2 * workers)])
                rec["dask_s_per_column"] = (time.perf_counter() - t0) / args.count
                t0 = time.perf_counter()
                client.gather([client.submit(render_rows, job, b.tolist(), pure=False) for b in np.array_split(ps, 2 * workers)])
                rec["dask_s_per_row"] = (time.perf_counter() - t0) / args.count
                rec["dask_workers"] = workers
        print(json.dumps(rec), file=sys.stderr, flush=True)
        out.append(rec)
    print(machine_line())
    print(f"{args.scene}, {size[0]}x{size[1]} px, {args.spp} spp, {args.count} columns and rows each")
    dask = bool(args.dask)
    print("| lights | dot side | row spp | s/column | s/row | " + ("s/column dask | s/row dask | " if dask else "")
          + "column noise | row noise |")
    print("|---|---|---|---|---|" + ("---|---|" if dask else "") + "---|---|")
    for r in out:
        print(f"| {r['lights']} | {r['dot_side']:.4f} | {r['row_spp']} | {r['s_per_column']:.3f} | {r['s_per_row']:.3f} | "
              + (f"{r['dask_s_per_column']:.3f} | {r['dask_s_per_row']:.3f} | " if dask else "")
              + f"{r['column_noise']:.3f} | {r['row_noise']:.3f} |")
    return out


def coverage(args) -> None:
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.core.method import kernel_nystrom
    from relume.core.metrics import model_relative_error, partial_error_terms, bootstrap_ratio_interval
    from relume.core.samples import sampled_rows
    from relume.io.datasets import load_dataset

    print(machine_line())
    print("| dataset | S | K test lights | trials | full eq 15 | interval holds it | mean interval width |")
    print("|---|---|---|---|---|---|---|")
    for path in args.datasets:
        ds = load_dataset(path)
        T = ds.matrix()
        for S in [int(s) for s in args.samples.split(",")]:
            model = kernel_nystrom(uniform_random_samples(MatrixRig(ds.T), S, seed=args.seed), seed=args.seed)
            full = model_relative_error(model, T)
            R = model.matrix()
            unsampled = np.setdiff1d(np.arange(T.shape[1]), model.lights)
            num, den = partial_error_terms(T[:, unsampled], R[:, unsampled], skip_rows=sampled_rows(model.pixels, model.n_channels))
            rng = np.random.default_rng(args.seed)
            for K in [int(k) for k in args.test_lights.split(",")]:
                held, widths = 0, []
                for t in range(args.trials):
                    pick = rng.choice(unsampled.size, K, replace=False)
                    lo, hi = bootstrap_ratio_interval([(num[pick], den[pick])], seed=t)
                    held += lo <= full <= hi
                    widths.append(hi - lo)
                print(f"| {os.path.basename(path)} | {S} | {K} | {args.trials} | {full:.4f} | {held / args.trials:.3f} | "
                      f"{np.mean(widths):.4f} |", flush=True)


def paper(args) -> None:
    from relume.capture.paper_loop import acquire
    from relume.core.method import kernel_nystrom
    from relume.core.metrics import model_partial_error
    from relume.evaluation.demo import TimedRig, interpolation_error
    from relume.capture.sampling import next_lights
    from relume.core.samples import Samples
    from relume.io.datasets import load_partial_truth
    from relume.scenes.ground_truth import RenderJob, render_partial_truth

    size, lights = parse_size(args.size, "size"), parse_size(args.lights, "lights")
    gamma = args.gamma if args.gamma in ("auto", "paper") else float(args.gamma)
    rows = []
    for scene in args.scenes.split(","):
        os.makedirs(args.cache, exist_ok=True)
        truth_path = os.path.join(args.cache, f"{scene}-{size[0]}x{size[1]}-{lights[0]}x{lights[1]}-K{args.test_lights}.npz")
        job = RenderJob(scene, size, lights, args.spp, 0)
        t0 = time.perf_counter()
        if not os.path.exists(truth_path):
            render_partial_truth(truth_path, job, test_lights=args.test_lights, dask=args.dask)
        truth_seconds = time.perf_counter() - t0
        pt = load_partial_truth(truth_path)
        rig = TimedRig(MitsubaRig(scene, size=size, lights=lights, spp=args.spp, seed=0, row_spp=args.row_spp))
        rig.rig.columns([0]), rig.rig.rows([0])  # warm-up outside the clock
        positions = rig.rig.renderer.plane.positions()
        result = acquire(rig, eps=args.eps, max_samples=args.max_samples, seed=0, light_positions=positions, fit_model=False,
                         on_iteration=lambda it, st: print(f"{scene}: iteration {it.iteration} r={it.rows} c={it.cols} "
                                                            f"ratio {it.ratio:.4f} {it.seconds:.1f} s", file=sys.stderr, flush=True))
        s = result.samples
        model, fit_seconds = _timed(lambda: kernel_nystrom(s, gamma=gamma, seed=0))
        from relume.lighting.products import relight_points
        from relume.lighting.lights import PointLight

        relight_points(model, [PointLight(0.37, 0.61)])  # the first product also makes the model's factors
        _, relight_seconds = _timed(relight_points, model, [PointLight(0.5, 0.5)])  # bilinear: 4 lights
        kn = model_partial_error(model, pt)
        # interpolation with the same number of images: the loop's c columns plus r more, continuing its light sequence
        extra = next_lights(model.light_shape, len(s.pixels), taken=s.lights, seed=0)
        more = np.moveaxis(rig.rig.columns(extra), 0, -1).reshape(s.m, -1)
        allc = np.concatenate([s.lights, extra])
        order = np.argsort(allc)
        same = Samples(np.concatenate([s.columns, more], axis=1)[:, order], s.rows, s.pixels, allc[order], s.image_shape, s.light_shape)
        ip_same = interpolation_error(s, pt, positions)
        ip = interpolation_error(same, pt, positions)
        rec = {"scene": scene, "images": rig.count["columns"] + rig.count["rows"], "rows": len(s.pixels), "columns": len(s.lights),
               "stopped": result.stopped, "columns_s": rig.seconds["columns"], "rows_s": rig.seconds["rows"], "fit_s": fit_seconds,
               "relight_s": relight_seconds, "gamma": float(model.gamma), "s_per_column": rig.per("columns"),
               "s_per_row": rig.per("rows"), "kn": kn, "interp_same_images": ip_same, "interp_same_count": ip,
               "truth_s": truth_seconds, "brute_force_h": model.n * rig.per("columns") / 3600}
        print(json.dumps(rec, default=float), file=sys.stderr, flush=True)
        rows.append(rec)
    print(machine_line())
    print(f"{size[0]}x{size[1]} px, {lights[0]}x{lights[1]} lights, {args.spp} spp, eps {args.eps}, max {args.max_samples} samples, "
          f"gamma {args.gamma}, row spp {args.row_spp or 'as a column'}, {args.test_lights} test lights")
    print("| scene | images (rows + columns) | columns | rows | fit | relight 1 light | eq 15 [95 % interval] | "
          "interpolation, same count [interval] | brute force |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        kn, ip = r["kn"], r["interp_same_count"]
        print(f"| {r['scene']} | {r['images']} ({r['rows']} + {r['columns']}) | {r['columns_s']:.0f} s ({r['s_per_column']:.3f} s each) | "
              f"{r['rows_s']:.0f} s ({r['s_per_row']:.3f} s each) | {r['fit_s']:.1f} s | {r['relight_s']:.2f} s | "
              f"{kn['relative_error']:.3f} [{kn['relative_error_interval'][0]:.3f}, {kn['relative_error_interval'][1]:.3f}] | "
              f"{ip['relative_error']:.3f} [{ip['relative_error_interval'][0]:.3f}, {ip['relative_error_interval'][1]:.3f}] | "
              f"{r['brute_force_h']:.1f} h |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    sp = sub.add_parser("speed")
    sp.add_argument("--scene", default="shadow")
    sp.add_argument("--size", default="64x48")
    sp.add_argument("--lights", default="32x32,128x128,512x384,1024x768")
    sp.add_argument("--spp", type=int, default=64)
    sp.add_argument("--count", type=int, default=8, help="columns and rows timed per resolution")
    sp.add_argument("--dask", default=None)
    cp = sub.add_parser("coverage")
    cp.add_argument("datasets", nargs="+")
    cp.add_argument("--samples", default="50,150")
    cp.add_argument("--test-lights", default="50,100,200")
    cp.add_argument("--trials", type=int, default=200)
    cp.add_argument("--seed", type=int, default=0)
    pp = sub.add_parser("paper")
    pp.add_argument("--scenes", default="shadow,caustic,interreflection")
    pp.add_argument("--size", default="64x48")
    pp.add_argument("--lights", default="1024x768")
    pp.add_argument("--spp", type=int, default=64)
    pp.add_argument("--eps", type=float, default=0.05)
    pp.add_argument("--max-samples", type=int, default=150)
    pp.add_argument("--test-lights", type=int, default=200)
    pp.add_argument("--gamma", default="auto")
    pp.add_argument("--row-spp", type=int, default=None, help="paths per dual-camera pixel of a row (default: as many paths as a column)")
    pp.add_argument("--dask", default=None, help="render the test lights on Dask")
    pp.add_argument("--cache", default="data/paper-scale")
    args = ap.parse_args(argv)
    {"speed": speed, "coverage": coverage, "paper": paper}[args.what](args)


if __name__ == "__main__":
    main()
