"""Relighting benchmarks (issue 6): speed against plain float32 products measured in the same run,
peak memory against the factors, the interactive point light, and the paper's scale on a LocalCluster.

    .venv/bin/python benchmarks/bench_relight.py patterns [--gamma 0.4] [--repeat 3]
    .venv/bin/python benchmarks/bench_relight.py point [--gamma 0.4]
    .venv/bin/python benchmarks/bench_relight.py paper [--store /tmp/relume-paper.zarr] [--windows 4]
    .venv/bin/python benchmarks/bench_relight.py window [--store ...] [--window-blocks 2]
    .venv/bin/python benchmarks/bench_relight.py profile [--gamma 0.4]
    .venv/bin/python benchmarks/bench_relight.py interp --dataset data/interreflection.npz

Each part prints one JSON record on stdout (progress on stderr). Models come from
:func:`relume.evaluation.synthetic_models.lowrank_samples` (factors only, T is never formed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def best_of(fn, repeat: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), times


def make_model(image_shape, light_shape, *, samples: int, gamma: float, rank: int = 16, seed: int = 0):
    from relume.core.linalg import Truncation
    from relume.core.method import fit
    from relume.evaluation.synthetic_models import lowrank_samples

    s = lowrank_samples(image_shape=image_shape, light_shape=light_shape, pixels=samples, lights=samples, rank=rank,
                        gamma0=gamma, seed=seed)
    return fit(s, gamma=gamma, truncation=Truncation("relative", 1e-5), validate=False)


# ---- q = 16 patterns ---------------------------------------------------------------------------

def bench_patterns(args) -> dict:
    """q patterns at m = 256·192·3, n = 64·64, 150 + 150 samples, against the two plain products."""
    from relume import lighting as render
    from relume.core.nystrom import rank_k_factors

    image, lights = (192, 256, 3), (64, 64)
    model = make_model(image, lights, samples=150, gamma=args.gamma, rank=args.rank)
    if args.direct:  # rank not recorded: the engine multiplies by Q itself, not by its rank-k form
        from dataclasses import replace

        model = replace(model, rank=0)
    rng = np.random.default_rng(1)
    Lc = rng.random((args.q, 3, model.n)).astype(np.float32)  # coloured: per-channel vectors
    Lw = Lc[:, :1].copy()  # white: one vector for all channels
    render.relight_images(model, Lw[:1])  # computes the model's cached f(C) and rank-k form of Q once
    factors = model.nbytes  # what the blocks use: C, R, Q, and f(C) or the rank-k form (f(C) V, V, Z)

    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    render.relight_images(model, Lc)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()

    # The reference: the same shapes as two plain float32 products through the same BLAS.
    fC = model.kernel_columns
    Q = np.ascontiguousarray(model.coefficients[0])
    K = np.empty((model.m, model.n), dtype=np.float32)
    L2 = np.ascontiguousarray(Lw[:, 0].T)  # (n, q)
    out = np.empty((model.m, args.q), dtype=np.float32)
    np.matmul(fC, Q, out=K)  # touch K's pages once, outside the timings
    # Interleaved, so that the relight and the reference see the same load from other processes;
    # wall and CPU seconds (all threads of this process), best of `repeat` each.
    runs = {"white": [], "coloured": [], "mc_cn": [], "mn_nq": []}
    jobs = {"white": lambda: render.relight_images(model, Lw), "coloured": lambda: render.relight_images(model, Lc),
            "mc_cn": lambda: np.matmul(fC, Q, out=K), "mn_nq": lambda: np.matmul(K, L2, out=out)}
    for _ in range(args.repeat):
        for name, job in jobs.items():
            t, c = time.perf_counter(), time.process_time()
            job()
            runs[name].append((time.perf_counter() - t, time.process_time() - c))
    K = None  # the (m, n) buffer is freed
    wall = {k: min(w for w, _ in v) for k, v in runs.items()}
    cpu = {k: min(c for _, c in v) for k, v in runs.items()}
    reference, reference_cpu = wall["mc_cn"] + wall["mn_nq"], cpu["mc_cn"] + cpu["mn_nq"]
    t_white, t_colour = wall["white"], wall["coloured"]
    t_mc_cn, t_mn_nq = wall["mc_cn"], wall["mn_nq"]
    return {
        "part": "patterns", "model_rank": int(model.rank), "rank_k_form": model.factors is not None or rank_k_factors(model.coefficients, model.rank) is not None, "m": model.m, "n": model.n, "c": int(model.lights.size), "r": int(model.pixels.size), "q": args.q,
        "gamma": model.gamma, "threads": os.cpu_count(),
        "relight_white_s": t_white, "relight_coloured_s": t_colour,
        "product_mc_cn_s": t_mc_cn, "product_mn_nq_s": t_mn_nq, "reference_s": reference,
        "ratio_white": t_white / reference, "ratio_coloured": t_colour / reference,
        "cpu_s": cpu, "ratio_white_cpu": cpu["white"] / reference_cpu, "ratio_coloured_cpu": cpu["coloured"] / reference_cpu,
        "runs_wall_cpu": runs,
        "factors_MiB": factors / 2**20, "relight_peak_extra_MiB": peak / 2**20,
        "memory_goal_MiB": factors / 2**20 + 256, "peak_total_MiB": (factors + peak) / 2**20,
    }


def bench_profile(args) -> dict:
    """Where a pattern relight spends its time: the pieces of Model.block, single-threaded, summed over all blocks."""
    from threadpoolctl import threadpool_limits

    from relume import lighting as render
    from relume.core.kernel import inverse_kernel_map

    model = make_model((192, 256, 3), (64, 64), samples=150, gamma=args.gamma)
    Lw = np.ascontiguousarray(np.random.default_rng(1).random((model.n, args.q)).astype(np.float32))
    render.relight_images(model, Lw[:, :1].T)  # warm the caches
    rows = render.block_rows_for(model.n, 3)
    Q = np.ascontiguousarray(model.coefficients[0])  # the engine's Q (its scale is folded into kernel_columns)
    fC = model.kernel_columns
    t = dict(block_total=0.0, product_fC_Q=0.0, inverse_kernel_map=0.0, light_sum=0.0)
    with threadpool_limits(limits=1, user_api="blas"):
        for a in range(0, model.m, rows):
            b = min(a + rows, model.m)
            t0 = time.perf_counter()
            K = model.block(a, b)
            t1 = time.perf_counter()
            K @ Lw
            t2 = time.perf_counter()
            K2 = fC[a:b] @ Q
            t3 = time.perf_counter()
            inverse_kernel_map(K2, model.gamma, 1.0, out=K2)
            t4 = time.perf_counter()
            t["block_total"] += t1 - t0
            t["light_sum"] += t2 - t1
            t["product_fC_Q"] += t3 - t2
            t["inverse_kernel_map"] += t4 - t3
    t["overwrite_measured_and_rest"] = t["block_total"] - t["product_fC_Q"] - t["inverse_kernel_map"]
    return {"part": "profile", "m": model.m, "n": model.n, "c": int(model.lights.size), "q": args.q, "gamma": model.gamma,
            "block_rows": rows, "seconds_single_thread": t}


# ---- one point light --------------------------------------------------------------------------

def bench_point(args) -> dict:
    """One point light (four reconstructed columns, bilinear) at 512x384 RGB."""
    from relume import lighting as render

    model = make_model((384, 512, 3), (64, 64), samples=150, gamma=args.gamma)
    light = render.PointLight(0.431, 0.617)
    render.relight_images(model, light)  # warm the cached factors
    t_point, runs = best_of(lambda: render.relight_images(model, light), args.repeat * 10)
    on_grid = render.PointLight((10 + 0.5) / 64, (20 + 0.5) / 64)
    t_grid, _ = best_of(lambda: render.relight_images(model, on_grid), args.repeat * 10)
    fC = model.kernel_columns
    Q4 = np.ascontiguousarray(model.coefficients[0][:, :4])
    t_ref, _ = best_of(lambda: fC @ Q4, args.repeat * 10)
    t_read, _ = best_of(lambda: fC.sum(axis=0), args.repeat * 10)  # one pass over f(C): the memory-bandwidth floor
    return {"part": "point", "image": "512x384x3", "m": model.m, "n": model.n, "c": int(model.lights.size),
            "gamma": model.gamma, "point_light_ms": t_point * 1e3, "grid_light_ms": t_grid * 1e3,
            "product_mc_c4_ms": t_ref * 1e3, "read_fC_once_ms": t_read * 1e3, "fC_MiB": fC.nbytes / 2**20, "runs_ms": [t * 1e3 for t in runs]}


# ---- bilinear interpolation against rendered lights ---------------------------------------------

def bench_interp(args) -> dict:
    """How well bilinear interpolation between grid lights predicts a rendered light (``--dataset``).

    The even lights (ly, lx both even) of the dataset's light grid form a coarse grid of spacing 2; the
    light at (2i+1, 2j+1) is rendered exactly midway between four of them, where bilinear
    interpolation weighs each by 1/4; the light at (2i, 2j+1) midway between two (1/2 each).
    """
    from relume.core.metrics import ratio_error
    from relume.io.datasets import load_dataset

    if not args.dataset:
        raise SystemExit("bench_relight.py interp: --dataset PATH.npz is required")
    T = np.asarray(load_dataset(args.dataset).T, dtype=np.float64)  # (H, W, C, Ly, Lx)
    Ly, Lx = T.shape[3:]
    centre_num = centre_den = edge_num = edge_den = near_num = 0.0
    for y in range(1, Ly - 1, 2):
        for x in range(1, Lx - 1, 2):
            truth = T[..., y, x]
            pred = 0.25 * (T[..., y - 1, x - 1] + T[..., y - 1, x + 1] + T[..., y + 1, x - 1] + T[..., y + 1, x + 1])
            centre_num += np.sum((truth - pred) ** 2)
            centre_den += np.sum(truth ** 2)
            near_num += np.sum((truth - T[..., y - 1, x - 1]) ** 2)  # nearest coarse light alone
    for y in range(0, Ly, 2):
        for x in range(1, Lx - 1, 2):
            truth = T[..., y, x]
            edge_num += np.sum((truth - 0.5 * (T[..., y, x - 1] + T[..., y, x + 1])) ** 2)
            edge_den += np.sum(truth ** 2)
    return {"part": "interp", "dataset": args.dataset, "grid": f"{Lx}x{Ly}",
            "midway_between_4_relative_error": ratio_error(centre_num, centre_den),
            "midway_between_2_relative_error": ratio_error(edge_num, edge_den),
            "nearest_light_only_relative_error": ratio_error(near_num, centre_den)}


# ---- paper scale ----------------------------------------------------------------------------

PAPER_IMAGE = (1168, 1752, 3)
PAPER_LIGHTS = (768, 1024)


def write_paper_store(path: Path, *, gamma: float, samples: int = 150, rank: int = 16, seed: int = 0) -> None:
    """A model store at 1752x1168 px and 1024x768 lights, written chunk by chunk (C is 3.7 GB)."""
    import zarr

    from relume.core.kernel import kernel_map, sample_scale
    from relume.core.linalg import Truncation, truncated_pinv
    from relume.io.models import MODEL_CHUNK_ROWS, MODEL_FORMAT, MODEL_FORMAT_VERSION, open_model_store
    from relume.evaluation.synthetic_models import lowrank_samples

    H, W, C = PAPER_IMAGE
    m, n = H * W * C, int(np.prod(PAPER_LIGHTS))
    tmp = path.with_name(path.name + ".partial")
    group = zarr.open_group(str(tmp), mode="w")
    cols = group.create_array("columns", shape=(m, samples), dtype=np.float32, chunks=(MODEL_CHUNK_ROWS, samples))
    t = time.perf_counter()
    s = lowrank_samples(image_shape=PAPER_IMAGE, light_shape=PAPER_LIGHTS, pixels=samples, lights=samples, rank=rank,
                        gamma0=gamma, seed=seed, row_chunk=MODEL_CHUNK_ROWS, columns_out=cols)
    log(f"paper store: C written in {time.perf_counter() - t:.1f} s")
    A = np.asarray(cols.get_orthogonal_selection((s.row_index, slice(None))))
    scale = sample_scale(A, s.rows)  # the sampled maximum (C's maximum is 1 by construction, in A's rows or not)
    scale = max(scale, float(max(np.max(cols[a : a + MODEL_CHUNK_ROWS]) for a in range(0, m, MODEL_CHUNK_ROWS))))
    Wp, rank_kept = truncated_pinv(kernel_map(A, gamma, scale, dtype=np.float64), Truncation("relative", 1e-5))
    Q = group.create_array("coefficients", shape=(1, samples, n), dtype=np.float32, chunks=(1, samples, 65536))
    for j in range(0, n, 65536):  # Q = f(A)^+ f(R), a slab of lights at a time (f(R) in float64 is 2.8 GB)
        Q[0, :, j : j + 65536] = (Wp @ kernel_map(s.rows[:, j : j + 65536], gamma, scale, dtype=np.float64)).astype(np.float32)
    group.create_array("rows", data=s.rows, chunks=(s.rows.shape[0], 65536))
    group.create_array("pixels", data=s.pixels)
    group.create_array("lights", data=s.lights)
    group.attrs.update({"format": MODEL_FORMAT, "version": MODEL_FORMAT_VERSION, "gamma": gamma, "scale": scale,
                        "image_shape": list(PAPER_IMAGE), "light_shape": list(PAPER_LIGHTS), "symmetric": False,
                        "rank": int(rank_kept), "truncation": "relative:1e-05", "history": [],
                        "provenance": {"synthetic": "relume.evaluation.synthetic_models.lowrank_samples", "rank": rank, "seed": seed},
                        "estimated_error": None})
    os.replace(tmp, path)
    open_model_store(path)
    log(f"paper store: done in {time.perf_counter() - t:.1f} s at {path}")


def time_windows(source, L, client, *, block_rows: int, window_rows: int, windows: int) -> dict:
    """Relight the first ``windows`` windows of rows with relume's own Dask path, timed.

    :func:`relume.lighting.distributed.relight_dask_flat` (what ``relight_dask`` runs), its rows cut
    to the first ``windows`` windows, so Dask runs only their tasks. Each window's task is timed by
    Dask's task stream (wall seconds computing it), the workers' CPU by their process times before
    and after; the rows are checked finite.
    """
    import distributed
    from dask.utils import key_split

    from relume.lighting.distributed import relight_dask_flat

    flat, counts = relight_dask_flat(source, L, client, block_rows=block_rows, window_rows=window_rows,
                                     rows=slice(0, windows * window_rows))
    (task_layer,) = counts.dask.dependencies[counts.name]  # the windows' tasks: each clipped count is read from one
    cpu_before = client.run(time.process_time)
    with distributed.get_task_stream(client) as stream:
        t = time.perf_counter()
        values, _ = client.compute([flat, counts[:windows]], sync=True)
        wall = time.perf_counter() - t
    cpu = {w: c - cpu_before[w] for w, c in client.run(time.process_time).items()}
    assert np.all(np.isfinite(values))
    tasks = [d for d in stream.data if key_split(d["key"]) == key_split(task_layer)]
    task_wall = [sum(s["stop"] - s["start"] for s in d["startstops"] if s["action"] == "compute") for d in tasks]
    return {"wall_s": wall, "task_wall_s": task_wall, "worker_cpu_s": cpu}


def _worker_peak_rss_mib() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _worker_reference_gflops(rows: int = 1023, c: int = 150, lights: int = 1024, repeat: int = 200) -> float:
    """GFLOP/s (per CPU second) of the plain float32 product of one tile, (rows x c)(c x lights), single-threaded."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    A = rng.random((rows, c), dtype=np.float32)
    B = rng.random((c, lights), dtype=np.float32)
    out = np.empty((rows, lights), dtype=np.float32)
    with threadpool_limits(limits=1, user_api="blas"):
        np.matmul(A, B, out=out)
        t = time.process_time()
        for _ in range(repeat):
            np.matmul(A, B, out=out)
        dt = time.process_time() - t
    return 2.0 * rows * c * lights * repeat / dt / 1e9


def bench_paper(args) -> dict:
    """Time a fixed slice of row windows of one full-resolution pattern on a LocalCluster; extrapolate."""
    import distributed

    from relume.lighting.outofcore import open_stored_model
    from relume.lighting import as_light_batch
    from relume.lighting import block_rows_for

    path = Path(args.store)
    if not path.exists():
        write_paper_store(path, gamma=args.gamma)
    source = open_stored_model(path)
    L, _ = as_light_batch(np.random.default_rng(2).random(source.n).astype(np.float32), source.n, 3)  # one grey pattern
    block_rows = block_rows_for(source.n, 3)
    window_rows = args.window_blocks * block_rows
    windows_total = math.ceil(source.m / window_rows)
    cluster = distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None, processes=True)
    client = distributed.Client(cluster)
    try:
        timed = time_windows(source, L, client, block_rows=block_rows, window_rows=window_rows, windows=args.windows)
        rss = client.run(_worker_peak_rss_mib)
        ref = client.run(_worker_reference_gflops)  # both workers at once, as during the slice
    finally:
        client.close()
        cluster.close()
    wall = timed["wall_s"]
    task_wall = np.asarray(timed["task_wall_s"])
    mean_task, mean_cpu = float(task_wall.mean()), float(sum(timed["worker_cpu_s"].values()) / task_wall.size)
    flop_per_window = 2.0 * window_rows * source.lights.size * source.n + 2.0 * window_rows * source.n
    return {
        "part": "paper", "image": "1752x1168x3", "lights": "1024x768", "m": source.m, "n": source.n,
        "c": int(source.lights.size), "r": int(source.pixels.size), "gamma": source.gamma,
        "workers": args.workers, "block_rows": block_rows, "window_rows": window_rows, "windows_timed": args.windows,
        "windows_total": windows_total, "wall_s": wall, "task_wall_s": task_wall.tolist(),
        "worker_cpu_s": list(timed["worker_cpu_s"].values()),
        "mean_task_wall_s": mean_task, "mean_task_cpu_s": mean_cpu,
        "gflops_per_worker_wall": flop_per_window / mean_task / 1e9, "gflops_per_worker_cpu": flop_per_window / mean_cpu / 1e9,
        "reference_tile_gflops_per_worker_cpu": list(ref.values()),
        "ratio_cpu_to_plain_tile_products": float(np.mean(list(ref.values()))) / (flop_per_window / mean_cpu / 1e9),
        "worker_peak_rss_MiB": list(rss.values()),
        "EXTRAPOLATED_whole_image_s_this_machine": wall / args.windows * windows_total,
        "EXTRAPOLATED_whole_image_s_per_N_workers_from_cpu": {str(N): mean_cpu * windows_total / N for N in (1, 2, 8, 32, 128)},
        "total_flop": flop_per_window * windows_total,
    }


def bench_window(args) -> dict:
    """One paper-scale window in this process, single-threaded: setup (read C, R rows; the window's left factor) and compute.

    The stored model's rank-k form of Q is made when the store is opened, once for all windows."""
    from threadpoolctl import threadpool_limits

    from relume import lighting as render
    from relume.lighting.outofcore import open_stored_model, window_model

    path = Path(args.store)
    if not path.exists():
        write_paper_store(path, gamma=args.gamma)
    source = open_stored_model(path)
    L = np.random.default_rng(2).random((1, 1, source.n)).astype(np.float32)
    block_rows = render.block_rows_for(source.n, 3)
    rows = args.window_blocks * block_rows
    with threadpool_limits(limits=1, user_api="blas"):
        t, c = time.perf_counter(), time.process_time()
        model = window_model(source, 0, rows)
        model.block(0, 0)  # the window model's cached left factor, f(C) V (or f(C))
        setup = (time.perf_counter() - t, time.process_time() - c)
        out = np.empty((rows, 1), dtype=np.float32)
        t, c = time.perf_counter(), time.process_time()
        render.relight_rows(model, L, out, block_rows=block_rows, workers=1)
        compute = (time.perf_counter() - t, time.process_time() - c)
    tiles = args.window_blocks * math.ceil(source.n / render.light_tile_size(block_rows))
    ref = _worker_reference_gflops(rows=block_rows, c=source.lights.size, lights=render.light_tile_size(block_rows))
    flop = 2.0 * rows * source.lights.size * source.n
    return {"part": "window", "rows": rows, "block_rows": block_rows, "tiles": tiles,
            "setup_wall_s": setup[0], "setup_cpu_s": setup[1], "compute_wall_s": compute[0], "compute_cpu_s": compute[1],
            "cpu_ms_per_tile": compute[1] / tiles * 1e3, "gflops_cpu": flop / compute[1] / 1e9,
            "reference_tile_gflops_cpu": ref, "ratio_cpu_to_plain_tile_products": ref / (flop / compute[1] / 1e9)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("part", choices=["patterns", "point", "paper", "interp", "profile", "window"])
    p.add_argument("--dataset", help="interp: a rendered dataset (relume scene render NAME -o data/NAME.npz).")
    p.add_argument("--gamma", type=float, default=0.4, help="Kernel exponent of the synthetic model (1/γ = 2.5: a general power).")
    p.add_argument("--q", type=int, default=16)
    p.add_argument("--rank", type=int, default=16, help="Rank of the synthetic transport (patterns: the model's rank k follows it).")
    p.add_argument("--direct", action="store_true", help="patterns: without the rank-k form of Q (as a model of rank k = c).")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--store", default="/tmp/relume-paper.zarr", help="Paper-scale model store (written if missing, 3.7 GB).")
    p.add_argument("--windows", type=int, default=4, help="Row windows timed at paper scale.")
    p.add_argument("--window-blocks", type=int, default=2, help="Blocks of rows per window (task).")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    record = {"patterns": bench_patterns, "point": bench_point, "paper": bench_paper, "interp": bench_interp, "profile": bench_profile, "window": bench_window}[args.part](args)
    print(json.dumps(record))


if __name__ == "__main__":
    main()
