"""Models on disk: a versioned Zarr store, validated on load (DESIGN.md, "Data contracts").

Layout of ``MODEL.zarr`` (format ``relume-model``, version :data:`MODEL_FORMAT_VERSION`)::

    attrs:  format, version, gamma, scale, image_shape, light_shape, symmetric, rank,
            truncation, history (capture iterations), provenance (free JSON)
    columns       (m, c)      float32   measured C, chunked by row blocks (streamable)
    rows          (r*C, n)    float32   measured R
    coefficients  (G, c, n)   float32   Q = f(A)^+ f(R)
    pixels        (r,)        int64
    lights        (c,)        int64

Written to a temporary folder beside the target and renamed into place, so a failed write leaves
nothing at the path.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .errors import InputError, require
from .nystrom import Model

MODEL_FORMAT = "relume-model"
MODEL_FORMAT_VERSION = 1

#: Rows of ``columns`` per Zarr chunk: 65536 rows x 150 lights of float32 is ~40 MB, a block a
#: streaming reader holds at once.
MODEL_CHUNK_ROWS = 65536

_ARRAYS = {"columns": np.float32, "rows": np.float32, "coefficients": np.float32, "pixels": np.int64, "lights": np.int64}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if hasattr(x, "__dataclass_fields__"):
        return _jsonable({k: getattr(x, k) for k in x.__dataclass_fields__})
    return x


def save_model(path, model: Model, *, history: list | None = None, provenance: dict | None = None) -> None:
    """Write a model as a Zarr store exactly at ``path`` (atomically).

    Parameters
    ----------
    path : str or PathLike
    model : Model
    history : list of dict, keyword-only, optional
        The capture loop's iterations.
    provenance : dict, keyword-only, optional
        Where the samples came from (rig, seed, software version...).
    """
    import zarr

    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    require(parent.is_dir(), f"model output folder {str(parent)!r} must exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent))
    try:
        group = zarr.open_group(str(tmp), mode="w")
        for name, dtype in _ARRAYS.items():
            data = np.ascontiguousarray(getattr(model, name), dtype=dtype)
            chunks = (min(MODEL_CHUNK_ROWS, max(1, data.shape[0])),) + data.shape[1:] if data.ndim >= 1 else None
            group.create_array(name, data=data, chunks=chunks)
        group.attrs.update(_jsonable({
            "format": MODEL_FORMAT,
            "version": MODEL_FORMAT_VERSION,
            "gamma": model.gamma,
            "scale": model.scale,
            "image_shape": list(model.image_shape),
            "light_shape": list(model.light_shape),
            "symmetric": model.symmetric,
            "rank": model.rank,
            "truncation": model.truncation,
            "history": history if history is not None else model.info.get("history", []),
            "provenance": provenance if provenance is not None else model.info.get("provenance", {}),
            "estimated_error": model.info.get("estimated_error"),
        }))
        if p.exists():
            shutil.rmtree(p) if p.is_dir() else p.unlink()
        os.replace(tmp, p)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def open_model_store(path):
    """Open and validate a model store; return the Zarr group (arrays read lazily).

    Raises
    ------
    InputError
        If the path is missing, not a relume model, of another version, or its arrays have the
        wrong shapes or dtypes.
    """
    import zarr

    p = Path(path)
    require(p.exists(), f"model {str(path)!r} must exist, no such file or folder")
    try:
        group = zarr.open_group(str(p), mode="r")
        attrs = dict(group.attrs)
    except Exception as exc:
        raise InputError(f"model {str(path)!r} must be a relume model (Zarr store), could not read it ({exc})") from exc
    require(attrs.get("format") == MODEL_FORMAT, f"model {str(path)!r} must be a {MODEL_FORMAT!r} store, got format {attrs.get('format')!r}")
    require(attrs.get("version") == MODEL_FORMAT_VERSION,
            f"model {str(path)!r} must have format version {MODEL_FORMAT_VERSION}, got {attrs.get('version')!r}")
    for name, dtype in _ARRAYS.items():
        require(name in group, f"model {str(path)!r} must hold array {name!r}")
        require(np.dtype(group[name].dtype) == np.dtype(dtype), f"model {str(path)!r}: {name} must be {np.dtype(dtype)}, got {group[name].dtype}")
    H, W, C = attrs["image_shape"]
    n = int(np.prod(attrs["light_shape"]))
    r, c = group["pixels"].shape[0], group["lights"].shape[0]
    G = C if attrs["symmetric"] else 1
    want = {"columns": (H * W * C, c), "rows": (r * C, n), "coefficients": (G, c, n)}
    for name, shape in want.items():
        require(tuple(group[name].shape) == shape, f"model {str(path)!r}: {name} must have shape {shape}, got {tuple(group[name].shape)}")
    require(float(attrs["gamma"]) > 0 and float(attrs["scale"]) > 0, f"model {str(path)!r}: gamma and scale must be > 0")
    return group


def load_model(path) -> Model:
    """Load and validate a model written by :func:`save_model`.

    Returns
    -------
    Model
        With ``info["history"]``, ``info["provenance"]`` and ``info["estimated_error"]``.
    """
    group = open_model_store(path)
    attrs = dict(group.attrs)
    arrays = {name: np.asarray(group[name][...]) for name in _ARRAYS}
    return Model(
        **arrays,
        gamma=float(attrs["gamma"]),
        scale=float(attrs["scale"]),
        image_shape=tuple(int(s) for s in attrs["image_shape"]),
        light_shape=tuple(int(s) for s in attrs["light_shape"]),
        symmetric=bool(attrs["symmetric"]),
        rank=int(attrs["rank"]),
        truncation=str(attrs["truncation"]),
        info={"history": attrs.get("history", []), "provenance": attrs.get("provenance", {}),
              "estimated_error": attrs.get("estimated_error")},
    )


def model_summary(path) -> str:
    """One JSON line describing a stored model (shapes, γ, samples)."""
    group = open_model_store(path)
    a = dict(group.attrs)
    return json.dumps({"gamma": a["gamma"], "image_shape": a["image_shape"], "light_shape": a["light_shape"],
                       "pixels": int(group["pixels"].shape[0]), "lights": int(group["lights"].shape[0])})
