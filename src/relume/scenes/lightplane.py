"""The light plane: the paper's diffuser (section 4) with a grid of projector dots.

Geometry (scene units, y up; every grid scene shares it):

- The plane is horizontal at height ``y = HEIGHT`` (2.0), centred over the scene at ``x = z = 0``,
  above every object; nothing in the scenes reaches above it.
- An ``Lx x Ly`` grid of **square cells** of side ``s = EXTENT / max(Lx, Ly)`` (``EXTENT`` = 2.0)
  tiles a ``Lx·s x Ly·s`` rectangle (the whole 2 x 2 square for a square grid). Light ``(ly, lx)``
  is the cell centred at ``x = (lx + 0.5)·s - Lx·s/2``, ``z = (ly + 0.5)·s - Ly·s/2``.
- Each light is a **dot the size of its cell** (like the paper's 5x5 projector-pixel blocks, the
  dots tile the diffuser): a one-sided, downward-facing Lambertian area emitter of side ``s``
  (0.0625 at 32x32 lights, 0.0078 at 256x256) with **unit power**: radiance
  ``1 / (π s²)`` in each RGB channel, so ``Φ = π · L · s² = 1``. The dot's top side and the rest of
  the plane do not exist for the scene (light going up leaves it).

Because the dots tile the plane, the light plane seen from above is also an exact measuring grid
for rows by reciprocity (:mod:`relume.scenes.renderer`): the dual camera's pixel ``(ly, lx)`` is
cell ``(ly, lx)``; and a **light pattern** (every dot on at its own power ``x[ly, lx]``) is the
whole plane as one emitter whose radiance is a texture of ``Ly x Lx`` texels, texel ``(ly, lx)``
covering exactly cell ``(ly, lx)`` at radiance ``x[ly, lx] / (π s²)`` (:meth:`LightPlane.texels`):
the sum of the dots' emissions weighted by ``x``, so its image is ``T x``.

A plane anywhere (scene files, :mod:`relume.scenes.files`) has a frame: its ``center``, and
``axes = (e_x, e_y, n)``, a right-handed orthonormal triple: ``lx`` grows along ``e_x``, ``ly``
along ``e_y``, and the dots shine along ``n`` (the built-in frame: ``e_x = +x``, ``e_y = +z``,
``n = -y``, centre ``(0, HEIGHT, 0)``). Its ``extent`` ``(w, h)`` is covered by square cells of side
``s = max(w / Lx, h / Ly)`` (so the grid ``Lx·s x Ly·s`` covers the rectangle asked for), and its
``dual_distance`` is how far behind the plane (against ``n``) the dual camera may stand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import require

#: Height of the diffuser above the floor (y = 0), scene units.
HEIGHT = 2.0
#: Side of the square that holds the grid (its longer side), scene units.
EXTENT = 2.0
#: The largest grid accepted along each axis (the issue asks at least 256x256).
MAX_LIGHTS_PER_AXIS = 4096


@dataclass(frozen=True)
class LightPlane:
    """An ``Lx x Ly`` grid of unit-power diffuse dots on the diffuser.

    Attributes
    ----------
    lx, ly : int
        Lights across (x) and in depth (z).
    height : float
        The plane's height ``y`` (``HEIGHT``).
    side : float, optional
        Cell side ``s``; default ``EXTENT / max(Lx, Ly)``. (Marble's laser spots use the pixels'
        footprints on the slab instead.)
    """

    lx: int
    ly: int
    height: float = HEIGHT
    side: float | None = None
    center: tuple | None = None
    axes: tuple | None = None
    extent: tuple | None = None
    dual_distance: float | None = None

    def __post_init__(self):
        for name, v in (("Lx", self.lx), ("Ly", self.ly)):
            require(isinstance(v, (int, np.integer)) and 1 <= v <= MAX_LIGHTS_PER_AXIS,
                    f"lights {name} must be an integer in [1, {MAX_LIGHTS_PER_AXIS}], got {v!r}")

    @property
    def light_shape(self) -> tuple[int, int]:
        """``(Ly, Lx)``."""
        return (int(self.ly), int(self.lx))

    @property
    def n_lights(self) -> int:
        return int(self.lx * self.ly)

    @property
    def cell(self) -> float:
        """``s``: side of a cell and of its dot."""
        if self.side is not None:
            return float(self.side)
        if self.extent is not None:
            return max(float(self.extent[0]) / self.lx, float(self.extent[1]) / self.ly)
        return EXTENT / max(self.lx, self.ly)

    @property
    def size(self) -> tuple[float, float]:
        """``(Lx·s, Ly·s)``: the plane's extent in x and z."""
        return (self.lx * self.cell, self.ly * self.cell)

    @property
    def radiance(self) -> float:
        """Radiance of a unit-power Lambertian dot: ``1 / (π s²)``."""
        return 1.0 / (np.pi * self.cell**2)

    @property
    def origin(self) -> np.ndarray:
        """The plane's centre, ``(3,)``."""
        return np.array(self.center if self.center is not None else (0.0, self.height, 0.0), dtype=np.float64)

    @property
    def frame(self) -> np.ndarray:
        """``(3, 3)``: columns ``e_x, e_y, n`` (module notes)."""
        if self.axes is None:
            return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
        return np.asarray(self.axes, dtype=np.float64).T

    def positions(self) -> np.ndarray:
        """Centres of the dots.

        Returns
        -------
        ndarray of shape (Ly, Lx, 3), float64
        """
        s = self.cell
        wx, wz = self.size
        x = (np.arange(self.lx) + 0.5) * s - wx / 2
        z = (np.arange(self.ly) + 0.5) * s - wz / 2
        X, Z = np.meshgrid(x, z)
        if self.axes is None:
            return np.stack([X, np.full_like(X, self.height), Z], axis=-1)
        F = self.frame
        return self.origin + X[..., None] * F[:, 0] + Z[..., None] * F[:, 1]

    def to_world(self, half_x: float, half_y: float, at=None, flip: bool = False) -> np.ndarray:
        """``(4, 4)``: a Mitsuba ``rectangle``'s transform onto the plane: its local ``x, y`` along
        ``e_x, e_y`` scaled by ``half_x, half_y``, its normal ``+z`` along ``n`` (``flip``: ``e_x, -e_y, -n``),
        centred at ``at`` (default the plane's centre)."""
        F = self.frame.copy()
        if flip:
            F[:, 1:] *= -1
        M = np.eye(4)
        M[:3, :3] = F * np.array([half_x, half_y, 1.0])
        M[:3, 3] = self.origin if at is None else np.asarray(at, dtype=np.float64)
        return M

    def position(self, light: int) -> np.ndarray:
        """Centre of flat light ``light = ly·Lx + lx``, ``(3,)``."""
        ly, lx = divmod(int(light), self.lx)
        return self.positions()[ly, lx]

    def texels(self, weights) -> np.ndarray:
        """The whole plane's radiance texture under a light pattern: each cell's dot at its weight's power.

        Parameters
        ----------
        weights : array of shape (Ly, Lx)
            Power of each dot (non-negative; checked by the caller).

        Returns
        -------
        ndarray of shape (Ly, Lx, 3), float32
            Texel ``(ly, lx)`` (row ``ly`` along the plane's ``e_y``, i.e. the emitter rectangle's
            ``v``; column ``lx`` along ``e_x``, its ``u``) is ``weights[ly, lx] / (π s²)`` in each RGB
            channel: cell ``(ly, lx)`` emits ``weights[ly, lx]`` watts, as dot ``(ly, lx)`` at that power.
        """
        w = np.asarray(weights, dtype=np.float64).reshape(self.light_shape)
        return np.repeat((w * self.radiance)[..., None], 3, axis=-1).astype(np.float32)
