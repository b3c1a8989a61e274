"""``relume export-web``: the viewer as a static folder any static file server can host.

Layout of the folder (published through :func:`relume.io.atomic.publish`, marked ``viewer``)::

    index.html, viewer.js, shaders.js, lights.js, viewer.css, favicon.svg   the page (static/)
    model/manifest.json                                                       shapes, γ, scale, files
    model/*.bin                                                               the factors (relume.viewer.pack)
"""

from __future__ import annotations

import json
import shutil
from importlib import resources
from pathlib import Path

from ..io.jsonable import jsonable

#: The page's files, copied from the package's ``static/`` folder.
STATIC_FILES = ("index.html", "viewer.js", "shaders.js", "lights.js", "viewer.css", "favicon.svg")

#: Bytes written per call when copying a factor file (a 1 GB model never sits twice in memory).
WRITE_CHUNK = 8 << 20


def static_dir() -> Path:
    """The folder of the page's files inside the installed package."""
    return Path(str(resources.files("relume.viewer") / "static"))


def load_packed(model_path, *, truth=None):
    """Load and validate a model store (and a truth dataset) and pack it (:func:`relume.viewer.pack.pack_model`).

    A model of light directions (``relume fit``'s) is packed with its columns at a grid of
    directions over the hemisphere (:func:`relume.viewer.hemisphere.add_hemisphere`), for the
    page's hemisphere widget; with a truth, which holds the captured lights' images only, its
    widget stays the list of captured lights.

    Raises
    ------
    InputError
        A missing or damaged store, a truth of another shape.
    """
    from ..io.models import load_model
    from .pack import add_truth, pack_model

    model = load_model(model_path)
    dataset = None
    if truth is not None:
        from ..io.datasets import load_dataset

        dataset = load_dataset(truth)
    positions = dataset.light_positions if dataset is not None else None
    hemisphere = None
    if dataset is None and not model.symmetric and len(model.light_shape) == 1:
        from ..io.models import read_light_directions
        from ..lighting.direction_lights import stored_coefficients_at
        from .hemisphere import add_hemisphere

        directions = read_light_directions(model_path)
        if directions is not None:  # a model of light directions: the widget is the hemisphere
            model, hemisphere = add_hemisphere(model, directions, coefficients_at=stored_coefficients_at(model_path))
    packed = pack_model(model, light_positions=positions)
    if hemisphere is not None:
        packed.manifest.update(hemisphere)
    if dataset is not None:
        add_truth(packed, dataset, model)
    packed.manifest["title"] = Path(str(model_path)).name
    return packed


def write_viewer_folder(folder: Path, packed) -> None:
    """Write the page and the packed model into an (empty, temporary) folder."""
    folder.mkdir()
    src = static_dir()
    for name in STATIC_FILES:
        shutil.copyfile(src / name, folder / name)
    (folder / "model").mkdir()
    for name in packed.arrays:
        data = memoryview(packed.file_bytes(name))
        with open(folder / "model" / name, "wb") as f:
            for a in range(0, len(data), WRITE_CHUNK):
                f.write(data[a : a + WRITE_CHUNK])
    (folder / "model" / "manifest.json").write_text(json.dumps(jsonable(packed.manifest)))


def export_web(model_path, out_dir, *, truth=None, force: bool = False) -> Path:
    """Write the viewer of a model as a static folder (``index.html``, scripts, the factors).

    Parameters
    ----------
    model_path : str or PathLike
        A model store (``MODEL.zarr``).
    out_dir : str or PathLike
        The folder to write: absent, empty, or a viewer folder relume wrote (unless ``force``).
    truth : str or PathLike, keyword-only, optional
        A ground-truth dataset of the same scene (relit / truth / difference toggle, eq 15 error).
    force : bool, keyword-only
        Replace a folder relume did not write (never ``.``, ``/``, home or an input).

    Returns
    -------
    Path
        ``out_dir/index.html``.

    Raises
    ------
    InputError
        A missing or damaged model, a truth of another shape, an output that may not be replaced.
        Nothing is left half-written.
    """
    from ..io.atomic import check_output, publish
    from ..io.claims import release

    out = Path(out_dir)
    inputs = [("model", model_path)] + ([("--truth", truth)] if truth is not None else [])
    check_output(out, "viewer", inputs=inputs, force=force, what="--out")
    try:
        packed = load_packed(model_path, truth=truth)
        with publish(out, "viewer", force=force, suffix="", what="--out") as tmp:
            write_viewer_folder(Path(tmp), packed)
    finally:
        release(out)
    return out / "index.html"
