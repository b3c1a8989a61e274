"""Compressive light transport sensing (Peers, Mahajan, Lamond, Ghosh, Matusik, Ramamoorthi, Debevec
2009; Sen and Darabi 2009): non-adaptive random patterns, and each pixel's response to the light
plane recovered as a sparse vector in a 2-D wavelet basis.

The rig shows ``k - 1`` Bernoulli patterns (each light on with probability 1/2) and the all-on
pattern, the shared offset: ``T (2 b_i - 1) = 2 T b_i - T 1`` turns each binary pattern into a ±1
Bernoulli measurement, whose sensing matrix has the restricted isometry property with high
probability. Each row ``t`` of the flat transport (a pixel channel's response over the light plane)
is ``t = Ψᵀ a`` with ``a`` the coefficients of an orthonormal 2-D wavelet transform of the plane
(pywavelets, ``wavedec2`` / ``waverec2``, periodic extension); the ``k`` measurements of a row
are ``y = Φ Ψᵀ a``, and ``a`` is found by orthogonal matching pursuit (scikit-learn's
``orthogonal_mp_gram``: one Gram matrix of the dictionary for every pixel, each pixel solved by
Cholesky updates). The sparsity (atoms per row) is chosen by held-out patterns: a fifth of the
binary patterns is left out, the others' pursuit path predicts them, and the sparsity with the
least held-out error on a sample of rows is refit on every pattern.

Sen and Darabi's hierarchical use of coherence between neighbouring pixels (a pixel's support
as the prior of its neighbours') is not used: on relume's scenes (48x36 px, 32x32 lights) the
pursuit of every pixel, independently, costs seconds (``benchmarks/bench_budget.py``).

The result is a :class:`~relume.core.nystrom.Model` with ``columns`` the rows' wavelet coefficients
(at the atoms any row uses) and ``Q`` those atoms' synthesis: ``T̂ = A Ψ``.

References
----------
Peers et al., "Compressive light transport sensing", ACM TOG 28(1):3, 2009; Sen, Darabi,
"Compressive dual photography", Computer Graphics Forum 28(2), 2009; Pati, Rezaiifar,
Krishnaprasad, "Orthogonal matching pursuit", 1993; Rubinstein, Zibulevsky, Elad, "Efficient
implementation of the K-SVD algorithm using batch orthogonal matching pursuit", 2008.
"""

from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np

from .._optional import attempt_import
from ..errors import check_int, require
from ..core.pattern_models import pattern_model

#: The wavelet of the light plane's basis: Haar, whose atoms are piecewise constant, so a shadow
#: edge or a caustic's bright spot costs few atoms at every scale.
WAVELET = "haar"

#: Share of the binary patterns held out to choose the sparsity (:func:`choose_sparsity`).
HOLDOUT_SHARE = 0.2

#: Rows (pixel channels) whose held-out error chooses the sparsity: one number chosen from 500
#: rows' pooled errors, at a tenth of the full fit's cost on 48x36 px (5184 rows).
HOLDOUT_ROWS = 500

#: The sparsities tried, as fractions of the measurements ``k``: OMP recovers ``s``-sparse vectors
#: from about ``2 s log(n / s)`` random measurements, so ``s`` beyond ``k / 4`` fits noise; below
#: ``k / 32`` it is a handful of atoms at the budgets used (40-400 images).
SPARSITY_SHARES = (1 / 32, 1 / 16, 1 / 8, 1 / 4)
#: The most atoms per row: scikit-learn's Gram pursuit copies the ``p x p`` Gram matrix for every
#: row and then costs ``p s² / 2``; at 1024 lights and 32 atoms a row is about 6 ms on one core
#: (measured with ``orthogonal_mp_gram``, 1000 rows of 400 measurements: 4.4 s at 12 atoms,
#: 9.3 s at 50, 24 s at 100), so 5184 rows are half a minute.
SPARSITY_MAX = 32

#: The most atoms for which the pursuit works on the dictionary's Gram matrix (``p x p``, one copy
#: per row in scikit-learn's ``orthogonal_mp_gram``); beyond, on the ``k x p`` dictionary itself
#: (``orthogonal_mp``, one copy of it per row), the same pursuit. At 128x96 lights (``p`` = 12416)
#: with 400 measurements and 32 atoms a row took 4.0 s on the Gram matrix and 0.82 s on the
#: dictionary (2 shared cores at a load of 13); at 1024 lights both about 40 ms.
GRAM_MAX_ATOMS = 4096

#: Rows solved per call of the pursuit (bounds the Gram-products' temporaries, ``n x rows`` float64).
ROW_BATCH = 4096


def light_shape_2d(light_shape) -> tuple[int, int]:
    """The plane the wavelets run over: ``(Ly, Lx)``, or ``(1, L)`` for a list of lights."""
    light_shape = tuple(int(s) for s in light_shape)
    return light_shape if len(light_shape) == 2 else (1, light_shape[0])


#: Largest batch of unit coefficients reconstructed at once by :func:`wavelet_atoms`, in entries
#: (``batch x n`` float64: 64 MB).
ATOM_BATCH_ENTRIES = 1 << 23


@lru_cache(maxsize=8)
def wavelet_atoms(light_shape: tuple[int, ...], wavelet: str = WAVELET):
    """The synthesis atoms ``Ψ`` ``(p, n)``: row ``i`` is ``waverec2`` of the ``i``-th unit coefficient.

    With periodic extension (``mode="periodization"``) and sides that are powers of two the
    transform is orthonormal (``p = n``, ``Ψ Ψᵀ = I``); other sides give a few more coefficients
    than lights (a frame whose atoms are cut to the grid). Held sparse: a Haar atom of level ``j``
    covers ``4^j`` lights, so ``Ψ`` holds about ``n (3 log₂(side) + 1)`` non-zeros instead of ``n²``
    entries (at 256x192 lights, 1.2 million against 2.4 billion); the atoms are reconstructed in
    batches (:data:`ATOM_BATCH_ENTRIES`).

    Returns
    -------
    scipy.sparse.csr_array of shape (p, n), float64 (cached: do not modify)
    """
    from scipy import sparse

    pywt = attempt_import("pywt")
    shape = light_shape_2d(light_shape)
    n = int(np.prod(shape))
    axes = (1, 2) if shape[0] > 1 else (2,)  # a batch axis first

    def layout(b):  # the coefficient array's shape and slices for a batch of b planes
        arr, slices = pywt.coeffs_to_array(pywt.wavedecn(np.zeros((b,) + shape), wavelet, mode="periodization", axes=axes),
                                           axes=axes)
        return arr.shape, slices

    (_, *coefficient_shape), _ = layout(1)
    p = int(np.prod(coefficient_shape))
    batch = max(1, ATOM_BATCH_ENTRIES // max(n, p))
    layouts = {}
    rows, cols, vals = [], [], []
    for a in range(0, p, batch):
        b = min(batch, p - a)
        arr_shape, slices = layouts.setdefault(b, layout(b))
        unit = np.zeros((b, p))
        unit[np.arange(b), a + np.arange(b)] = 1.0
        rec = pywt.waverecn(pywt.array_to_coeffs(unit.reshape(arr_shape), slices, output_format="wavedecn"),
                            wavelet, mode="periodization", axes=axes)
        rec = rec[:, : shape[0], : shape[1]].reshape(b, n)
        i, j = np.nonzero(rec)
        rows.append(i + a)
        cols.append(j)
        vals.append(rec[i, j])
    return sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(p, n))


def compressive_patterns(light_shape, k: int, *, seed: int = 0) -> np.ndarray:
    """The all-on pattern and ``k - 1`` Bernoulli(1/2) binary patterns, ``(k, n)`` float64 (seeded)."""
    n = int(np.prod(light_shape))
    k = check_int(k, "compressive patterns", 2, 1 << 20)
    rng = np.random.default_rng([int(seed), 29])
    X = (rng.random((k, n)) < 0.5).astype(np.float64)
    X[0] = 1.0
    return X


def _pursue(D: np.ndarray, Y: np.ndarray, s: int) -> np.ndarray:
    """OMP of every column of ``Y`` ``(k, q)`` over the unit-norm atoms ``D`` ``(k, p)``: coefficients ``(p, q)``
    (on the Gram matrix up to :data:`GRAM_MAX_ATOMS` atoms, on ``D`` itself beyond)."""
    from sklearn.linear_model import orthogonal_mp, orthogonal_mp_gram

    gram = D.shape[1] <= GRAM_MAX_ATOMS
    G = D.T @ D if gram else None
    out = []
    with warnings.catch_warnings():  # a dark row ends the pursuit at once, with a warning per row
        warnings.simplefilter("ignore", RuntimeWarning)
        for a in range(0, Y.shape[1], ROW_BATCH):
            Yb = Y[:, a:a + ROW_BATCH]
            coef = orthogonal_mp_gram(G, D.T @ Yb, n_nonzero_coefs=int(s)) if gram else orthogonal_mp(D, Yb, n_nonzero_coefs=int(s))
            out.append(np.asarray(coef).reshape(D.shape[1], -1))
    return np.concatenate(out, axis=1)


def _path_errors(D: np.ndarray, Y: np.ndarray, held: np.ndarray, fit: np.ndarray, s: int) -> np.ndarray:
    """Squared held-out errors ``(s,)``: each row's pursuit on the ``fit`` measurements, 1 to ``s`` atoms,
    predicting the ``held`` ones (one row at a time: scikit-learn's path of several targets at once
    is cut to the first target's length when a pursuit ends early)."""
    from sklearn.linear_model import orthogonal_mp, orthogonal_mp_gram

    Df, Dh = D[fit], D[held]
    gram = D.shape[1] <= GRAM_MAX_ATOMS  # as _pursue
    G = Df.T @ Df if gram else None
    Xy = Df.T @ Y[fit] if gram else None
    err = np.zeros(s)
    for t in range(Y.shape[1]):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            if gram:
                coef, n_iter = orthogonal_mp_gram(G, Xy[:, t], n_nonzero_coefs=int(s), return_path=True, return_n_iter=True)
            else:
                coef, n_iter = orthogonal_mp(Df, Y[fit, t], n_nonzero_coefs=int(s), return_path=True, return_n_iter=True)
        coef = np.asarray(coef).reshape(D.shape[1], -1)[:, :max(int(n_iter), 1)]
        if int(n_iter) == 0:
            coef = np.zeros((D.shape[1], 1))
        coef = np.concatenate([coef, np.repeat(coef[:, -1:], s - coef.shape[1], axis=1)], axis=1)  # an early end keeps its fit
        err += np.sum((Dh @ coef - Y[held, t][:, None]) ** 2, axis=0)
    return err


def _dictionary(patterns: np.ndarray, atoms) -> tuple[np.ndarray, np.ndarray]:
    """``(D, norms)``: the ±1 sensing matrix (the all-on row kept) times ``Ψᵀ`` (``atoms``, the sparse
    ``(p, n)`` of :func:`wavelet_atoms`), columns scaled to unit norm."""
    S = np.asarray(patterns, dtype=np.float64).copy()
    S[1:] = 2.0 * S[1:] - S[0]
    D = np.asarray((atoms @ S.T).T)
    norms = np.linalg.norm(D, axis=0)
    norms[norms == 0] = 1.0
    return D / norms, norms


def _signed_measurements(images: np.ndarray) -> np.ndarray:
    """``(k, q)`` measurements of the ±1 patterns from the images ``(q, k)`` under the binary ones."""
    Y = np.asarray(images, dtype=np.float64).T.copy()
    Y[1:] = 2.0 * Y[1:] - Y[0]
    return Y


def choose_sparsity(images: np.ndarray, patterns: np.ndarray, atoms: np.ndarray, *, seed: int = 0) -> tuple[int, dict]:
    """The sparsity among :data:`SPARSITY_SHARES` whose held-out error is least.

    Parameters
    ----------
    images : ndarray of shape (m, k)
    patterns : ndarray of shape (k, n)
    atoms : sparse array of shape (p, n)
        :func:`wavelet_atoms`.

    Returns
    -------
    (int, dict)
        The sparsity, and each tried sparsity's held-out relative error (eq 15's measure, over the
        held-out patterns' images of :data:`HOLDOUT_ROWS` rows).
    """
    m, k = images.shape
    rng = np.random.default_rng([int(seed), 2929])
    binary = np.arange(1, k)
    held = np.sort(rng.choice(binary, size=max(1, int(round(HOLDOUT_SHARE * binary.size))), replace=False))
    fit = np.setdiff1d(np.arange(k), held)
    rows = np.sort(rng.choice(m, size=min(m, HOLDOUT_ROWS), replace=False))
    Y = _signed_measurements(images[rows])
    D, _ = _dictionary(patterns, atoms)
    candidates = sorted({min(SPARSITY_MAX, max(1, int(share * fit.size))) for share in SPARSITY_SHARES})
    err = _path_errors(D, Y, held, fit, candidates[-1])
    total = max(float(np.sum(Y[held] ** 2)), 1e-300)
    scores = {s: float(np.sqrt(err[s - 1] / total)) for s in candidates}
    best = min(scores, key=scores.get)
    return min(SPARSITY_MAX, int(round(best * k / fit.size))), scores


def compressive_model(images: np.ndarray, patterns: np.ndarray, image_shape, light_shape, *, sparsity: int | None = None,
                      wavelet: str = WAVELET, seed: int = 0):
    """Recover every row's wavelet coefficients from the images under ``patterns`` (module docstring).

    Parameters
    ----------
    images : ndarray of shape (m, k)
        Flat images, column ``i`` under pattern ``i``.
    patterns : ndarray of shape (k, n)
        From :func:`compressive_patterns` (the all-on pattern first).
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)
    sparsity : int, keyword-only, optional
        Atoms per row; by held-out patterns (:func:`choose_sparsity`) if omitted.
    wavelet : str, keyword-only
    seed : int, keyword-only
        Seeds the held-out split.

    Returns
    -------
    Model
        ``columns`` ``(m, u)``: each row's coefficients at the ``u`` atoms some row uses; ``Q``: those
        atoms ``(u, n)``. ``info``: ``images`` (k), ``sparsity``, ``sparsity_scores``.
    """
    images = np.asarray(images, dtype=np.float64)
    patterns = np.asarray(patterns, dtype=np.float64)
    k, n = patterns.shape
    require(images.ndim == 2 and images.shape[1] == k, f"images must have shape (m, k) with k={k}, got {images.shape}")
    require(np.all(patterns[0] == 1.0), "compressive patterns must start with the all-on pattern (the shared offset)")
    atoms = wavelet_atoms(tuple(int(s) for s in light_shape), wavelet)
    scores = {}
    if sparsity is None:
        sparsity, scores = choose_sparsity(images, patterns, atoms, seed=seed) if k >= 8 else (max(1, k // 4), {})
    sparsity = check_int(sparsity, "sparsity", 1, min(k, atoms.shape[0]))
    D, norms = _dictionary(patterns, atoms)
    coef = _pursue(D, _signed_measurements(images), sparsity) / norms[:, None]  # (p, m)
    used = np.flatnonzero(np.any(coef != 0, axis=1))
    if used.size == 0:  # nothing lit anywhere: one zero atom keeps the model's shape
        used = np.zeros(1, dtype=np.int64)
    return pattern_model(coef[used].T, atoms[used].toarray(), image_shape, light_shape, all_on=images[:, 0], method="compressive",
                         info={"images": int(k), "sparsity": int(sparsity), "wavelet": wavelet,
                               "sparsity_scores": {str(s): v for s, v in scores.items()}})


def capture_compressive(measure, image_shape, light_shape, images: int, *, seed: int = 0, sparsity: int | None = None):
    """Show ``images`` patterns (:func:`compressive_patterns`) through ``measure`` and recover (:func:`compressive_model`).

    Parameters
    ----------
    measure : callable (ndarray of shape (k,) + light_shape) -> ndarray of shape (k, H, W, C)
        A pattern rig's ``patterns``.

    Returns
    -------
    Model
    """
    light_shape = tuple(int(s) for s in light_shape)
    X = compressive_patterns(light_shape, images, seed=seed)
    M = np.asarray(measure(X.reshape((-1,) + light_shape)), dtype=np.float32)
    m = int(np.prod(image_shape))
    return compressive_model(M.reshape(-1, m).T, X, image_shape, light_shape, sparsity=sparsity, seed=seed)
