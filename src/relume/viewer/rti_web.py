"""PTM and HSH fits in the web format of relight and OpenLIME: ``info.json`` and coefficient planes
as JPEG images with a scale and bias per plane (``relume export-web DATASET --format ptm|hsh2|hsh3``).

The format (read from relight's ``src/rti.cpp`` and OpenLIME's ``src/ShaderRTI.js``; colour space
``rgb``): ``plane_j.jpg`` holds coefficient ``j`` of the red, green and blue channels in its red,
green and blue; plane ``p = 3 j + ch`` of ``nplanes = 3 k`` is dequantised as
``v = (q / 255 - bias[p]) · scale[p]``, and the viewer draws ``Σ_j b_j(d) v_{3j+ch}``, which it takes
as an sRGB value (OpenLIME linearises it with ``srgb2linear``). So, as RTIBuilder and relight do,
the fit is made to the sRGB-encoded images (the linear images clipped to [0, 1]), with the
basis of :func:`relume.core.rti_fits.ptm_basis` (``1, lu, lv, lu², lu·lv, lv²``) or
:func:`relume.core.rti_fits.hsh_basis` (``type: "hsh"``, 4 or 9 coefficients).

References
----------
Ponchio, Corsini, Scopigno, "RELIGHT: a compact and accurate RTI representation for the web",
Graphical Models 105, 2019; Malzbender et al. 2001 (PTM); Gautron et al. 2004 (HSH).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import require
from ..core.rti_fits import BASIS_TERMS, fit_rti, unit_directions

#: ``--format`` values and their ``type`` in ``info.json``.
WEB_FORMATS = {"ptm": "ptm", "hsh2": "hsh", "hsh3": "hsh"}

#: JPEG quality of the planes (relight's default).
DEFAULT_QUALITY = 95

#: Smallest range of a plane's values: a constant plane (a flat coefficient) would divide by 0.
MIN_PLANE_RANGE = 1e-6


def quantize_planes(planes: np.ndarray) -> tuple[np.ndarray, list[float], list[float]]:
    """Coefficient planes to bytes with relight's per-plane scale and bias.

    Parameters
    ----------
    planes : ndarray of shape (k, H, W, 3)
        Coefficient ``j``'s value per pixel and channel.

    Returns
    -------
    (bytes, scale, bias)
        ``bytes`` uint8 ``(k, H, W, 3)``, ``q = round(255 (v - min) / (max - min))`` per plane
        ``p = 3 j + ch``; ``scale[p] = max - min`` and ``bias[p] = -min / (max - min)``, so that
        ``(q / 255 - bias) · scale`` is ``v`` to within half a quantisation step.
    """
    planes = np.asarray(planes, dtype=np.float64)
    lo = planes.min(axis=(1, 2))  # (k, 3)
    hi = planes.max(axis=(1, 2))
    span = np.maximum(hi - lo, MIN_PLANE_RANGE)
    q = np.round(255.0 * (planes - lo[:, None, None, :]) / span[:, None, None, :])
    return (np.clip(q, 0, 255).astype(np.uint8), [float(v) for v in span.ravel()],
            [float(v) for v in (-lo / span).ravel()])


def rti_web_files(images: np.ndarray, directions, method: str, *, quality: int = DEFAULT_QUALITY) -> dict:
    """What the web format holds for a capture: ``{"info": dict, "planes": uint8 (k, H, W, 3)}``.

    Parameters
    ----------
    images : ndarray of shape (H, W, C, L), linear (C = 1 or 3)
    directions : ndarray of shape (L, 3)
    method : one of :data:`WEB_FORMATS`
    quality : int, keyword-only
    """
    require(method in WEB_FORMATS, f"--format must be one of {tuple(WEB_FORMATS)}, got {method!r}")
    require(1 <= int(quality) <= 100, f"JPEG quality must be in [1, 100], got {quality}")
    from ..io.images import srgb_encode

    T = np.asarray(images, dtype=np.float32)
    H, W, C, L = T.shape
    if C == 1:
        T = np.repeat(T, 3, axis=2)
    d = unit_directions(directions, "light directions")
    fit = fit_rti(method, srgb_encode(T).reshape(H * W * 3, L), d, (H, W, 3))
    planes, scale, bias = quantize_planes(fit.coefficients())
    k = BASIS_TERMS[method]
    info = {"width": int(W), "height": int(H), "format": "jpg", "type": WEB_FORMATS[method], "colorspace": "rgb",
            "nplanes": 3 * k, "quality": int(quality), "lights": [round(float(v), 6) for v in d.ravel()],
            "materials": [{"scale": scale, "bias": bias}]}
    return {"info": info, "planes": planes}


def export_rti_web(dataset_path, out_dir, *, method: str, quality: int = DEFAULT_QUALITY, force: bool = False) -> Path:
    """Fit ``method`` to every image of a light-direction capture and write it for relight/OpenLIME.

    Parameters
    ----------
    dataset_path : str or PathLike
        A dataset of shape ``(H, W, C, L)`` with unit light directions (``relume import``).
    out_dir : str or PathLike
        The folder to write: ``info.json`` and ``plane_0.jpg`` ... (published whole, marked ``viewer``).
    method : one of :data:`WEB_FORMATS`, keyword-only
    quality : int, keyword-only
    force : bool, keyword-only

    Returns
    -------
    Path
        ``out_dir/info.json``.
    """
    from .._optional import attempt_import
    from ..io.atomic import check_output, publish, recover
    from ..io.claims import release
    from ..io.datasets import load_dataset

    require(method in WEB_FORMATS, f"--format must be one of {tuple(WEB_FORMATS)}, got {method!r}")
    out = Path(out_dir)
    check_output(out, "viewer", inputs=[("DATASET", dataset_path)], force=force, what="--out")
    Image = attempt_import("PIL.Image")
    try:
        recover(dataset_path)
        ds = load_dataset(dataset_path)
        where = f"dataset {str(dataset_path)!r}"
        require(len(ds.light_shape) == 1 and ds.light_positions is not None,
                f"{where} must be a list of light directions (H, W, C, L) with light_positions for --format "
                f"{method}, got light shape {ds.light_shape}")
        norms = np.linalg.norm(np.asarray(ds.light_positions, dtype=np.float64), axis=1)
        require(bool(np.all(np.abs(norms - 1.0) <= 1e-3)),
                f"{where} must have unit light directions for --format {method}, got |d| up to {norms.max():.4g}")
        files = rti_web_files(np.asarray(ds.T), ds.light_positions, method, quality=quality)
        with publish(out, "viewer", force=force, suffix="", what="--out") as tmp:
            tmp = Path(tmp)
            tmp.mkdir()
            for j, plane in enumerate(files["planes"]):
                # 4:4:4: the three channels of a plane are three coefficient planes, not a colour to subsample
                Image.fromarray(plane, "RGB").save(tmp / f"plane_{j}.jpg", quality=int(quality), subsampling=0)
            (tmp / "info.json").write_text(json.dumps(files["info"]) + "\n")
    finally:
        release(out)
    return out / "info.json"
