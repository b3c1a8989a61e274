"""What the methods that capture under light patterns share: signed products at their optical cost,
and the pattern model (a :class:`~relume.core.nystrom.Model` with no sampled light or pixel).

A rig measures ``T x`` for a non-negative pattern ``x`` with one image
(:class:`relume.capture.rigs.base.PatternRig`). A signed vector costs what it costs optically
(O'Toole and Kutulakos 2010, section 4): two images ``x⁺`` and ``x⁻`` (``"split"``), or one image of
``x - min(x)`` plus a shared offset image, the all-on pattern ``T 1``, taken once (``"offset"``).
:class:`SignedProducts` makes that bookkeeping, and its ``images`` is what the capture took.

A pattern model is ``T ≈ columns · Q`` (γ = 1): ``columns`` ``(m, c)`` are images under
patterns (or factors made from them) and ``Q`` ``(c, n)`` combines them, so every tool that
relights a Nyström model relights it; no entry is overwritten as measured (none was measured on
its own), and values are clamped to ``[0, T 1]``'s largest entry: for a non-negative ``T`` no
entry exceeds its row's sum, the image under every light at once.

A pattern model has no held-out light or pixel to score it by. :func:`signed_probe_estimate` estimates eq 15
by cross-validation on measurements (Ward 2009): images under a few random ±1 probe patterns
``s`` that the fit did not use; since ``E[s sᵀ] = I``, ``E‖(T̂ - T) s‖² = ‖T̂ - T‖²_F`` and
``E‖T s‖² = ‖T‖²_F``, so their ratio estimates eq 15 without the truth (each ±1 probe is one
binary image ``b = (1 + s) / 2`` and the all-on image, ``T s = 2 T b - T 1``).

References
----------
O'Toole, Kutulakos, "Optical computing for fast light transport analysis", ACM TOG 29(6):164, 2010.
Ward, "Compressed sensing with cross validation", IEEE Trans. Inf. Theory 55(12):5773-5782, 2009.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import require
from .nystrom import Model

#: How a signed vector is measured (:class:`SignedProducts`): ``"offset"``, one image of
#: ``x - min(x)`` plus the shared all-on image; ``"split"``, two images ``x⁺`` and ``x⁻``.
SIGNED_MODES = ("offset", "split")

#: The reconstruction bound of a pattern model as a multiple of the all-on image's largest value:
#: 1, since ``T_ij <= Σ_j T_ij = (T 1)_i`` for a non-negative matrix (noise aside).
ALL_ON_MARGIN = 1.0


@dataclass
class SignedProducts:
    """Products with signed vectors from a rig that takes only non-negative patterns, counting images.

    Parameters
    ----------
    measure : callable (ndarray of shape (k, d)) -> ndarray of shape (k, p)
        Images (flat) under ``k`` non-negative patterns; one image each.
    d : int
        The pattern's length.
    signed : {"offset", "split"}
    levels : int, optional
        The values a pattern can take between 0 and full range (255 for an 8-bit projector image):
        each pattern is rounded to them before it is shown, and :attr:`applied` is the vector that
        was. None: shown as computed.

    Attributes
    ----------
    images : int
        Images taken so far (the offset image counted once, when first needed).
    offset : ndarray of shape (p,), float64, or None
        The measurement under the all-on pattern, once taken (by a constant pattern or as the offset).
    applied : ndarray of shape (d,), float64, or None
        The signed vector whose product the last call returned: its ``x`` with each shown pattern
        rounded to ``levels`` (``x`` itself without ``levels``).
    """

    measure: Callable[[np.ndarray], np.ndarray]
    d: int
    signed: str = "offset"
    images: int = 0
    offset: np.ndarray | None = field(default=None, repr=False)
    levels: int | None = None
    applied: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        require(self.signed in SIGNED_MODES, f"signed must be one of {SIGNED_MODES}, got {self.signed!r}")
        require(self.levels is None or int(self.levels) >= 1, f"levels must be an integer >= 1, got {self.levels!r}")

    def _take(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One image of the non-negative ``x``, shown at the full range: ``max(x) · T (x / max(x))``,
        and the vector whose product that is (``x``, or ``x`` with the shown pattern rounded to :attr:`levels`).

        A projector's or a light stage's power per light is bounded (at 1, a rig's unit), and a
        pattern that uses a fifth of that range collects a fifth of the light against the same camera
        noise: Krylov vectors are such patterns (entries about ``1 / √n`` about their minimum).
        """
        self.images += 1
        x = np.asarray(x, dtype=np.float64)
        top = float(x.max()) if x.size else 0.0
        scale = top if top > 0 else 1.0
        shown = x / scale
        if self.levels is not None:
            shown = np.round(shown * int(self.levels)) / int(self.levels)
        return scale * np.asarray(self.measure(shown[None]), dtype=np.float64)[0], scale * shown

    def cost(self, x: np.ndarray) -> int:
        """Images that :meth:`__call__` would take for ``x``."""
        x = np.asarray(x, dtype=np.float64)
        if x.min() >= 0:
            return 1
        if self.signed == "split":
            return 1 + int(x.max() > 0)
        return int(x.max() > x.min()) + int(self.offset is None)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``T x̃`` for a signed ``x`` ``(d,)``: ``(p,)`` float64, ``x̃`` = :attr:`applied` (``x``
        unless its patterns were rounded to :attr:`levels`)."""
        x = np.asarray(x, dtype=np.float64).reshape(self.d)
        lo, hi = float(x.min()), float(x.max())
        if lo >= 0:
            y, self.applied = self._take(x)
            if self.offset is None and hi > 0 and hi == lo:  # a constant pattern is the all-on image, scaled
                self.offset = y / hi
            return y
        if self.signed == "split":
            y, minus = self._take(np.maximum(-x, 0.0))
            y, self.applied = -y, -minus
            if hi > 0:
                plus_y, plus = self._take(np.maximum(x, 0.0))
                y, self.applied = y + plus_y, self.applied + plus
            return y
        if self.offset is None:
            self.offset = self._take(np.ones(self.d))[0]  # all on: exact at any levels
        if hi == lo:  # constant and negative
            self.applied = x.copy()
            return lo * self.offset
        y, shown = self._take(x - lo)
        self.applied = shown + lo
        return y + lo * self.offset


def pattern_model(columns: np.ndarray, coefficients: np.ndarray, image_shape, light_shape, *, all_on: np.ndarray,
                  method: str, info: dict | None = None) -> Model:
    """A model ``T ≈ columns · Q`` made from images under light patterns (γ = 1, nothing sampled).

    Parameters
    ----------
    columns : ndarray of shape (m, c)
    coefficients : ndarray of shape (c, n)
    image_shape : (H, W, C)
    light_shape : (Ly, Lx) or (L,)
    all_on : ndarray of shape (m,)
        The image under every light at once: its largest value bounds every entry (:data:`ALL_ON_MARGIN`).
    method : str
        The model's ``method`` and ``truncation`` fields.
    info : dict, optional
        More of what the method found: ``images`` (the field) and its settings (into ``info``).

    Returns
    -------
    Model
        ``pixels`` and ``lights`` empty, ``rows`` ``(0, n)``, ``coefficients`` ``(1, c, n)``,
        ``rank`` 0 (no rank-k form), clamped to ``[0, max(all_on)]``.
    """
    H, W, C = (int(s) for s in image_shape)
    n = int(np.prod(light_shape))
    columns = np.ascontiguousarray(columns, dtype=np.float32)
    coefficients = np.ascontiguousarray(coefficients, dtype=np.float32)
    require(columns.ndim == 2 and columns.shape[0] == H * W * C and columns.shape[1] >= 1,
            f"columns must have shape (m, c) with m={H * W * C}, c >= 1, got {columns.shape}")
    require(coefficients.shape == (columns.shape[1], n),
            f"coefficients must have shape (c, n) = ({columns.shape[1]}, {n}), got {coefficients.shape}")
    top = float(np.max(all_on)) if np.size(all_on) else 0.0
    require(top > 0, f"the all-on image must hold a positive value (the scene is lit), got maximum {top}")
    return Model(columns=columns, rows=np.zeros((0, n), dtype=np.float32), coefficients=coefficients[None],
                 pixels=np.zeros(0, dtype=np.int64), lights=np.zeros(0, dtype=np.int64), gamma=1.0, scale=top,
                 image_shape=(H, W, C), light_shape=tuple(int(s) for s in light_shape), symmetric=False, rank=0,
                 truncation=str(method), margin=ALL_ON_MARGIN).with_info(method=str(method), **(info or {}))


#: Share of a pattern capture's images spent on probes for the held-out estimate (:func:`signed_probe_estimate`),
#: and the fewest probes: Ward 2009's estimate with ``h`` probes is within a factor ``1 ± ε`` of the
#: true error with probability ``1 - 2 exp(-h ε² / 4)`` (per pixel channel; pooled over the image it
#: is tighter), so a few probes suffice for the 1.5x the default compares by.
PROBE_SHARE = 0.05
MIN_PROBES = 3


def probe_count(images: int) -> int:
    """Probe images out of a budget of ``images``: ``max(MIN_PROBES, round(PROBE_SHARE · images))``."""
    return max(MIN_PROBES, int(round(PROBE_SHARE * int(images))))


def probe_patterns(light_shape, count: int, *, seed: int = 0) -> np.ndarray:
    """``count`` random binary probe patterns ``(count,) + light_shape``, float64 (each light on with
    probability 1/2; ``2 b - 1`` is a Rademacher ±1 vector), seeded apart from every method's patterns.

    A draw with every light on or every light off (likely only with a handful of lights) has its
    first light flipped: a probe is a pattern with some lights on and some off."""
    shape = (int(count),) + tuple(int(s) for s in light_shape)
    rng = np.random.default_rng([int(seed), 2930])
    on = (rng.random(shape) < 0.5).reshape(shape[0], -1)
    if on.shape[1] > 1:
        constant = on.all(axis=1) | ~on.any(axis=1)
        on[constant, 0] = ~on[constant, 0]
    return on.reshape(shape).astype(np.float64)


#: The two-sided level of :func:`signed_probe_estimate`'s interval: 90 %, as the held-out estimate's.
PROBE_INTERVAL_LEVEL = 0.90


def signed_probe_estimate(predicted: np.ndarray, measured: np.ndarray, *, noise_variance: float = 0.0,
                          projected_energy: float | None = None,
                          projection: np.ndarray | None = None) -> tuple[float, tuple[float, float] | None]:
    """Eq 15 from ±1 probes, against the clean transport, with a jackknife interval over the probes.

    Each probe ``s_k = 2 b_k - 1`` is measured as ``z_k = 2 y_k - y_1`` (its binary image and the
    all-on image). With ``E = T̂ - T`` and noise of variance ``σ_z²`` per entry of ``z``,
    ``E‖T̂ s - z‖² = ‖E‖²_F + m σ_z²`` and ``E‖z‖² = ‖T‖²_F + m σ_z²`` (Ward 2009, the noise
    removed): no entry of ``T̂`` need be exact, not even ``T̂ 1`` (a model clamped to
    ``[0, max T 1]`` moves it).

    Parameters
    ----------
    predicted : ndarray of shape (h, m)
        ``T̂ s_k``, the model's images under the probes' signs.
    measured : ndarray of shape (h, m)
        ``z_k``.
    noise_variance : float, keyword-only
        ``σ_z²`` (``5 σ²`` for images of noise variance ``σ²`` each: ``2² σ² + σ²``).
    projected_energy, projection : keyword-only, optional
        For a model whose linear part is a projection plus noise, ``T̂_lin = T P + N``: ``‖T P‖²``
        (``‖T̂_lin‖² - ‖N‖²``) and ``T̂_lin s_k`` ``(h, m)``. Given, ``‖T‖²`` is
        ``‖T P‖² + ‖T (I - P)‖²``, the second from the probes (``‖T̂_lin s - z‖² - m σ_z² - ‖N‖²``
        in expectation ``‖T (I - P)‖²``; ``‖N‖²`` folded into ``projected_energy`` by the caller as
        ``‖T̂_lin‖² - 2 ‖N‖²``): the measured images' energy instead of the probes' ``‖z‖²``,
        whose spread over random signs is large where the columns are alike (those of a
        non-negative ``T`` are).

    Returns
    -------
    estimate : float
        ``sqrt(mean_k (‖T̂ s_k - z_k‖² - m σ_z²) / ‖T‖²)``, the numerator clipped at 0.
    interval : (float, float) or None
        ``estimate ± t_{0.95, h-1} · se_jackknife`` (Efron and Stein 1981), clipped at 0; None
        with fewer than 2 probes.
    """
    P = np.asarray(predicted, dtype=np.float64)
    Z = np.asarray(measured, dtype=np.float64)
    require(P.ndim == 2 and P.shape == Z.shape and P.shape[0] >= 1,
            f"predicted and measured probe images must have the same shape (h, m), h >= 1, got {P.shape} and {Z.shape}")
    require(np.isfinite(noise_variance) and noise_variance >= 0, f"noise variance must be a number >= 0, got {noise_variance}")
    h, m = P.shape
    noise = float(noise_variance) * m
    err = np.sum((P - Z) ** 2, axis=1) - noise  # (h,): ‖E‖² each, in expectation
    if projection is not None and projected_energy is not None:
        L = np.asarray(projection, dtype=np.float64)
        require(L.shape == Z.shape, f"projection must have shape {Z.shape}, got {L.shape}")
        total = float(projected_energy) + (np.sum((L - Z) ** 2, axis=1) - noise)  # (h,): ‖T‖² each
    else:
        total = np.sum(Z ** 2, axis=1) - noise

    def ratio(keep) -> float:
        d = float(total[keep].mean())
        return float(np.sqrt(max(float(err[keep].mean()), 0.0) / d)) if d > 0 else float("nan")

    est = ratio(np.ones(h, dtype=bool))
    if h < 2 or not np.isfinite(est):
        return est, None
    from scipy.stats import t as student_t

    leave = np.array([ratio(np.arange(h) != k) for k in range(h)])
    se = float(np.sqrt((h - 1) / h * np.sum((leave - leave.mean()) ** 2)))
    half = float(student_t.ppf(0.5 + PROBE_INTERVAL_LEVEL / 2, h - 1)) * se
    return est, (max(est - half, 0.0), est + half)
