"""The virtual rig: a built-in Mitsuba scene as a :class:`~relume.capture.rigs.base.Rig` (``scene:NAME``).

Columns are images under single unit-power dots of the light plane (one loaded scene, the dot
moved with ``mi.traverse``); rows are rendered by reciprocity with the paper's dual setup (a laser
at the camera's pinhole lighting one pixel's footprint, a dual camera over the diffuser). See
:mod:`relume.scenes.renderer` for the geometry, the estimators and the derivation of the row scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...scenes.renderer import SceneRenderer
from .base import check_light_indices, check_pixel_indices


@dataclass
class MitsubaRig:
    """Sample a built-in scene's transport matrix by rendering.

    Parameters
    ----------
    scene : str
        ``caustic``, ``shadow``, ``interreflection``, ``general`` or ``marble``.
    size : (W, H), keyword-only
        Image width and height in pixels.
    lights : (Lx, Ly), keyword-only
        The light grid; ignored for ``marble``, whose ``light_shape`` is ``(H, W)`` (symmetric).
    spp : int, keyword-only
        Samples per pixel of a column (a row traces as many light paths, W·H·spp).
    seed : int, keyword-only
        Sampler seed, the same for every column and row (frozen noise) unless
        ``independent_noise``.
    independent_noise : bool, keyword-only
    directions : array of shape (L, 3), optional, keyword-only
        Distant lights instead of the plane (unit irradiance each, ``light_shape == (L,)``);
        columns only.

    Notes
    -----
    ``columns(lights)`` is ``(k, H, W, 3)`` and ``rows(pixels)`` is ``(k, 3) + light_shape``, both
    float32 linear radiance for unit-power lights. The first call loads the scene (and compiles
    Mitsuba's kernels under ``llvm_ad_rgb``); construction does no work.
    """

    scene: str
    size: tuple[int, int] = (64, 48)
    lights: tuple[int, int] = (32, 32)
    spp: int = 64
    seed: int = 0
    independent_noise: bool = False
    directions: object = None
    _renderer: SceneRenderer | None = field(default=None, init=False, repr=False)

    @property
    def renderer(self) -> SceneRenderer:
        if self._renderer is None:
            self._renderer = SceneRenderer(self.scene, size=tuple(self.size), lights=tuple(self.lights), spp=self.spp,
                                           seed=self.seed, independent_noise=self.independent_noise,
                                           directions=self.directions)
        return self._renderer

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return self.renderer.image_shape

    @property
    def light_shape(self) -> tuple[int, ...]:
        return self.renderer.light_shape

    @property
    def symmetric(self) -> bool:
        return self.renderer.spec.symmetric

    @property
    def n_lights(self) -> int:
        return self.renderer.n_lights

    @property
    def n_pixels(self) -> int:
        H, W, _ = self.image_shape
        return H * W

    def columns(self, lights) -> np.ndarray:
        """Images under each light alone at unit power.

        Parameters
        ----------
        lights : array of int, shape (k,)
            Flat light indices ``ly·Lx + lx`` (marble: pixel indices ``y·W + x`` of the spot).

        Returns
        -------
        ndarray of shape (k, H, W, 3), float32
        """
        idx = check_light_indices(lights, self.n_lights)
        H, W, C = self.image_shape
        if idx.size == 0:
            return np.zeros((0, H, W, C), np.float32)
        return np.stack([self.renderer.column(int(j)) for j in idx])

    def rows(self, pixels) -> np.ndarray:
        """Each pixel's response to every light, by reciprocity (one render per pixel).

        Parameters
        ----------
        pixels : array of int, shape (k,)
            Flat pixel indices ``y·W + x``.

        Returns
        -------
        ndarray of shape (k, 3) + light_shape, float32
        """
        idx = check_pixel_indices(pixels, self.n_pixels)
        if idx.size == 0:
            return np.zeros((0, self.image_shape[2]) + tuple(self.light_shape), np.float32)
        return np.stack([self.renderer.row(int(p)) for p in idx])
