"""Idea (issue 16): interpolation, plus rows at the pixels the columns say interpolation cannot predict.

Usage::

    python benchmarks/bench_budget_interp_rows.py DATASET [DATASET ...] [--budgets 300] [--seeds 0,1] [--row-shares 0.05,0.1,0.25] [--truth OTHER]

A budget of ``B`` images: ``c = B - r`` columns at the Sobol lights of ``relume evaluate --budget``,
then the held-out residual of (kernel-space) interpolation on the columns alone (each tenth of the
sampled lights predicted from the rest, :func:`relume.core.interpolation.kernel_interpolate`, γ by
:func:`relume.core.interpolation.interpolation_gamma`) ranks the pixels by the energy of their
residual, and the ``r`` worst pixels' rows are captured. The reconstruction is the
interpolation from the ``c`` columns with those rows as measured: the rows are spent exactly where
a pixel's response along the light plane has structure finer than the lights' spacing (a shadow
edge, a highlight, or a render's per-pixel spike), which no number of columns interpolates.

Printed per budget: interpolation and kernel-space interpolation with all ``B`` images as columns,
kernel Nyström (r = c = B/2, random pixels), and this method per row share; each cell is eq 15
over the unmeasured entries / the error over the whole matrix (measured entries exact) / eq 15
over the entries none of the methods in the row measured (the same entries for all: the chosen
pixels are the hardest, so eq 15 alone flatters a method that samples them). ``--truth`` scores
against an independent render of the same scene (another sampler seed): the seed-specific noise
of the render the samples come from is then error, not structure. ``--describe`` prints only
where each dataset's energy sits (:func:`describe`). The machine: 2 cores, no GPU, shared with
other jobs.

Measured (seed 0, 300 images; 48x36 px, 32x32 lights, 16 spp renders ``relume scene render NAME
--lights 32x32 --size 48x36 --spp 16``; 2 cores shared with four other jobs, load 6-12; cells eq 15
/ whole matrix / common entries)::

    python benchmarks/bench_budget_interp_rows.py data/interreflection.npz data/general.npz data/shadow.npz data/caustic.npz --budgets 300 --seeds 0

    dataset          interp             k-interp           KN random          rows 5 %           rows 10 %          rows 25 %          whole, common /better
    interreflection  0.400/0.341/0.363  0.376/0.321/0.363  0.385/0.344/0.381  0.371/0.317/0.363  0.367/0.315/0.364  0.349/0.297/0.365  0.871, 1.001
    general          1.238/1.003/1.108  0.975/0.791/0.937  0.975/0.830/0.951  0.921/0.549/0.935  0.909/0.529/0.935  0.938/0.545/0.935  0.638, 0.983
    shadow           0.195/0.164/0.183  0.195/0.164/0.183  0.139/0.124/0.138  0.196/0.165/0.185  0.197/0.167/0.188  0.205/0.176/0.199  1.337, 1.348
    caustic          1.096/0.939/0.895  0.918/0.786/0.895  0.900/0.817/0.897  0.864/0.733/0.895  0.870/0.720/0.895  0.883/0.720/0.895  0.881, 0.999
    interreflection, --truth data/interreflection-seed1.npz (relume scene render ... --seed 1):
                     0.494/0.517/0.454  0.466/0.499/0.452  0.443/0.489/0.449  0.464/0.497/0.452  0.459/0.498/0.451  0.457/0.511/0.452  1.017, 1.005

    python benchmarks/bench_budget_interp_rows.py --describe data/shadow.npz data/interreflection.npz data/caustic.npz data/general.npz dev.npz
    shadow: 30 brightest of 1728 pixels hold 10.3% of the energy; 0.0188% of the entries are spikes, holding 0.0%
    interreflection: 12.2%; 0.0030%, 9.2% (its seed-1 render: 16.7%; 0.0031%, 13.5%)
    caustic: 61.3%; 0.6368%, 70.1%
    general: 86.4%; 0.0096%, 91.0%
    dev.npz: 14.0%; 0.0058%, 0.1%

Not kept: where it gains (the whole matrix of interreflection, general, caustic: 0.64-0.88x) the gain
is the measured pixels, the render's firefly pixels; on the entries left to predict it is
0.98-1.00x, and against an independent render 1.0x. On shadow, whose sharp structure is in every
pixel, rows spent this way are lost columns (1.34x).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from budget_experiment import (ROW_HEAD, budget_samples, budgets_below, dataset_line, experiment_parser, float_list,
                               int_list, machine_line, open_dataset, row_head, sobol_lights, truth_matrix)
from relume.core.interpolation import INTERPOLATION_FOLDS, interpolation_gamma, interpolation_model, kernel_interpolate
from relume.core.method import kernel_nystrom
from relume.core.samples import sampled_rows


def heldout_residual_energy(C, lights, coords, Ch, seed):
    """Per pixel, the squared held-out residual of kernel-space interpolation over the sampled lights, ``(P,)``; and γ."""
    scale = float(C.max())
    g, _ = interpolation_gamma(C, lights, coords, seed=seed, scale=scale)
    rng = np.random.default_rng(seed)
    c = lights.size
    res = np.zeros(C.shape[0])
    for held in np.array_split(rng.permutation(c), INTERPOLATION_FOLDS):
        keep = np.setdiff1d(np.arange(c), held)
        pred = kernel_interpolate(C[:, keep], lights[keep], lights[held], coords, gamma=g, scale=scale)
        res += np.sum((np.asarray(pred, np.float64) - C[:, held]) ** 2, axis=1)
    return res.reshape(-1, Ch).sum(axis=1), g


def describe(T, image_shape, light_shape) -> str:
    """Where a render's energy sits: the 30 brightest pixels' share, and isolated spikes along the light plane.

    A spike is an entry above 5x the median of its four light-plane neighbours (same pixel and
    channel); its excess over that median is energy no interpolation between lights predicts.
    """
    Ch = image_shape[2]
    T = np.asarray(T, np.float64)
    e = np.sort((T**2).reshape(-1, Ch, T.shape[1]).sum(axis=(1, 2)))[::-1]
    G = T.reshape(T.shape[0], *light_shape)
    P = np.pad(G, ((0, 0), (1, 1), (1, 1)), mode="edge")
    med = np.median(np.stack([P[:, :-2, 1:-1], P[:, 2:, 1:-1], P[:, 1:-1, :-2], P[:, 1:-1, 2:]]), axis=0)
    spike = G > 5 * med + 1e-3 * G.mean()
    share = float(((G - med)[spike] ** 2).sum() / (G**2).sum())
    return (f"30 brightest of {e.size} pixels hold {e[:30].sum() / e.sum():.1%} of the energy; "
            f"{spike.mean():.4%} of the entries are spikes along the light plane, holding {share:.1%}")


def interp_rows(rig, T, L, r, ds, coords, seed):
    """The full estimate ``(m, n)`` and the pixels: kernel-space interpolation from ``L`` + rows at the ``r`` worst pixels."""
    Ch = ds.image_shape[2]
    C = np.ascontiguousarray(T[:, L], dtype=np.float32)
    energy, g = heldout_residual_energy(C, L, coords, Ch, seed)
    P = np.sort(np.argsort(energy)[::-1][:r])
    model = interpolation_model(C, L, ds.image_shape, ds.light_shape, coords, estimate=False, gamma=g)
    est = model.matrix().astype(np.float64)
    if r:
        est[sampled_rows(P, Ch)] = np.asarray(rig.rows(P), np.float64).reshape(r * Ch, -1)
    return est, P, g


def errors(est, E, rows, lights, common_rows, common_cols):
    """(eq 15, whole matrix, common entries)."""
    keep_r = np.ones(E.shape[0], bool)
    keep_r[rows] = False
    keep_c = np.ones(E.shape[1], bool)
    keep_c[lights] = False
    d = est - E
    eq15 = np.linalg.norm(d[keep_r][:, keep_c]) / np.linalg.norm(E[keep_r][:, keep_c])
    whole = np.linalg.norm(d) / np.linalg.norm(E)
    common = np.linalg.norm(d[common_rows][:, common_cols]) / np.linalg.norm(E[common_rows][:, common_cols])
    return float(eq15), float(whole), float(common)


def main(argv=None) -> int:
    ap = experiment_parser(__doc__, budgets="300", seeds="0,1")
    ap.add_argument("--row-shares", default="0.05,0.1,0.25")
    ap.add_argument("--truth", default=None, help="score against this dataset instead (an independent render of the same scene)")
    ap.add_argument("--describe", action="store_true", help="only print where each dataset's energy sits (describe())")
    a = ap.parse_args(argv)
    print(machine_line())
    shares = float_list(a.row_shares)
    for path in a.datasets:
        ds, T, rig, coords = open_dataset(path)
        if a.describe:
            print(f"{path}: {describe(T, ds.image_shape, ds.light_shape)}", flush=True)
            continue
        E = truth_matrix(a.truth, T).astype(np.float64)
        Ch = ds.image_shape[2]
        n = T.shape[1]
        t0 = time.perf_counter()
        names = ["interp", "k-interp", "KN random"] + [f"rows {s:g}" for s in shares]
        print(dataset_line(path, ds) + (f", scored against {a.truth}" if a.truth else ""))
        print(f"{ROW_HEAD} | " + " | ".join(f"{x:>17}" for x in names) + " | best whole/better, best common/better  (γ)")
        summary = {}
        for B in budgets_below(a.budgets, n):
            for seed in int_list(a.seeds):
                L = sobol_lights(ds, B, seed=seed)
                C = np.ascontiguousarray(T[:, L], dtype=np.float32)
                cand = []  # (estimate, rows measured, lights measured)
                for gam in ("plain", "auto"):
                    m = interpolation_model(C, L, ds.image_shape, ds.light_shape, coords, estimate=False, gamma=gam, seed=seed)
                    cand.append((m.matrix().astype(np.float64), np.zeros(0, np.int64), L))
                s = budget_samples(rig, ds, B, seed=seed)
                cand.append((kernel_nystrom(s, seed=seed).matrix().astype(np.float64), s.row_index, s.lights))
                gs = []
                for share in shares:
                    rr = int(round(share * B))
                    est, P, g = interp_rows(rig, T, L[:B - rr], rr, ds, coords, seed)
                    cand.append((est, sampled_rows(P, Ch), L[:B - rr]))
                    gs.append(g)
                cr = np.ones(T.shape[0], bool)
                cc = np.ones(n, bool)
                for _, rows, lights in cand:
                    cr[rows] = False
                    cc[lights] = False
                errs = [errors(est, E, rows, lights, cr, cc) for est, rows, lights in cand]
                bw = min(errs[0][1], errs[2][1])
                bc = min(errs[0][2], errs[2][2])
                rw = min(e[1] for e in errs[3:]) / bw
                rc = min(e[2] for e in errs[3:]) / bc
                summary.setdefault(B, []).append([x for e in errs for x in e] + [rw, rc])
                print(f"{row_head(B, seed)} | " + " | ".join(f"{e[0]:.3f}/{e[1]:.3f}/{e[2]:.3f}" for e in errs)
                      + f" | {rw:.3f}, {rc:.3f}  ({', '.join(f'{g:g}' for g in gs)})", flush=True)
        for B, v in summary.items():
            m = np.mean(v, axis=0)
            k = len(names)
            print(f"{B:>6} mean | " + " | ".join(f"{m[3*i]:.3f}/{m[3*i+1]:.3f}/{m[3*i+2]:.3f}" for i in range(k))
                  + f" | {m[3*k]:.3f}, {m[3*k+1]:.3f}", flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
