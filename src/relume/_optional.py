"""Lazy import of optional heavy dependencies, with the extra to install when one is missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import InputError

_EXTRA_OF = {
    "mitsuba": "render",
    "drjit": "render",
    "OpenEXR": "images",
    "cv2": "images",
    "imageio": "images",
    "imageio_ffmpeg": "images",
    "PIL": "images",
    "dask": "dask",
    "distributed": "dask",
    "matplotlib": "report",
    "pywt": "report",
    "skimage": "report",
}


def attempt_import(name: str) -> ModuleType:
    """Import ``name`` or raise :class:`InputError` naming the extra that provides it."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        extra = _EXTRA_OF.get(name.split(".")[0], "all")
        raise InputError(
            f"{name} is needed for this and is not installed: pip install 'relume[{extra}]' ({exc})"
        ) from exc
