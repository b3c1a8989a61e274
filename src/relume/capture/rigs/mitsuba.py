"""The virtual rig: a Mitsuba scene as a :class:`~relume.capture.rigs.base.Rig` (``scene:NAME``, ``scene:PATH.xml``).

The scene is a built-in one, a Mitsuba 3 scene file (:meth:`MitsubaRig.from_file`) or a
``mi.load_dict`` dictionary (:meth:`MitsubaRig.from_dict`); see :mod:`relume.scenes.files`.

Columns are images under single unit-power dots of the light plane (one loaded scene, the dot
moved with ``mi.traverse``); rows are rendered by reciprocity with the paper's dual setup (a laser
at the camera's pinhole lighting one pixel's footprint, a dual camera over the diffuser). See
:mod:`relume.scenes.renderer` for the geometry, the estimators and the derivation of the row scale.

It is a :class:`~relume.capture.rigs.base.DualPatternRig`: ``patterns(X)`` renders the image under
each light pattern in one render (the whole plane as one emitter with a texel per dot), and
``pixel_patterns(Y)`` the diffuser's response to each pixel pattern in one render (the laser
showing the pattern).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import require
from ...scenes.renderer import SceneRenderer
from .base import check_light_indices, check_patterns, check_pixel_indices


@dataclass
class MitsubaRig:
    """Sample a built-in scene's transport matrix by rendering.

    Parameters
    ----------
    scene : str or SceneSpec
        ``caustic``, ``shadow``, ``interreflection``, ``general`` or ``marble``; a scene file's
        reference ``PATH[,plane=...][,keep_emitters=1]``; or a spec (:meth:`from_file`, :meth:`from_dict`).
    size : (W, H) or None, keyword-only
        Image width and height in pixels; None: 64x48 for a built-in scene, a file's film size.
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
    row_spp : int, optional, keyword-only
        Paths per dual-camera pixel of a row (default: as many paths as a column, at least one
        per light); see :class:`~relume.scenes.renderer.SceneRenderer`.

    Notes
    -----
    ``columns(lights)`` is ``(k, H, W, 3)`` and ``rows(pixels)`` is ``(k, 3) + light_shape``, both
    float32 linear radiance for unit-power lights; ``patterns(X)`` and ``pixel_patterns(Y)`` are
    their weighted sums, one render each, with the same ``spp`` (a pattern's image) and paths (a pixel
    pattern's, as a row) and the same seeds rule (a pattern's seed drawn from its values under
    ``independent_noise``). The first call loads the scene (and compiles
    Mitsuba's kernels under ``llvm_ad_rgb``); construction does no work.
    """

    #: A render's Monte Carlo noise is a share of what the image holds (docs/validation.md measures a
    #: half-on pattern's at 675x a column's): multiplexing cannot gain, and relume's default does not
    #: spend images checking (:mod:`relume.capture.pattern_default`).
    pattern_noise = "proportional"

    scene: object
    size: tuple[int, int] | None = None
    lights: tuple[int, int] = (32, 32)
    spp: int = 64
    seed: int = 0
    independent_noise: bool = False
    directions: object = None
    row_spp: int | None = None
    _renderer: SceneRenderer | None = field(default=None, init=False, repr=False)
    _column_noise: dict = field(default_factory=dict, init=False, repr=False)

    @property
    def renderer(self) -> SceneRenderer:
        if self._renderer is None:
            self._renderer = SceneRenderer(self.scene, size=None if self.size is None else tuple(self.size), lights=tuple(self.lights), spp=self.spp,
                                           seed=self.seed, independent_noise=self.independent_noise,
                                           directions=self.directions, row_spp=self.row_spp)
        return self._renderer

    @classmethod
    def from_file(cls, path, *, plane: str = "auto", keep_emitters: bool = False, **kwargs) -> "MitsubaRig":
        """A rig on a Mitsuba 3 scene file (read, never changed).

        Parameters
        ----------
        path : path
            The ``.xml`` file; textures and meshes resolve relative to its folder, as in Mitsuba.
        plane : str, keyword-only
            ``auto`` or ``CENTER;NORMAL;UP;WxH`` (scene units; :func:`relume.scenes.files.parse_plane`).
        keep_emitters : bool, keyword-only
            Keep the file's emitters as a constant ambient term (removed by default).
        **kwargs
            ``size``, ``lights``, ``spp``, ``seed``, ``independent_noise``.
        """
        from ...scenes.files import scene_file_spec, scene_reference

        return cls(scene_file_spec(scene_reference(path, plane=plane, keep_emitters=keep_emitters)), **kwargs)

    @classmethod
    def from_dict(cls, scene: dict, *, plane: str = "auto", keep_emitters: bool = False, **kwargs) -> "MitsubaRig":
        """A rig on a ``mi.load_dict``-style scene dictionary (e.g. ``mi.cornell_box()``; not changed)."""
        from ...scenes.files import scene_dict_spec

        return cls(scene_dict_spec(scene, plane=plane, keep_emitters=keep_emitters), **kwargs)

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
        if not self.measures_noise:
            return np.stack([self.renderer.column(int(j)) for j in idx])
        images = []
        for j in idx:
            image, variance = self.renderer.column_and_noise(int(j))
            self._column_noise[int(j)] = variance
            images.append(image)
        return np.stack(images)

    @property
    def measures_noise(self) -> bool:
        """Whether :meth:`columns` measures each image's noise (:meth:`column_noise`): with a seed per
        image (``independent_noise``), ``spp >= 2``, and not symmetric (whose one measurement of
        each entry is its column and its row alike)."""
        return bool(self.independent_noise) and int(self.spp) >= 2 and not self.symmetric

    def column_noise(self, lights) -> np.ndarray | None:
        """The noise variance of each pixel of the columns :meth:`columns` last rendered for ``lights``.

        Each column is rendered as two passes of half the paths
        (:meth:`relume.scenes.renderer.SceneRenderer.column_and_noise`), whose difference measures
        its Monte Carlo noise at every pixel: the second measurement of every entry that the
        held-out estimate removes the captures' noise with, at no image's cost.

        Returns
        -------
        ndarray of shape (k, H, W, 3), float32, or None
            None where the rig does not measure it (:attr:`measures_noise`) or a light's column
            was not rendered by this rig.
        """
        idx = check_light_indices(lights, self.n_lights)
        if not self.measures_noise or any(int(j) not in self._column_noise for j in idx):
            return None
        H, W, C = self.image_shape
        if idx.size == 0:
            return np.zeros((0, H, W, C), np.float32)
        return np.stack([self._column_noise[int(j)] for j in idx])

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

    def patterns(self, X) -> np.ndarray:
        """Images under light patterns, one render each: ``T x`` (module notes of :mod:`relume.scenes.renderer`).

        Parameters
        ----------
        X : array of shape (k,) + light_shape
            Each pattern's power per light, non-negative and finite (InputError otherwise: a signed
            pattern is two images, ``x⁺`` and ``x⁻``). Marble: the spots' powers, ``(k, H, W)``.

        Returns
        -------
        ndarray of shape (k, H, W, 3), float32
            ``patterns(X)[i] = Σ_j X[i, j] columns([j])[0]`` up to Monte Carlo noise.
        """
        require(self.directions is None, "light patterns need the light plane's grid, not a list of directions")
        P = check_patterns(X, self.light_shape, "patterns")
        H, W, C = self.image_shape
        if len(P) == 0:
            return np.zeros((0, H, W, C), np.float32)
        return np.stack([self.renderer.pattern(p) for p in P])

    def pixel_patterns(self, Y) -> np.ndarray:
        """The light plane's response to pixel patterns by reciprocity, one render each: ``yᵀ T`` per channel.

        Parameters
        ----------
        Y : array of shape (k, H, W)
            Each pattern's weight per pixel, non-negative and finite.

        Returns
        -------
        ndarray of shape (k, 3) + light_shape, float32
            ``pixel_patterns(Y)[i] = Σ_p Y[i, p] rows([p])[0]`` up to Monte Carlo noise.
        """
        require(self.directions is None, "pixel patterns by reciprocity need the light plane's grid, not a list of directions")
        H, W, C = self.image_shape
        P = check_patterns(Y, (H, W), "pixel patterns")
        if len(P) == 0:
            return np.zeros((0, C) + tuple(self.light_shape), np.float32)
        return np.stack([self.renderer.pixel_pattern(p) for p in P])
