"""Truncated pseudoinverses for the Nyström intersection (paper, eq 6-7).

``A⁺ = V_A Σ_A⁻¹ U_Aᵀ`` keeps only the singular values a :class:`Truncation` rule accepts. The rule
matters: with measured (noisy) samples, inverting singular values that are only noise multiplies
that noise into every reconstructed entry, and with the kernel (small γ lifts the dark, noisy
entries) a tiny cutoff blows up.

Rules
-----
``relative``
    keep ``σ_i > value · σ_1`` (numpy's ``rcond``).
``energy``
    keep the smallest k with ``Σ_{i≤k} σ_i² ≥ value · Σ σ_i²``.
``noise``
    keep ``σ_i > ω(β) · median(σ) · value``, the optimal hard threshold for a low-rank matrix in
    white noise of unknown level (Gavish & Donoho 2014, eq 4-5; ``β`` the aspect ratio), with
    ``value`` a multiplier (1 is their threshold).
``holdout`` (the default)
    the relative cutoff among :data:`HOLDOUT_CUTOFFS` whose reconstruction best predicts held-out
    samples (``value`` folds; :mod:`relume.core.holdout`). It needs the samples, so
    :func:`relume.core.method.fit` resolves it to a ``relative`` rule before any pseudoinverse.

Measured (docs/ideas.md): no fixed rule is best on both noise-free and
rendered (noisy) data. A tiny relative cutoff is needed to recover exactly low-rank kernel-mapped
data, and blows up (errors of 100-2700 %) with the kernel on the rendered data, where 1e-2 or an
energy fraction of 0.9999 do well; the held-out choice adapts to each.

References
----------
Wang et al. 2009, equations 6-7. Gavish, Donoho, "The optimal hard threshold for singular values
is 4/√3", IEEE Trans. Inf. Theory 60(8), 2014.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, require

TRUNCATION_RULES = ("relative", "energy", "noise", "holdout")


@dataclass(frozen=True)
class Truncation:
    """A rule for which singular values of A the pseudoinverse keeps.

    Attributes
    ----------
    rule : {"relative", "energy", "noise"}
    value : float
        The rule's parameter (see the module docstring).
    """

    rule: str
    value: float

    def __post_init__(self):
        require(self.rule in TRUNCATION_RULES, f"truncation rule must be one of {TRUNCATION_RULES}, got {self.rule!r}")
        if self.rule == "holdout":
            require(self.value >= 2 and float(self.value).is_integer(), f"holdout truncation takes a fold count >= 2, got {self.value}")
        elif self.rule == "energy":
            require(0 < self.value <= 1, f"energy truncation must be in (0, 1], got {self.value}")
        else:
            require(self.value >= 0 and np.isfinite(self.value), f"{self.rule} truncation must be finite and >= 0, got {self.value}")

    @classmethod
    def parse(cls, text: str) -> "Truncation":
        """Parse ``RULE:VALUE`` (e.g. ``relative:1e-2``, ``energy:0.999``, ``noise:1``)."""
        rule, sep, value = str(text).partition(":")
        require(sep == ":" and rule in TRUNCATION_RULES, f"truncation must be RULE:VALUE with RULE in {TRUNCATION_RULES}, got {text!r}")
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"truncation value must be a number, got {text!r}") from None
        return cls(rule, v)

    def __str__(self) -> str:
        return f"{self.rule}:{self.value:g}"

    def kept(self, s: np.ndarray, shape: tuple[int, int]) -> int:
        """How many of the singular values ``s`` (descending) of a matrix of ``shape`` to keep."""
        if self.rule == "holdout":
            raise ValueError("the holdout truncation must be resolved with the samples (relume.core.method.fit) first")
        if s.size == 0 or s[0] <= 0:
            return 0
        if self.rule == "relative":
            return int(np.count_nonzero(s > self.value * s[0]))
        if self.rule == "holdout":
            require(self.value >= 2 and float(self.value).is_integer(), f"holdout truncation takes a fold count >= 2, got {self.value}")
        elif self.rule == "energy":
            return energy_rank(s.astype(np.float64) ** 2, self.value)
        beta = min(shape) / max(shape)
        omega = 0.56 * beta**3 - 0.95 * beta**2 + 1.82 * beta + 1.43  # Gavish-Donoho eq 5 (approximation)
        tau = self.value * omega * float(np.median(s))
        # Never below float64 round-off relative to σ_1 (a noise-free matrix has a zero median).
        tau = max(tau, FLOAT64_FLOOR * s[0])
        return int(np.count_nonzero(s > tau))


#: An energy share reached up to this relative round-off counts as reached (:func:`energy_rank`):
#: cumulative sums of squared singular values carry float64 round-off of about 1e-16 per term, so
#: a matrix of exact rank k holds 100 % of its energy at k and not at k + 1.
ENERGY_ROUNDOFF = 1e-12


def energy_rank(squared: np.ndarray, fraction: float) -> int:
    """The smallest k with ``Σ_{i≤k} σ_i² ≥ fraction · Σ σ_i²``: the rank holding an energy share.

    The ``energy`` truncation rule and the rank of section 5.1 (:func:`relume.core.metrics.rank_at_energy`)
    both use it.

    Parameters
    ----------
    squared : ndarray of shape (k,)
        Squared singular values ``σ_i²`` (eigenvalues of a Gram matrix), largest first, non-negative.
    fraction : float in (0, 1]

    Returns
    -------
    int
        0 when every ``σ_i`` is 0.
    """
    cumulative = np.cumsum(np.asarray(squared, dtype=np.float64))
    if cumulative.size == 0 or cumulative[-1] <= 0:
        return 0
    k = np.searchsorted(cumulative, fraction * cumulative[-1] * (1 - ENERGY_ROUNDOFF)) + 1
    return int(min(cumulative.size, k))


#: Singular values below this fraction of σ_1 are round-off in float64 and never inverted,
#: whatever the rule (about 100 ulp at the sizes of A used here).
FLOAT64_FLOOR = 1e-13

#: The default rule, chosen by the measurement in docs/ideas.md.
DEFAULT_TRUNCATION = Truncation("holdout", 10)

#: Relative cutoffs the held-out rule chooses among: from float32-level (exactly low-rank data)
#: to 10 % (heavily noisy samples): decades where the error is flat, finer steps around 1e-2,
#: where rendered data put the best cutoff.
HOLDOUT_CUTOFFS = (1e-6, 1e-5, 1e-4, 1e-3, 2e-3, 3e-3, 5e-3, 7e-3, 1e-2, 1.5e-2, 2e-2, 3e-2, 5e-2, 1e-1)


@contextlib.contextmanager
def one_blas_thread():
    """BLAS (OpenBLAS, MKL) on one thread inside the block, whatever the process's default.

    Every product of a reconstruction runs this way, in memory, streamed or on a Dask worker
    (whose BLAS is single-threaded too), so that a product's summation order, and with it its
    float32 bits, depends only on the operands' shapes and the CPU, never on how many threads a
    library chose for it.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def small_svd(A: np.ndarray, *, compute_uv: bool = True):
    """``np.linalg.svd(A, full_matrices=False)`` on one BLAS thread, for the small matrices of the fit.

    ``A`` is ``r·C x c`` or smaller (450 x 150 at the paper's sample counts): threads gain nothing
    there, and on a machine busy with other work they lose a great deal (measured on 2 shared cores:
    one 450 x 150 SVD took 3.7 s with two OpenBLAS threads, 10-20 ms with one). One thread also
    keeps the bits the same whatever the core count.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return np.linalg.svd(A, full_matrices=False, compute_uv=compute_uv)


def truncated_pinv(A: np.ndarray, truncation: Truncation = DEFAULT_TRUNCATION) -> tuple[np.ndarray, int]:
    """The pseudoinverse of A from its SVD, keeping the singular values the rule accepts (eq 6-7).

    Parameters
    ----------
    A : ndarray of shape (r, c)
    truncation : Truncation

    Returns
    -------
    pinv : ndarray of shape (c, r), float64
    kept : int
        The number of singular values kept (the numerical rank used).

    Notes
    -----
    .. math:: A^+ = V_A \\Sigma_A^{-1} U_A^T

    computed in float64 whatever the input precision, since A is small and its conditioning decides
    the reconstruction's accuracy.
    """
    A = np.asarray(A, dtype=np.float64)
    U, s, Vt = small_svd(A)
    k = max(1, min(truncation.kept(s, A.shape), s.size)) if s.size and s[0] > 0 else 0
    if k == 0:
        return np.zeros(A.shape[::-1]), 0
    k = max(1, min(k, int(np.count_nonzero(s > FLOAT64_FLOOR * s[0]))))
    return (Vt[:k].T / s[:k]) @ U[:, :k].T, k
