"""Equal images against a clean truth: noisy captures on the virtual rig, scored against test lights rendered with 64x the paths.

Usage::

    python benchmarks/bench_clean_truth.py [--scenes shadow,interreflection,general,caustic,marble]
        [--spp 64] [--independent-noise] [--budgets 100,200,300,400] [--trials 2]
        [--methods interpolation,kernel-interpolation,kernel-nystrom,default,smooth-nystrom]
        [--row-spp N] [--truth-spp 4096] [--test-lights 48] [--size 48x36] [--lights 32x32] [--json OUT]
        [--noise-lights 8] [--noise-only]
    python benchmarks/bench_clean_truth.py --from-json OUT.json [--per-trial]   # the estimate's summary of a saved run

The tables of ``bench_budget.py`` simulate captures on one rendered dataset and score them on its
own unsampled entries: the captures and the truth are the same render, so they share its Monte
Carlo noise (one sampler seed for every column makes that noise alike from light to light, and
rows record it like structure). Here, as a user's capture would be, every method renders its
columns and rows on the rig at ``--spp`` (``relume evaluate --rig scene:NAME,...,spp=N``), and is
scored (eq 15 of Wang et al. 2009, with its 95 % bootstrap interval over the test lights) against
a partial truth of ``--test-lights`` columns rendered at ``--truth-spp`` with another seed
(``relume scene render NAME --test-lights K --spp 4096 --seed 7``; rendered here into
``data/clean/`` when missing). The truth's own noise is printed by ``bench_noise_floor.py`` on it.
The symmetric scene (``marble``: its lights are its pixels) is run at 24x18 px, every image a
column and a row (``evaluate --rig --budget`` on a symmetric rig). The pattern methods
(``--methods ...,hadamard,arnoldi,compressive``) render every image under a light pattern on the
rig (``rig.patterns``; Arnoldi also pixel patterns); their images are not kept in the cache.

Rendered images are kept in ``data/clean/cache-*.npz`` (one per scene and capture setting), so a
second run with other methods or budgets renders nothing it rendered before. For every scene and
budget it prints each method's error and estimate, and each method's error over the better of
interpolation and kernel Nyström. First, per scene, one capture's own noise: ``--noise-lights``
test lights rendered on the rig, against the truth (``--noise-only``: that and nothing else).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from relume.capture.acquisition import check_truth_for_rig
from relume.capture.sampling import take_samples
from relume.capture.rigs.registry import open_rig
from relume.evaluation.rig_budget import CachingRig, evaluate_budgets_on_rig
from relume.evaluation.trials import budget_lights, budget_pixels, budget_split, light_coordinates_of
from relume.io.datasets import load_truth
from relume.scenes import SCENES

#: Where the truths and the render caches go (git-ignored).
CLEAN_DIR = os.path.join("data", "clean")
#: The truth's sampler seed: any seed but the rig's (0), so its noise is independent of the captures'.
TRUTH_SEED = 7
METHODS = "interpolation,kernel-interpolation,kernel-nystrom,default,smooth-nystrom"


#: The symmetric scene's image (its lights are its pixels), as in the README's equal-images table.
SYMMETRIC_SIZE = "24x18"


def truth_path(scene: str, size: str, lights: str | None, spp: int, test_lights: int) -> str:
    grid = f"-{lights}" if lights else ""
    return os.path.join(CLEAN_DIR, f"{scene}-{size}{grid}-truth-{spp}spp-seed{TRUTH_SEED}-K{test_lights}.npz")


def render_truth(scene: str, size: str, lights: str | None, spp: int, test_lights: int) -> str:
    """The partial truth's path, rendered by ``relume scene render --test-lights`` if missing
    (``lights`` None: a symmetric scene, whose lights are its pixels)."""
    path = truth_path(scene, size, lights, spp, test_lights)
    if not os.path.exists(path):
        t0 = time.perf_counter()
        grid = ["--lights", lights] if lights else []
        subprocess.run([sys.executable, "-m", "relume.cli", "scene", "render", scene, *grid, "--size", size,
                        "--spp", str(spp), "--seed", str(TRUTH_SEED), "--test-lights", str(test_lights), "-o", path],
                       check=True)
        print(f"{scene}: rendered the truth ({test_lights} test lights, {spp} spp) in {time.perf_counter() - t0:.0f} s")
    return path


def load_cache(path: str, cached: CachingRig, *, rows: bool = True) -> None:
    """Fill ``cached`` with the images a previous run rendered (``c<light>``, ``r<pixel>`` and the
    columns' noise variances ``n<light>``; ``rows`` False: the columns only)."""
    if os.path.exists(path):
        with np.load(path) as z:
            cached.preload(columns={int(k[1:]): z[k] for k in z.files if k[0] == "c"},
                           rows={int(k[1:]): z[k] for k in z.files if k[0] == "r"} if rows else None,
                           noise={int(k[1:]): z[k] for k in z.files if k[0] == "n"})


def save_cache(path: str, cached: CachingRig) -> None:
    """Write every image ``cached`` holds, atomically."""
    columns, rows = cached.images()
    arrays = ({f"c{j}": a for j, a in columns.items()} | {f"r{p}": a for p, a in rows.items()}
              | {f"n{j}": a for j, a in cached.noise().items()})
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def capture_noise(cached: CachingRig, truth, count: int) -> float:
    """eq 15's ratio of one capture against the truth, ``||C - T|| / ||T||``, over the truth's
    first ``count`` test lights rendered on the rig: the noise a capture brings (kept in the cache)."""
    lights = truth.lights[:count]
    captured = np.asarray(cached.columns(lights), dtype=np.float64).reshape(lights.size, -1).T
    clean = np.asarray(truth.column_matrix()[:, : lights.size], dtype=np.float64)
    return float(np.linalg.norm(captured - clean) / np.linalg.norm(clean))


def open_clean_rig(scene: str, *, spp: int, independent_noise: bool, size: str = "48x36", lights: str = "32x32",
                   truth_spp: int = 4096, test_lights: int = 48, row_spp: int | None = None):
    """``(spec, opened, cached, truth, cache_path)`` for a scene: the rig spec at ``spp``, the rig
    opened, wrapped in a :class:`CachingRig` filled from its cache file, and the clean partial truth
    (rendered if missing, checked against the rig). A symmetric scene is taken at
    :data:`SYMMETRIC_SIZE` with its pixels as its lights. ``row_spp``: the rows' paths per entry
    (the rig's ``row_spp``; None: as many paths per row as a column traces)."""
    size, lights = (SYMMETRIC_SIZE, None) if SCENES[scene].symmetric else (size, lights)
    tpath = render_truth(scene, size, lights, truth_spp, test_lights)
    spec = (f"scene:{scene}" + (f",lights={lights}" if lights else "") + f",size={size},spp={spp}"
            + (f",row_spp={row_spp}" if row_spp and not SCENES[scene].symmetric else "")
            + (",independent_noise=1" if independent_noise else ""))
    opened = open_rig(spec)
    truth = load_truth(tpath)
    check_truth_for_rig(truth, opened.rig, where=f"truth {tpath!r}", rig_description=opened.description)
    def cache_file(rows: str) -> str:
        return os.path.join(CLEAN_DIR, f"cache-{scene}-{size}-{lights or 'symmetric'}-{spp}spp{rows}"
                            f"{'-independent-2pass' if independent_noise else ''}.npz")

    cached = CachingRig(opened.rig)
    cache_path = cache_file("")
    if row_spp and not SCENES[scene].symmetric:  # the columns do not depend on the rows' paths
        load_cache(cache_path, cached, rows=False)
        cache_path = cache_file(f"-rows{row_spp}spp")
    load_cache(cache_path, cached)
    return spec, opened, cached, truth, cache_path


def add_trial_arguments(ap: argparse.ArgumentParser, *, scenes: str) -> None:
    """The options of the one-budget benchmarks on these captures: ``--scenes``, ``--spp``,
    ``--independent-noise``, ``--budget`` and ``--seed`` (one trial)."""
    ap.add_argument("--scenes", default=scenes)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--independent-noise", action="store_true")
    ap.add_argument("--row-spp", type=int, default=None, help="The rows' paths per entry (default: a column's paths per row).")
    ap.add_argument("--budget", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)


def trial_samples(rig, opened, images: int, *, seed: int, rows: int | None = None):
    """``(samples, coordinates)`` of one Nyström budget trial on ``rig`` (a :class:`CachingRig`), as
    ``evaluate --budget`` takes them: ``rows`` pixels at random (:func:`budget_split`'s share by
    default) and ``images - rows`` lights of the Sobol sequence; the lights' coordinates ``(n, d)``."""
    H, W, C = rig.image_shape
    shape = tuple(rig.light_shape)
    r = budget_split(images)[0] if rows is None else int(rows)
    samples = take_samples(rig, budget_pixels((H, W, C), r, seed=seed),
                           budget_lights(shape, images - r, seed=seed, light_positions=opened.light_positions))
    return samples, light_coordinates_of(shape, opened.light_positions)


def estimate_summary(results: list[dict]) -> dict:
    """Per method, over every trial of ``results`` (``evaluate_budgets_on_rig``'s records): how often
    the estimate is within 1.5x of the clean-truth error, how often its interval covers it (trials
    that record one), how often it meets the truth's own 95 % interval over its few test lights
    (``overlaps``: the clean error is itself measured on ``--test-lights`` lights), how often the
    held-out estimate against the measured entries was within 1.5x, and the range of estimate / error."""
    out: dict = {}
    for r in results:
        for t in r["trials"]:
            m = r["method"]
            e, est = t["relative_error"], t.get("estimated_error")
            if est is None or not np.isfinite(est) or e <= 0:
                continue
            o = out.setdefault(m, {"trials": 0, "within": 0, "covered": 0, "overlaps": 0, "intervals": 0, "holdout_within": 0,
                                   "ratios": [], "noise": []})
            o["trials"] += 1
            o["within"] += int(1 / 1.5 <= est / e <= 1.5)
            o["ratios"].append(est / e)
            h = t.get("holdout_error", est)
            o["holdout_within"] += int(h is not None and 1 / 1.5 <= h / e <= 1.5)
            iv = t.get("estimated_error_interval")
            if iv and iv[0] is not None and iv[1] is not None:
                o["intervals"] += 1
                o["covered"] += int(iv[0] <= e <= iv[1])
                tv = t.get("relative_error_interval")
                o["overlaps"] += int(bool(tv) and tv[0] is not None and iv[0] <= tv[1] and tv[0] <= iv[1])
            if t.get("estimated_noise") is not None:
                o["noise"].append(t["estimated_noise"])
    return out


def print_estimate_summary(results: list[dict], label: str = "") -> None:
    for m, o in estimate_summary(results).items():
        cov = (f"interval (90 %) covers it in {o['covered']} of {o['intervals']} (meets its 95 % interval over the "
               f"test lights in {o['overlaps']})" if o["intervals"] else "no interval")
        noise = f"; estimated noise {min(o['noise']):.3f}-{max(o['noise']):.3f}" if o["noise"] else ""
        print(f"{label}{m}: estimate within 1.5x of the clean error in {o['within']} of {o['trials']} trials "
              f"(est/err {min(o['ratios']):.2f}-{max(o['ratios']):.2f}; the held-out estimate against the measured "
              f"entries: {o['holdout_within']}), {cov}{noise}")


def trial_rows(results: list[dict]) -> list[dict]:
    """Per trial of ``results`` (``evaluate_budgets_on_rig``'s records) with an estimate: the method
    (and, for ``default``, what it chose), images, seed, the clean error and its 95 % interval over
    the test lights, the estimate, ``ratio`` (estimate / clean error), its 90 % interval and
    ``covers`` (the interval holds the clean error; None without an interval)."""
    out = []
    for r in results:
        for t in r["trials"]:
            e, est = t["relative_error"], t.get("estimated_error")
            if est is None or not np.isfinite(est) or e <= 0:
                continue
            iv = t.get("estimated_error_interval") or [None, None]
            has = iv[0] is not None and iv[1] is not None
            out.append({"method": r["method"], "chosen": t.get("method", r["method"]), "images": r["images"],
                        "seed": t.get("seed"), "error": e, "error_interval": t.get("relative_error_interval"),
                        "estimate": est, "ratio": est / e, "interval": iv if has else None,
                        "covers": bool(iv[0] <= e <= iv[1]) if has else None, "noise": t.get("estimated_noise")})
    return out


def print_trials(results: list[dict], label: str = "") -> None:
    """One line per trial (:func:`trial_rows`)."""
    f = lambda x: "   -  " if x is None else f"{x:6.3f}"  # noqa: E731
    for t in trial_rows(results):
        tv = t["error_interval"] or [None, None]
        iv = t["interval"] or [None, None]
        cov = "-" if t["covers"] is None else ("yes" if t["covers"] else "NO")
        print(f"{label}{t['method']:<15} {t['chosen']:<21} {t['images']:>4} {t['seed']!s:>3}  clean {t['error']:.3f} "
              f"[{f(tv[0])}, {f(tv[1])}]  est {t['estimate']:.3f} [{f(iv[0])}, {f(iv[1])}]  "
              f"est/err {t['ratio']:.2f}  covers {cov:<3}  noise {f(t['noise'])}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="shadow,interreflection,general,caustic,marble")
    ap.add_argument("--spp", type=int, default=64, help="The captures' samples per pixel (the rig's default: 64).")
    ap.add_argument("--independent-noise", action="store_true", help="A seed per image (camera-like noise).")
    ap.add_argument("--budgets", default="100,200,300,400")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--methods", default=METHODS)
    ap.add_argument("--row-spp", type=int, default=None,
                    help="The rows' paths per entry (the rig's row_spp; default: as many paths per row as a column).")
    ap.add_argument("--truth-spp", type=int, default=4096)
    ap.add_argument("--test-lights", type=int, default=48)
    ap.add_argument("--size", default="48x36")
    ap.add_argument("--lights", default="32x32")
    ap.add_argument("--json", default=None)
    ap.add_argument("--noise-lights", type=int, default=8,
                    help="Test lights rendered on the rig to measure one capture's noise (default 8).")
    ap.add_argument("--noise-only", action="store_true", help="Measure the captures' noise, and evaluate nothing.")
    ap.add_argument("--from-json", default=None, help="Print the estimate's summary of a saved --json run, and nothing else.")
    ap.add_argument("--per-trial", action="store_true", help="With --from-json: also one line per trial (estimate / clean error, covered).")
    a = ap.parse_args(argv)
    if a.from_json:
        with open(a.from_json) as fh:
            saved = json.load(fh)
        every = []
        for scene, res in saved.items():
            if a.per_trial:
                print_trials(res.get("results", []), f"{scene:<16}")
            print_estimate_summary(res.get("results", []), f"{scene}: ")
            every += res.get("results", [])
        print_estimate_summary(every, "all scenes: ")
        return 0
    print(f"machine: {os.cpu_count()} cores, no GPU (timings indicative only); captures at {a.spp} spp, "
          f"{'independent' if a.independent_noise else 'frozen (one seed for every image)'} noise; "
          f"truths at {a.truth_spp} spp, seed {TRUTH_SEED}, {a.test_lights} test lights; rows at "
          f"{f'{a.row_spp} paths per entry' if a.row_spp else 'a column' + chr(39) + 's paths per row'}")
    os.makedirs(CLEAN_DIR, exist_ok=True)
    budgets = [int(b) for b in a.budgets.split(",")]
    methods = a.methods.split(",")
    out = {}
    for scene in a.scenes.split(","):
        symmetric = SCENES[scene].symmetric
        spec, opened, cached, truth, cache_path = open_clean_rig(
            scene, spp=a.spp, independent_noise=a.independent_noise, size=a.size, lights=a.lights,
            truth_spp=a.truth_spp, test_lights=a.test_lights, row_spp=a.row_spp)
        noise = capture_noise(cached, truth, a.noise_lights)
        print(f"{spec}: one capture against the truth, over {min(a.noise_lights, truth.lights.size)} test lights: "
              f"{noise:.3f}")
        if a.noise_only:
            save_cache(cache_path, cached)
            out[scene] = {"capture_noise": noise}
            if a.json:
                with open(a.json, "w") as fh:
                    json.dump(out, fh)
            continue
        before = cached.rendered_columns + cached.rendered_rows
        t0 = time.perf_counter()
        ev = evaluate_budgets_on_rig(cached, truth, budgets, methods=methods, trials=a.trials, seed=0,
                                     light_positions=opened.light_positions, name=spec, truth_path=truth.path,
                                     symmetric=symmetric)
        save_cache(cache_path, cached)
        rendered = cached.rendered_columns + cached.rendered_rows - before
        patterns = cached.record()["patterns"]  # the pattern methods' images (not kept in the cache file)
        print(f"\n{spec} against {truth.path}: {time.perf_counter() - t0:.0f} s, {rendered} images rendered "
              + (f"and {patterns} patterns " if patterns else "")
              + f"({cached.rendering_seconds:.0f} s), {before} from the cache")
        print(f"{'images':>6} {'method':<22} {'eq 15':>7} {'95 % interval':>17} {'estimate':>8} {'est/err':>7} {'/better':>7}")
        recs = ev.result["results"]
        for B in budgets:
            at = {r["method"]: r for r in recs if r["images"] == B}
            base = [at[m]["mean_relative_error"] for m in ("interpolation", "kernel-nystrom") if m in at]
            better = min(base) if len(base) == 2 else None
            for m, r in at.items():
                e, est = r["mean_relative_error"], r["mean_estimated_error"]
                lo, hi = r.get("relative_error_interval", [float("nan")] * 2)
                chosen = ",".join(sorted({t.get("method", m) for t in r["trials"]}))
                ratio = f"{e / better:7.2f}" if better else f"{'':>7}"
                print(f"{B:>6} {m:<22} {e:7.3f} [{lo:6.3f}, {hi:6.3f}] {est:8.3f} {est / e:7.2f} {ratio}"
                      + (f"  ({chosen})" if m == "default" else ""))
        print_estimate_summary(recs)
        out[scene] = dict(ev.result, capture_noise=noise)
        if a.json:  # after every scene, so an interrupted run keeps the scenes it finished
            with open(a.json, "w") as fh:
                json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
