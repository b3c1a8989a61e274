"""Equal images: interpolation, kernel Nyström (the paper's r = c split) and relume's default, per budget.

Usage::

    python benchmarks/bench_budget.py DATASET [DATASET ...] [--budgets 100,200,300,400] [--trials 2] [--json OUT]

For every dataset, budget and seed: each method's eq 15 error at the same number of images
(``relume evaluate --budget``), the default's choice and its probe (the columns-only comparison,
:func:`relume.core.method.probe_rows`), and the held-out estimate against the truth. Prints, per
dataset and budget, the mean errors, the default's ratio to the better of the two, and at the end
the share of trials whose estimate is within 1.5x of the truth; the paired estimate spread (the
standard deviation of ``log(estimate / true)`` of interpolation, in kernel space where run, minus
that of kernel Nyström over the same captures: how far apart two methods' estimates must be to
mean anything, :data:`relume.core.method.ESTIMATE_COMPARISON_SPREAD`); and the images each method
needs for 10 % and 5 % (among the budgets run). Budgets above a dataset's lights - 1 are skipped.
``--symmetric`` evaluates symmetric datasets (every image a column and, by reciprocity, a row).
``--from-json OUT [OUT ...]`` prints the same tables from the records of earlier runs (``--json``)
instead of running, pooling their trials (the spread over several datasets' runs).
``--rig SPEC --truth PATH`` (repeatable, in pairs) renders every image on a rig instead
(:func:`relume.evaluation.rig_budget.evaluate_budgets_on_rig`, as ``relume evaluate --rig``), e.g.
``--rig scene:shadow,lights=32x32,size=48x36,spp=16,independent_noise=1 --truth shadow.npz``: a seed
per image (camera-like noise) for columns, rows and patterns alike, scored against the truth.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from relume.evaluation.rig_budget import evaluate_budgets, evaluate_budgets_on_rig
from relume.evaluation.trials import budget_limit, images_for_error
from relume.io.datasets import load_dataset


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="*")
    ap.add_argument("--from-json", nargs="+", default=None, help="Print from these --json records instead of running.")
    ap.add_argument("--budgets", default="100,200,300,400")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--methods", default="interpolation,kernel-nystrom,default")
    ap.add_argument("--json", default=None, help="Also write every record here.")
    ap.add_argument("--symmetric", action="store_true", help="Symmetric datasets (light_shape == image size).")
    ap.add_argument("--rig", action="append", default=[], help="Render on this rig (relume evaluate --rig); pairs with --truth.")
    ap.add_argument("--truth", action="append", default=[], help="The truth of the --rig of the same position.")
    a = ap.parse_args(argv)
    if len(a.rig) != len(a.truth):
        ap.error(f"--rig and --truth must come in pairs, got {len(a.rig)} --rig and {len(a.truth)} --truth")
    print(f"machine: {os.cpu_count()} cores, no GPU, shared with other jobs (timings indicative only)")
    methods = a.methods.split(",")
    everything = {}
    within, total = 0, 0
    paired = []
    row_pairs = []  # (smooth / kernel Nyström in truth, the same of their estimates), paired trials
    probes = []  # (probe's Nyström / interpolation, the truth's at the full budget)
    def runs():
        if a.from_json:
            for f in a.from_json:
                with open(f) as fh:
                    for path, out in json.load(fh).items():
                        yield path, out, f"from {f}"
            return
        for path in a.datasets:
            ds = load_dataset(path)
            budgets = [b for b in (int(x) for x in a.budgets.split(",")) if b <= budget_limit(ds)]
            t0 = time.perf_counter()
            out = evaluate_budgets(ds, budgets, methods=methods, trials=a.trials, **({"symmetric": True} if a.symmetric else {}))
            yield path, out, (f"image {ds.image_shape}, lights {ds.light_shape}, brute force {out['brute_force_images']} "
                              f"images ({time.perf_counter() - t0:.0f} s)")
        for spec, truth_path in zip(a.rig, a.truth):
            yield spec, *_run_rig(spec, truth_path, a, methods)

    for path, out, what in runs():
        everything[path] = out
        by = {(r["method"], r["images"]): r for r in out["results"]}
        budgets = sorted({r["images"] for r in out["results"]})
        print(f"\n{path}: {what}")
        print(f"{'images':>6} " + " ".join(f"{m:>15}" for m in methods) + "  default/better  chosen            probe N/I")
        for B in budgets:
            errs = {m: by[m, B]["mean_relative_error"] for m in methods}
            line = f"{B:>6} " + " ".join(f"{errs[m]:>15.4f}" for m in methods)
            if "default" in methods and "interpolation" in methods and "kernel-nystrom" in methods:
                better = min(errs["interpolation"], errs["kernel-nystrom"])
                d = by["default", B]["trials"]
                chosen = ",".join(t["method"][:6] for t in d)
                probe = ",".join(f"{t['probe']['nystrom_error'] / t['probe']['interpolation_error']:.2f}"
                                 if t["probe"] else "-" for t in d)
                line += f"  {errs['default'] / better:>14.3f}  {chosen:<17} {probe}"
            print(line)
            for m in methods:
                for t in by[m, B]["trials"]:
                    ratio = t["estimated_error"] / t["relative_error"] if t["relative_error"] > 0 else np.nan
                    total += 1
                    within += bool(1 / 1.5 <= ratio <= 1.5)
            interp = "kernel-interpolation" if "kernel-interpolation" in methods else "interpolation"
            if interp in methods and "kernel-nystrom" in methods and "default" in methods:
                for td, ti, tn in zip(by["default", B]["trials"], by[interp, B]["trials"], by["kernel-nystrom", B]["trials"]):
                    if td["probe"] and ti["relative_error"] > 0:
                        probes.append((td["probe"]["nystrom_error"] / td["probe"]["interpolation_error"],
                                       tn["relative_error"] / ti["relative_error"]))
            if "smooth-nystrom" in methods and "kernel-nystrom" in methods:
                for ts, tn in zip(by["smooth-nystrom", B]["trials"], by["kernel-nystrom", B]["trials"]):
                    if min(ts["relative_error"], tn["relative_error"], ts["estimated_error"], tn["estimated_error"]) > 0:
                        row_pairs.append((ts["relative_error"] / tn["relative_error"],
                                          ts["estimated_error"] / tn["estimated_error"]))
            if interp in methods and "kernel-nystrom" in methods:
                for ti, tn in zip(by[interp, B]["trials"], by["kernel-nystrom", B]["trials"]):
                    if min(ti["relative_error"], tn["relative_error"], ti["estimated_error"], tn["estimated_error"]) > 0:
                        paired.append(np.log(ti["estimated_error"] / ti["relative_error"])
                                      - np.log(tn["estimated_error"] / tn["relative_error"]))
        for target in (0.10, 0.05):
            needs = {m: images_for_error([r for r in out["results"] if r["method"] == m], target) for m in methods}
            print(f"images for {target:.0%}: " + ", ".join(f"{m} {v if v is not None else '> ' + str(max(budgets))}"
                                                          for m, v in needs.items()))
    print(f"\nestimated_error within 1.5x of the truth: {within}/{total} trials ({within / max(total, 1):.0%})")
    if probes:
        pr = np.array(probes)
        agree = int(np.sum((pr[:, 0] < 1) == (pr[:, 1] < 1)))
        close = int(np.sum(((pr[:, 0] < 1) != (pr[:, 1] < 1)) & (np.abs(np.log(pr[:, 1])) <= np.log(1.05))))
        d = np.log(pr[:, 1] / pr[:, 0])
        print(f"probe against the truth (kernel Nystrom / interpolation): same winner in {agree} of {len(pr)} trials "
              f"({close} of the others within 5 % in truth); mean log(true / probe) {d.mean():+.3f}, sd {d.std(ddof=1) if len(d) > 1 else 0:.3f}")
    if len(paired) > 1:
        print(f"paired estimate spread (sd of log(est/true), interpolation minus kernel Nystrom): "
              f"{np.std(paired, ddof=1):.3f} over {len(paired)} pairs")
    if row_pairs:
        rp = np.array(row_pairs)
        worse, higher = rp[:, 0] > 1, rp[:, 1] > 1
        from relume.core.method import ROW_COMPARISON_MARGIN

        kn_taken = rp[:, 1] > np.exp(ROW_COMPARISON_MARGIN)  # the default's rule: kernel Nyström lower beyond the margin
        print(f"row methods (smooth-nystrom against kernel-nystrom, {len(rp)} paired trials): smooth worse in truth in "
              f"{int(worse.sum())} (at most {rp[:, 0].max():.2f}x); its estimate the higher in {int(higher.sum())}, "
              f"at most {rp[~worse, 1].max() if (~worse).any() else float('nan'):.2f}x where it was the better fit; "
              f"the lower estimate picks the worse fit in {int(np.sum(higher != worse))}, the default's rule "
              f"(kernel Nystrom only when lower by more than {np.exp(ROW_COMPARISON_MARGIN):.2f}x) in "
              f"{int(np.sum(kn_taken != worse))}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(everything, fh)
    return 0


def _run_rig(spec: str, truth_path: str, a, methods) -> tuple[dict, str]:
    """One rig's records (:func:`evaluate_budgets_on_rig`) and the line that says what ran."""
    from relume.capture.acquisition import check_truth_for_rig
    from relume.capture.rigs.registry import open_rig
    from relume.io.datasets import load_truth

    opened = open_rig(spec)
    truth = load_truth(truth_path)
    check_truth_for_rig(truth, opened.rig, where=f"--truth {truth_path!r}", rig_description=opened.description)
    n = int(np.prod(opened.rig.light_shape))
    budgets = [b for b in (int(x) for x in a.budgets.split(",")) if b <= n - 1]
    t0 = time.perf_counter()
    ev = evaluate_budgets_on_rig(opened.rig, truth, budgets, methods=methods, trials=a.trials,
                                 light_positions=opened.light_positions, name=spec, truth_path=truth_path,
                                 symmetric=opened.symmetric or a.symmetric)
    rd = ev.result["rendered"]
    return ev.result, (f"rendered on the rig against {truth_path}: {rd['columns']} columns, {rd['rows']} rows, "
                       f"{rd['patterns']} patterns in {rd['seconds']:.0f} s ({time.perf_counter() - t0:.0f} s in all)")


if __name__ == "__main__":
    sys.exit(main())
