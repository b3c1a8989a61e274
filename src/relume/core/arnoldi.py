"""Optical Arnoldi (O'Toole and Kutulakos 2010): a low-rank transport from products ``T x`` and, in
the dual setup, ``Tᵀ y``, each one image, chosen by a Krylov iteration run through the scene.

The scene is the matrix-vector product: showing a light pattern ``x`` and taking an image gives
``T x``; showing a pixel pattern ``y`` from the camera's side (the dual setup) and imaging the light
plane gives ``yᵀ T``. A Krylov iteration picks each pattern from the images before it.

- **General transport, dual setup**: Golub–Kahan–Lanczos bidiagonalisation (the Arnoldi process
  of ``[0 T; Tᵀ 0]``), alternating a light pattern ``v_j`` and a pixel pattern ``u_j``, each
  re-orthogonalised against all before it. The images give ``T V`` and ``Uᵀ T``.
- **Symmetric transport** (``light_shape == (H, W)``, light ``j`` on the point that pixel ``j``
  sees, section 5.3 of Wang et al.): Lanczos, light patterns only (``T`` is its own dual). The
  images give ``T V``, and ``Vᵀ T = (T V)ᵀ``.

Colour: a light pattern's image holds every channel, and a grey pixel pattern's light-plane image
too, so the iteration runs on the channels' sum ``G = Σ_c T_c`` (one image per product) and the
model keeps each channel's own products. On a transport of rank k (all channels together), k
steps are exact.

The reconstruction uses every image: ``T̂_c = T_c V Vᵀ + U Uᵀ T_c (I - V Vᵀ)``, exact on the
Krylov spaces from both sides (the textbook Lanczos estimate ``U Uᵀ T_c V Vᵀ`` drops
``T_c V Vᵀ``'s part outside ``U``; with ``U = V`` in the symmetric case). Krylov vectors are signed:
each costs one image of ``x - min(x)`` plus the all-on image shared by all
(:class:`~relume.core.pattern_models.SignedProducts`, ``"offset"``), or two images (``"split"``);
the all-on image is also the first pattern (the iteration starts from ``1 / √n``), and the dual
setup's offset is its own all-on pixel pattern. The model's ``images`` counts every image taken.

References
----------
O'Toole, Kutulakos, "Optical computing for fast light transport analysis", ACM TOG 29(6):164,
SIGGRAPH Asia 2010; Golub, Kahan, "Calculating the singular values and pseudo-inverse of a
matrix", SIAM J. Numer. Anal. B 2(2), 1965; Lanczos 1950.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import require
from .pattern_models import SignedProducts, pattern_model

#: A new Krylov vector whose norm after re-orthogonalisation is below this fraction of its norm
#: before has no new direction (the products span an invariant subspace, or float64 round-off):
#: the iteration stops there rather than normalise noise.
BREAKDOWN = 1e-10

#: Gram–Schmidt passes per new Krylov vector: "twice is enough" (Giraud et al. 2005) for
#: orthogonality to working precision.
REORTHOGONALISE = 2


def _orthogonalise(w: np.ndarray, basis: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """``w`` minus its components along the orthonormal ``basis``, and the kept share of its norm."""
    before = float(np.linalg.norm(w))
    if basis:
        B = np.stack(basis, axis=1)
        for _ in range(REORTHOGONALISE):
            w = w - B @ (B.T @ w)
    after = float(np.linalg.norm(w))
    return w, (after / before if before > 0 else 0.0)


def _shown_step(applied: np.ndarray, product: np.ndarray, basis: list, products: list) -> tuple[np.ndarray, np.ndarray]:
    """The vector a rig was shown (a Krylov vector rounded to its pattern levels) made the basis's
    next one, with its product exact: ``w = x̃ - B Bᵀ x̃`` and ``T w = T x̃ - (T B) Bᵀ x̃`` from the
    products before it, both divided by ``|w|``."""
    w = np.asarray(applied, dtype=np.float64).copy()
    p = np.asarray(product, dtype=np.float64).reshape(-1).copy()
    if basis:
        B = np.stack(basis, axis=1)
        PB = np.stack([np.asarray(q).reshape(-1) for q in products], axis=1)
        for _ in range(REORTHOGONALISE):
            c = B.T @ w
            w = w - B @ c
            p = p - PB @ c
    norm = float(np.linalg.norm(w))
    return w / norm, (p / norm).reshape(np.shape(product))


def arnoldi_model(forward, image_shape, light_shape, images: int, *, adjoint=None, symmetric: bool = False,
                  signed: str = "offset", every: int | None = None, stop: Callable | None = None,
                  levels: int | None = None):
    """Capture with the Krylov iteration through ``forward`` (and ``adjoint``) until ``images`` images are taken.

    Parameters
    ----------
    forward : callable (ndarray of shape (k, n)) -> ndarray of shape (k, m)
        Flat images ``T x`` under ``k`` non-negative light patterns (one image each).
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)
    images : int
        The most images to take, >= 1 (2 with the dual setup).
    adjoint : callable (ndarray of shape (k, H·W)) -> ndarray of shape (k, C, n), keyword-only
        ``yᵀ T_c`` per channel under ``k`` non-negative pixel patterns (the dual setup); needed
        unless ``symmetric``.
    symmetric : bool, keyword-only
        ``light_shape == (H, W)`` and each channel's ``T_c`` symmetric: Lanczos on light patterns.
    signed : {"offset", "split"}, keyword-only
        How a signed pattern is measured (:class:`~relume.core.pattern_models.SignedProducts`).
    every, stop : keyword-only, optional
        Every ``every`` images (after a whole step), the model so far is made and passed to
        ``stop(model) -> bool``; True ends the iteration there (a target reached). The model returned
        is then that one: the same as a capture with a budget of the images taken.
    levels : int, keyword-only, optional
        The values a shown pattern takes (255: an 8-bit projector image). Each Krylov vector is
        rounded to them as it is shown, and the vector shown, orthonormalised against those
        before it, takes its place, its product made exact from theirs (:func:`_shown_step`): the
        model is built from what the scene was shown. None: shown as computed.

    Returns
    -------
    Model
        ``columns`` ``(m, k_v + C·k_u)`` (``T V`` and ``U`` per channel), ``Q`` ``(k_v + C·k_u, n)``
        (``Vᵀ`` and ``Uᵀ T_c (I - V Vᵀ)`` per channel); ``info``: ``images`` (taken, the offsets
        included), ``light_patterns`` ``k_v``, ``pixel_patterns`` ``k_u``, ``symmetric``.

    Raises
    ------
    InputError
        Without ``adjoint`` for a non-symmetric transport, or a symmetric one whose lights are not its pixels.
    """
    H, W, C = (int(s) for s in image_shape)
    light_shape = tuple(int(s) for s in light_shape)
    n, P_ = int(np.prod(light_shape)), H * W
    if symmetric:
        require(n == P_, f"a symmetric transport's lights must be its pixels ({P_}), got {n} lights")
    else:
        require(adjoint is not None, "arnoldi needs the dual setup (pixel patterns, Tᵀ y) for a transport that is not symmetric")
    require(int(images) >= (1 if symmetric else 2),
            f"arnoldi images must be >= {1 if symmetric else 2}, got {images}")
    budget = int(images)
    fwd = SignedProducts(lambda X: np.asarray(forward(X), dtype=np.float64), n, signed, levels=levels)
    dual = None if symmetric else SignedProducts(lambda Y: np.asarray(adjoint(Y), dtype=np.float64).reshape(len(Y), -1), P_,
                                                 signed, levels=levels)
    taken = lambda: fwd.images + (0 if dual is None else dual.images)  # noqa: E731

    V, TV = [], []  # light patterns (n,) orthonormal, and their images (m,)
    U, UT = [], []  # pixel patterns (H·W,) orthonormal, and their light-plane images (C, n)
    v = np.full(n, 1.0 / np.sqrt(n))
    due = [int(every) if every else None]
    stopped_at = []  # the model that ``stop`` accepted

    def checkpoint() -> bool:
        """After a whole step: every ``every`` images, ``stop`` on the model so far."""
        if stop is None or due[0] is None or taken() < due[0]:
            return False
        while due[0] <= taken():
            due[0] += int(every)
        model = _assemble(V, TV, U, UT, symmetric, (H, W, C), light_shape, taken(), signed)
        if stop(model):
            stopped_at.append(model)
            return True
        return False

    while True:
        # a light pattern
        if taken() + fwd.cost(v) > budget:
            break
        product = fwd(v)
        if levels is not None:
            v, product = _shown_step(fwd.applied, product, V, TV)
        V.append(v)
        TV.append(product)
        g = TV[-1].reshape(P_, C).sum(axis=1)  # G v: the channels' sum (pixel space)
        if symmetric:
            if checkpoint():
                break
            v, kept = _orthogonalise(g, V)
            if kept < BREAKDOWN:
                break
            v = v / np.linalg.norm(v)
            continue
        # a pixel pattern
        u, kept = _orthogonalise(g, U)
        if kept < BREAKDOWN:
            break
        u = u / np.linalg.norm(u)
        if taken() + dual.cost(u) > budget:
            break
        product = dual(u).reshape(C, n)
        if levels is not None:
            u, product = _shown_step(dual.applied, product, U, UT)
        U.append(u)
        UT.append(product)
        if checkpoint():
            break
        v, kept = _orthogonalise(UT[-1].sum(axis=0), V)  # Gᵀ u
        if kept < BREAKDOWN:
            break
        v = v / np.linalg.norm(v)
    require(bool(V), f"arnoldi images must allow one light pattern, got {budget}")
    if stopped_at:
        return stopped_at[0]
    return _assemble(V, TV, U, UT, symmetric, (H, W, C), light_shape, taken(), signed)


def _assemble(V, TV, U, UT, symmetric: bool, image_shape, light_shape, images: int, signed: str):
    """The pattern model ``T̂_c = T_c V Vᵀ + U Uᵀ T_c (I - V Vᵀ)`` from the steps so far (module docstring)."""
    H, W, C = image_shape
    n, P_ = int(np.prod(light_shape)), H * W
    m = P_ * C
    Vm = np.stack(V, axis=1)  # (n, kv)
    TVm = np.stack(TV, axis=1)  # (m, kv)
    kv = Vm.shape[1]
    if symmetric:  # U = V; Vᵀ T_c = (T_c V)ᵀ
        Um = Vm
        UTc = [TVm[c::C].T for c in range(C)]  # (kv, n) each
    else:
        Um = np.stack(U, axis=1) if U else np.zeros((P_, 0))
        UTc = [np.stack([d[c] for d in UT]) if UT else np.zeros((0, n)) for c in range(C)]
    ku = Um.shape[1]
    columns = np.zeros((m, kv + C * ku))
    columns[:, :kv] = TVm
    Q = np.empty((kv + C * ku, n))
    Q[:kv] = Vm.T
    for c in range(C):
        columns[c::C, kv + c * ku: kv + (c + 1) * ku] = Um
        Q[kv + c * ku: kv + (c + 1) * ku] = UTc[c] - (UTc[c] @ Vm) @ Vm.T
    all_on = TVm[:, 0] * np.sqrt(n)  # the first pattern is 1 / √n
    return pattern_model(columns, Q, (H, W, C), light_shape, all_on=all_on, method="arnoldi",
                         info={"images": int(images), "light_patterns": int(kv), "pixel_patterns": int(0 if symmetric else ku),
                               "symmetric": bool(symmetric), "signed": signed})
