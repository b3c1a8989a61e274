"""What a pattern costs on the virtual rig (issue 29): one light pattern's render against one column's,
one pixel pattern's against one row's, as ratios measured in the same run on the same rig.

For each built-in scene, at the size given: after one warm-up render of each kind (Mitsuba's kernel
compilation, once per loaded scene, is not counted), ``--repeats`` renders of a column, a one-dot
light pattern (the pattern machinery alone: it traces the paths of that dot's column), a dense random
light pattern, a row and a dense random pixel pattern, interleaved in an order shuffled every round,
so that load from other work on the machine falls on all kinds alike. Each pattern is a new one (new
texture data, the same compiled kernel). Also printed: the first render of each kind (load and
compile included).

    .venv/bin/python benchmarks/bench_patterns.py --size 32x24 --lights 16x16 --spp 32

The ratios are of CPU time (``time.process_time``: every thread of this process), which other work on
a shared machine disturbs far less than wall-clock time; compare within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from relume.capture.rigs.mitsuba import MitsubaRig
from relume.scenes import SCENES
from relume.sizes import parse_size


def _timed(f) -> tuple[float, float]:
    """Wall-clock and CPU seconds (all of this process's threads: Dr.Jit's pool included) of ``f()``."""
    t0, c0 = time.perf_counter(), time.process_time()
    f()
    return time.perf_counter() - t0, time.process_time() - c0


def bench_scene(name: str, size, lights, spp: int, repeats: int, seed: int = 0) -> dict:
    rig = MitsubaRig(name, size=size, lights=lights, spp=spp, seed=seed)
    H, W, _ = rig.image_shape
    rng = np.random.default_rng(seed)
    lights_ = rng.integers(0, rig.n_lights, repeats + 1)
    pixels = rng.integers(0, H * W, repeats + 1)
    def one_dot(i):
        X = np.zeros((1, rig.n_lights))
        X[0, lights_[i]] = 1.0
        return rig.patterns(X.reshape((1,) + tuple(rig.light_shape)))

    kinds = {"column": lambda i: rig.columns(lights_[i:i + 1]),
             "one_dot": one_dot,
             "pattern": lambda i: rig.patterns(rng.random((1,) + tuple(rig.light_shape))),
             "row": lambda i: rig.rows(pixels[i:i + 1]),
             "pixel_pattern": lambda i: rig.pixel_patterns(rng.random((1, H, W)))}
    first = {k: _timed(lambda: f(0))[0] for k, f in kinds.items()}
    times = {k: [] for k in kinds}
    order = list(kinds)
    for i in range(1, repeats + 1):
        for k in rng.permutation(order):
            times[k].append(_timed(lambda: kinds[k](i)))
    sec = {k: float(np.median([t[0] for t in v])) for k, v in times.items()}
    cpu = {k: float(np.median([t[1] for t in v])) for k, v in times.items()}
    return {"scene": name, "image": [W, H], "light_shape": list(rig.light_shape), "spp": spp, "repeats": repeats,
            "seconds": sec, "cpu_seconds": cpu, "first_seconds": first,
            "one_dot_over_column": cpu["one_dot"] / cpu["column"], "pattern_over_column": cpu["pattern"] / cpu["column"],
            "pixel_pattern_over_row": cpu["pixel_pattern"] / cpu["row"]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="32x24")
    ap.add_argument("--lights", default="16x16")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=8, help="renders of each kind timed (the median is printed)")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    size, lights = parse_size(args.size, "size"), parse_size(args.lights, "lights")
    results = []
    print(f"size {args.size}, lights {args.lights} (marble: the pixels), spp {args.spp}, median of {args.repeats}", file=sys.stderr)
    print("cpu s: median CPU seconds of one render (all threads); ratios of those; wall s: median wall-clock", file=sys.stderr)
    print(f"{'scene':<16} {'cpu s/col':>9} {'dot/col':>8} {'pat/col':>8} {'cpu s/row':>9} {'pix/row':>8} "
          f"{'wall s/col':>10} {'wall s/pat':>10} {'1st col':>8} {'1st pat':>8}", file=sys.stderr)
    for name in args.scenes.split(","):
        r = bench_scene(name, size, lights, args.spp, args.repeats)
        results.append(r)
        s, c, f = r["seconds"], r["cpu_seconds"], r["first_seconds"]
        print(f"{name:<16} {c['column']:>9.3f} {r['one_dot_over_column']:>8.2f} {r['pattern_over_column']:>8.2f} {c['row']:>9.3f} "
              f"{r['pixel_pattern_over_row']:>8.2f} {s['column']:>10.3f} {s['pattern']:>10.3f} {f['column']:>8.2f} {f['pattern']:>8.2f}",
              file=sys.stderr, flush=True)
    if args.json:
        json.dump(results, sys.stdout)
        print()


if __name__ == "__main__":
    main()
