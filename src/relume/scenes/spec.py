"""What a scene of the virtual rig is: its camera and its :class:`SceneSpec` (built-in scenes in
:mod:`relume.scenes.library`, scene files in :mod:`relume.scenes.files`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: ``look_at(origin, target, up)``, horizontal field of view in degrees.

    A scene file's camera (:mod:`relume.scenes.files`) gives its sensor's ``to_world`` matrix
    (4x4, rows) instead, which then wins over ``look_at``, and its film size ``(W, H)``, the image
    size when none is asked for.
    """

    origin: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 38.0
    to_world: tuple | None = None
    film: tuple[int, int] | None = None


@dataclass(frozen=True)
class SceneSpec:
    """A scene of the virtual rig.

    Attributes
    ----------
    name, summary : str
    content : callable mi -> dict
        The scene's shapes (a ``mi.load_dict`` fragment), without camera, integrator or lights.
    camera : Camera
    column_integrator, row_integrator : dict
        Mitsuba integrators for a column (camera, one dot) and a row (dual camera over the
        diffuser, the pixel's laser). ``row_integrator`` is None for symmetric scenes.
    column_estimator, row_estimator : str
        What each estimator captures and leaves out.
    symmetric : bool
        Lights are laser spots on the surface points the pixels see (``light_shape == (H, W)``).
    glass_view_integrator : dict, optional
        A second column estimator for the pixels that see a delta (glass) surface first: the
        column is ``(1 - m)·column_integrator + m·glass_view_integrator`` with ``m`` the pixel's
        glass coverage (``caustic``: the light tracer cannot reach the camera through glass).
    spot_depth : float, optional
        Symmetric scenes: how far below the top face the laser spot's patch sits.
    place_plane : callable (W, H) -> dict, optional
        Scene files: the light plane's frame for an image of that size (``LightPlane`` keywords:
        ``center``, ``axes``, ``extent``, ``dual_distance``); None: the built-in plane.
    ambient : callable mi -> dict, optional
        Scene files kept with their own emitters: the shapes *and* the emitters, whose image is
        added to every column (and its pixel to every row) as a constant ambient term.
    version : str, optional
        Scene files: a hash of the file and what it references, for :func:`scene_version`.
    """

    name: str
    summary: str
    content: Callable
    camera: Camera
    column_integrator: dict
    row_integrator: dict | None
    column_estimator: str
    row_estimator: str
    symmetric: bool = False
    tags: tuple[str, ...] = field(default_factory=tuple)
    glass_view_integrator: dict | None = None
    spot_depth: float | None = None
    place_plane: Callable | None = None
    ambient: Callable | None = None
    version: str | None = None
