"""Viewer benchmark (issue 14): frame times and time to first image in headless Chromium.

Models (synthetic, ``relume.evaluation.synthetic_models.lowrank_samples``, γ = γ0 = 0.5):

- the speed model: 512x384 RGB, 32x32 lights, 60 sampled pixels and lights, rank k = 45 (the
  rank-k form ``f(C) V``, ``Z``);
- the load model: 512x384 RGB, 32x32 lights, 16 sampled, rank 12: about 50 MB of files.

Measured, each served by ``relume view``'s server on 127.0.0.1:

- frame time of a moving point light (4 lit lights): relight passes, resolve, display, finished
  on the GPU (``gl.finish`` and a one-pixel read), median of ``--frames`` positions;
- frame time of a full-plane area light (all 1024 lights, 16 passes of 64), median of ``--area``;
- time to first image: page load to the first relit, auto-exposed image (download, textures,
  shaders, relight), measured by the page and from the test's ``goto``.

And the precision of each texture in half floats (why ``columns.bin`` is half and the rest float32):
eq 15's norm ratio of the numpy emulation of the shaders (``relume.viewer.pack.relight_packed``)
with one factor rounded to float16, against float32.

    python benchmarks/bench_viewer.py [--frames 20] [--area 1] [--skip-speed]

The output names the browser and the GPU (WebGL renderer string). On a machine without a GPU
Chromium runs WebGL2 on SwiftShader (the CPU); a desktop GPU is one to three orders of
magnitude faster.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from relume.core.linalg import Truncation
from relume.core.method import fit
from relume.evaluation.synthetic_models import lowrank_samples
from relume.io.models import save_model
from relume.lighting.lights import PointLight, point_lights_vector
from relume.viewer.export import load_packed
from relume.viewer.pack import pack_model, relight_packed
from relume.viewer.server import make_server, url_of

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]


def make_model(rank: int, samples: int, seed: int = 0):
    """A 512x384 model whose blocks use the rank-``rank`` form (the fit keeps every singular value
    above float32 round-off; ``rank`` then sets the k of ``Q = V Z``, as a fit that kept ``rank`` would)."""
    s = lowrank_samples(image_shape=(384, 512, 3), light_shape=(32, 32), pixels=samples, lights=samples, rank=rank,
                        gamma0=0.5, seed=seed)
    return replace(fit(s, gamma=0.5, truncation=Truncation("relative", 1e-9)), rank=rank)


def small_model():
    """The browser tests' grid model: 16x12 px, 8x10 lights, γ = 0.25 (the tests' synthetic transport)."""
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.evaluation.synthetic import synthetic_transport

    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=3)
    return fit(uniform_random_samples(MatrixRig(T), 20, seed=1), gamma=0.25, truncation=Truncation("relative", 1e-6))


def precision(model, label: str) -> None:
    """Eq 15 norm ratio of the relit image with one texture in half floats, against all float32."""
    exact = pack_model(model, half=False)
    j = int(model.lights[0])
    Ly, Lx = model.light_shape
    at_sampled = PointLight((j % Lx + 0.5) / Lx, (j // Lx + 0.5) / Ly)
    lightings = {"off-grid point": point_lights_vector([PointLight(0.37, 0.61)], model.light_shape, 3),
                 "sampled grid": point_lights_vector([at_sampled], model.light_shape, 3),
                 "full-plane": np.ones((1, model.n), np.float32)}
    for name, L in lightings.items():
        ref = relight_packed(exact, L)
        parts = []
        for texture in ("columns.bin", "left.bin", "right.bin"):
            p = pack_model(model, half=False)
            p.arrays[texture] = p.arrays[texture].astype(np.float16).astype(np.float32)
            err = np.linalg.norm(relight_packed(p, L) - ref) / np.linalg.norm(ref)
            parts.append(f"{texture.split('.')[0]} {err:.2e}")
        print(f"  {label}, {name} light: half-float error (eq 15) " + ", ".join(parts))


def serve(path):
    srv = make_server(load_packed(path), port=0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


def first_image(browser, url):
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    t0 = time.perf_counter()
    page.goto(url)
    page.evaluate("window.relume.debug.ready")
    wall = time.perf_counter() - t0
    inside = page.evaluate("window.relume.state.firstImageMs") / 1e3
    parts = page.evaluate("window.relume.state.timings")
    print("  first image: " + ", ".join(f"{k} {v / 1e3:.2f} s" for k, v in parts.items()))
    return page, wall, inside


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20, help="point-light positions timed")
    ap.add_argument("--area", type=int, default=1, help="full-plane area-light evaluations timed (0: none)")
    ap.add_argument("--skip-speed", action="store_true", help="only the precision table")
    args = ap.parse_args()
    load_avg = lambda: "load average %.1f" % os.getloadavg()[0]  # noqa: E731
    print(f"machine: {os.cpu_count()} CPU cores, shared with other jobs while measured ({load_avg()} at the start); "
          "no GPU unless the renderer says so")
    t0 = time.perf_counter()
    speed = make_model(45, 60)
    load = make_model(12, 16, seed=1)
    print(f"models made in {time.perf_counter() - t0:.1f} s: speed k={speed.rank} ({pack_model(speed).nbytes / 1e6:.0f} MB packed), "
          f"load k={load.rank} ({pack_model(load).nbytes / 1e6:.0f} MB packed)")
    precision(small_model(), "test model 16x12, gamma 0.25")
    precision(load, f"load model 512x384, gamma 0.5, k={load.rank}")
    if args.skip_speed:
        return
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        save_model(Path(tmp) / "speed.zarr", speed)
        save_model(Path(tmp) / "load.zarr", load)
        servers = [serve(Path(tmp) / "load.zarr"), serve(Path(tmp) / "speed.zarr")]
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            print(f"browser: Chromium {browser.version} (headless, playwright)")
            page, wall, inside = first_image(browser, url_of(servers[0]))
            print(f"GPU (WebGL renderer): {page.evaluate('window.relume.debug.renderer()')}")
            print(f"time to first image, load model ({pack_model(load).nbytes / 1e6:.0f} MB): {wall:.2f} s from goto, "
                  f"{inside:.2f} s in the page (goal <= 2 s)")
            page.close()
            page, wall, inside = first_image(browser, url_of(servers[1]))
            print(f"time to first image, speed model ({pack_model(speed).nbytes / 1e6:.0f} MB): {wall:.2f} s from goto, "
                  f"{inside:.2f} s in the page")
            ms = page.evaluate(f"window.relume.debug.timeFrames({args.frames}, "
                               "i => [{x: 0.5 + 0.4 * Math.cos(i / 3), y: 0.5 + 0.4 * Math.sin(i / 3)}])")
            med = statistics.median(ms)
            print(f"point light, 512x384 RGB, k={speed.rank}: median {med:.1f} ms per frame ({1e3 / med:.1f} fps), "
                  f"min {min(ms):.1f}, max {max(ms):.1f} over {len(ms)} positions ({load_avg()})")
            groups = {}
            for g in (1, 4, 8):  # lights per read of the left factor, compared on pages open side by side
                other = browser.new_page()
                other.goto(url_of(servers[1]) + f"?group={g}")
                other.evaluate("window.relume.debug.ready")
                groups[g] = other
            times = {g: [] for g in groups}
            for _ in range(3):  # interleaved rounds, so that a change of load hits every variant alike
                for g, other in groups.items():
                    times[g] += other.evaluate("window.relume.debug.timeFrames(3, "
                                               "i => [{x: 0.5 + 0.4 * Math.cos(i / 3), y: 0.5 + 0.4 * Math.sin(i / 3)}])")
            print("point light by lights per left-factor read (?group=N): " +
                  ", ".join(f"{g}: {statistics.median(t):.0f} ms" for g, t in times.items()) + f" ({load_avg()})")
            for other in groups.values():
                other.close()
            if not args.area:
                browser.close()
                return
            # every light at unit power (a 32x32 pattern of ones), evaluated in full once per timing
            page.evaluate("window.relume.state.pattern = {h: 32, w: 32, k: 1, data: new Float32Array(1024).fill(1)}")
            ms = page.evaluate(f"window.relume.debug.timeFrames({args.area}, i => [])")
            passes = page.evaluate("window.relume.state.passCount")
            full = statistics.median(ms)
            print(f"full-plane area light, 32x32 = 1024 lights, k={speed.rank}: median {full / 1e3:.2f} s per image, "
                  f"{passes} passes of up to 64 lights shown progressively ({full / passes:.0f} ms per pass; {load_avg()})")
            browser.close()
        for s in servers:
            s.shutdown()
            s.server_close()


if __name__ == "__main__":
    main()
