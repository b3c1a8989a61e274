"""Small PNG previews of linear renders (tone mapped for display only, never for data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._optional import attempt_import
from ..io.atomic import publish
from ..errors import require
from ..io.images import srgb_encode

#: Percentile of a panel's values mapped to white: bright dots and caustics may clip, the rest shows.
WHITE_PERCENTILE = 99.5


def tonemap(img: np.ndarray, white: float | None = None) -> np.ndarray:
    """Linear ``(H, W, 3)`` -> sRGB uint8, scaled so the ``WHITE_PERCENTILE`` value is white."""
    img = np.asarray(img, dtype=np.float64)
    if white is None:
        white = float(np.percentile(img, WHITE_PERCENTILE)) if img.size else 1.0
    return (srgb_encode(img / (white if white > 0 else 1.0)) * 255 + 0.5).astype(np.uint8)


def side_by_side(images, *, gap: int = 2, whites=None) -> np.ndarray:
    """Tone-map each image and join them left to right with a black gap, ``(H, ΣW + gaps, 3)`` uint8."""
    whites = whites or [None] * len(images)
    panels = [tonemap(im, w) for im, w in zip(images, whites)]
    H = max(p.shape[0] for p in panels)
    out = []
    for i, p in enumerate(panels):
        if i:
            out.append(np.zeros((H, gap, 3), np.uint8))
        out.append(np.pad(p, ((0, H - p.shape[0]), (0, 0), (0, 0))))
    return np.concatenate(out, axis=1)


def write_png(path, rgb8: np.ndarray, *, scale: int = 1, force: bool = False) -> None:
    """Write ``(H, W, 3)`` uint8 as PNG exactly at ``path`` (:func:`relume.io.atomic.publish`: absent or
    an image relume wrote, unless ``force``; a temporary file, then a rename)."""
    Image = attempt_import("PIL.Image")
    p = Path(path)
    require(p.parent.exists() or str(p.parent) in ("", "."), f"output folder {str(p.parent)!r} must exist")
    img = Image.fromarray(np.ascontiguousarray(rgb8))
    if scale > 1:
        img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
    with publish(p, "image", force=force) as tmp:
        img.save(tmp, format="PNG")
