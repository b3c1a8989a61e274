"""The pattern methods beside the column/row methods at equal images (issue 29), as the tables of
docs/validation.md ("The field's other methods at equal images"), under two noise models.

- ``--rig SPEC --truth PATH``: every image rendered on the virtual rig with its own seed
  (``independent_noise=1``): Monte Carlo noise, a fixed share of each image's own brightness
  whatever the light (a camera whose exposure is set for each image, photon-limited), scored
  against a cleaner render (more samples per pixel). Equivalent to ``bench_budget.py --rig``.
- ``--dataset PATH --sigma-rel S``: the dataset as the transport, every image (column, row, light
  or pixel pattern) with fresh additive Gaussian noise of one ``sigma = S x RMS(T)``
  (:class:`relume.evaluation.synthetic.NoisyRig`: a camera at a fixed exposure, read noise), scored
  against the dataset itself (a clean truth).
- ``--dataset PATH --sigma-rel S --noise proportional``: the same, but each image's noise is ``S``
  times its own value, pixel by pixel (``x (1 + S z)``, clipped at 0): the rig's Monte Carlo noise
  model on an exact transport, to tell the noise model's part from the renderer's.
- ``--rig SPEC --truth PATH --measure-noise K``: only the noise of ``K`` columns and ``K`` half-on
  random binary patterns rendered on the rig, against the truth's (``T x``): relative (over the
  image's own norm) and absolute (a pattern's over a column's), the numbers the docs' account uses.
- ``--rig SPEC --time-renders K``: only the seconds per image of ``K`` columns, rows, half-on
  light patterns and pixel patterns on the rig (a pattern is one render, whatever its lights).
- ``--from-json OUT.json ...``: the tables from earlier runs' records (this script's or
  ``bench_budget.py --json``'s); runs of the same scene (e.g. ``--seed 0`` and ``--seed 1``) are
  pooled, their trials together.

    .venv/bin/python benchmarks/bench_pattern_methods.py --rig scene:shadow,lights=32x32,size=32x24,spp=16,independent_noise=1 \\
        --truth shadow256.npz --budgets 40,100,200,400
    .venv/bin/python benchmarks/bench_pattern_methods.py --dataset shadow256.npz --sigma-rel 0.5 --budgets 40,100,200,400

Each table row: one budget, the mean eq 15 error of every method (``--trials``, one by default;
with more, the range of the trials' errors beside it), the best in bold, relume's default over the best of all of them (with the rows and columns it
bought), and the best column/row method's error over the best pattern method's (below 1: the
column/row methods win).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

METHODS = ("interpolation", "kernel-interpolation", "kernel-nystrom", "default", "hadamard", "arnoldi", "compressive")
PATTERN_METHODS = ("hadamard", "arnoldi", "compressive")


class ProportionalNoiseRig:
    """A matrix rig whose every image (column, row, light or pixel pattern) carries fresh noise of
    ``sigma_rel`` times its own value, entry by entry: ``x (1 + sigma_rel z)``, clipped at 0."""

    def __init__(self, T, sigma_rel: float, seed: int = 0):
        from relume.capture.rigs import MatrixRig

        self.rig, self.sigma_rel, self.rng = MatrixRig(T), float(sigma_rel), np.random.default_rng(seed)
        self.image_shape, self.light_shape = self.rig.image_shape, self.rig.light_shape

    def _noisy(self, x):
        x = np.asarray(x, dtype=np.float64)
        return np.maximum(x * (1 + self.sigma_rel * self.rng.standard_normal(x.shape)), 0).astype(np.float32)

    def columns(self, lights):
        return self._noisy(self.rig.columns(lights))

    def rows(self, pixels):
        return self._noisy(self.rig.rows(pixels))

    def patterns(self, X):
        return self._noisy(self.rig.patterns(X))

    def pixel_patterns(self, Y):
        return self._noisy(self.rig.pixel_patterns(Y))


def measure_noise(rig, T: np.ndarray, k: int, seed: int = 0) -> dict:
    """Relative noise ``‖image - truth‖ / ‖truth‖`` of ``k`` columns and ``k`` half-on binary patterns,
    and the ratio of their median absolute noises (``T`` ``(m, n)``, the truth)."""
    rng = np.random.default_rng(seed)
    n = T.shape[1]
    L = rng.choice(n, k, replace=False)
    cols = np.asarray(rig.columns(L), np.float64).reshape(k, -1)
    X = (rng.random((k,) + tuple(rig.light_shape)) < 0.5).astype(np.float32)
    pats = np.asarray(rig.patterns(X), np.float64).reshape(k, -1)
    tp = (T @ X.reshape(k, -1).T.astype(np.float64)).T
    col_abs = np.array([np.linalg.norm(c - T[:, j]) for c, j in zip(cols, L)])
    pat_abs = np.array([np.linalg.norm(p - t) for p, t in zip(pats, tp)])
    return {"column_relative": float(np.median(col_abs / np.linalg.norm(T[:, L], axis=0))),
            "pattern_relative": float(np.median(pat_abs / np.linalg.norm(tp, axis=1))),
            "pattern_over_column_absolute": float(np.median(pat_abs) / np.median(col_abs)),
            "lights_on_per_pattern": float(X.reshape(k, -1).sum(axis=1).mean())}


def time_renders(rig, k: int, seed: int = 0) -> dict:
    """Seconds per image of ``k`` columns, rows, half-on light patterns and pixel patterns on ``rig``
    (one image of each first, untimed: the scenes' loading and compiling)."""
    rng = np.random.default_rng(seed)
    (H, W, _), n = rig.image_shape, int(np.prod(rig.light_shape))
    X = (rng.random((k + 1,) + tuple(rig.light_shape)) < 0.5).astype(np.float32)
    Y = (rng.random((k + 1, H, W)) < 0.5).astype(np.float32)
    kinds = {"column": (rig.columns, rng.choice(n, k + 1, replace=False)), "row": (rig.rows, rng.choice(H * W, k + 1, replace=False)),
             "light pattern": (rig.patterns, X), "pixel pattern": (rig.pixel_patterns, Y)}
    out = {}
    for kind, (render, what) in kinds.items():
        render(what[:1])
        t0 = time.perf_counter()
        render(what[1:])
        out[kind] = (time.perf_counter() - t0) / k
    return out


def scene_label(name: str) -> str:
    """``shadow`` from ``scene:shadow,lights=...`` or ``shadow.npz + additive noise ...``."""
    import os.path

    head = name.split(",")[0].split(" + ")[0]
    return head.split(":", 1)[1] if head.startswith("scene:") else os.path.splitext(os.path.basename(head))[0]


def pool(results: list[dict]) -> dict:
    """One record set from several runs of one scene: each (method, budget)'s trials together, their mean."""
    by: dict = {}
    for out in results:
        for r in out["results"]:
            got = by.setdefault((r["method"], r["images"]), {**r, "trials": []})
            got["trials"] = got["trials"] + list(r["trials"])
    for r in by.values():
        r["mean_relative_error"] = float(np.mean([t["relative_error"] for t in r["trials"]]))
    return {**results[0], "results": list(by.values())}


def table(result: dict, methods=METHODS, *, scene: str | None = None, header: bool = True) -> str:
    """A markdown table of ``result`` (an equal-images record set): a row per budget (a first column
    ``scene`` when given; ``header=False`` leaves out the header, to stack several scenes)."""
    by = {(r["method"], r["images"]): r for r in result["results"]}
    methods = [m for m in methods if any(k[0] == m for k in by)]
    budgets = sorted({r["images"] for r in result["results"]})
    first = "| scene " if scene is not None else ""
    lines = [first + "| images | " + " | ".join(methods) + " | default / best | best column/row / best pattern |",
             "|---" * (len(methods) + 3 + (scene is not None)) + "|"] if header else []
    for B in budgets:
        errs = {m: by[m, B]["mean_relative_error"] for m in methods if (m, B) in by}
        best = min(errs.values())
        cells = [(f"**{errs[m]:.3f}**" if errs[m] == best else f"{errs[m]:.3f}") + spread(by[m, B]) for m in methods if m in errs]
        chosen = ",".join(f"{t['rows']}r+{t['cols']}c" for t in by["default", B]["trials"]) if ("default", B) in by else ""
        ratio = f"{errs['default'] / best:.2f}x ({chosen})" if "default" in errs else "-"
        cr = [v for m, v in errs.items() if m not in PATTERN_METHODS]
        pt = [v for m, v in errs.items() if m in PATTERN_METHODS]
        versus = f"{min(cr) / min(pt):.2f}" if cr and pt else "-"
        lines.append((f"| {scene} " if scene is not None else "") + f"| {B} | " + " | ".join(cells) + f" | {ratio} | {versus} |")
    return "\n".join(lines)


def spread(record: dict) -> str:
    """`` (lo-hi)``, the range of a record's trials' errors, when it has more than one trial."""
    e = [t["relative_error"] for t in record["trials"]]
    return f" ({min(e):.3f}-{max(e):.3f})" if len(e) > 1 else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rig", default=None)
    ap.add_argument("--truth", default=None)
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--sigma-rel", type=float, default=0.5, help="--dataset: the noise's sigma as a multiple of RMS(T).")
    ap.add_argument("--noise", choices=("additive", "proportional"), default="additive",
                    help="--dataset: one sigma for every image (additive) or sigma-rel times each value (proportional).")
    ap.add_argument("--budgets", default="40,100,200,400")
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--symmetric", action="store_true")
    ap.add_argument("--seed", type=int, default=0, help="The first trial's seed (trial k: seed + k); --dataset: also the noise's.")
    ap.add_argument("--json", default=None, help="Also write the records here.")
    ap.add_argument("--from-json", nargs="+", default=None)
    ap.add_argument("--measure-noise", type=int, default=0, help="--rig: only measure K columns' and patterns' noise.")
    ap.add_argument("--time-renders", type=int, default=0,
                    help="--rig: only time K columns, rows, light patterns and pixel patterns (seconds per image).")
    a = ap.parse_args(argv)
    methods = a.methods.split(",")
    print(f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs (timings indicative only)")
    if a.from_json:  # one table, a scene per block of rows; runs of one scene pooled (their trials together)
        pooled: dict = {}
        for f in a.from_json:
            with open(f) as fh:
                for name, out in json.load(fh).items():
                    print(f"{name} (from {f})", file=sys.stderr)
                    pooled.setdefault(scene_label(name), []).append(out)
        for k, (scene, outs) in enumerate(pooled.items()):
            print(table(pool(outs), methods, scene=scene, header=k == 0))
        return 0
    from relume.evaluation.rig_budget import evaluate_budgets_on_rig
    from relume.io.datasets import load_dataset, load_truth

    budgets = [int(x) for x in a.budgets.split(",")]
    t0 = time.perf_counter()
    if a.rig:
        from relume.capture.acquisition import check_truth_for_rig
        from relume.capture.rigs.registry import open_rig

        if a.truth is None and not a.time_renders:
            ap.error("--rig needs --truth (but for --time-renders)")
        opened = open_rig(a.rig)
        if a.time_renders:
            got = time_renders(opened.rig, a.time_renders)
            print(f"{a.rig}: seconds per image (the mean of {a.time_renders} each): "
                  + ", ".join(f"{kind} {sec:.3f}" for kind, sec in got.items()))
            return 0
        truth = load_truth(a.truth)
        check_truth_for_rig(truth, opened.rig, where=f"--truth {a.truth!r}", rig_description=opened.description)
        n = int(np.prod(opened.rig.light_shape))
        name, rig, positions, sym = a.rig, opened.rig, opened.light_positions, opened.symmetric or a.symmetric
        if a.measure_noise:
            got = measure_noise(rig, np.asarray(truth.matrix(), np.float64), a.measure_noise)
            print(f"{name} against {a.truth}: median of {a.measure_noise} each: column noise {got['column_relative']:.3f} "
                  f"of the column, half-on pattern ({got['lights_on_per_pattern']:.0f} lights) noise {got['pattern_relative']:.3f} "
                  f"of the pattern's image; a pattern's noise is {got['pattern_over_column_absolute']:.0f}x a column's")
            return 0
        truth_path = a.truth
    elif a.dataset:
        from relume.evaluation.synthetic import NoisyRig

        truth = load_dataset(a.dataset)
        T = np.asarray(truth.T, dtype=np.float32)
        if a.noise == "additive":
            sigma = a.sigma_rel * float(np.sqrt(np.mean(np.square(T, dtype=np.float64))))
            rig = NoisyRig(T, sigma, seed=a.seed)
            name = f"{a.dataset} + additive noise sigma {a.sigma_rel:g} x RMS(T) = {sigma:.4g}"
        else:
            rig = ProportionalNoiseRig(T, a.sigma_rel, seed=a.seed)
            name = f"{a.dataset} + proportional noise {a.sigma_rel:g} x each value"
        n = int(np.prod(rig.light_shape))
        positions, sym = None, a.symmetric
        truth_path = a.dataset
    else:
        ap.error("give --rig SPEC --truth PATH, --dataset PATH or --from-json")
    budgets = [b for b in budgets if b <= n - 1]
    def progress(B, m, k, trials, t):  # one line per trial, to time a run as it goes
        print(f"  {B} images, {m}, trial {k}/{trials}: error {t.relative_error:.3f} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)

    ev = evaluate_budgets_on_rig(rig, truth, budgets, methods=methods, trials=a.trials, seed=a.seed, light_positions=positions,
                                 name=name, truth_path=truth_path, symmetric=sym, progress=progress)
    out = ev.result
    print(f"\n{name}: {n} lights, {time.perf_counter() - t0:.0f} s\n{table(out, methods)}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({name: out}, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
