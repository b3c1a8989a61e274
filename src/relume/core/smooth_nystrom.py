"""Kernel Nyström with coefficients fit to the rows under two priors: near the interpolation
weights, and smooth over the light plane (beyond the paper; issue 16, equal images).

Nyström writes the image under every light ``j`` as a combination of the sampled columns in
kernel space, ``f(T)[:, j] ≈ f(C) q_j`` (eq 8), with ``q_j = f(A)⁺ f(R)[:, j]`` the least-squares
fit of the sampled rows (eq 4-5). Interpolation over the light plane is the same form with
``q_j = w_j``, the thin-plate spline's weights (:func:`relume.core.interpolation.interpolation_weights`),
which use the lights' positions and no rows. Here the coefficients ``Q = [q_1 … q_n]`` (c x n)
minimise

.. math::

    \\|f(A) Q - f(R)\\|_F^2 + λ \\|Q - W\\|_F^2 + μ\\, \\mathrm{tr}(Q\\, L\\, Q^T),

the rows' fit (eq 5's), a pull toward the interpolation weights (λ → ∞ is interpolation in kernel
space from the ``c`` columns), and smoothness over the light plane (``L``: the graph Laplacian of
neighbouring lights, so ``tr(Q L Qᵀ) = Σ_{j~k} ||q_j - q_k||²``: neighbouring lights get similar
coefficients). λ = μ = 0 is the kernel Nyström of eq 8 without truncation. The normal equations

.. math::

    (f(A)^T f(A) + λ I)\\, Q + μ\\, Q L = f(A)^T f(R) + λ W

are a Sylvester equation; with ``f(A)ᵀf(A) = V D Vᵀ`` and ``L = U Λ Uᵀ`` it is diagonal,
``Q = V X Uᵀ`` with ``X_ik = (Vᵀ (f(A)ᵀf(R) + λW) U)_ik / (D_i + λ + μ Λ_k)``
(:func:`smooth_coefficients`); on a regular grid of lights ``U`` is the 2-D DCT
(:class:`GridLaplacianBasis`, no decomposition), otherwise a dense ``eigh`` (:func:`laplacian_basis`).
γ, λ and μ are chosen by predicting held-out samples
(:func:`select_smooth`): folds of sampled pixels and of sampled lights held out together, as
kernel Nyström's estimate does (:mod:`relume.core.holdout`), so the choice needs no truth. A rig
measures the block ``A`` twice, in the columns (at the sampled pixels) and in the rows (at the
sampled lights), each with its own noise; an unsampled pixel is reconstructed from its entries in
the columns, so the held-out pixels are predicted from theirs too, and the coefficients are fit on
whichever measurement of ``A`` predicts them better.

Measured at equal images (docs/ideas.md): on the shadow scene (32x32 lights) 0.88x kernel Nyström's error at 300
images; where interpolation wins (smooth scenes) it chooses a large λ and falls back to
interpolation from its columns, which costs it the images spent on rows. With captures rendered
on the rig and a clean truth (``benchmarks/bench_clean_truth.py``) it is 0.69-0.94x the better of
interpolation and kernel Nyström at 300 images on every built-in scene (docs/validation.md
"Against a clean truth").

References
----------
Wang, Dong, Tong, Lin, Guo, "Kernel Nyström method for light transport", ACM TOG 28(3):29, 2009,
doi:10.1145/1531326.1531335, equations 4, 5, 8 and 15.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import require
from .interpolation import interpolation_noise, interpolation_weights
from .kernel import inverse_kernel_map, kernel_map, reconstruction_bound
from .noise_estimate import BlockNoise, fold_standard_error, with_full_capture_estimate, with_noise_estimate
from .nystrom import Model
from .samples import Samples, sampled_rows

#: The kernel exponents tried (``f(x) = (x / scale)^γ``, eq 8). On the shadow scene the held-out
#: choice was γ = 0.75-1 (the smoothness prior does part of what a small γ does for plain Nyström).
#: Noisy captures want smaller γ, as kernel-space interpolation's grid has
#: (:data:`relume.core.interpolation.INTERPOLATION_GAMMAS`). With 64-spp captures on the rig
#: (``benchmarks/bench_clean_truth.py``, both noise modes) caustic chose 1/8 in 16 of 16 trials and
#: interreflection 1/8-1/4 in 9 of 16; on caustic at 300 images (docs/ideas.md) eq 15
#: against the clean truth was 0.314, against 0.364 with γ ≥ 1/2 only.
SMOOTH_GAMMAS = (1.0, 0.75, 0.5, 0.25, 0.125)

#: λ as multiples of ``||f(A)||²_F / c`` (the mean squared norm of a column of ``f(A)``, so the grid
#: does not depend on the images' units): from a light touch (1e-4) to interpolation (1e3).
SMOOTH_LAMBDAS = (1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 1.0, 1e3)

#: μ in the same unit; the Laplacian's eigenvalues lie in [0, 8] on a 4-neighbour grid, so μ = 0.1
#: already smooths the highest-frequency coefficient patterns as strongly as λ = 0.8 pulls.
SMOOTH_MUS = (0.0, 3e-3, 1e-2, 3e-2, 0.1)

#: Folds of sampled pixels and of sampled lights, paired, for the held-out choice (each fold
#: predicted from the other four fifths of both).
SMOOTH_FOLDS = 5

#: The second fold count of the estimate's extrapolation to the full capture (:func:`smooth_nystrom`):
#: predictions from two thirds of the samples beside :data:`SMOOTH_FOLDS`' four fifths, read
#: through a power law at the full size as kernel Nyström's estimate is
#: (:func:`relume.core.holdout.extrapolated_error`). Without it the estimate is that of a capture
#: four fifths the size: 1.09-1.27x the true error on shadow at 60-200 images (docs/acquisition.md).
SMOOTH_EXTRAPOLATION_FOLDS = 3

#: The held-out rows are scored at most at this many of the lights a fold did not sample (a uniform
#: draw, weighted back to all of them). At 300 images on 32x32 lights (docs/ideas.md,
#: 64-spp captures with a seed per image) the choice was that of scoring every light on general,
#: shadow and interreflection, with estimates within 0.3 %; on caustic μ differed (0.03 against
#: 0.1: eq 15 0.314 against 0.347, estimate within 0.6 %). The fit took 0.61-0.63x the time on
#: caustic and interreflection.
SMOOTH_SCORED_LIGHTS = 256

#: Lights closer than this multiple of the median nearest-light distance are neighbours: on a grid
#: the four axis neighbours (distance 1) and not the diagonal ones (√2).
NEIGHBOUR_RADIUS = 1.2

#: The most lights the dense eigendecomposition of the Laplacian (O(n³) time, n² memory) is run on:
#: 4096 lights take 8.4-10.9 s (``bench_fit_scale.py smooth``, 2 cores, two runs) and 128 MiB. Lights on a regular
#: grid need no decomposition (:class:`GridLaplacianBasis`) and go up to :data:`MAX_SMOOTH_GRID_LIGHTS`.
MAX_SMOOTH_LIGHTS = 4096

#: The most lights of a regular grid the smoothed fit is run on (its DCT eigenbasis costs nothing;
#: the held-out choice's time grows with the lights: ``bench_fit_scale.py smooth``). 128x128 lights;
#: the paper's 1024x768 would hold a c x n coefficient matrix of 0.9 GB per 150 columns.
MAX_SMOOTH_GRID_LIGHTS = 16384

#: Relative tolerance of :func:`grid_spacing`'s check that coordinates are a regular grid.
GRID_TOLERANCE = 1e-6


def light_graph_laplacian(coordinates: np.ndarray, *, radius: float = NEIGHBOUR_RADIUS) -> np.ndarray:
    """The graph Laplacian of neighbouring lights, ``(n, n)``: degree on the diagonal, -1 per neighbour pair.

    Parameters
    ----------
    coordinates : ndarray of shape (n, d)
        Light coordinates (:func:`relume.core.interpolation.light_coordinates`).
    radius : float, keyword-only
        Lights closer than ``radius`` times the median nearest-light distance are neighbours.

    Returns
    -------
    ndarray of shape (n, n), float64
        Symmetric, rows summing to 0, so ``tr(Q L Qᵀ) = Σ_{j~k} ||q_j - q_k||²``.
    """
    P = np.asarray(coordinates, dtype=np.float64)
    n = P.shape[0]
    require(n <= MAX_SMOOTH_LIGHTS, f"lights must number at most {MAX_SMOOTH_LIGHTS} for the smoothness prior, got {n}")
    D = np.sqrt(np.maximum(np.sum(P**2, 1)[:, None] + np.sum(P**2, 1)[None] - 2 * P @ P.T, 0.0))
    np.fill_diagonal(D, np.inf)
    near = float(np.median(D.min(axis=1))) if n > 1 else 1.0
    adj = (D < radius * near).astype(np.float64)
    return np.diag(adj.sum(axis=1)) - adj


def grid_spacing(coordinates: np.ndarray, light_shape) -> float | None:
    """The spacing of ``coordinates`` if they are a regular square grid in ``light_shape``'s flat order, else None.

    Parameters
    ----------
    coordinates : ndarray of shape (n, d)
        Light coordinates (:func:`relume.core.interpolation.light_coordinates`).
    light_shape : (Ly, Lx) or (L,)
        Lights in row-major order: light ``y·Lx + x`` at grid position ``(y, x)``.

    Returns
    -------
    float or None
        ``h`` when light ``(y, x)`` sits at ``origin + x·a + y·b`` with ``|a| = |b| = h`` and ``a ⟂ b``
        (within :data:`GRID_TOLERANCE`): then :func:`light_graph_laplacian` links exactly the four
        axis neighbours, the Laplacian of the grid graph.
    """
    P = np.asarray(coordinates, dtype=np.float64)
    shape = tuple(int(v) for v in light_shape)
    if len(shape) not in (1, 2) or P.ndim != 2 or P.shape[0] != int(np.prod(shape)) or P.shape[0] < 2:
        return None
    Ly, Lx = (1, shape[0]) if len(shape) == 1 else shape
    G = P.reshape(Ly, Lx, -1)
    steps = [G[0, 1] - G[0, 0]] if Lx > 1 else []
    steps += [G[1, 0] - G[0, 0]] if Ly > 1 else []
    h = float(np.linalg.norm(steps[0]))
    if h <= 0 or any(abs(float(np.linalg.norm(v)) - h) > GRID_TOLERANCE * h for v in steps):
        return None
    if len(steps) == 2 and abs(float(steps[0] @ steps[1])) > GRID_TOLERANCE * h * h:
        return None
    a = steps[0] if Lx > 1 else np.zeros_like(steps[0])
    b = steps[-1] if Ly > 1 else np.zeros_like(steps[0])
    yy, xx = np.meshgrid(np.arange(Ly), np.arange(Lx), indexing="ij")
    ideal = G[0, 0] + xx[..., None] * a + yy[..., None] * b
    return h if float(np.max(np.abs(ideal - G))) <= GRID_TOLERANCE * h * max(Lx, Ly) else None


def _dct_basis(size: int) -> tuple[np.ndarray, np.ndarray]:
    """The path graph's Laplacian eigenpairs on ``size`` nodes: ``2 - 2 cos(πk / size)`` and the
    orthonormal DCT-II vectors ``(size, size)`` (column ``k``), as ``scipy.fft.dct(norm="ortho")`` applies them."""
    from scipy.fft import dct

    return 2.0 - 2.0 * np.cos(np.pi * np.arange(size) / size), dct(np.eye(size), axis=0, norm="ortho").T


class GridLaplacianBasis:
    """The eigenbasis of the Laplacian of a ``Ly x Lx`` grid graph (the four axis neighbours), without a decomposition.

    The grid graph is the Cartesian product of two paths, whose Laplacian eigenvectors are the
    DCT-II basis (Strang, "The discrete cosine transform", SIAM Review 41(1), 1999), so
    ``L = U Λ Uᵀ`` with ``U = U_y ⊗ U_x`` and ``Λ_(k,l) = λ_k + λ_l``: ``M @ U`` is a 2-D orthonormal
    DCT of each row of ``M`` (:func:`scipy.fft.dctn`), O(n log n) per row against the dense basis's
    O(n²), and nothing of size n² is held.

    Parameters
    ----------
    light_shape : (Ly, Lx) or (L,)

    Attributes
    ----------
    eigenvalues : ndarray of shape (n,)
        In the flat order of ``(k, l)``, not sorted.
    """

    def __init__(self, light_shape):
        shape = tuple(int(v) for v in light_shape)
        require(len(shape) in (1, 2) and all(v >= 1 for v in shape),
                f"light_shape must be (Ly, Lx) or (L,) with sizes >= 1, got {light_shape!r}")
        self.shape = (1, shape[0]) if len(shape) == 1 else shape
        (ly, self._Uy), (lx, self._Ux) = _dct_basis(self.shape[0]), _dct_basis(self.shape[1])
        self.eigenvalues = (ly[:, None] + lx[None, :]).ravel()
        self.eigenvalues.setflags(write=False)

    def forward(self, M: np.ndarray) -> np.ndarray:
        """``M @ U`` for ``M`` ``(k, n)``: each row's coefficients in the eigenbasis, ``(k, n)``."""
        from scipy.fft import dctn

        M = np.asarray(M, dtype=np.float64)
        return dctn(M.reshape((-1,) + self.shape), axes=(1, 2), norm="ortho").reshape(M.shape)

    def inverse(self, X: np.ndarray) -> np.ndarray:
        """``X @ Uᵀ`` for ``X`` ``(k, n)``: rows back on the lights, ``(k, n)``."""
        from scipy.fft import idctn

        X = np.asarray(X, dtype=np.float64)
        return idctn(X.reshape((-1,) + self.shape), axes=(1, 2), norm="ortho").reshape(X.shape)

    def rows(self, lights: np.ndarray) -> np.ndarray:
        """``U[lights]``: the eigenvectors' entries at those lights, ``(k, n)``."""
        y, x = np.divmod(np.asarray(lights, dtype=np.int64), self.shape[1])
        return (self._Uy[y][:, :, None] * self._Ux[x][:, None, :]).reshape(y.size, -1)


class DenseLaplacianBasis:
    """An eigenbasis held as a matrix: ``np.linalg.eigh`` of :func:`light_graph_laplacian` (any lights).

    Parameters
    ----------
    eigenvalues : ndarray of shape (n,)
    eigenvectors : ndarray of shape (n, n)
        Orthonormal columns.
    """

    def __init__(self, eigenvalues: np.ndarray, eigenvectors: np.ndarray):
        self.eigenvalues, self.U = eigenvalues, eigenvectors

    def forward(self, M: np.ndarray) -> np.ndarray:
        """``M @ U``, ``(k, n)``."""
        return np.asarray(M, dtype=np.float64) @ self.U

    def inverse(self, X: np.ndarray) -> np.ndarray:
        """``X @ Uᵀ``, ``(k, n)``."""
        return np.asarray(X, dtype=np.float64) @ self.U.T

    def rows(self, lights: np.ndarray) -> np.ndarray:
        """``U[lights]``, ``(k, n)``."""
        return self.U[np.asarray(lights, dtype=np.int64)]


def laplacian_basis(coordinates: np.ndarray, light_shape=None):
    """The eigenbasis of :func:`light_graph_laplacian` that the smoothed fit works in.

    Lights on a regular square grid in ``light_shape``'s order (:func:`grid_spacing`) get the
    :class:`GridLaplacianBasis` (no decomposition, up to :data:`MAX_SMOOTH_GRID_LIGHTS` lights);
    any others the dense :func:`laplacian_eigen` (kept between calls, up to :data:`MAX_SMOOTH_LIGHTS`).

    Parameters
    ----------
    coordinates : ndarray of shape (n, d)
    light_shape : tuple, optional
        The lights' shape; None: no grid is assumed.

    Returns
    -------
    GridLaplacianBasis or DenseLaplacianBasis
        With ``eigenvalues`` ``(n,)``, ``forward(M)`` = ``M @ U``, ``inverse(X)`` = ``X @ Uᵀ``, ``rows(lights)`` = ``U[lights]``.
    """
    if light_shape is not None and grid_spacing(coordinates, light_shape) is not None:
        n = int(np.prod(light_shape))
        require(n <= MAX_SMOOTH_GRID_LIGHTS, f"lights must number at most {MAX_SMOOTH_GRID_LIGHTS} on a grid for the "
                                             f"smoothness prior, got {n}")
        return GridLaplacianBasis(light_shape)
    return DenseLaplacianBasis(*laplacian_eigen(coordinates))


def smooth_light_limit(coordinates: np.ndarray | None, light_shape) -> int:
    """The most lights the smoothed fit takes for these lights: :data:`MAX_SMOOTH_GRID_LIGHTS` on a
    regular grid (:func:`grid_spacing`), else :data:`MAX_SMOOTH_LIGHTS`."""
    on_grid = coordinates is not None and grid_spacing(coordinates, light_shape) is not None
    return MAX_SMOOTH_GRID_LIGHTS if on_grid else MAX_SMOOTH_LIGHTS


def _as_basis(basis):
    """A basis object, from one or from an ``(eigenvalues, eigenvectors)`` pair."""
    return basis if hasattr(basis, "forward") else DenseLaplacianBasis(*basis)


_EIGEN_CACHE: dict = {}


def laplacian_eigen(coordinates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh`` of :func:`light_graph_laplacian`: eigenvalues ``(n,)`` and eigenvectors ``(n, n)``.

    The dense decomposition costs O(n³) (8.4-10.9 s at 4096 lights on 2 cores in two runs, ``python
    benchmarks/bench_fit_scale.py smooth``) and depends on the
    lights alone, so the last one computed is kept and returned again for the same coordinates (an
    adaptive capture refits on the same light plane every iteration). The arrays are read-only.
    """
    P = np.ascontiguousarray(coordinates, dtype=np.float64)
    key = (P.shape, P.tobytes())
    eig = _EIGEN_CACHE.get(key)
    if eig is None:
        lam, U = np.linalg.eigh(light_graph_laplacian(P))
        lam.setflags(write=False)
        U.setflags(write=False)
        _EIGEN_CACHE.clear()
        _EIGEN_CACHE[key] = eig = (lam, U)
    return eig


class CoefficientSolver:
    """``Q(λ, μ)`` of the Sylvester equation for fixed ``f(A)``, ``f(R)``, ``W``, in the eigenbases of ``f(A)ᵀf(A)`` and ``L``.

    Parameters
    ----------
    fA : ndarray of shape (r·C, c)
    fR : ndarray of shape (r·C, n)
    W : ndarray of shape (c, n)
        The interpolation weights the coefficients are pulled toward.
    basis : GridLaplacianBasis, DenseLaplacianBasis or (ndarray (n,), ndarray (n, n))
        The eigenbasis of :func:`light_graph_laplacian` (:func:`laplacian_basis`), or its
        ``np.linalg.eigh`` pair.
    """

    def __init__(self, fA: np.ndarray, fR: np.ndarray, W: np.ndarray, basis):
        fA = np.asarray(fA, dtype=np.float64)
        self.basis = _as_basis(basis)
        self.d, self.V = np.linalg.eigh(fA.T @ fA)
        self.lam_L = self.basis.eigenvalues
        self.G = self.V.T @ self.basis.forward(fA.T @ np.asarray(fR, dtype=np.float64))
        self.Wt = self.V.T @ self.basis.forward(W)
        self.unit = float(np.sum(fA**2)) / max(fA.shape[1], 1) or 1.0

    def transformed(self, lam: float, mu: float) -> np.ndarray:
        """``X`` with ``Q = V X Uᵀ``, ``(c, n)``; ``lam`` and ``mu`` in units of ``||f(A)||²_F / c``."""
        lam, mu = lam * self.unit, mu * self.unit
        return (self.G + lam * self.Wt) / (self.d[:, None] + lam + mu * self.lam_L[None, :])

    def coefficients(self, lam: float, mu: float) -> np.ndarray:
        """``Q``, ``(c, n)``."""
        return self.V @ self.basis.inverse(self.transformed(lam, mu))


def smooth_coefficients(fA: np.ndarray, fR: np.ndarray, W: np.ndarray, laplacian: np.ndarray, lam: float, mu: float) -> np.ndarray:
    """The coefficients ``Q`` minimising the rows' fit plus λ·(pull to ``W``) plus μ·(smoothness), ``(c, n)``.

    Parameters
    ----------
    fA : ndarray of shape (r·C, c)
        ``f(A)``.
    fR : ndarray of shape (r·C, n)
        ``f(R)``.
    W : ndarray of shape (c, n)
        Interpolation weights.
    laplacian : ndarray of shape (n, n)
        :func:`light_graph_laplacian`.
    lam, mu : float >= 0
        In units of ``||f(A)||²_F / c``.

    Returns
    -------
    ndarray of shape (c, n), float64
        Solves ``(f(A)ᵀf(A) + λI) Q + μ Q L = f(A)ᵀf(R) + λW``.
    """
    require(lam >= 0 and mu >= 0, f"lam and mu must be >= 0, got {lam}, {mu}")
    return CoefficientSolver(fA, fR, W, np.linalg.eigh(laplacian)).coefficients(lam, mu)


#: Which measurement of the block ``A`` (sampled pixels x sampled lights) the coefficients are fit
#: on: ``"rows"`` (the rows' entries at the sampled lights, eq 5's ``A``) or ``"columns"`` (the
#: columns' entries at the sampled pixels). A rig measures ``A`` twice, and the two differ by its
#: noise; the held-out choice tries both (:func:`select_smooth`).
SMOOTH_DESIGNS = ("rows", "columns")


@dataclass(frozen=True)
class SmoothChoice:
    """What :func:`select_smooth` chose: γ, λ, μ, the measurement of ``A`` fit on (:data:`SMOOTH_DESIGNS`)
    and the held-out error (eq 15's measure over the held-out rows and columns)."""

    gamma: float
    lam: float
    mu: float
    holdout_error: float
    design: str = "rows"
    #: The held-out error's two parts at the choice, each over its own entries: the held-out
    #: pixels' rows at unsampled lights (against the rows as measured, their noise included) and
    #: the held-out lights' columns at unsampled pixels (against the columns as measured).
    rows_error: float = float("nan")
    columns_error: float = float("nan")
    #: The held-out error's standard error over its value, from the folds' spread (the jackknife,
    #: :func:`relume.core.noise_estimate.fold_standard_error`).
    relative_se: float = float("nan")


def column_block(samples: Samples) -> np.ndarray:
    """``A`` as the columns measured it: the sampled pixels' entries of ``C``, ``(r·C, c)`` float64
    (the rows' own measurement is ``R[:, lights]``)."""
    return np.asarray(samples.columns, dtype=np.float64)[sampled_rows(samples.pixels, samples.n_channels)]


def _power(x: np.ndarray, g: float, scale: float) -> np.ndarray:
    return kernel_map(np.maximum(np.asarray(x, dtype=np.float64), 0.0), g, scale, dtype=np.float64)


def select_smooth(samples: Samples, coordinates: np.ndarray, laplacian_eig, *, gammas=SMOOTH_GAMMAS,
                  lambdas=SMOOTH_LAMBDAS, mus=SMOOTH_MUS, folds: int = SMOOTH_FOLDS, seed: int = 0,
                  designs=SMOOTH_DESIGNS) -> SmoothChoice:
    """Choose γ, λ, μ and the design by predicting held-out samples, as :mod:`relume.core.holdout` does.

    The sampled pixels and the sampled lights are split into ``folds`` folds each, paired; holding
    out pixel fold ``i`` and light fold ``i`` leaves a smaller capture of the same aspect. Its
    coefficients ``Q'`` are fit to the kept pixels' rows over the kept lights' columns (pulled toward
    the kept lights' interpolation weights), on ``A`` as the rows measured it (``design="rows"``) or
    as the columns did (``"columns"``). It then predicts what it did not measure, as the
    reconstruction predicts an unsampled entry, from the kept columns:

    - the held-out pixels' rows at every light it did not sample, ``f⁻¹(f(A_held) Q')`` with
      ``A_held`` the held-out pixels' entries of the kept columns (their noise included);
    - the held-out lights' columns at every unsampled pixel, ``f⁻¹(f(C_kept) Q'_held)`` (eq 15's
      block: a pixel whose response the random rows rarely measure, a firefly's, counts here).

    The squared errors are pooled over folds in value space (eq 15's ratio). Where the two
    measurements of ``A`` agree (captures simulated on one matrix) the designs are the same fit
    and only ``"rows"`` is tried.

    Parameters
    ----------
    samples : Samples
        With rows (not symmetric).
    coordinates : ndarray of shape (n, d)
        Light coordinates (each fold's interpolation weights).
    laplacian_eig : basis or (ndarray (n,), ndarray (n, n))
        The eigenbasis of :func:`light_graph_laplacian` (:func:`laplacian_basis`), or its ``np.linalg.eigh`` pair.
    gammas, lambdas, mus : sequences, keyword-only
    folds, seed : int, keyword-only
    designs : sequence of str, keyword-only
        Among :data:`SMOOTH_DESIGNS`.

    Returns
    -------
    SmoothChoice
    """
    require(samples.rows is not None and not samples.symmetric, "samples must have rows (not symmetric) for the smooth fit")
    designs = tuple(designs)
    laplacian_eig = _as_basis(laplacian_eig)
    require(bool(designs) and all(d in SMOOTH_DESIGNS for d in designs),
            f"designs must be among {SMOOTH_DESIGNS}, got {designs!r}")
    Ch = samples.n_channels
    r, c, n = samples.pixels.size, samples.lights.size, samples.n
    require(r >= 2 and c >= 2, f"samples must have at least 2 sampled pixels and 2 sampled lights for a held-out choice, got {r} and {c}")
    scale = samples.scale
    bound = reconstruction_bound(scale)
    R = np.asarray(samples.rows, dtype=np.float64)
    Cm = np.asarray(samples.columns, dtype=np.float64)
    Ac = column_block(samples)
    if np.array_equal(Ac, R[:, samples.lights]):
        designs = designs[:1]  # one measurement of A: the designs are the same fit
    unsampled = np.ones(Cm.shape[0], dtype=bool)
    unsampled[sampled_rows(samples.pixels, Ch)] = False  # eq 15's pixels, flat rows
    rng = np.random.default_rng(seed)
    k = max(2, min(folds, r, c))
    plans = []
    for held_p, held_l in zip(np.array_split(rng.permutation(r), k), np.array_split(rng.permutation(c), k)):
        kept_l = np.setdiff1d(np.arange(c), held_l)
        unseen = np.setdiff1d(np.arange(n), samples.lights[kept_l])  # lights the smaller capture did not sample
        weight = 1.0  # the rows' part scored at a uniform subset of them, scaled back to all
        if unseen.size > SMOOTH_SCORED_LIGHTS:
            weight = unseen.size / SMOOTH_SCORED_LIGHTS
            unseen = np.sort(rng.choice(unseen, SMOOTH_SCORED_LIGHTS, replace=False))
        hh = sampled_rows(held_p, Ch)
        plans.append((sampled_rows(np.setdiff1d(np.arange(r), held_p), Ch), hh, kept_l, held_l, unseen, weight,
                      interpolation_weights(samples.lights[kept_l], np.arange(n), coordinates),
                      R[hh][:, unseen], Cm[unsampled][:, held_l]))
    total_rows = sum(w * float(np.sum(tr**2)) for *_, w, _W, tr, _tc in plans)
    total_columns = sum(float(np.sum(tc**2)) for *_, tc in plans)
    total = total_rows + total_columns
    fold_truth = np.array([w * float(np.sum(tr**2)) + float(np.sum(tc**2)) for *_, w, _W, tr, tc in plans])
    best = None
    for g in gammas:
        fR = _power(R, g, scale)
        fAc = _power(Ac, g, scale)
        fC = _power(Cm[unsampled], g, scale)
        for design in designs:
            fA = fR[:, samples.lights] if design == "rows" else fAc
            err_rows = np.zeros((len(lambdas), len(mus)))
            err_columns = np.zeros_like(err_rows)
            per_fold = np.zeros((len(plans),) + err_rows.shape)
            for f, (hk, hh, kept_l, held_l, unseen, weight, Wk, rows_truth, cols_truth) in enumerate(plans):
                sol = CoefficientSolver(fA[hk][:, kept_l], fR[hk], Wk, laplacian_eig)
                left_rows = fAc[hh][:, kept_l] @ sol.V  # as an unsampled pixel: from its columns' entries
                left_cols = fC[:, kept_l] @ sol.V
                U_scored = sol.basis.rows(np.concatenate([unseen, samples.lights[held_l]])).T  # (n, u + h)
                for i, lam in enumerate(lambdas):
                    for j, mu in enumerate(mus):
                        XU = sol.transformed(lam, mu) @ U_scored  # Q' at the scored lights, in V's basis
                        pred = inverse_kernel_map(left_rows @ XU[:, :unseen.size], g, scale, bound=bound)
                        e_rows = weight * float(np.sum((pred - rows_truth) ** 2))
                        pred = inverse_kernel_map(left_cols @ XU[:, unseen.size:], g, scale, bound=bound)
                        e_cols = float(np.sum((pred - cols_truth) ** 2))
                        err_rows[i, j] += e_rows
                        err_columns[i, j] += e_cols
                        per_fold[f, i, j] = e_rows + e_cols
            err = err_rows + err_columns
            i, j = np.unravel_index(int(np.argmin(err)), err.shape)
            e = float(np.sqrt(err[i, j] / total)) if total > 0 else 0.0
            if best is None or e < best.holdout_error:
                best = SmoothChoice(float(g), float(lambdas[i]), float(mus[j]), e, design,
                                    float(np.sqrt(err_rows[i, j] / total_rows)) if total_rows > 0 else 0.0,
                                    float(np.sqrt(err_columns[i, j] / total_columns)) if total_columns > 0 else 0.0,
                                    fold_standard_error(per_fold[:, i, j][:, None], fold_truth[:, None], overlap=True) / e if e > 0 else float("nan"))
    return best


def smooth_nystrom(samples: Samples, coordinates: np.ndarray, *, gammas=SMOOTH_GAMMAS, lambdas=SMOOTH_LAMBDAS,
                   mus=SMOOTH_MUS, folds: int = SMOOTH_FOLDS, seed: int = 0, designs=SMOOTH_DESIGNS) -> Model:
    """Kernel Nyström with row-fitted coefficients pulled toward interpolation and smooth over the light plane.

    Parameters
    ----------
    samples : Samples
        Columns ``C`` ``(m, c)`` and rows ``R`` ``(r·C, n)``; symmetric samples (lights = pixels)
        give their rows from their columns (:meth:`relume.core.samples.Samples.measured_rows`).
    coordinates : ndarray of shape (n, d)
        Light coordinates (:func:`relume.core.interpolation.light_coordinates`).
    gammas, lambdas, mus, designs : sequences, keyword-only
        The grids :func:`select_smooth` chooses from (:data:`SMOOTH_GAMMAS`, :data:`SMOOTH_LAMBDAS`,
        :data:`SMOOTH_MUS`, :data:`SMOOTH_DESIGNS`).
    folds, seed : int, keyword-only

    Returns
    -------
    Model
        ``T ≈ f⁻¹(f(C) Q)`` with ``Q`` of :func:`smooth_coefficients` (``coefficients`` ``(1, c, n)``),
        measured rows and columns kept as measured, values clamped to ``[0, margin · scale]`` as
        any model's; ``truncation`` ``"smooth"``; ``info``: ``method`` ``"smooth-nystrom"``,
        ``estimated_error`` (the held-out error of the choice, extrapolated to the full capture by
        a second fold count, :data:`SMOOTH_EXTRAPOLATION_FOLDS`, and with the captures' measured
        noise removed); ``info``: ``lambda``, ``mu``, ``design``, the held-out error's parts
        ``estimated_error_rows`` and ``estimated_error_columns`` (:class:`SmoothChoice`: where rows
        are noisier than columns, the rows' part is the larger), ``holdout_error_folds`` (before
        the extrapolation), ``extrapolation_factor`` and ``comparison_error`` (the estimate without
        the extrapolation, which :func:`relume.core.method.relume_default` compares).
    """
    samples.validate()
    symmetric = samples.symmetric  # A measured once: no noise estimate
    if samples.symmetric:  # every sampled light's column is, by reciprocity, its point's row
        samples = replace(samples, rows=samples.measured_rows(), symmetric=False)
    require(samples.rows is not None, "samples must have rows (or be symmetric) for smooth_nystrom")
    coordinates = np.asarray(coordinates, dtype=np.float64)
    require(coordinates.shape[0] == samples.n, f"coordinates must have one row per light ({samples.n}), got {coordinates.shape[0]}")
    W = interpolation_weights(samples.lights, np.arange(samples.n), coordinates)
    lap_eig = laplacian_basis(coordinates, samples.light_shape)
    choice = select_smooth(samples, coordinates, lap_eig, gammas=gammas, lambdas=lambdas, mus=mus, folds=folds,
                           seed=seed, designs=designs)
    scale = samples.scale
    fR = _power(samples.rows, choice.gamma, scale)
    fA = fR[:, samples.lights] if choice.design == "rows" else _power(column_block(samples), choice.gamma, scale)
    Q = CoefficientSolver(fA, fR, W, lap_eig).coefficients(choice.lam, choice.mu)
    noise = interpolation_noise(samples.columns, samples.rows, samples.pixels, samples.lights, samples.n_channels, coordinates,
                                seed=seed, column_noise=samples.column_noise) if not symmetric else None
    e, er, ec = choice.holdout_error, choice.rows_error, choice.columns_error
    # the pooled sum's sides weigh as their energies: e² = (w_r e_r² + w_c e_c²) / (w_r + w_c)
    weights = (1.0, 1.0) if abs(er - ec) <= 1e-12 * max(er, ec, 1e-300) else (abs(e * e - ec * ec), abs(er * er - e * e))
    side_noise = BlockNoise(0.0, 0.0, 0) if noise is None else noise.for_sides((er, ec), weights)
    mean_noise = None if noise is None else noise.mean
    record = with_noise_estimate(
        {"method": "smooth-nystrom", "lambda": choice.lam, "mu": choice.mu, "design": choice.design,
         "estimated_error_rows": choice.rows_error, "estimated_error_columns": choice.columns_error},
        e, choice.relative_se, side_noise, mean_noise)
    r, c = samples.pixels.size, samples.lights.size
    near_k, far_k = max(2, min(folds, r, c)), max(2, min(SMOOTH_EXTRAPOLATION_FOLDS, r, c))
    far = None  # the choice scored again from fewer samples (tiny captures: the same fold count, no second score)
    if far_k < near_k and choice.holdout_error > 0:
        far = select_smooth(samples, coordinates, lap_eig, gammas=(choice.gamma,), lambdas=(choice.lam,), mus=(choice.mu,),
                            folds=far_k, seed=seed, designs=(choice.design,)).holdout_error
    with_full_capture_estimate(record, far, choice.relative_se, side_noise, 1.0 - 1.0 / near_k, 1.0 - 1.0 / far_k)
    return Model(
        columns=np.ascontiguousarray(samples.columns, dtype=np.float32),
        rows=np.ascontiguousarray(samples.rows, dtype=np.float32),
        coefficients=np.ascontiguousarray(Q[None].astype(np.float32)),
        pixels=np.asarray(samples.pixels, dtype=np.int64),
        lights=np.asarray(samples.lights, dtype=np.int64),
        gamma=choice.gamma,
        scale=scale,
        image_shape=tuple(int(s) for s in samples.image_shape),
        light_shape=tuple(int(s) for s in samples.light_shape),
        symmetric=False,
        rank=0,
        truncation="smooth",
    ).with_info(holdout_error_folds=e, **record)
