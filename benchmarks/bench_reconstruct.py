"""Engine benchmark (issue 2): full reconstruction and relighting against plain float32 products.

At m = 128·128·3, n = 64·64, 150 sampled pixels (450 rows) and 150 lights, γ = 0.4:

- full reconstruction ``Model.matrix()`` (product, f⁻¹, measured entries put back) against the
  (m x c)(c x n) float32 product through the same BLAS (labelled: the model does rank-k work,
  k <= 20 here, so this reference is the product of the factors' full width c = 150);
- ``Model.matrix()`` against its own unavoidable parts measured in the same run (issue 17, goal
  <= 1.2x): the rank-k product (m x k)(k x n) and one exp/log pass (``exp(p · log x)``, the power
  of f⁻¹) over the m x n float32 entries;
- ``Model.relight_flat(L)`` for q = 16 light vectors against that product plus the (m x n)(n x q) one;
- relight's peak memory (tracemalloc: numpy reports its allocations) against factors + 256 MiB.

Each time is the best of ``--repeat`` runs, the reference measured in the same process.

    python benchmarks/bench_reconstruct.py [--repeat 3] [--size 128x128]
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np

from relume.core.linalg import Truncation
from relume.core.method import fit
from relume.core.samples import Samples


def best_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def synthetic_samples(H: int, W: int, Ly: int, Lx: int, r: int, c: int, seed: int = 0) -> Samples:
    """Samples of a non-negative rank-20 matrix at the given shapes (values in [0, 1])."""
    rng = np.random.default_rng(seed)
    m, n, C = H * W * 3, Ly * Lx, 3
    pixels = np.sort(rng.choice(H * W, r, replace=False))
    lights = np.sort(rng.choice(n, c, replace=False))
    U = rng.uniform(0, 1, (m, 20)).astype(np.float32)
    V = rng.uniform(0, 1, (20, n)).astype(np.float32)
    columns = U @ V[:, lights]
    rows_idx = (pixels[:, None] * C + np.arange(C)).ravel()
    rows = U[rows_idx] @ V
    scale = max(columns.max(), rows.max())
    return Samples(columns / scale, rows / scale, pixels, lights, (H, W, C), (Ly, Lx))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--size", default="128x128", help="image WxH")
    ap.add_argument("--lights", default="64x64", help="light grid LXxLY")
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--q", type=int, default=16)
    ap.add_argument("--gamma", type=float, default=0.4)
    args = ap.parse_args()
    W, H = (int(v) for v in args.size.split("x"))
    Lx, Ly = (int(v) for v in args.lights.split("x"))
    s = synthetic_samples(H, W, Ly, Lx, args.samples, args.samples)
    model = fit(s, gamma=args.gamma, truncation=Truncation("relative", 1e-2))
    m, n, c, q = model.m, model.n, len(model.lights), args.q
    _ = model.kernel_columns  # factors are computed once, before timing (they belong to the model)
    fC = model.kernel_columns
    Q = model.coefficients[0]
    L = np.random.default_rng(1).uniform(0, 1, (n, q)).astype(np.float32)
    K = np.empty((m, n), dtype=np.float32)

    t_mc_cn = best_time(lambda: np.matmul(fC, Q, out=K), args.repeat)
    from relume.core.kernel import power_inplace
    from relume.core.nystrom import run_blocks, BLOCK_ROWS, rank_k_factors

    low = model.factors if model.factors is not None else rank_k_factors(model.coefficients, model.rank)
    k = 0 if low is None else low[1].shape[0]
    if low is not None:  # the rank-k product and one exp/log pass, blockwise on all cores as the model runs them
        Lk, Z = model.kernel_columns @ low[0], low[1]  # the rank-k form's left factor, scale^γ f(C) V
        bounds = [(a, min(a + BLOCK_ROWS, m)) for a in range(0, m, BLOCK_ROWS)]
        t_rank_k = best_time(lambda: run_blocks(lambda a, b: np.matmul(Lk[a:b], Z, out=K[a:b]), bounds), args.repeat)
        np.abs(K, out=K)
        t_power = best_time(lambda: run_blocks(lambda a, b: power_inplace(K[a:b], 1.0 / args.gamma), bounds), args.repeat)
    t_mn_nq = best_time(lambda: K @ L, args.repeat)
    # Both write into the same preallocated (m, n) buffer, so neither pays for fresh pages.
    t_matrix = best_time(lambda: model.matrix(out=K), args.repeat)
    K = None  # the (m, n) buffer is freed before the relight is timed
    t_relight = best_time(lambda: model.relight_flat(L), args.repeat)

    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    model.relight_flat(L)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    factors = model.nbytes

    print(f"shapes: m={m} (H={H} W={W} C=3), n={n}, c={c}, r={len(model.pixels)} pixels, q={q}, gamma={args.gamma}")
    print(f"reference (m x c)(c x n) float32 product : {t_mc_cn * 1e3:8.1f} ms")
    print(f"reference (m x n)(n x q) float32 product : {t_mn_nq * 1e3:8.1f} ms")
    print(f"full reconstruction Model.matrix()       : {t_matrix * 1e3:8.1f} ms  ratio {t_matrix / t_mc_cn:5.2f}x to the c = {c} product (goal <= 1.5x)")
    if low is not None:
        print(f"unavoidable: rank-k (m x k)(k x n), k={k:<3}  : {t_rank_k * 1e3:8.1f} ms")
        print(f"unavoidable: one exp/log pass over m x n  : {t_power * 1e3:8.1f} ms")
        print(f"Model.matrix() / unavoidable parts       : {t_matrix / (t_rank_k + t_power):5.2f}x (goal <= 1.2x)")
    import os
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (shared with other work when above the core count)")
    print(f"relight Model.relight_flat(L), q={q:<3}     : {t_relight * 1e3:8.1f} ms  ratio {t_relight / (t_mc_cn + t_mn_nq):5.2f}x (goal <= 1.5x)")
    print(f"relight peak memory beyond the model     : {peak / 2**20:8.1f} MiB (factors {factors / 2**20:.1f} MiB; goal <= 256 MiB extra)")


if __name__ == "__main__":
    main()
