"""A model from a complete capture on disk: every light's image in a dataset (``relume fit``).

What ``relume fit DATA -o MODEL.zarr`` runs: load the dataset (an imported dome, handheld RTI or
photometric-stereo capture, or any dataset), fit it by :func:`relume.core.complete_fit.fit_complete`
(the default: the method of least held-out error), and store the model with its lights'
directions, so that ``relume render --direction`` relights it between the captured lights.
"""

from __future__ import annotations

import json
from typing import Callable

import numpy as np

from ..errors import require


def _quiet(_: str) -> None:
    pass


def dataset_directions(ds) -> np.ndarray | None:
    """A dataset's light directions ``(n, 3)`` when its lights are directions, else None.

    A dataset's lights are directions when its description says ``"lights": "directions"``
    (``relume import``), its lights are a list and it has ``light_positions``.
    """
    try:
        desc = json.loads(ds.description) if ds.description else {}
    except ValueError:
        desc = {}
    if not (isinstance(desc, dict) and desc.get("lights") == "directions"):
        return None
    require(len(ds.light_shape) == 1 and ds.light_positions is not None,
            f"dataset {ds.path!r} says its lights are directions, so it must have light_positions of shape (L, 3) "
            f"and light_shape (L,), got light_shape {list(ds.light_shape)}")
    from ..core.directions import check_unit_directions

    return check_unit_directions(ds.light_positions, f"dataset {ds.path!r}: light_positions (directions)")


def fit_dataset(dataset, out, *, method: str = "default", seed: int = 0, force: bool = False,
                progress: Callable[[str], None] = _quiet) -> dict:
    """Fit a relightable model from every image of a dataset and write it at ``out``.

    Parameters
    ----------
    dataset : str or PathLike
        A dataset (``.npz`` or ``.zarr``): every light's image.
    out : str or PathLike
        The model store to write (through :func:`relume.io.atomic.publish`).
    method : str, keyword-only
        ``"default"`` (least held-out error) or a method of
        :data:`relume.core.complete_fit.COMPLETE_METHODS`.
    seed : int, keyword-only
        Seeds the held-out folds.
    progress : callable, keyword-only

    Returns
    -------
    dict
        ``{"dataset", "model", "method", "estimated_error", "candidates", "choice", "lights",
        "directions", "image_shape"}``.
    """
    from ..core.complete_fit import CompleteCapture, check_applies, complete_method_names, fit_complete
    from ..core.interpolation import light_coordinates
    from ..io.atomic import check_output
    from ..io.datasets import load_dataset
    from ..io.models import save_model

    names = complete_method_names()
    require(method in names, f"--method must be one of {', '.join(names)}, got {method!r}")
    check_output(out, "model", inputs=(("DATA", dataset),), force=force)
    ds = load_dataset(dataset)
    directions = dataset_directions(ds)
    capture = CompleteCapture(ds.matrix(), ds.image_shape, ds.light_shape,
                              light_coordinates(ds.light_shape, ds.light_positions), ds.mask, directions=directions)
    check_applies(capture, method)
    progress(f"fitting {capture.n} lights, {ds.image_shape[1]}x{ds.image_shape[0]} px, method {method}")
    fit = fit_complete(capture, method=method, seed=seed)
    for name, err in fit.candidates.items():
        progress(f"  {name}: held-out error {err:.4f}" if err is not None else f"  {name}: could not be scored")
    provenance = {"fit": {"dataset": str(dataset), **fit.record(), "seed": seed, "complete": True}}
    save_model(out, fit.model, provenance=provenance, light_directions=directions, force=force)
    return {"dataset": str(dataset), "model": str(out), **fit.record(), "lights": capture.n,
            "directions": directions is not None, "image_shape": list(ds.image_shape)}
