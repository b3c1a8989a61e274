"""Idea (issue 16): volume-maximising sample choice at equal images, against interpolation.

Usage::

    python benchmarks/bench_budget_volume.py DATASET [DATASET ...] [--budgets 200,300,400] [--seeds 0,1]

For a budget of ``B`` images, kernel Nyström gets ``S = B/2`` rows and ``S`` columns chosen by the
acquisition loop of ``relume acquire --selection volume`` (:func:`relume.capture.loop.acquire`,
batches of 10, the paper's choice for the first batch, then pivoted QR on ``f(R)`` for lights and
on ``f(C)`` for pixels, never stopping early) and by ``--selection paper`` beside it;
interpolation gets all ``B`` images as columns at the Sobol lights of ``relume evaluate --budget``
(:func:`relume.evaluation.trials.budget_lights`); kernel Nyström with random pixels and Sobol
lights is ``relume evaluate --budget``'s ``kernel-nystrom``. For each: eq 15 over the entries the
capture did not measure, the error over the whole matrix (sampled entries exact: the fairer
measure between methods that measure different entries), eq 15 over the entries that none of the
four measured (the same entries for every method: the volume choice samples the hardest pixels,
which eq 15 then leaves out), and the held-out estimate over eq 15. ``--truth`` scores against an
independent render of the scene (another sampler seed). The machine: 2 cores, no GPU, shared with
other jobs.

Measured (48x36 px, 32x32 lights, 16 spp renders, ``relume scene render NAME --lights 32x32 --size
48x36 --spp 16``; 2 cores shared with four other jobs, load 6-12; mean of seeds 0 and 1; cells eq 15
/ whole matrix / common entries; the shadow run predates the common-entries column)::

    python benchmarks/bench_budget_volume.py data/shadow.npz data/interreflection.npz --budgets 200,300,400 --seeds 0,1

    dataset          images  interp             KN random          KN paper loop      KN volume loop     est/eq15 vol
    shadow              200  0.2245/0.2014      0.1648/0.1518      0.1643/0.1512      0.1735/0.1598      1.23
    shadow              300  0.1952/0.1642      0.1396/0.1238      0.1388/0.1224      0.1440/0.1273      1.25
    shadow              400  0.1661/0.1297      0.1229/0.1039      0.1240/0.1045      0.1246/0.1054      1.25
    interreflection     200  0.409/0.369/0.230  0.394/0.361/0.264  0.389/0.357/0.246  0.253/0.225/0.254  1.85
    interreflection     300  0.410/0.348/0.172  0.399/0.355/0.198  0.400/0.351/0.197  0.163/0.138/0.176  1.76
    interreflection     400  0.414/0.323/0.074  0.436/0.370/0.115  0.406/0.340/0.123  0.091/0.073/0.092  3.16

Not kept. On shadow the volume loop is 1.02-1.05x the better baseline (whole matrix). On
interreflection it cuts eq 15 and the whole-matrix error 2.5x at 300 images, but on the entries
no method measured it is 1.02x interpolation at 300 and 1.31x at 400 (1.10x at 200): the whole
gain is in the pixels it samples, the few whose rows hold the render's isolated spikes along the
light plane (0.003 % of the entries carry 9 % of the energy); measured, they are exact, and they
leave eq 15. Its held-out estimate is 1.8-3.2x pessimistic there.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, int_list,
                               interpolation_baseline, machine_line, open_dataset, row_head, sobol_lights, truth_matrix,
                               whole_error)
from relume.capture.loop import acquire
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.core.samples import sampled_rows
from relume.evaluation.trials import budget_split

BATCH = 10


def common_error(models, truth) -> list[float]:
    """Eq 15 of each model over the entries none of ``models`` measured (the same entries for all)."""
    rows = np.ones(truth.shape[0], bool)
    cols = np.ones(truth.shape[1], bool)
    for m in models:
        rows[sampled_rows(m.pixels, m.n_channels)] = False
        cols[m.lights] = False
    Tt = truth[rows][:, cols].astype(np.float64)
    return [float(np.linalg.norm(m.matrix()[rows][:, cols] - Tt) / np.linalg.norm(Tt)) for m in models]


def loop_samples(rig, counts, selection: str, seed: int, light_positions=None) -> dict:
    """The acquisition loop's samples at each ``S`` of ``counts`` (``relume acquire --selection``)."""
    out = {}

    def keep(it, state):
        if it.cols in counts:
            out[it.cols] = state.samples

    acquire(rig, batch_rows=BATCH, batch_cols=BATCH, eps=1e-12, max_samples=max(counts), seed=seed,
            fit_model=False, selection=selection, on_iteration=keep, light_positions=light_positions)
    return out


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="200,300,400", seeds="0,1")
    ap.add_argument("--truth", default=None, help="score against this dataset instead (an independent render of the same scene)")
    a = ap.parse_args(argv)
    print(machine_line())
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        E = truth_matrix(a.truth, T)
        n = T.shape[1]
        bs = budgets_below(a.budgets, n)
        print(dataset_line(path, ds) + (f", scored against {a.truth}" if a.truth else ""))
        print(f"{ROW_HEAD} | {'interp':>17} | {'KN random':>17} | {'KN paper loop':>17} | {'KN volume loop':>17} | "
              f"{'est/eq15 vol':>12} {'vol/better':>10}   (each: eq 15 / whole matrix / common entries; ratio on common)", flush=True)
        t0 = time.perf_counter()
        summary = {B: [] for B in bs}
        for seed in int_list(a.seeds):
            S_of = {B: budget_split(B)[0] for B in bs}
            loops = {sel: loop_samples(rig, sorted(set(S_of.values())), sel, seed, ds.light_positions) for sel in ("paper", "volume")}
            for B in bs:
                r, _ = budget_split(B)
                mi = interpolation_baseline(T, sobol_lights(ds, B, seed=seed), ds, coords)
                mk = kernel_nystrom(budget_samples(rig, ds, B, seed=seed), seed=seed)
                models = [mi, mk] + [kernel_nystrom(loops[sel][r], seed=seed) for sel in ("paper", "volume")]
                common = common_error(models, E)
                row = [(model_relative_error(m, E), whole_error(m, E), e3) for m, e3 in zip(models, common)]
                est = models[3].info["estimated_error"] / row[3][0]
                ratio = row[3][2] / min(row[0][2], row[1][2])
                summary[B].append([x for t in row for x in t] + [est, ratio])
                print(f"{row_head(B, seed)} | " + " | ".join(f"{e:.3f}/{w:.3f}/{c_:.3f}" for e, w, c_ in row)
                      + f" | {est:>12.3f} {ratio:>10.3f}", flush=True)
        for B in bs:
            m = np.mean(summary[B], axis=0)
            print(f"{B:>6} mean | " + " | ".join(f"{m[3*i]:.3f}/{m[3*i+1]:.3f}/{m[3*i+2]:.3f}" for i in range(4))
                  + f" | {m[12]:>12.3f} {m[13]:>10.3f}", flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
