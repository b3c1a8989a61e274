"""Multiplexed illumination (Schechner, Nayar and Belhumeur 2003): the transport from images under
Hadamard-derived binary patterns, exact from a full set, a low-pass estimate from fewer.

Each pattern turns on about half the lights, so every image collects about ``n / 2`` lights' worth
of signal instead of one: against additive camera noise the decoded entries are about ``√n / 2``
times less noisy than one light at a time (the multiplexing gain). Schechner et al. use the
S-matrix, which exists for ``n = 4t - 1`` lights; relume's grids have ``2^a x 2^b`` lights, for
which the equivalent non-negative set is the all-on pattern ``1`` and the half-on patterns
``(1 + w_i) / 2`` of the Walsh functions ``w_i`` (±1, a Sylvester Hadamard matrix): the all-on
image is the shared offset, ``T w_i = 2 T (1 + w_i)/2 - T 1``, so ``k`` Walsh functions cost ``k``
images (the all-on pattern is the first of them), the same count as the S-matrix's, at the same
gain up to ``(n + 1) / n``.

With fewer than ``n`` images: the first ``k`` Walsh functions in 2-D sequency order (fewest sign
changes over the light plane first) and the minimum-norm transport consistent with the images, which
for an orthogonal set is the projection of each pixel's light response onto those Walsh functions:
a low-pass reconstruction over the light plane. That is what multiplexing gives without a prior:
the unmeasured Walsh coefficients are unknown, and zero is the least-squares choice; sequency
order puts first the coefficients that carry a smooth response's energy. A side of the light
grid that is not a power of two is padded to one (the pad's lights do not exist: the patterns are
cut to the grid), so a full set there is the padded grid's size, more than ``n``.

References
----------
Schechner, Nayar, Belhumeur, "A theory of multiplexed illumination", ICCV 2003, and
"Multiplexing for optimal lighting", IEEE TPAMI 29(8), 2007; Harwit and Sloane, "Hadamard
Transform Optics", 1979 (S-matrices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import check_int, require
from .pattern_models import pattern_model

#: Singular values of the cut patterns below this fraction of the largest are dropped by the
#: minimum-norm decode on a padded grid: the cut Walsh functions of a padded grid can be nearly
#: dependent, and their inverse would multiply the camera's noise by its reciprocal.
DECODE_RCOND = 1e-6


def sequency_order(N: int) -> np.ndarray:
    """The rows of Sylvester's Hadamard matrix of order ``N`` (a power of two) by sign changes.

    Returns
    -------
    ndarray of shape (N,), int64
        ``order[s]`` is the row with ``s`` sign changes (the Walsh function of sequency ``s``).
    """
    from scipy.linalg import hadamard

    H = hadamard(N)
    changes = np.count_nonzero(np.diff(H, axis=1) != 0, axis=1)
    return np.argsort(changes, kind="stable")


def padded_shape(light_shape) -> tuple[int, ...]:
    """Each side of ``light_shape`` rounded up to a power of two: the Walsh functions' grid."""
    return tuple(1 << max(0, int(s) - 1).bit_length() for s in light_shape)


def full_pattern_count(light_shape) -> int:
    """Patterns that determine the transport exactly: the padded grid's size (``n`` on a ``2^a x 2^b`` grid)."""
    return int(np.prod(padded_shape(light_shape)))


@dataclass(frozen=True)
class HadamardPatterns:
    """The first ``k`` Walsh functions of a light grid and the binary patterns that measure them.

    Attributes
    ----------
    walsh : ndarray of shape (k, n), float64
        ±1 Walsh functions cut to the grid, in 2-D sequency order (the first is all ones).
    patterns : ndarray of shape (k, n), float64
        What the rig shows: ``1`` first, then ``(1 + w_i) / 2`` (0 or 1).
    padded : bool
        The grid is not ``2^a x 2^b`` (the Walsh functions are cut from a larger grid).
    """

    walsh: np.ndarray
    patterns: np.ndarray
    padded: bool


def hadamard_patterns(light_shape, k: int) -> HadamardPatterns:
    """The first ``k`` sequency-ordered 2-D Walsh functions over ``light_shape`` and their binary patterns.

    A 2-D Walsh function is ``w_a(ly) w_b(lx)`` (one per axis, sequencies ``a`` and ``b``); they are
    ordered by ``a / Ny + b / Nx`` (the padded sides), then by the larger of the two: a zig-zag
    over the plane's frequencies, lowest first.

    Parameters
    ----------
    light_shape : (Ly, Lx) or (L,)
    k : int
        In ``[1, full_pattern_count(light_shape)]``.

    Returns
    -------
    HadamardPatterns
    """
    from scipy.linalg import hadamard

    light_shape = tuple(int(s) for s in light_shape)
    padded = padded_shape(light_shape)
    k = check_int(k, "Hadamard patterns", 1, int(np.prod(padded)))
    axes = [hadamard(N)[sequency_order(N)][:, :L].astype(np.float64) for N, L in zip(padded, light_shape)]
    grids = np.meshgrid(*[np.arange(N) for N in padded], indexing="ij")
    freq = [g.ravel() / N for g, N in zip(grids, padded)]
    order = np.lexsort((np.max(freq, axis=0), np.sum(freq, axis=0)))[:k]
    index = [g.ravel()[order] for g in grids]
    walsh = np.ones((k, int(np.prod(light_shape))))
    for axis, (A, idx) in enumerate(zip(axes, index)):  # outer product of the axes' functions, flat row-major
        shape = [1] * len(light_shape)
        shape[axis] = light_shape[axis]
        walsh = (walsh.reshape((k,) + light_shape) * A[idx].reshape((k,) + tuple(shape))).reshape(k, -1)
    patterns = (1.0 + walsh) / 2.0
    patterns[0] = 1.0
    return HadamardPatterns(walsh=walsh, patterns=patterns, padded=padded != light_shape)


def hadamard_decoder(hp: HadamardPatterns) -> np.ndarray:
    """``D`` ``(k, n)`` with the transport estimate ``T̂ = M D`` from the images ``M = T Pᵀ`` ``(m, k)``.

    ``T̂`` is the minimum-norm transport consistent with the images. On a ``2^a x 2^b`` grid the
    Walsh functions are orthogonal (``w_i · w_j = n δ_ij``) and this is the closed form
    ``T̂ = Σ_i (T w_i) w_iᵀ / n`` with ``T w_0 = M_0`` and ``T w_i = 2 M_i - M_0``; on a padded
    grid it is ``pinv(P)ᵀ`` (singular values below :data:`DECODE_RCOND` dropped).

    Returns
    -------
    ndarray of shape (k, n), float64
    """
    P, Wf = hp.patterns, hp.walsh
    k, n = P.shape
    if hp.padded:
        from scipy.linalg import pinv

        return pinv(P, rtol=DECODE_RCOND).T
    D = 2.0 * Wf / n
    D[0] = (Wf[0] - Wf[1:].sum(axis=0)) / n
    return D


def decoded_energy(images: np.ndarray, decoder: np.ndarray, noise_variance: float = 0.0) -> tuple[float, float]:
    """``(‖M D‖²_F, m σ² ‖D‖²_F)``: a linear decode's energy and its noise's expected energy.

    Computed through ``k x k`` Gram matrices (``‖M D‖² = tr(MᵀM · D Dᵀ)``), never the ``(m, n)`` product.

    Parameters
    ----------
    images : ndarray of shape (m, k)
    decoder : ndarray of shape (k, n)
    noise_variance : float
        ``σ²``, each image entry's noise variance.
    """
    M = np.asarray(images, dtype=np.float64)
    D = np.asarray(decoder, dtype=np.float64)
    energy = float(np.sum((M.T @ M) * (D @ D.T)))
    return energy, float(M.shape[0]) * float(noise_variance) * float(np.sum(D * D))


def hadamard_model(images: np.ndarray, hp: HadamardPatterns, image_shape, light_shape):
    """The multiplexed estimate as a :class:`~relume.core.nystrom.Model`: ``T̂ = M D``.

    Parameters
    ----------
    images : ndarray of shape (m, k)
        The flat images under ``hp.patterns`` (column ``i`` under pattern ``i``).
    hp : HadamardPatterns
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)

    Returns
    -------
    Model
        ``columns = M``, ``Q = D`` (:func:`hadamard_decoder`), ``images = k``; exact
        (up to float32) at :func:`full_pattern_count` patterns.
    """
    images = np.asarray(images)
    k = hp.patterns.shape[0]
    require(images.ndim == 2 and images.shape[1] == k, f"images must have shape (m, k) with k={k} patterns, got {images.shape}")
    return pattern_model(images, hadamard_decoder(hp), image_shape, light_shape, all_on=images[:, 0], method="hadamard",
                         info={"images": int(k), "padded": bool(hp.padded)})


def capture_hadamard(measure, image_shape, light_shape, images: int):
    """Take ``images`` images under the first Walsh patterns and decode them (:func:`hadamard_model`).

    Parameters
    ----------
    measure : callable (ndarray of shape (k,) + light_shape) -> ndarray of shape (k, H, W, C)
        A pattern rig's ``patterns``.
    images : int
        Patterns to show, one image each; at most :func:`full_pattern_count`.

    Returns
    -------
    Model
    """
    light_shape = tuple(int(s) for s in light_shape)
    hp = hadamard_patterns(light_shape, images)
    M = np.asarray(measure(hp.patterns.reshape((-1,) + light_shape)), dtype=np.float32)
    m = int(np.prod(image_shape))
    return hadamard_model(M.reshape(-1, m).T, hp, image_shape, light_shape)
