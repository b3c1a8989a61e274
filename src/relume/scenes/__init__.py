"""The virtual rig's scenes on Mitsuba 3 (issues 3 and 4).

- :data:`SCENES`, :func:`get_scene`: the built-in procedural scenes (``caustic``, ``shadow``,
  ``interreflection``, ``general``, ``marble``) and the estimators that render them;
- :class:`LightPlane`: the diffuser's grid of unit-power dots (extent and dot size documented there);
- :class:`SceneRenderer`: columns (one dot moved with ``mi.traverse``) and rows by reciprocity;
- :func:`render_ground_truth`: every column into a ``.npz`` or Zarr dataset, resumable, optionally
  on a dask.distributed cluster;
- :mod:`~relume.scenes.files`: a user's Mitsuba 3 scene file (or ``mi.load_dict`` dictionary) as a
  scene (its camera, its shapes, the light plane placed by ``plane=auto`` or given), and
  :mod:`~relume.scenes.spec`, what a scene is (:class:`Camera`, :class:`SceneSpec`).

Mitsuba is imported lazily (the ``render`` extra); importing this package does not load it.
Here "render" always means running the renderer.

May import: :mod:`relume.core`, :mod:`relume.io` (datasets, image previews), the base modules, and
Mitsuba, Dr.Jit, dask.distributed and rich (lazily). Not capture, lighting, evaluation or the CLI:
the virtual rig that samples these scenes lives in :mod:`relume.capture.rigs.mitsuba`.
"""

from .library import SCENES, Camera, SceneSpec, get_scene
from .lightplane import EXTENT, HEIGHT, LightPlane
from .renderer import SceneRenderer, dual_spp, pixel_area, row_scale

__all__ = ["SCENES", "Camera", "SceneSpec", "get_scene", "EXTENT", "HEIGHT", "LightPlane",
           "SceneRenderer", "dual_spp", "pixel_area", "row_scale"]
