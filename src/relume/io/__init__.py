"""Files: light transport datasets, model stores, images, atomic writes, load-time checks, JSON values.

Owns: datasets on disk (``.npz`` or Zarr, validated on load: ``datasets``), model stores
(versioned Zarr: ``models``), EXR / PNG / MP4 in and out and tone mapping (``images``), writing
through a temporary file and a rename (``atomic``), the checks every loader shares (claimed sizes
against memory, Zarr chunks, ``.npz`` members, JSON: ``checks``), values as JSON can hold them
(``jsonable``).

May import: :mod:`relume.core` (the Model a store holds), the base modules, and zarr, OpenEXR,
imageio, Pillow (lazily, through ``relume._optional``). Not scenes, capture, lighting, evaluation
or the CLI.
"""
