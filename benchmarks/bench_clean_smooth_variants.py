"""Variants of the smoothed row fit against a clean truth, at one image budget: what else was tried to reach 0.8x on shadow.

Usage::

    python benchmarks/bench_clean_smooth_variants.py [--scene shadow] [--images 300] [--seeds 0,1]
        [--frozen-noise] [--clean-columns] [--json OUT]

The captures are rendered on the virtual rig at 64 spp with a seed per image (``--frozen-noise``:
one seed for every image) and scored against the clean partial truth of ``bench_clean_truth.py``
(48 test lights at 4096 spp, seed 7; both shared with it through ``open_clean_rig``, renders
cached in ``data/clean/``). eq 15 is taken over the test lights no method sampled, at the
unsampled pixels. Per trial seed it prints:

- **split**: the smoothed fit (``relume.core.smooth_nystrom.smooth_nystrom``) with ``r`` rows and
  ``images - r`` columns, for several ``r``;
- **k-means pixels**: the rows at pixels chosen by k-means on the sampled columns (the paper's
  choice, ``relume.capture.sampling.kmeans_pixels``) instead of uniformly at random, for the
  smoothed fit and for kernel Nyström;
- **per-cluster coefficients**: pixels clustered by their normalised columns (k-means, 2 and 4
  clusters), each cluster's coefficients refit to its own rows, pulled toward the global ones with
  weight ``λ₂`` (the global fit's μ kept);
- **residual over the image**: the fit's residual at the sampled pixels spread to every pixel by a
  thin-plate spline over the image plane, added with weight ``α``;
- **distance-weighted pull**: the pull toward the interpolation weights grown with the distance
  from the light to each sampled light, ``λ (1 + (d / h)^p)`` (``h`` the sampled lights' median
  spacing), with and without the smoothness term (solved by conjugate gradients).

For the last three the grid of ``λ₂``, ``α`` or ``λ`` is scored against the truth itself and the
best is printed: an *upper bound* on what a held-out choice of that weight could gain, not a method.
``--clean-columns`` also renders the trial's columns at 4096 spp (about 2 minutes on shadow) and
prints the smoothed fit applied to them (the part of the error the columns' own noise brings) and
the best coefficients fit to the truth at every pixel, from the noisy and from the clean columns.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import zlib

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import LinearOperator, cg
from sklearn.cluster import KMeans

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_truth import CLEAN_DIR, TRUTH_SEED, open_clean_rig, save_cache, trial_samples  # noqa: E402

from relume.capture.rigs.registry import open_rig  # noqa: E402
from relume.capture.sampling import kmeans_pixels, pixel_features, take_samples  # noqa: E402
from relume.core.interpolation import interpolation_weights  # noqa: E402
from relume.core.kernel import inverse_kernel_map, kernel_map, reconstruction_bound  # noqa: E402
from relume.core.method import kernel_nystrom  # noqa: E402
from relume.core.samples import sampled_rows  # noqa: E402
from relume.core.smooth_nystrom import (CoefficientSolver, column_block, laplacian_eigen, light_graph_laplacian,  # noqa: E402
                                        smooth_nystrom)


def power(x, g, scale):
    """``f(x) = (max(x, 0) / scale)^γ`` in float64 (eq 8)."""
    return kernel_map(np.maximum(np.asarray(x, dtype=np.float64), 0.0), g, scale, dtype=np.float64)


def inverse(k, g, scale):
    """``f⁻¹`` clamped to the reconstruction bound, as the models do."""
    return inverse_kernel_map(k, g, scale, bound=reconstruction_bound(scale))


class Scorer:
    """eq 15 of a prediction at the truth's test lights ``(m, K)``, over the unsampled pixels and the unsampled test lights."""

    def __init__(self, truth, samples):
        self.T = np.asarray(truth.column_matrix(), dtype=np.float64)
        self.lights = np.asarray(truth.lights)
        self.keep = ~np.isin(self.lights, samples.lights)
        self.pixels = np.ones(self.T.shape[0], dtype=bool)
        self.pixels[sampled_rows(samples.pixels, samples.n_channels)] = False

    def __call__(self, P) -> float:
        d = (np.asarray(P, dtype=np.float64) - self.T)[self.pixels][:, self.keep]
        return float(np.linalg.norm(d) / np.linalg.norm(self.T[self.pixels][:, self.keep]))

    def model(self, model) -> float:
        """eq 15 of a model's columns at the test lights."""
        return self(model.columns_at(self.lights).reshape(self.lights.size, -1).T)


def global_fit(samples, model, coordinates):
    """The smoothed fit's pieces for its own choice: ``(g, fA, fR, W, Q)``."""
    g, lam, mu = model.gamma, model.info["lambda"], model.info["mu"]
    fR = power(samples.rows, g, samples.scale)
    fA = fR[:, samples.lights] if model.info["design"] == "rows" else power(column_block(samples), g, samples.scale)
    W = interpolation_weights(samples.lights, np.arange(samples.n), coordinates)
    Q = CoefficientSolver(fA, fR, W, laplacian_eigen(coordinates)).coefficients(lam, mu)
    return g, fA, fR, W, Q


def per_cluster(samples, model, fit, coordinates, score, clusters, weights):
    g, fA, fR, W, Q = fit
    Ch, c = samples.n_channels, samples.lights.size
    Cm = np.asarray(samples.columns, dtype=np.float64)
    X = Cm.reshape(-1, Ch, c).sum(1)
    X = X / (np.linalg.norm(X, axis=1, keepdims=True) + 1e-30)
    fC = power(Cm, g, samples.scale)
    eig = laplacian_eigen(coordinates)
    unit = float(np.sum(fA**2)) / c
    out = {}
    for k in clusters:
        labels = KMeans(k, n_init=3, random_state=0).fit_predict(X)
        row_label, label = np.repeat(labels[samples.pixels], Ch), np.repeat(labels, Ch)
        errs = []
        for w in weights:
            P = np.empty((Cm.shape[0], score.lights.size))
            for q in range(k):
                i = row_label == q
                Qk = Q
                sub = float(np.sum(fA[i] ** 2)) / c
                if i.sum() >= 3 and sub > 0:  # λ₂ in the global unit, rescaled to the cluster's own (a dark cluster keeps Q)
                    Qk = CoefficientSolver(fA[i], fR[i], Q, eig).coefficients(w * unit / sub, model.info["mu"] * unit / sub)
                j = label == q
                P[j] = inverse(fC[j] @ Qk[:, score.lights], g, samples.scale)
            errs.append(score(P))
        out[k] = dict(zip(map(str, weights), errs))
    return out


def residual_over_image(samples, fit, score, alphas):
    g, fA, fR, W, Q = fit
    H, Wd, Ch = samples.image_shape
    Cm = np.asarray(samples.columns, dtype=np.float64)
    P = inverse(power(Cm, g, samples.scale) @ Q[:, score.lights], g, samples.scale)
    sr = sampled_rows(samples.pixels, Ch)
    res = (np.asarray(samples.rows, dtype=np.float64)[:, score.lights] - P[sr]).reshape(samples.pixels.size, Ch, -1)
    yy, xx = np.divmod(np.arange(H * Wd), Wd)
    Wp = interpolation_weights(samples.pixels, np.arange(H * Wd), np.stack([yy, xx], 1).astype(np.float64))
    spread = np.einsum("rp,rck->pck", Wp, res).reshape(H * Wd * Ch, -1)
    return {str(a): score(np.maximum(P + a * spread, 0.0)) for a in alphas}


def distance_pull(samples, fit, coordinates, score, exponents, lambdas, mus):
    g, fA, fR, W, Q = fit
    c, n = samples.lights.size, samples.n
    Cm = np.asarray(samples.columns, dtype=np.float64)
    fC = power(Cm, g, samples.scale)
    unit = float(np.sum(fA**2)) / c
    Ps = coordinates[samples.lights]
    Dss = np.sqrt(((Ps[:, None] - Ps[None]) ** 2).sum(-1))
    np.fill_diagonal(Dss, np.inf)
    h = float(np.median(Dss.min(1)))
    D = np.sqrt(((coordinates[None] - Ps[:, None]) ** 2).sum(-1))  # (c, n)
    G, B = fA.T @ fA, fA.T @ fR
    L = csr_matrix(light_graph_laplacian(coordinates))
    out = {}
    for p in exponents:
        for lam in lambdas:
            Lam = lam * unit * (1 + (D / h) ** p)
            for mu in mus:
                def matvec(x, Lam=Lam, mu=mu):
                    Qx = x.reshape(c, n)
                    return (G @ Qx + Lam * Qx + mu * unit * (L @ Qx.T).T).ravel()

                op = LinearOperator((c * n, c * n), matvec=matvec, dtype=np.float64)
                x, _ = cg(op, (B + Lam * W).ravel(), x0=W.ravel().copy(), rtol=1e-6, maxiter=2000)
                Qd = x.reshape(c, n)
                out[f"p={p} lambda={lam} mu={mu}"] = score(inverse(fC @ Qd[:, score.lights], g, samples.scale))
    return out


def clean_columns(scene, samples, independent_noise, spec):
    """The trial's columns rendered at 4096 spp, ``(m, c)``, kept in ``data/clean/`` (git-ignored)."""
    path = os.path.join(CLEAN_DIR, f"clean-columns-{scene}-{'independent' if independent_noise else 'frozen'}-"
                                   f"{samples.lights.size}-{zlib.crc32(samples.lights.tobytes()):08x}.npz")
    if os.path.exists(path):
        with np.load(path) as z:
            if np.array_equal(z["lights"], samples.lights):
                return z["columns"].astype(np.float64)
    spec = spec.replace("spp=64", f"spp=4096,seed={TRUTH_SEED}")  # the truth's seed, not the captures'
    rig = open_rig(spec).rig
    t0 = time.perf_counter()
    cols = np.asarray(rig.columns(samples.lights), dtype=np.float32).reshape(samples.lights.size, -1).T
    print(f"  rendered {samples.lights.size} columns at 4096 spp in {time.perf_counter() - t0:.0f} s")
    tmp = path + ".tmp.npz"
    np.savez(tmp, lights=samples.lights, columns=cols)
    os.replace(tmp, path)
    return cols.astype(np.float64)


def decomposition(samples, fit, score, C0):
    g, fA, fR, W, Q = fit
    Cm = np.asarray(samples.columns, dtype=np.float64)
    out = {"column noise": float(np.linalg.norm(Cm - C0) / np.linalg.norm(C0)),
           "smooth, noisy columns": score(inverse(power(Cm, g, samples.scale) @ Q[:, score.lights], g, samples.scale)),
           "smooth, clean columns": score(inverse(power(C0, g, samples.scale) @ Q[:, score.lights], g, samples.scale))}
    T = score.T[:, score.keep]
    for name, Cx in (("noisy", Cm), ("clean", C0)):
        fC = power(Cx, g, samples.scale)
        Qb, *_ = np.linalg.lstsq(fC, power(T, g, samples.scale), rcond=None)
        P = np.zeros_like(score.T)
        P[:, score.keep] = inverse(fC @ Qb, g, samples.scale)
        out[f"best coefficients on the truth, {name} columns"] = score(P)
    return out


def add_variant_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of the one-scene variant benchmarks: ``--scene``, ``--images``, ``--seeds``, ``--frozen-noise``."""
    ap.add_argument("--scene", default="shadow")
    ap.add_argument("--images", type=int, default=300)
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--frozen-noise", action="store_true", help="One seed for every image (the rig's default).")


def open_variant_captures(a):
    """Print the run's header and open its captures: ``(independent, spec, opened, cached, truth, cache_path)``
    (:func:`bench_clean_truth.open_clean_rig` at 64 spp)."""
    independent = not a.frozen_noise
    print(f"machine: {os.cpu_count()} cores, no GPU; {a.scene} at {a.images} images, captures at 64 spp, "
          f"{'a seed per image' if independent else 'one seed'}; eq 15 against the clean truth")
    return (independent,) + tuple(open_clean_rig(a.scene, spp=64, independent_noise=independent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_variant_arguments(ap)
    ap.add_argument("--splits", default="75,100,150,175,200", help="Rows r of the split (columns: images - r).")
    ap.add_argument("--clean-columns", action="store_true", help="Also render the columns at 4096 spp and decompose.")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    independent, spec, opened, cached, truth, cache_path = open_variant_captures(a)
    C = cached.image_shape[2]
    out = {"scene": a.scene, "images": a.images, "independent_noise": independent, "trials": []}
    for seed in (int(s) for s in a.seeds.split(",")):
        rec = {"seed": seed, "split": {}}
        r = a.images // 2
        fits = {}  # rows -> (samples, the smoothed fit)
        for rows in sorted({int(x) for x in a.splits.split(",")} | {r}):
            s, coords = trial_samples(cached, opened, a.images, seed=seed, rows=rows)
            fits[rows] = s, smooth_nystrom(s, coords, seed=seed)
            rec["split"][str(rows)] = Scorer(truth, s).model(fits[rows][1])
            print(f"seed {seed}: split r={rows} c={a.images - rows}: smooth {rec['split'][str(rows)]:.4f}", flush=True)
        save_cache(cache_path, cached)
        base, model = fits[r]
        score = Scorer(truth, base)
        km = take_samples(cached, np.sort(kmeans_pixels(pixel_features(np.asarray(base.columns), C), r, seed=seed)),
                          base.lights)
        save_cache(cache_path, cached)
        score_km = Scorer(truth, km)
        rec["random pixels"] = {"smooth": score.model(model), "kernel-nystrom": score.model(kernel_nystrom(base, seed=seed))}
        rec["k-means pixels"] = {"smooth": score_km.model(smooth_nystrom(km, coords, seed=seed)),
                                 "kernel-nystrom": score_km.model(kernel_nystrom(km, seed=seed))}
        print(f"seed {seed}: pixels at random: smooth {rec['random pixels']['smooth']:.4f}, kernel Nyström "
              f"{rec['random pixels']['kernel-nystrom']:.4f}; by k-means: smooth {rec['k-means pixels']['smooth']:.4f}, "
              f"kernel Nyström {rec['k-means pixels']['kernel-nystrom']:.4f}", flush=True)
        print(f"seed {seed}: the smoothed fit's choice: γ {model.gamma}, λ {model.info['lambda']}, μ {model.info['mu']}, "
              f"design {model.info['design']}")
        fit = global_fit(base, model, coords)
        rec["per-cluster"] = per_cluster(base, model, fit, coords, score, (2, 4), (0.03, 0.1, 0.3, 1.0, 3.0, 10.0))
        for k, errs in rec["per-cluster"].items():
            print(f"seed {seed}: per-cluster coefficients, {k} clusters, by λ₂: "
                  + ", ".join(f"{w}: {e:.4f}" for w, e in errs.items()), flush=True)
        rec["residual"] = residual_over_image(base, fit, score, (0.0, 0.1, 0.25, 0.5, 1.0))
        print(f"seed {seed}: residual over the image, by α: " + ", ".join(f"{w}: {e:.4f}" for w, e in rec["residual"].items()))
        rec["distance pull"] = distance_pull(base, fit, coords, score, (1, 2), (1e-3, 3e-3, 1e-2), (0.0, 3e-3, 1e-2, 3e-2))
        best = min(rec["distance pull"], key=rec["distance pull"].get)
        print(f"seed {seed}: distance-weighted pull, best of {len(rec['distance pull'])} against the truth: "
              f"{best}: {rec['distance pull'][best]:.4f}; without smoothness: "
              + ", ".join(f"{k}: {v:.4f}" for k, v in rec["distance pull"].items() if k.endswith("mu=0.0")), flush=True)
        if a.clean_columns:
            C0 = clean_columns(a.scene, base, independent, spec)
            rec["decomposition"] = decomposition(base, fit, score, C0)
            print(f"seed {seed}: " + "; ".join(f"{k} {v:.4f}" for k, v in rec["decomposition"].items()), flush=True)
        out["trials"].append(rec)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
