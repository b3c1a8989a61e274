"""The interactive viewer: a model relit on the GPU in the browser (``relume view``, ``relume export-web``).

Owns: packing a model's factors into the binary files the page loads as WebGL2 textures
(``pack``), the static viewer folder (``export``), the local server (``server``), the page
itself (``static/``: HTML, JavaScript, GLSL shaders; no file is fetched from the internet), and
PTM and HSH fits in relight/OpenLIME's web format (``rti_web``, ``export-web --format``), and a
model of light directions' columns over a grid of the hemisphere for the page's hemisphere
widget (``hemisphere``).

May import: :mod:`relume.core`, :mod:`relume.io`, :mod:`relume.lighting`, the base modules and the
standard library (``http.server``). Not scenes, capture, evaluation or the CLI.
"""

from .export import export_web
from .pack import PackedModel, pack_model, relight_packed

__all__ = ["PackedModel", "export_web", "pack_model", "relight_packed"]
