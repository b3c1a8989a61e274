"""Rigs by name: ``dataset:PATH``, ``scene:NAME[,key=value...]``, ``session:DIR`` (docs/architecture.md, "Conventions": rigs are plugins).

:func:`open_rig` parses a rig spec and returns an :class:`OpenedRig`: the rig, whether it is
symmetric, its light positions and, where the rig knows it, the full matrix (for eq 15). Heavy
backends (Mitsuba) are imported only when their scheme is opened. New schemes register with
:func:`register_scheme`.
"""

from __future__ import annotations

import json
from typing import Callable

import numpy as np

from ...errors import InputError, require
from .base import OpenedRig
from .specs import split_dataset_spec


#: scheme -> opener(rest_of_spec, spec) -> OpenedRig
_SCHEMES: dict[str, Callable[[str, str], OpenedRig]] = {}


def register_scheme(scheme: str, opener: Callable[[str, str], OpenedRig]) -> None:
    """Register an opener for ``scheme:...`` specs (a later registration replaces an earlier one)."""
    _SCHEMES[scheme] = opener


def schemes() -> tuple[str, ...]:
    """The registered schemes, sorted."""
    return tuple(sorted(_SCHEMES))


def open_rig(spec: str) -> OpenedRig:
    """Open a rig from its spec.

    Parameters
    ----------
    spec : str
        ``dataset:PATH[,noise=S[,noise_seed=N]]`` (a ``.npz`` or Zarr dataset; ``noise``: each image with fresh
        additive noise of ``S x RMS(T)``, a camera's at a fixed exposure), ``scene:NAME[,lights=LXxLY,size=WxH,spp=N,seed=N,row_spp=N,independent_noise=1]``
        (the virtual Mitsuba rig, ``independent_noise=1``: a seed per image, camera-like noise; NAME a built-in scene or a Mitsuba scene file ``PATH.xml``, which also
        takes ``plane=auto|CENTER;NORMAL;UP;WxH`` and ``keep_emitters=1``, docs/virtual-rig.md) or ``session:DIR`` (a capture session of a physical rig).

    Returns
    -------
    OpenedRig

    Raises
    ------
    InputError
        For an unknown scheme, a malformed option, or a rig that cannot be opened.
    """
    text = str(spec)
    scheme, sep, rest = text.partition(":")
    require(bool(sep) and scheme in _SCHEMES,
            f"rig must be SCHEME:VALUE with SCHEME one of {', '.join(schemes())} (e.g. dataset:T.npz), got {text!r}")
    require(rest != "", f"rig {text!r} must name something after '{scheme}:'")
    return _SCHEMES[scheme](rest, text)


def _description(text: str) -> dict:
    try:
        d = json.loads(text) if text else {}
    except ValueError:
        return {"text": text}
    return d if isinstance(d, dict) else {"text": text}


def dataset_is_symmetric(description: dict, image_shape, light_shape) -> bool:
    """Whether a dataset is a symmetric (subsurface) one: ``light_shape == (H, W)`` and its
    description says so (``"symmetric": true``, or lights that are the pixels' surface points)."""
    H, W, _ = image_shape
    if tuple(light_shape) != (H, W):
        return False
    if description.get("symmetric") is True:
        return True
    return "symmetric" in str(description.get("lights", "")).lower()


def _open_dataset(text: str, spec: str) -> OpenedRig:
    """``dataset:PATH[,noise=S[,noise_seed=N]]`` (:func:`split_dataset_spec`)."""
    from ...io.datasets import load_dataset
    from .matrix import MatrixRig, NoisyRig

    path, options = split_dataset_spec(text, spec)
    require("noise" in options or "noise_seed" not in options, f"rig {spec!r}: noise_seed must be used with noise=S")
    ds = load_dataset(path)
    desc = _description(ds.description)
    rig = MatrixRig(ds.T)
    if "noise" in options:
        try:
            share = float(options["noise"])
        except ValueError:
            share = float("nan")
        require(np.isfinite(share) and share >= 0, f"rig {spec!r}: noise must be a number >= 0 (a multiple of RMS(T)), "
                                                   f"got {options['noise']!r}")
        seed = options.get("noise_seed", "0")
        require(seed.isdigit(), f"rig {spec!r}: noise_seed must be a non-negative integer, got {seed!r}")
        T = np.asarray(ds.T, dtype=np.float32)
        # RMS(T) image row by image row: no float64 copy of the whole matrix
        energy = sum(float(np.sum(np.square(row, dtype=np.float64))) for row in T)
        rig = NoisyRig(T, share * float(np.sqrt(energy / T.size)), seed=int(seed))
        desc = {**desc, "noise": {"additive_rms_share": share, "seed": int(seed)}}
    return OpenedRig(
        rig=rig, spec=spec,
        symmetric=dataset_is_symmetric(desc, ds.image_shape, ds.light_shape),
        light_positions=ds.light_positions, truth=ds.matrix, description=desc,
    )


SCENE_OPTIONS = ("lights", "size", "spp", "seed", "row_spp", "independent_noise")
#: Options of a scene file only (relume.scenes.files): where the light plane goes, whether the
#: file's own emitters stay (as a constant ambient term).
SCENE_FILE_OPTIONS = ("plane", "keep_emitters")


def _open_scene(text: str, spec: str) -> OpenedRig:
    """``scene:NAME[,opts]`` or ``scene:PATH.xml[,opts,plane=...,keep_emitters=1]``.

    A plane's value holds ``;`` and commas (``plane=0,1.9,0;0,-1,0;0,0,-1;2x2``): it runs to the
    next ``,KEY=`` of a known option, so the spec stays unambiguous.
    """
    from ...scenes.files import is_scene_file_reference, parse_flag, scene_reference, split_options

    name, options = split_options(text, SCENE_OPTIONS + SCENE_FILE_OPTIONS, label=f"rig {spec!r}")
    for key, value in options.items():
        require(value != "", f"rig {spec!r}: option {key} must have a value, got {key}=")
    from ...scenes import SCENES

    if name not in SCENES and is_scene_file_reference(name):
        keep = parse_flag(options.pop("keep_emitters", "0"), f"rig {spec!r}: keep_emitters")
        name = scene_reference(name, plane=options.pop("plane", "auto"), keep_emitters=keep)
    else:
        extra = [k for k in SCENE_FILE_OPTIONS if k in options]
        require(not extra, f"rig {spec!r}: {', '.join(extra)} must be used with a scene file (.xml), got scene {name!r}")
    try:
        from .mitsuba import MitsubaRig
    except ImportError as exc:
        raise InputError(f"rig {spec!r}: the virtual Mitsuba rig (relume.capture.rigs.mitsuba.MitsubaRig) is not available here ({exc})") from exc
    from ...sizes import parse_size

    kwargs: dict = {}
    if "lights" in options:
        kwargs["lights"] = parse_size(options["lights"], f"rig {spec!r}: lights")
    if "size" in options:
        kwargs["size"] = parse_size(options["size"], f"rig {spec!r}: size")
    for key in ("spp", "seed", "row_spp"):
        if key in options:
            require(options[key].isdigit(), f"rig {spec!r}: {key} must be a non-negative integer, got {options[key]!r}")
            kwargs[key] = int(options[key])
    if "independent_noise" in options:
        kwargs["independent_noise"] = parse_flag(options["independent_noise"], f"rig {spec!r}: independent_noise")
    rig = MitsubaRig(name, **kwargs)
    _ = rig.image_shape, rig.light_shape  # checks the scene name, size, spp and seed now (no rendering)
    symmetric = bool(getattr(rig, "symmetric", False))
    renderer = getattr(rig, "renderer", None)
    desc = renderer.description() if hasattr(renderer, "description") else {"scene": name}
    plane = getattr(renderer, "plane", None)
    positions = plane.positions() if plane is not None and hasattr(plane, "positions") else None
    return OpenedRig(rig=rig, spec=spec, symmetric=symmetric, light_positions=positions, truth=None, description=desc)


def _open_session(path: str, spec: str) -> OpenedRig:
    try:
        from .session_rig import open_session_rig
    except ImportError as exc:
        raise InputError(f"rig {spec!r}: capture sessions (relume.capture.rigs.session) are not available here ({exc})") from exc
    return open_session_rig(path, spec)


register_scheme("dataset", _open_dataset)
register_scheme("scene", _open_scene)
register_scheme("session", _open_session)
