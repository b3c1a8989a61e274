"""Rendering columns and rows of a scene's transport matrix with Mitsuba 3.

Columns
-------
The column scene holds the scene's shapes, the camera and **one** dot emitter (a
:class:`~relume.scenes.lightplane.LightPlane` cell). It is loaded once; light ``j`` is rendered by
moving the dot there through ``mi.traverse`` (``dot.to_world``), so a 32x32 grid is 1024 renders of
one loaded scene. ``marble``'s dot is the laser spot: a unit-power Lambertian patch of pixel
``j``'s footprint, facing down at the scene's ``spot_depth`` (one transport mean free path) under
the top face (the camera looks straight down, so the footprints are a regular ``W x H`` grid and
``light_shape == (H, W)``).

Rows by reciprocity (the paper's dual setup)
--------------------------------------------
The dual scene holds the same shapes, a **laser**: a ``projector`` emitter at the camera's pinhole
with the camera's field of view and a one-hot ``H x W`` texture lighting pixel ``p``'s footprint,
and the **diffuser**: the light plane as a thin Lambertian transmitter (``difftrans``,
transmittance 1) watched from above by a **dual camera** whose ``Lx x Ly`` pixels are exactly the
plane's cells. One render gives pixel ``p``'s response to all lights, ``(C, Ly, Lx)``.

The global scale, derived (Mitsuba's conventions, box pixel filter):

- A camera pixel's value is the mean radiance over its footprint on the film plane at ``z = 1``;
  its importance is ``W_p(ω) = 1 / (A_pix cos³θ)`` inside the pixel's cone, with
  ``A_pix = (2 tan(fov_x / 2) / W)²`` the pixel's area on that plane; ``∫ W_p dω = 1``.
- The projector with texture value ``t`` at pixel ``p`` has intensity ``I(ω) = π t / cos³θ`` in
  that cone (``projector.cpp``: ``π · scale · E / (z² cos θ)`` over distance², with
  ``dist² cos³θ = z² cos θ``). With ``t = 1``, ``I = π A_pix · W_p``.
- A dot of area ``A_j = s²`` at unit power has radiance ``1 / (π A_j)``, so by reciprocity
  ``T[p, j] = Φ_j / (π A_j)``, with ``Φ_j`` the flux that a source of intensity ``W_p`` at the pinhole
  delivers to cell ``j`` from below.
- The diffuser (transmittance 1) turns irradiance ``E`` from below into radiance ``E / π`` above;
  the dual camera's pixel ``j`` reads the mean over cell ``j``: ``D_j = Φ_j^I / (π A_j)``.

Hence ``T[p, j] = D_j / (π A_pix)``: **row scale** ``1 / (π A_pix)``, independent of the light grid.
For ``marble``, rows are columns: ``T[p, j]`` is the light of the spot under ``j`` leaving through
pixel ``p``'s footprint, a function of the offset between the two in a homogeneous slab much larger
than the view (its ``R_d(x_p, x_j)``, section 5.3), the same for ``(p, j)`` and ``(j, p)``.

Patterns (issue 29)
-------------------
A **light pattern** ``x`` (every dot on at its own power) is one render of the pattern scene: the
column scene with the dot replaced by the whole plane, one ``area`` emitter whose radiance is a
``bitmap`` texture of ``Ly x Lx`` texels (nearest filter), texel ``(ly, lx)`` exactly over cell
``(ly, lx)`` at ``x[ly, lx] / (π s²)`` (:meth:`~relume.scenes.lightplane.LightPlane.texels`). The dots tile
the plane, so this emitter is the weighted sum of the dots and the image is ``T x`` up to Monte Carlo
noise. Mitsuba's area emitter samples its points in proportion to the texture (as the projector
does), so the paths go where the pattern is bright: a pattern of one dot is sampled as that dot's
column, and with one seed ``2x`` traces the paths of ``x`` at twice the weight (exactly twice the
image). The pattern goes in as texture data (``mi.traverse``), so one compiled kernel serves every pattern, as
the opaque dot transform does for columns: a pattern costs what a column costs.

A **pixel pattern** ``y`` (the dual setup's projector showing ``y``) is one render of the dual scene
with the laser's ``H x W`` texture set to ``y`` instead of one pixel: the diffuser reads ``yᵀ T``, at the
same row scale. The projector samples its texture in proportion to its values, so the paths go
where ``y`` is bright. Marble's pixel patterns are its light patterns (``T`` is symmetric).

Noise
-----
Every column (and every row) is rendered with the same sampler seed by default: the Monte Carlo
error is frozen, the same pattern for every light, so it adds no rank. ``independent_noise=True``
gives light ``j`` the seed ``seed + 1 + j`` (row ``p``: ``seed + 1 + p``), like a real camera, and
a pattern a seed drawn from its values (:func:`pattern_seed`): another pattern, other noise; the same
pattern again, the same image (as the same column again). Under independent noise a column can also
be rendered as two passes of half the paths each (:meth:`SceneRenderer.column_and_noise`): the same
image in distribution, and the passes' difference measures its noise at every pixel, which is what
the virtual rig gives the held-out estimate (:meth:`relume.capture.rigs.mitsuba.MitsubaRig.column_noise`).
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import require
from ._difftrans import register as register_difftrans
from ._mitsuba import announce, mitsuba
from .library import MARBLE_MEDIUM, SceneSpec, get_scene
from .lightplane import HEIGHT, LightPlane

#: Height of the dual camera above the diffuser; any height works (the diffuser is Lambertian).
DUAL_CAMERA_DISTANCE = 1.0
#: Height of marble's top face (the laser spot's depth below it is the scene's ``spot_depth``).
MARBLE_TOP = 0.0
#: Rays per pixel side when measuring which pixels see glass first (caustic's mixed estimator).
GLASS_COVERAGE_RAYS = 4
#: The largest image accepted along each axis.
MAX_IMAGE_SIDE = 8192
#: The most samples per pixel accepted (2^20). Mitsuba's ``sample_count`` is a 32-bit integer and
#: its JIT variants split a render of more than 2^32 samples into passes; at 2^20 spp the Monte
#: Carlo noise (relative 1/√spp, 1e-3) is already below the 8-bit PNG step and the half-float EXR
#: precision, while a 64x48 column takes 3·10^9 paths: ``--spp 1e12`` is a typo, refused before
#: anything is loaded or rendered.
MAX_SPP = 2**20

#: Below this many light paths per row entry the rig warns, once, when it renders a row by the
#: equal-paths rule: a reciprocal row's per-entry noise falls as 1/√paths (1.2 at one path on
#: `shadow`), and on `shadow` at 1024x768 lights kernel Nyström from such rows lost to
#: interpolation at 1 and 16 paths and tied it at 64 (docs/virtual-rig.md).
FEW_ROW_PATHS = 16


#: Added to a column's seed to seed its second pass (:meth:`SceneRenderer.column_and_noise`): past
#: every light's own seed (``seed + 1 + j`` for the paper's 1024x768 lights and fewer).
SECOND_PASS_SEED = 1 << 30


def pattern_seed(seed: int, weights: np.ndarray) -> int:
    """The sampler seed of a pattern's render under independent noise: ``seed`` moved by a hash of
    the pattern's float32 values (SHA-1), so a pattern's noise depends on the pattern, not on the order
    in which patterns are asked for."""
    h = int.from_bytes(hashlib.sha1(np.ascontiguousarray(weights, dtype=np.float32).tobytes()).digest()[:4], "little")
    return int(seed + 1 + h) % 2**31


def pixel_area(fov_x: float, width: int) -> float:
    """``A_pix``: a pixel's area on the camera's film plane at ``z = 1``."""
    return (2.0 * math.tan(math.radians(fov_x) / 2.0) / width) ** 2


def row_scale(fov_x: float, width: int) -> float:
    """``1 / (π A_pix)``: dual-camera readings to transport values (derived in the module notes)."""
    return 1.0 / (math.pi * pixel_area(fov_x, width))


def dual_spp(spp: int, image_shape, light_shape) -> int:
    """Light paths per dual-camera pixel so that a row traces as many paths as a column (W·H·spp)."""
    H, W = image_shape[:2]
    n = int(np.prod(light_shape))
    return max(1, int(math.ceil(spp * H * W / n)))


@dataclass
class SceneRenderer:
    """A loaded scene that renders columns and rows (state: the Mitsuba scenes, loaded lazily).

    Parameters
    ----------
    scene : str or SceneSpec
        A name from :data:`relume.scenes.SCENES`, a scene file's reference
        ``PATH[,plane=...,keep_emitters=1]`` or a spec built from one (:mod:`relume.scenes.files`).
    size : (W, H), or None
        Image width and height in pixels; None: a scene file's film size.
    lights : (Lx, Ly)
        The light grid (ignored for symmetric scenes, whose lights are the ``H x W`` pixels).
    spp : int
        Samples per pixel of a column; a row traces the same number of paths (at least one per light).
    seed : int
    independent_noise : bool
        Seed each light (row) differently instead of freezing the noise.
    directions : array of shape (L, 3), optional
        A list of distant lights instead of the plane (a light stage): unit vectors from the scene
        towards each light, each a ``directional`` emitter of unit irradiance (on a plane facing
        it); ``light_shape == (L,)``. Columns only: rows by reciprocity need the plane's grid.
    row_spp : int, optional
        Paths per dual-camera pixel (per light) of a row, instead of :func:`dual_spp`'s
        equal-paths rule, which gives 1 at 512x384 lights and beyond: one path per entry, a
        per-entry noise of about 1.2 (docs/virtual-rig.md, "High light resolution").
    """

    scene: object
    size: tuple[int, int] | None
    lights: tuple[int, int] = (32, 32)
    spp: int = 64
    seed: int = 0
    independent_noise: bool = False
    directions: object = None
    row_spp: int | None = None
    _col: object = field(default=None, init=False, repr=False)
    _dual: object = field(default=None, init=False, repr=False)
    _glass: object = field(default=None, init=False, repr=False)
    _ambient: object = field(default=None, init=False, repr=False)
    _pat: object = field(default=None, init=False, repr=False)

    def __post_init__(self):
        self.spec: SceneSpec = self.scene if isinstance(self.scene, SceneSpec) else get_scene(self.scene)
        if isinstance(self.scene, SceneSpec):
            self.scene = self.spec.name
        if self.size is None:  # a scene file's film size (built-in scenes: the rig's 64x48)
            self.size = tuple(self.spec.camera.film) if self.spec.camera.film is not None else (64, 48)
        W, H = self.size
        for name, v in (("width", W), ("height", H)):
            require(isinstance(v, (int, np.integer)) and 1 <= v <= MAX_IMAGE_SIDE,
                    f"size {name} must be an integer in [1, {MAX_IMAGE_SIDE}], got {v!r}")
        require(isinstance(self.spp, (int, np.integer)) and 1 <= self.spp <= MAX_SPP,
                f"spp must be an integer in [1, {MAX_SPP}] (2^20), got {self.spp!r}")
        require(isinstance(self.seed, (int, np.integer)) and 0 <= self.seed < 2**31, f"seed must be an integer in [0, 2^31), got {self.seed!r}")
        require(self.row_spp is None or (isinstance(self.row_spp, (int, np.integer)) and 1 <= self.row_spp <= MAX_SPP),
                f"row_spp must be an integer in [1, {MAX_SPP}] (2^20), got {self.row_spp!r}")
        if self.spec.symmetric:  # laser spots: the pixels' footprints on the slab's top face (y = 0)
            cam = self.spec.camera
            footprint = 2.0 * (cam.origin[1] - MARBLE_TOP) * math.tan(math.radians(cam.fov) / 2.0) / W
            self.plane = LightPlane(int(W), int(H), height=MARBLE_TOP - self.spec.spot_depth, side=footprint)
        elif self.spec.place_plane is not None:  # a scene file's plane, placed for this image size
            self.plane = LightPlane(*self.lights, **self.spec.place_plane((int(W), int(H))))
        else:
            self.plane = LightPlane(*self.lights)
        if self.directions is not None:
            require(not self.spec.symmetric, f"scene {self.scene!r} is lit by laser spots, not by a list of directions")
            d = np.asarray(self.directions, dtype=np.float64)
            require(d.ndim == 2 and d.shape[1] == 3 and len(d) >= 1,
                    f"directions must have shape (L, 3) with L >= 1, got {d.shape}")
            norms = np.linalg.norm(d, axis=1)
            require(bool(np.all(np.isfinite(d))) and bool(np.all(norms > 0)), "directions must be finite and non-zero")
            self.directions = d / norms[:, None]

    # ---------------------------------------------------------------- shapes
    @property
    def image_shape(self) -> tuple[int, int, int]:
        W, H = self.size
        return (int(H), int(W), 3)

    @property
    def light_shape(self) -> tuple[int, ...]:
        return (len(self.directions),) if self.directions is not None else self.plane.light_shape

    @property
    def n_lights(self) -> int:
        return int(np.prod(self.light_shape))

    @property
    def scale(self) -> float:
        """``1 / (π A_pix)`` (module notes): dual-camera readings to transport values."""
        return row_scale(self.spec.camera.fov, self.image_shape[1])

    def description(self) -> dict:
        """Provenance for a dataset's ``description``."""
        from ._mitsuba import variant

        d = {"scene": self.scene, "summary": self.spec.summary, "size": list(self.size), "spp": int(self.spp), "row_spp": self.row_spp,
             "seed": int(self.seed), "independent_noise": bool(self.independent_noise), "variant": variant(),
             "column_integrator": self.spec.column_integrator, "column_estimator": self.spec.column_estimator,
             "row_estimator": self.spec.row_estimator}
        if self.directions is not None:
            d["directions"] = self.directions.tolist()
        else:
            d["light_plane"] = {"lights": [self.plane.lx, self.plane.ly], "height": self.plane.height,
                                "extent": list(self.plane.size), "dot_side": self.plane.cell,
                                "dot_radiance": self.plane.radiance, "power": 1.0}
            if self.plane.axes is not None:
                d["light_plane"].pop("height")
                d["light_plane"].update(center=self.plane.origin.tolist(), axes=[list(a) for a in self.plane.axes],
                                        dual_distance=self.plane.dual_distance)
        if self.spec.ambient is not None:
            d["ambient"] = "the scene's own emitters kept: their image is added to every column (a constant term)"
        if self.spec.symmetric:
            d["lights"] = "laser spots on the footprints of the H x W pixels on the slab (symmetric)"
        return d

    # ---------------------------------------------------------------- scene dicts
    def _transform(self, cam):
        mi = mitsuba()
        if cam.to_world is not None:  # a scene file's sensor
            return mi.ScalarTransform4f(np.asarray(cam.to_world, dtype=np.float64))
        return mi.ScalarTransform4f().look_at(origin=list(cam.origin), target=list(cam.target), up=list(cam.up))

    def _sensor(self, to_world, fov, width, height) -> dict:
        return {"type": "perspective", "fov": float(fov), "fov_axis": "x", "to_world": to_world,
                "film": {"type": "hdrfilm", "width": int(width), "height": int(height), "rfilter": {"type": "box"},
                         "pixel_format": "rgb"},
                "sampler": {"type": "independent", "sample_count": int(self.spp)}}

    def _laser(self) -> dict:
        mi = mitsuba()
        H, W, _ = self.image_shape
        tex = np.zeros((H, W, 3), np.float32)
        tex[H // 2, W // 2] = 1.0
        return {"type": "projector", "fov": float(self.spec.camera.fov), "fov_axis": "x",
                "to_world": self._transform(self.spec.camera),
                "irradiance": {"type": "bitmap", "data": mi.TensorXf(tex), "filter_type": "nearest", "raw": True,
                               "wrap_mode": "clamp"}}

    def _dot_transform(self, light: int):
        """Dot ``light``: a square of side ``s`` at its cell's centre, facing down."""
        mi = mitsuba()
        s = self.plane.cell
        p = self.plane.position(light)
        if self.plane.axes is not None:
            return mi.ScalarTransform4f(self.plane.to_world(s / 2, s / 2, at=p))
        return mi.ScalarTransform4f().translate(p.tolist()).rotate([1, 0, 0], 90).scale([s / 2, s / 2, 1.0])

    def _sun_transform(self, light: int):
        """Directional light ``light``: its local +z is the travel direction, minus ``directions[light]``."""
        mi = mitsuba()
        d = -self.directions[int(light)]
        up = [0.0, 0.0, 1.0] if abs(d[1]) > 0.99 else [0.0, 1.0, 0.0]
        return mi.ScalarTransform4f().look_at(origin=[0.0, 0.0, 0.0], target=d.tolist(), up=up)

    def column_scene_dict(self, *, all_lights: bool = False, pattern: bool = False) -> dict:
        """The column scene: shapes, camera, and one dot (or the whole plane lit, for previews; or the
        whole plane under a radiance texture, for light patterns: the dot becomes ``plane``)."""
        mi = mitsuba()
        W, H = self.size
        d = {"type": "scene", "integrator": dict(self.spec.column_integrator)}
        d.update(self.spec.content(mi))
        d["sensor"] = self._sensor(self._transform(self.spec.camera), self.spec.camera.fov, W, H)
        if self.directions is not None:
            require(not all_lights, "a list of directions has no all-lights preview")
            require(not pattern, "light patterns need the light plane's grid, not a list of directions")
            d["sun"] = {"type": "directional", "to_world": self._sun_transform(0), "irradiance": {"type": "rgb", "value": [1.0] * 3}}
            return d
        if all_lights or pattern:  # the sum of all columns: the whole plane at the dots' radiance
            wx, wz = self.plane.size
            tf = mi.ScalarTransform4f().translate([0.0, self.plane.height, 0.0]).rotate([1, 0, 0], 90).scale([wx / 2, wz / 2, 1.0])
            if self.plane.axes is not None:
                tf = mi.ScalarTransform4f(self.plane.to_world(wx / 2, wz / 2))
        else:
            tf = self._dot_transform(0)
        radiance = {"type": "rgb", "value": [self.plane.radiance] * 3}
        if pattern:  # a texel per cell, set per pattern (a Bitmap here: TensorXf data makes load_dict print)
            radiance = {"type": "bitmap", "bitmap": mi.Bitmap(self.plane.texels(np.zeros(self.plane.light_shape))),
                        "filter_type": "nearest", "raw": True, "wrap_mode": "clamp"}
        key = "plane" if pattern else "dot"
        d[key] = {"type": "rectangle", "to_world": tf, "bsdf": {"type": "diffuse", "reflectance": _black()},
                  "emitter": {"type": "area", "radiance": radiance}}
        if self.spec.symmetric:  # the spot lies inside the medium: transparent, and the medium on both sides
            ref = {"type": "ref", "id": MARBLE_MEDIUM}
            d[key].update(bsdf={"type": "null"}, interior=ref, exterior=ref)
        return d

    def dual_scene_dict(self) -> dict:
        """The dual scene: shapes, the laser at the camera, the diffuser and the dual camera."""
        mi = mitsuba()
        require(self.spec.row_integrator is not None, f"scene {self.scene!r} is symmetric: its rows are its columns")
        d = {"type": "scene", "integrator": dict(self.spec.row_integrator)}
        d.update(self.spec.content(mi))
        wx, wz = self.plane.size
        d["diffuser"] = {"type": "rectangle",
                         "to_world": mi.ScalarTransform4f().translate([0.0, HEIGHT, 0.0]).rotate([1, 0, 0], -90).scale([wx / 2, wz / 2, 1.0]),
                         "bsdf": {"type": register_difftrans(), "transmittance": 1.0}}
        fov = math.degrees(2.0 * math.atan((wx / 2) / DUAL_CAMERA_DISTANCE))
        dual_tf = mi.ScalarTransform4f().look_at(origin=[0.0, HEIGHT + DUAL_CAMERA_DISTANCE, 0.0], target=[0.0, HEIGHT, 0.0],
                                                 up=[0.0, 0.0, -1.0])
        if self.plane.axes is not None:  # a scene file's plane: the diffuser on it, the dual camera behind it
            F, c = self.plane.frame, self.plane.origin
            dist = float(self.plane.dual_distance or DUAL_CAMERA_DISTANCE)
            d["diffuser"]["to_world"] = mi.ScalarTransform4f(self.plane.to_world(wx / 2, wz / 2, flip=True))
            fov = math.degrees(2.0 * math.atan((wx / 2) / dist))
            dual_tf = mi.ScalarTransform4f().look_at(origin=(c - dist * F[:, 2]).tolist(), target=c.tolist(), up=(-F[:, 1]).tolist())
        d["sensor"] = self._sensor(dual_tf, fov, self.plane.lx, self.plane.ly)
        d["laser"] = self._laser()
        return d

    # ---------------------------------------------------------------- rendering
    def _seed(self, index: int) -> int:
        return int(self.seed + 1 + index) % 2**31 if self.independent_noise else int(self.seed)

    def _column_scene(self):
        if self._col is None:
            mi = mitsuba()
            scene = mi.load_dict(self.column_scene_dict())
            self._col = (scene, mi.traverse(scene))
            if self.spec.glass_view_integrator is not None:
                self._glass = (mi.load_dict(dict(self.spec.glass_view_integrator)), self.glass_coverage(scene))
        return self._col

    def glass_coverage(self, scene=None) -> np.ndarray:
        """Fraction of each pixel whose first hit is a delta (glass or mirror) surface, ``(H, W, 1)``.

        Measured with ``GLASS_COVERAGE_RAYS²`` stratified rays per pixel.
        """
        scene = scene if scene is not None else self._column_scene()[0]
        H, W, _ = self.image_shape
        k = GLASS_COVERAGE_RAYS
        sub = (np.arange(k) + 0.5) / k
        u = (np.arange(W)[:, None] + sub[None, :]).ravel() / W  # (W·k,)
        v = (np.arange(H)[:, None] + sub[None, :]).ravel() / H  # (H·k,)
        _, valid, delta = _first_hits(scene, u, v)
        return (valid & delta).reshape(H, k, W, k).mean(axis=(1, 3))[..., None].astype(np.float32)

    def _dual_scene(self):
        if self._dual is None:
            mi = mitsuba()
            scene = mi.load_dict(self.dual_scene_dict())
            self._dual = (scene, mi.traverse(scene))
        return self._dual

    def _set_laser_texture(self, params, weights) -> None:
        """The laser's ``H x W`` texture: ``weights`` (one pixel for a row, a pattern), the same in R, G, B."""
        mi = mitsuba()
        params["laser.irradiance.data"] = mi.TensorXf(np.repeat(np.asarray(weights, np.float32)[..., None], 3, axis=-1))
        params.update()

    def _pattern_scene(self):
        if self._pat is None:
            mi = mitsuba()
            scene = mi.load_dict(self.column_scene_dict(pattern=True))
            self._pat = (scene, mi.traverse(scene))
        return self._pat

    def column(self, light: int) -> np.ndarray:
        """The image under light ``light`` alone at unit power, ``(H, W, 3)`` float32."""
        img = self._render_image(self._light_scene(light), self._seed(int(light)))
        return img + self.ambient_image() if self.spec.ambient is not None else img

    def column_and_noise(self, light: int) -> tuple[np.ndarray, np.ndarray]:
        """The image under light ``light`` from two passes, and each pixel's noise variance in it.

        The ``spp`` paths per pixel are traced as two passes of ``a = spp // 2`` and ``b = spp - a``
        paths with independent seeds (``seed + 1 + light`` and that plus :data:`SECOND_PASS_SEED`):
        the image is their path-weighted mean, distributed as one pass of ``spp`` paths, and the
        passes' difference measures its Monte Carlo noise where it is, fireflies included:
        ``E (x_a - x_b)² = σ²/a + σ²/b`` for a per-path variance ``σ²``, and the image's variance
        is ``σ²/spp``, so ``var = (x_a - x_b)² · a b / spp²``.

        Returns
        -------
        image, variance : ndarray of shape (H, W, 3), float32
            The image as :meth:`column` renders it (its own noise) and the per-entry estimate of
            its noise variance. Needs ``independent_noise`` (with one seed for every image the
            noise is alike from light to light, not the image's own) and ``spp >= 2``.
        """
        require(self.independent_noise and self.spp >= 2,
                f"a column's noise is measured with independent_noise and spp >= 2, got independent_noise="
                f"{self.independent_noise}, spp={self.spp}")
        scene = self._light_scene(light)
        a = self.spp // 2
        b = self.spp - a
        seed = self._seed(int(light))
        first = self._render_image(scene, seed, spp=a).astype(np.float64)
        second = self._render_image(scene, (seed + SECOND_PASS_SEED) % 2**31, spp=b).astype(np.float64)
        img = ((a * first + b * second) / self.spp).astype(np.float32)
        variance = ((first - second) ** 2 * (a * b / self.spp**2)).astype(np.float32)
        return (img + self.ambient_image() if self.spec.ambient is not None else img), variance

    def _light_scene(self, light: int):
        """The column scene with its dot (or sun) moved to light ``light``."""
        scene, params = self._column_scene()
        if self.directions is not None:
            params["sun.to_world"] = _opaque_transform(self._sun_transform(light))
        else:
            params["dot.to_world"] = _opaque_transform(self._dot_transform(light))
        params.update()
        return scene

    def ambient_image(self) -> np.ndarray:
        """A scene file's own emitters kept (``keep_emitters``): their image, ``(H, W, 3)``, rendered once
        with the column estimator (seed ``seed``) and added to every column; zeros otherwise."""
        if self.spec.ambient is None:
            return np.zeros(self.image_shape, np.float32)
        if self._ambient is None:
            mi = mitsuba()
            W, H = self.size
            d = {"type": "scene", "integrator": dict(self.spec.column_integrator)}
            d.update(self.spec.ambient(mi))
            d["sensor"] = self._sensor(self._transform(self.spec.camera), self.spec.camera.fov, W, H)
            self._ambient = self._render_image(mi.load_dict(d), int(self.seed))
        return self._ambient

    def _render_image(self, scene, seed: int, spp: int | None = None) -> np.ndarray:
        """One camera image of a column scene, ``(H, W, 3)``, mixing estimators where the scene says
        (``spp`` paths per pixel, default :attr:`spp`)."""
        mi = mitsuba()
        spp = int(self.spp if spp is None else spp)
        self._column_scene()  # the glass mix, if any, is set up with the column scene
        announce()
        img = _finite_nonneg(np.asarray(mi.render(scene, spp=spp, seed=seed), dtype=np.float32)[..., :3])
        if self._glass is not None:  # pixels that see glass: the path tracer (SceneSpec.glass_view_integrator)
            integrator, m = self._glass
            through = np.asarray(mi.render(scene, integrator=integrator, spp=spp, seed=seed), dtype=np.float32)
            img = (1 - m) * img + m * _finite_nonneg(through[..., :3])
        return img

    def pattern(self, weights) -> np.ndarray:
        """The image under light pattern ``weights`` (dot ``j`` at power ``weights[j]``), ``(H, W, 3)`` float32.

        One render of the pattern scene (module notes, "Patterns"): ``T x`` for ``x = weights.ravel()``.

        Parameters
        ----------
        weights : array of shape light_shape
            Non-negative (checked by the rig, :func:`relume.capture.rigs.base.check_patterns`).
        """
        require(self.directions is None, "light patterns need the light plane's grid, not a list of directions")
        w = np.asarray(weights, dtype=np.float32).reshape(self.light_shape)
        most = float(np.finfo(np.float32).max) / float(self.plane.radiance)  # the texels are float32
        require(float(w.max(initial=0.0)) <= most, f"a light pattern's powers must be at most {most:.3g} (their "
                f"radiance, {float(self.plane.radiance):.3g} per unit power, must fit in float32), got {float(w.max()):.3g}")
        texels = self.plane.texels(w)
        if not texels.any():  # no light (or below float32's range): nothing to render
            return np.zeros(self.image_shape, np.float32)
        mi = mitsuba()
        scene, params = self._pattern_scene()
        params["plane.emitter.radiance.data"] = mi.TensorXf(texels)
        params.update()
        seed = pattern_seed(self.seed, w) if self.independent_noise else int(self.seed)
        img = self._render_image(scene, seed)
        # the kept emitters' constant term is in every column: once per unit of the pattern's total power
        return img + np.float32(w.sum(dtype=np.float64)) * self.ambient_image() if self.spec.ambient is not None else img

    def pixel_pattern(self, weights) -> np.ndarray:
        """The light plane's response to pixel pattern ``weights``: ``yᵀ T``, ``(3,) + light_shape`` float32.

        One render of the dual scene with the laser showing ``weights`` (module notes, "Patterns").

        Parameters
        ----------
        weights : array of shape (H, W)
            Non-negative (checked by the rig).
        """
        H, W, _ = self.image_shape
        y = np.asarray(weights, dtype=np.float32).reshape(H, W)
        if self.spec.symmetric:  # yᵀ T = (T y)ᵀ: the light pattern on the spots
            return np.ascontiguousarray(np.moveaxis(self.pattern(y), -1, 0))
        require(self.directions is None, "pixel patterns by reciprocity need the light plane's grid, not a list of directions")
        if not y.any():
            return np.zeros((3,) + tuple(self.light_shape), np.float32)
        seed = pattern_seed(self.seed, y) if self.independent_noise else int(self.seed)
        out = self._dual_render(y, self._dual_spp(), seed)
        if self.spec.ambient is not None:  # each pixel's ambient value, weighted, for every light
            out += (y[..., None].astype(np.float64) * self.ambient_image()).sum(axis=(0, 1)).astype(np.float32)[:, None, None]
        return out

    def _dual_spp(self) -> int:
        return int(self.row_spp) if self.row_spp is not None else dual_spp(self.spp, self.image_shape, self.light_shape)

    def _dual_render(self, laser, spp: int, seed: int) -> np.ndarray:
        """The diffuser under the laser's texture ``laser`` ``(H, W)``, at the row scale: ``(3,) + light_shape``."""
        mi = mitsuba()
        scene, params = self._dual_scene()
        self._set_laser_texture(params, laser)
        announce()
        img = mi.render(scene, spp=spp, seed=seed)
        vals = np.asarray(img, dtype=np.float32)[..., :3] * np.float32(self.scale)
        return np.ascontiguousarray(np.moveaxis(_finite_nonneg(vals), -1, 0))

    def row(self, pixel: int) -> np.ndarray:
        """Pixel ``pixel``'s response to every light, ``(3,) + light_shape`` float32."""
        if self.spec.symmetric:  # T[p, :] = T[:, p] by reciprocity
            return np.ascontiguousarray(np.moveaxis(self.column(pixel), -1, 0))
        require(self.directions is None, "rows by reciprocity need the light plane's grid, not a list of directions")
        H, W, _ = self.image_shape
        laser = np.zeros((H, W), np.float32)
        laser[divmod(int(pixel), W)] = 1.0
        spp = self._dual_spp()
        if self.row_spp is None and spp < FEW_ROW_PATHS:
            lights = "x".join(str(int(v)) for v in reversed(self.light_shape))  # W x H, as the rig spec writes it
            warnings.warn(f"rows get {spp} light path(s) per entry at {lights} lights (as many paths as a column); "
                          f"their noise enters every reconstructed column, so kernel Nyström pays only with cleaner rows: "
                          f"row_spp=64 in the rig spec gives 64 (each row costs more); relume's default stops buying "
                          f"rows that do not pay", stacklevel=2)
        row = self._dual_render(laser, spp, self._seed(int(pixel)))
        if self.spec.ambient is not None:  # the kept emitters' constant term: pixel p's ambient value for every light
            y, x = divmod(int(pixel), self.image_shape[1])
            row += self.ambient_image()[y, x][:, None, None]
        return row

    def surface_points(self) -> np.ndarray:
        """The points the pixel centres see (marble's laser spots), ``(H, W, 3)``; NaN where none."""
        H, W, _ = self.image_shape
        points, valid, _ = _first_hits(self._column_scene()[0], (np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
        points[~valid] = np.nan
        return points.reshape(H, W, 3)

    def preview(self) -> tuple[np.ndarray, np.ndarray]:
        """Images under all lights at once and under the centre light, each ``(H, W, 3)``."""
        mi = mitsuba()
        scene = mi.load_dict(self.column_scene_dict(all_lights=True))
        everything = self._render_image(scene, int(self.seed))
        ly, lx = self.plane.ly // 2, self.plane.lx // 2
        return everything, self.column(ly * self.plane.lx + lx)


def _first_hits(scene, u, v):
    """First surface hit of the camera ray through film points ``(u[i], v[j])`` (a grid, row-major).

    Returns
    -------
    points : ndarray of shape (len(v)·len(u), 3)
    valid, delta : ndarray of bool, same length
        Whether the ray hit something, and whether that surface's BSDF is a delta (glass, mirror).
    """
    mi = mitsuba()
    U, V = (a.ravel() for a in np.meshgrid(u, v))
    sensor = scene.sensors()[0]
    if mi.variant().startswith("scalar"):  # one ray at a time
        points, valid, delta = np.zeros((U.size, 3)), np.zeros(U.size, bool), np.zeros(U.size, bool)
        for i in range(U.size):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(U[i], V[i]), mi.Point2f(0.5, 0.5))
            si = scene.ray_intersect(ray)
            if si.is_valid():
                points[i], valid[i] = np.array(si.p), True
                delta[i] = mi.has_flag(si.bsdf().flags(), mi.BSDFFlags.Delta)
        return points, valid, delta
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(U, V), mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    points = np.array(si.p).reshape(3, -1).T
    valid = np.array(si.is_valid()).astype(bool)
    delta = np.array(mi.has_flag(si.bsdf().flags(), mi.BSDFFlags.Delta)).astype(bool)
    return points, valid, delta


def _black():
    return {"type": "rgb", "value": [0.0, 0.0, 0.0]}


def _opaque_transform(transform):
    """A scalar transform as an opaque Dr.Jit one, for a scene parameter that changes per render.

    A scalar value assigned to a scene parameter is baked into the compiled kernel as a literal,
    so every dot position would compile a kernel of its own (about 0.3 s for a small column, over a
    second for marble, against 0.02 s to render it); an opaque value is data the same kernel reads.
    """
    import drjit as dr

    mi = mitsuba()
    out = mi.Transform4f(mi.Matrix4f(np.asarray(transform.matrix, dtype=np.float32)))
    dr.make_opaque(out)
    return out


def _finite_nonneg(a: np.ndarray) -> np.ndarray:
    """Renderer output as float32; NaN/Inf (a rare numerical failure in a path) count as no light."""
    a = np.nan_to_num(np.asarray(a, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    return np.maximum(a, 0.0, out=a)
