"""The inverse kernel map's fractional power: ``np.power`` against ``exp(p · log x)``.

Every entry of a reconstructed block needs ``max(k, 0)^{1/γ}`` (section 3.2), so this elementwise
power bounds how close relighting and reconstruction come to their two matrix products (issues 2
and 6). Both forms run here on the same float32 block, one core, with the block product
``(b x c)(c x n)`` of the benchmarks as the reference; the maximum relative difference between the
two forms is printed too.

    .venv/bin/python benchmarks/bench_power.py [--gamma 0.4] [--repeat 30]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_limits

from relume.core.kernel import power_inplace


def ns_per_entry(f, size: int, repeat: int) -> float:
    f()
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best / size * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gamma", type=float, default=0.4)
    ap.add_argument("--rows", type=int, default=256, help="block rows (nystrom.BLOCK_ROWS)")
    ap.add_argument("--lights", type=int, default=4096)
    ap.add_argument("--samples", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    x = rng.random((args.rows, args.lights), dtype=np.float32)
    x[::7] = 0.0
    p = 1.0 / args.gamma
    y = np.empty_like(x)
    A = rng.random((args.rows, args.samples), dtype=np.float32)
    B = rng.random((args.samples, args.lights), dtype=np.float32)

    def numpy_power():
        np.power(x, np.float32(p), out=y)

    def relume_power():
        np.copyto(y, x)
        power_inplace(y, p)

    def copy_only():
        np.copyto(y, x)

    def product():
        np.matmul(A, B, out=y)

    with threadpool_limits(limits=1, user_api="blas"):
        t = {name: ns_per_entry(f, x.size, args.repeat)
             for name, f in [("np_power", numpy_power), ("power_inplace", relume_power),
                             ("copy", copy_only), ("block_product", product)]}
    ref = np.power(x, np.float32(p))
    relume_power()
    nz = ref > 0
    t["power_inplace_minus_copy"] = t["power_inplace"] - t["copy"]
    result = {"gamma": args.gamma, "ns_per_entry": t,
              "speedup_vs_np_power": t["np_power"] / t["power_inplace_minus_copy"],
              "power_over_block_product": t["power_inplace_minus_copy"] / t["block_product"],
              "max_relative_difference": float(np.max(np.abs(y[nz] - ref[nz]) / ref[nz])),
              "zeros_kept": bool(np.all(y[~nz] == 0))}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
