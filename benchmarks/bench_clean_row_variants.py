"""Shadow against the clean truth, round two: how much of the smoothed fit's error is the rows' noise, and what was tried against it.

Usage::

    python benchmarks/bench_clean_row_variants.py [--scene shadow] [--images 300] [--seeds 0,1]
        [--frozen-noise] [--json OUT]

The captures (64 spp, a seed per image unless ``--frozen-noise``) and the clean partial truth
(48 test lights at 4096 spp) are those of ``bench_clean_truth.py``; eq 15 (Wang et al. 2009) is
taken over the test lights no method sampled, at the unsampled pixels, as in
``bench_clean_smooth_variants.py``, whose 4096-spp renders of each trial's columns it reuses
(rendered when missing). Per trial seed, with ``r = c = images / 2``:

- **rows' noise**: each test light's coefficients fit by a ridge (the smoothed fit's γ and λ, no
  smoothness, nothing pulled) to the sampled pixels' rows as captured, and to the truth's entries
  at the same pixels (rows without noise), with ``A`` from the noisy or the 4096-spp columns;
- **transposed fit**: the smoothed fit with rows and columns exchanged (each pixel a combination
  of the sampled pixels' rows, coefficients fit to the columns, pulled toward the thin-plate
  weights over the image plane and smooth over it), alone and averaged with the smoothed fit;
- **residual correction**: the smoothed fit plus ``α`` times the transposed coefficients applied to
  its residual at the sampled pixels (``f(C)Q + α Pᵀ(f(R) - f(A)Q)``);
- **rows' low rank**: the rows replaced by a truncated SVD (the Gavish-Donoho threshold, and 20,
  40, 80 components) before the smoothed fit;
- **a light graph from the rows**: each light joined to its ``k`` nearest lights by its entries of
  ``f(R)`` (and to its grid neighbours), the smoothness prior on that graph;
- **noisy rows weighed down**: each sampled pixel's row and its columns' entries scaled by
  ``(v / median v + τ)^(-p/2)``, ``v`` the squared difference of its two measurements of ``A``;
- **rows denoised along the light plane**: each row, as an image over the lights, through a
  Gaussian filter (σ = 0.5 light; ``scipy.ndimage``) or, where scikit-image is installed (it is not
  a dependency of relume: ``pip install scikit-image``), a wavelet (BayesShrink), total-variation
  (weight 0.1 and 0.3 of the row's spread) or non-local-means denoiser, before the smoothed fit and
  kernel Nyström; with the rows' own error against the truth.

Transposed fit and residual correction pick their weights (γ, λ, μ, α) with the truth: they bound
what a held-out choice could gain. The others choose as the smoothed fit does, by held-out samples.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_clean_denoise import gavish_donoho_omega  # noqa: E402
from bench_clean_smooth_variants import (Scorer, add_variant_arguments, clean_columns, global_fit, inverse,  # noqa: E402
                                         open_variant_captures, power)
from bench_clean_truth import save_cache, trial_samples  # noqa: E402

from relume.core.interpolation import interpolation_weights  # noqa: E402
from relume.core.method import kernel_nystrom  # noqa: E402
from relume.core.samples import sampled_rows  # noqa: E402
from relume.core.smooth_nystrom import (SMOOTH_MUS, CoefficientSolver, DenseLaplacianBasis, column_block,  # noqa: E402
                                        laplacian_eigen, light_graph_laplacian, select_smooth, smooth_nystrom)


def ridge_errors(samples, g, lam_units, score, C0):
    sr = sampled_rows(samples.pixels, samples.n_channels)
    Cm = np.asarray(samples.columns, dtype=np.float64)
    fC, fC0 = power(Cm, g, samples.scale), power(C0, g, samples.scale)
    rows = power(np.asarray(samples.rows, dtype=np.float64)[:, score.lights], g, samples.scale)
    clean_rows = power(score.T[sr], g, samples.scale)
    unit = float(np.sum(fC[sr] ** 2)) / fC.shape[1]
    out = {}
    for name, A, B, Cpred in (("noisy A, captured rows", fC[sr], rows, fC), ("noisy A, rows without noise", fC[sr], clean_rows, fC),
                              ("clean A, rows without noise, clean columns", fC0[sr], clean_rows, fC0)):
        q = np.linalg.solve(A.T @ A + lam_units * unit * np.eye(A.shape[1]), A.T @ B)
        out[name] = score(inverse(Cpred @ q, g, samples.scale))
    return out


def transposed(samples, fit, score, alphas=(0.25, 0.5, 0.75, 1.0)):
    """The transposed smoothed fit, its average with the smoothed fit, and the residual correction, best against the truth."""
    g0, _, _, _, Q = fit
    H, Wd, Ch = samples.image_shape
    yy, xx = np.divmod(np.arange(H * Wd), Wd)
    pcoords = np.stack([yy, xx], 1).astype(np.float64)
    basis = DenseLaplacianBasis(*laplacian_eigen(pcoords))
    Cm, R = np.asarray(samples.columns, dtype=np.float64), np.asarray(samples.rows, dtype=np.float64)
    Wp = interpolation_weights(samples.pixels, np.arange(H * Wd), pcoords)  # (r, H·W)
    fQ = Q[:, score.lights]
    fit_k = [power(Cm[ch::Ch], g0, samples.scale) @ fQ for ch in range(Ch)]  # the smoothed fit, kernel space, (H·W, K)
    residual = [power(R[ch::Ch][:, score.lights], g0, samples.scale) - fit_k[ch][samples.pixels] for ch in range(Ch)]  # (r, K)
    P_col = inverse(power(Cm, g0, samples.scale) @ fQ, g0, samples.scale)
    best = {"transposed": np.inf, "average with the smoothed fit": np.inf, "residual correction": np.inf}
    for g in (1.0, 0.75, 0.5, 0.25):
        rows_k = [power(R[ch::Ch][:, score.lights], g, samples.scale).T for ch in range(Ch)]  # (K, r)
        fR = np.vstack([power(Cm[ch::Ch].T, g, samples.scale) for ch in range(Ch)])
        for design in ("rows", "columns"):
            blocks = [(R[ch::Ch][:, samples.lights] if design == "rows" else Cm[ch::Ch][samples.pixels]).T for ch in range(Ch)]
            sol = CoefficientSolver(np.vstack([power(b, g, samples.scale) for b in blocks]), fR, Wp, basis)
            for lam in (1e-4, 1e-3, 1e-2, 0.1, 1.0):
                for mu in (0.0, 3e-3, 1e-2, 3e-2, 0.1, 0.3):
                    Pt = sol.coefficients(lam, mu)  # (r, H·W)
                    pred = np.empty_like(P_col)
                    for ch in range(Ch):
                        pred[ch::Ch] = inverse(rows_k[ch] @ Pt, g, samples.scale).T
                    best["transposed"] = min(best["transposed"], score(pred))
                    best["average with the smoothed fit"] = min(best["average with the smoothed fit"], score(0.5 * (pred + P_col)))
                    if g == g0:
                        for a in alphas:
                            out = np.empty_like(P_col)
                            for ch in range(Ch):
                                out[ch::Ch] = inverse(fit_k[ch] + a * (Pt.T @ residual[ch]), g, samples.scale)
                            best["residual correction"] = min(best["residual correction"], score(out))
    return best


def rows_low_rank(samples, coords, score, seed):
    R = np.asarray(samples.rows, dtype=np.float64)
    U, sv, Vt = np.linalg.svd(R, full_matrices=False)
    tau = gavish_donoho_omega(min(R.shape) / max(R.shape)) * np.median(sv)
    out = {}
    for name, k in ((f"Gavish-Donoho ({int(np.sum(sv > tau))} components)", int(np.sum(sv > tau))), ("20", 20), ("40", 40), ("80", 80)):
        low = np.maximum((U[:, :k] * sv[:k]) @ Vt[:k], 0.0).astype(np.float32)
        out[name] = score.model(smooth_nystrom(replace(samples, rows=low), coords, seed=seed))
    return out


def fit_in_basis(samples, coords, basis, score, seed, mus=SMOOTH_MUS):
    ch = select_smooth(samples, coords, basis, seed=seed, mus=mus)
    fR = power(samples.rows, ch.gamma, samples.scale)
    fA = fR[:, samples.lights] if ch.design == "rows" else power(column_block(samples), ch.gamma, samples.scale)
    W = interpolation_weights(samples.lights, np.arange(samples.n), coords)
    Q = CoefficientSolver(fA, fR, W, basis).coefficients(ch.lam, ch.mu)
    return score(inverse(power(samples.columns, ch.gamma, samples.scale) @ Q[:, score.lights], ch.gamma, samples.scale))


def rows_graph(samples, coords, score, seed, ks=(4, 8, 16)):
    F = power(np.asarray(samples.rows, dtype=np.float64), 0.5, samples.scale).T  # (n, r·C)
    grid = -(light_graph_laplacian(coords) - np.diag(np.diag(light_graph_laplacian(coords))))
    out = {}
    for k in ks:
        _, idx = cKDTree(F).query(F, k + 1)
        adj = np.zeros_like(grid)
        adj[np.repeat(np.arange(F.shape[0]), k), idx[:, 1:].ravel()] = 1.0
        adj = np.maximum(np.maximum(adj, adj.T), grid)
        basis = DenseLaplacianBasis(*np.linalg.eigh(np.diag(adj.sum(1)) - adj))
        out[str(k)] = fit_in_basis(samples, coords, basis, score, seed, mus=SMOOTH_MUS + (0.3, 1.0))
    return out


def rows_weighed(samples, coords, score, seed, settings=((1, 1.0), (1, 0.3), (2, 1.0), (2, 0.3))):
    Ch = samples.n_channels
    R = np.asarray(samples.rows, dtype=np.float64)
    Ac = column_block(samples)
    v = np.mean((R[:, samples.lights] - Ac) ** 2, axis=1)
    sr = sampled_rows(samples.pixels, Ch)
    out = {}
    for p, tau in settings:
        w = (v / np.median(v) + tau) ** (-p / 2)
        cols = np.asarray(samples.columns, dtype=np.float64).copy()
        cols[sr] *= w[:, None]
        s = replace(samples, rows=(R * w[:, None]).astype(np.float32), columns=cols.astype(np.float32))
        out[f"p={p} tau={tau}"] = score.model(smooth_nystrom(s, coords, seed=seed))
    return out


def denoised_rows(R: np.ndarray, light_shape, kind: str) -> np.ndarray:
    """Each row of ``R`` ``(r·C, n)`` denoised as a ``light_shape`` image, clipped at 0, ``(r·C, n)`` float32."""
    from scipy.ndimage import gaussian_filter

    out = np.zeros(R.shape, dtype=np.float64)
    for i, row in enumerate(np.asarray(R, dtype=np.float64)):
        img = row.reshape(light_shape)
        if img.max() <= 0:
            continue
        if kind == "gaussian 0.5":
            d = gaussian_filter(img, 0.5, mode="nearest")
        else:
            from skimage.restoration import denoise_nl_means, denoise_tv_chambolle, denoise_wavelet, estimate_sigma

            if kind == "wavelet":
                d = denoise_wavelet(img, method="BayesShrink", mode="soft", rescale_sigma=True)
            elif kind.startswith("tv"):
                d = denoise_tv_chambolle(img, weight=float(kind.split()[1]) * img.std())
            else:
                sigma = estimate_sigma(img)
                d = denoise_nl_means(img, h=0.8 * sigma, sigma=sigma, patch_size=3, patch_distance=5, fast_mode=True)
        out[i] = np.nan_to_num(d).ravel()
    return np.maximum(out, 0.0).astype(np.float32)


def rows_denoised(samples, coords, score, seed):
    kinds = ("gaussian 0.5", "wavelet", "tv 0.1", "tv 0.3", "nl-means")
    if importlib.util.find_spec("skimage") is None:
        print("scikit-image not installed: the wavelet, TV and non-local-means denoisers are skipped")
        kinds = kinds[:1]
    sr = sampled_rows(samples.pixels, samples.n_channels)
    clean = score.T[sr]
    out = {}
    for kind in ("none",) + kinds:
        R = np.asarray(samples.rows) if kind == "none" else denoised_rows(samples.rows, samples.light_shape, kind)
        s = replace(samples, rows=R)
        out[kind] = {"rows": float(np.linalg.norm(R[:, score.lights] - clean) / np.linalg.norm(clean)),
                     "smooth-nystrom": score.model(smooth_nystrom(s, coords, seed=seed)),
                     "kernel-nystrom": score.model(kernel_nystrom(s, seed=seed))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_variant_arguments(ap)
    ap.add_argument("--only-denoised", action="store_true", help="Run the denoised rows' variant alone.")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    independent, spec, opened, cached, truth, cache_path = open_variant_captures(a)
    out = {"scene": a.scene, "images": a.images, "independent_noise": independent, "trials": []}
    for seed in (int(x) for x in a.seeds.split(",")):
        s, coords = trial_samples(cached, opened, a.images, seed=seed)
        save_cache(cache_path, cached)
        score = Scorer(truth, s)
        model = smooth_nystrom(s, coords, seed=seed)
        fit = global_fit(s, model, coords)
        rec = {"seed": seed, "smooth-nystrom": score.model(model)}
        print(f"seed {seed}: the smoothed fit {rec['smooth-nystrom']:.4f} (γ {model.gamma}, λ {model.info['lambda']}, "
              f"μ {model.info['mu']}, design {model.info['design']})", flush=True)
        if not a.only_denoised:
            C0 = clean_columns(a.scene, s, independent, spec)
            rec["rows' noise"] = ridge_errors(s, model.gamma, model.info["lambda"], score, C0)
            print(f"seed {seed}: ridge per test light (λ {model.info['lambda']}): "
                  + "; ".join(f"{k} {v:.4f}" for k, v in rec["rows' noise"].items()), flush=True)
            rec["transposed"] = transposed(s, fit, score)
            print(f"seed {seed}: best against the truth: " + "; ".join(f"{k} {v:.4f}" for k, v in rec["transposed"].items()), flush=True)
            rec["rows' low rank"] = rows_low_rank(s, coords, score, seed)
            print(f"seed {seed}: rows' truncated SVD: " + "; ".join(f"{k} {v:.4f}" for k, v in rec["rows' low rank"].items()), flush=True)
            rec["rows' light graph"] = rows_graph(s, coords, score, seed)
            print(f"seed {seed}: light graph from the rows, k nearest: " + "; ".join(f"{k} {v:.4f}" for k, v in rec["rows' light graph"].items()), flush=True)
            rec["rows weighed"] = rows_weighed(s, coords, score, seed)
            print(f"seed {seed}: noisy rows weighed down: " + "; ".join(f"{k} {v:.4f}" for k, v in rec["rows weighed"].items()), flush=True)
        rec["rows denoised"] = rows_denoised(s, coords, score, seed)
        print(f"seed {seed}: rows denoised along the light plane (rows' error, smoothed fit, kernel Nyström): "
              + "; ".join(f"{k} {v['rows']:.3f} {v['smooth-nystrom']:.4f} {v['kernel-nystrom']:.4f}"
                          for k, v in rec["rows denoised"].items()), flush=True)
        out["trials"].append(rec)
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
