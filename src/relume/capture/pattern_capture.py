"""Capture under light patterns on any pattern rig: the methods ``arnoldi``, ``compressive`` and
``hadamard`` at a number of images, each giving a :class:`~relume.core.nystrom.Model`.

- ``hadamard``: multiplexed illumination, the first ``images`` sequency-ordered Walsh patterns
  (:mod:`relume.core.hadamard`; exact at a full set, a low-pass estimate below it).
- ``arnoldi``: optical Arnoldi (:mod:`relume.core.arnoldi`): Golub–Kahan with the dual setup
  (``pixel_patterns``), Lanczos on light patterns alone for a symmetric transport; signed
  patterns cost one image each plus a shared offset image, counted.
- ``compressive``: Bernoulli patterns and per-row OMP in a Haar basis (:mod:`relume.capture.compressive`).

The model's ``images`` is the images the capture took (at most ``images``).
:func:`capture_patterns_estimated` adds the held-out estimate of eq 15 (``estimated_error``),
what ``relume acquire --method`` stores.
"""

from __future__ import annotations

import numpy as np

from ..errors import require
from ..core.arnoldi import arnoldi_model
from ..core.hadamard import capture_hadamard
from ..core.hadamard import decoded_energy
from ..core.pattern_models import probe_count, probe_patterns, signed_probe_estimate
from .compressive import capture_compressive

#: The pattern methods, by the names of ``relume evaluate --budget --method`` and ``relume acquire --method``.
PATTERN_METHODS = ("arnoldi", "compressive", "hadamard")


def capture_patterns(rig, method: str, images: int, *, symmetric: bool = False, seed: int = 0, signed: str = "offset"):
    """Capture ``images`` images under ``method``'s patterns on ``rig`` and reconstruct.

    Parameters
    ----------
    rig : PatternRig (:class:`relume.capture.rigs.base.PatternRig`)
        ``patterns``; ``pixel_patterns`` for ``arnoldi`` on a transport that is not symmetric.
    method : one of :data:`PATTERN_METHODS`
    images : int
        The most images to take.
    symmetric : bool, keyword-only
        A symmetric transport (lights = pixels): ``arnoldi`` runs Lanczos on light patterns.
    seed : int, keyword-only
        ``compressive``'s patterns and held-out split.
    signed : {"offset", "split"}, keyword-only
        ``arnoldi``'s signed patterns (:class:`relume.core.pattern_models.SignedProducts`).

    Returns
    -------
    Model

    Raises
    ------
    InputError
        An unknown method, a rig that cannot show patterns, or ``arnoldi`` on a non-symmetric
        transport without the dual setup.
    """
    require(method in PATTERN_METHODS, f"method must be one of {PATTERN_METHODS}, got {method!r}")
    require(callable(getattr(rig, "patterns", None)), f"method {method} needs a rig that shows light patterns; "
            f"{type(rig).__name__} has no patterns")
    image_shape = tuple(int(s) for s in rig.image_shape)
    light_shape = tuple(int(s) for s in rig.light_shape)
    H, W, C = image_shape
    m = H * W * C
    if method == "hadamard":
        return capture_hadamard(rig.patterns, image_shape, light_shape, images)
    if method == "compressive":
        return capture_compressive(rig.patterns, image_shape, light_shape, images, seed=seed)

    def forward(X):
        return np.asarray(rig.patterns(X.reshape((-1,) + light_shape)), dtype=np.float64).reshape(len(X), m)

    adjoint = None
    if not symmetric:
        require(callable(getattr(rig, "pixel_patterns", None)),
                f"method arnoldi needs the dual setup (pixel patterns) for a transport that is not symmetric; "
                f"{type(rig).__name__} has none")

        def adjoint(Y):
            return np.asarray(rig.pixel_patterns(Y.reshape(-1, H, W)), dtype=np.float64).reshape(len(Y), C, -1)

    return arnoldi_model(forward, image_shape, light_shape, images, adjoint=adjoint, symmetric=symmetric, signed=signed,
                         levels=getattr(rig, "pattern_levels", None))


def pattern_probe_estimate(model, probes: np.ndarray, probe_images: np.ndarray, *, all_on: np.ndarray,
                           noise_variance: float = 0.0, noise_energy: float = 0.0) -> tuple[float, tuple[float, float] | None]:
    """Eq 15 of a pattern model from binary probes, as ±1 probes against a measured all-on image.

    Each probe's ``T s = 2 T b - T 1`` comes from the images alone, without trusting ``T̂ 1`` (which
    the clamp to ``[0, max T 1]`` moves where a low-pass decode rings below 0):
    :func:`relume.core.pattern_models.signed_probe_estimate`, ``‖T‖²`` from the model's own energy
    plus what the probes say it misses. That split holds where the model's error is orthogonal to it:
    a projection (Hadamard's low-pass ``T P``) and optical Arnoldi's ``T - (I - U Uᵀ) T (I - V Vᵀ)``.

    Parameters
    ----------
    model : Model
        A pattern model (:func:`relume.core.pattern_models.pattern_model`: ``columns · coefficients[0]``).
    probes : ndarray of shape (h,) + light_shape
    probe_images : ndarray of shape (h, m)
    all_on : ndarray of shape (m,)
        The all-on image as measured.
    noise_variance : float, keyword-only
        Each image entry's noise variance, where measured (0: the estimate is against the noisy probes).
    noise_energy : float, keyword-only
        The model's decoded noise energy ``‖N‖²_F`` where known (Hadamard: ``m σ² ‖D‖²_F``).

    Returns
    -------
    estimate, interval
        As :func:`relume.core.pattern_models.signed_probe_estimate`.
    """
    h = int(probes.shape[0])
    signs = 2.0 * np.asarray(probes, dtype=np.float64).reshape(h, -1) - 1.0
    M = np.asarray(model.columns, dtype=np.float64)
    D = np.asarray(model.coefficients[0], dtype=np.float64)
    energy = decoded_energy(M, D)[0]
    predicted = np.asarray(model.relight_flat(signs.T), dtype=np.float64).T
    measured = 2.0 * np.asarray(probe_images, dtype=np.float64).reshape(h, -1) - np.asarray(all_on, dtype=np.float64)[None]
    return signed_probe_estimate(predicted, measured, noise_variance=5.0 * noise_variance,
                                 projected_energy=energy - 2.0 * noise_energy, projection=(M @ (D @ signs.T)).T)


def hadamard_probe_estimate(model, probes: np.ndarray, probe_images: np.ndarray, *,
                            noise_variance: float = 0.0) -> tuple[float, tuple[float, float] | None]:
    """:func:`pattern_probe_estimate` of a Hadamard model: its first column is the all-on image, and its
    decoded noise energy ``m σ² ‖D‖²_F`` is known (:func:`relume.core.hadamard.decoded_energy`)."""
    M = np.asarray(model.columns, dtype=np.float64)
    D = np.asarray(model.coefficients[0], dtype=np.float64)
    noise_energy = decoded_energy(M, D, noise_variance)[1]  # m σ² ‖D‖²_F
    return pattern_probe_estimate(model, probes, probe_images, all_on=M[:, 0], noise_variance=noise_variance,
                                  noise_energy=noise_energy)


def capture_patterns_estimated(rig, method: str, images: int, *, symmetric: bool = False, seed: int = 0,
                               signed: str = "offset"):
    """:func:`capture_patterns` with a held-out estimate of eq 15, all within ``images`` images.

    - ``compressive``: cross-validation on its own patterns (Ward 2009): a fifth of the binary
      patterns is held out, the fit on the others predicts them (the score that chooses the
      sparsity, :func:`relume.capture.compressive.choose_sparsity`, on a sample of rows), and the
      model is refit on every pattern; the estimate is the chosen sparsity's held-out error. No
      image is spent on it.
    - ``hadamard``, ``arnoldi``: their patterns are not random, so a held-out one says nothing of the
      rest (a left-out Walsh pattern is orthogonal to the kept ones); :func:`relume.core.pattern_models.probe_count`
      images of the budget go to random probe patterns instead, the method captures with the rest,
      and the probes score it (:func:`pattern_probe_estimate`).

    Returns
    -------
    Model
        ``estimated_error`` (NaN if nothing could score it), ``info["estimate"]`` (how),
        ``images`` every image taken (the probes included), ``info["probes"]``.
    """
    require(method in PATTERN_METHODS, f"method must be one of {PATTERN_METHODS}, got {method!r}")
    if method == "compressive":
        model = capture_patterns(rig, method, images, symmetric=symmetric, seed=seed, signed=signed)
        scores = model.info.get("sparsity_scores") or {}
        est = float(min(scores.values())) if scores else float("nan")
        return model.with_info(estimated_error=est, estimate="held-out patterns (a fifth, on a sample of rows)", probes=0)
    h = probe_count(images)
    require(images - h >= 2, f"images must leave at least 2 images beside the {h} probe images of the estimate, got {images}")
    light_shape = tuple(int(s) for s in rig.light_shape)
    model = capture_patterns(rig, method, images - h, symmetric=symmetric, seed=seed, signed=signed)
    probes = probe_patterns(light_shape, h, seed=seed)
    probe_images = np.asarray(rig.patterns(probes), dtype=np.float64).reshape(h, -1)
    if method == "hadamard":
        est = hadamard_probe_estimate(model, probes, probe_images)[0]
    else:  # arnoldi: its first pattern is the constant one, its first column that image over √n
        all_on = np.asarray(model.columns[:, 0], dtype=np.float64) * np.sqrt(float(model.n))
        est = pattern_probe_estimate(model, probes, probe_images, all_on=all_on)[0]
    return model.with_info(estimated_error=est, estimate=f"{h} random probe patterns", probes=h,
                           images=(images - h if model.images is None else model.images) + h)
