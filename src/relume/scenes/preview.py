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


# --------------------------------------------------------------------- where the lights are
#: Colours of the overlay (sRGB): the plane's outline, its dots, the camera.
OUTLINE_RGB = (255, 220, 0)
DOT_RGB = (255, 120, 0)
CAMERA_RGB = (0, 220, 255)
#: The overview camera's horizontal field of view (degrees) and how far it turns from the rig's
#: camera towards its up and right (so the plane, the scene and the camera are all in view).
OVERVIEW_FOV = 50.0
OVERVIEW_UP, OVERVIEW_RIGHT = 0.8, 0.5
#: The overview's background, as a fraction of its white.
BACKGROUND = 0.08
#: Points drawn along each edge of the outline.
OUTLINE_STEPS = 400


def project(M: np.ndarray, fov_x: float, size, points: np.ndarray):
    """Pixel coordinates of world ``points`` ``(k, 3)`` in a perspective camera ``M`` (4x4 to_world,
    Mitsuba's convention: film ``u = 1/2 - x / (2 z tan(fov/2))``), and whether each is in front.

    Returns
    -------
    cols, rows : ndarray of shape (k,), float
    front : ndarray of bool, shape (k,)
    """
    W, H = size
    M = np.asarray(M, dtype=np.float64)
    local = (np.asarray(points, np.float64) - M[:3, 3]) @ M[:3, :3]  # R^T (p - o), R orthonormal
    tx = np.tan(np.radians(fov_x) / 2)
    ty = tx * H / W
    z = local[:, 2]
    front = z > 1e-9
    zs = np.where(front, z, 1.0)
    u = 0.5 - local[:, 0] / (2 * tx * zs)
    v = 0.5 - local[:, 1] / (2 * ty * zs)
    return u * W, v * H, front


def draw_points(rgb8: np.ndarray, cols, rows, front, colour, radius: int = 0) -> np.ndarray:
    """Mark pixels ``(rows, cols)`` (those in front and inside) with ``colour``; squares of ``2·radius + 1``."""
    H, W = rgb8.shape[:2]
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            c = np.floor(cols).astype(np.int64) + dx
            r = np.floor(rows).astype(np.int64) + dy
            ok = front & (c >= 0) & (c < W) & (r >= 0) & (r < H)
            rgb8[r[ok], c[ok]] = colour
    return rgb8


def plane_outline(plane, steps: int = OUTLINE_STEPS) -> np.ndarray:
    """Points along the light plane's four edges, ``(4·steps, 3)``."""
    wx, wy = plane.size
    F, c = plane.frame, plane.origin
    t = np.linspace(-0.5, 0.5, steps)
    edges = []
    for a, b in ((t * wx, np.full_like(t, -wy / 2)), (t * wx, np.full_like(t, wy / 2)),
                 (np.full_like(t, -wx / 2), t * wy), (np.full_like(t, wx / 2), t * wy)):
        edges.append(c + a[:, None] * F[:, 0] + b[:, None] * F[:, 1])
    return np.concatenate(edges)


def draw_plane(rgb8: np.ndarray, M, fov_x: float, plane, *, camera_at=None) -> np.ndarray:
    """Draw ``plane``'s outline and dot centres (and a camera position) into a view ``(H, W, 3)`` uint8."""
    H, W = rgb8.shape[:2]
    out = rgb8.copy()
    dot = max(0, min(W, H) // 160)
    draw_points(out, *project(M, fov_x, (W, H), plane_outline(plane)), OUTLINE_RGB)
    draw_points(out, *project(M, fov_x, (W, H), plane.positions().reshape(-1, 3)), DOT_RGB, radius=dot)
    if camera_at is not None:
        draw_points(out, *project(M, fov_x, (W, H), np.asarray(camera_at, np.float64)[None]), CAMERA_RGB, radius=dot + 2)
    return out


def overview_transform(renderer, size=(4, 3)) -> np.ndarray:
    """A camera (4x4 to_world) that sees the scene's box, the light plane and the rig's camera: from
    the rig's camera's side, turned towards its up and right, at the distance that fits them all in
    :data:`OVERVIEW_FOV`."""
    from .files import _look_at

    cam = renderer.spec.camera
    M = np.asarray(cam.to_world, np.float64) if cam.to_world is not None else _look_at(cam)
    scene = renderer._column_scene()[0]
    bb = scene.bbox()
    lo, hi = np.array(bb.min, np.float64).ravel(), np.array(bb.max, np.float64).ravel()
    wx, wy = renderer.plane.size
    F, c = renderer.plane.frame, renderer.plane.origin
    corners = np.array([c + sx * wx / 2 * F[:, 0] + sy * wy / 2 * F[:, 1] for sx in (-1, 1) for sy in (-1, 1)])
    pts = np.vstack([corners, M[:3, 3][None], lo[None], hi[None]])
    centre = (pts.min(0) + pts.max(0)) / 2
    radius = float(np.linalg.norm(pts - centre, axis=1).max()) or 1.0
    back = M[:3, 3] - centre
    back = back / (np.linalg.norm(back) or 1.0)
    d = back + OVERVIEW_UP * M[:3, 1] - OVERVIEW_RIGHT * M[:3, 0]
    d /= np.linalg.norm(d)
    half = min(np.radians(OVERVIEW_FOV) / 2, np.arctan(np.tan(np.radians(OVERVIEW_FOV) / 2) * size[1] / size[0]))
    dist = radius / np.sin(half) * 1.05
    origin = centre + dist * d
    z = (centre - origin) / np.linalg.norm(centre - origin)
    up = M[:3, 1] - (M[:3, 1] @ z) * z
    x = np.cross(up / np.linalg.norm(up), z)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def _coverage(scene, T, size) -> np.ndarray:
    """Whether each pixel centre of camera ``T`` (``OVERVIEW_FOV``) sees a surface, ``(H, W, 1)`` float."""
    from .files import _intersect

    W, H = size
    tx = np.tan(np.radians(OVERVIEW_FOV) / 2)
    ty = tx * H / W
    u, v = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    local = np.stack([(1 - 2 * u.ravel()) * tx, (1 - 2 * v.ravel()) * ty, np.ones(u.size)], axis=1)
    d = local @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t, _, _ = _intersect(scene, np.broadcast_to(T[:3, 3], d.shape), d)
    return np.isfinite(t).reshape(H, W, 1).astype(np.float32)


def overview(renderer, size, *, spp: int = 16, seed: int = 0) -> np.ndarray:
    """The scene under a uniform sky from :func:`overview_transform`, with the light plane's outline,
    its dots and the rig's camera drawn in: ``(H, W, 3)`` uint8."""
    from ._mitsuba import announce, mitsuba

    mi = mitsuba()
    W, H = size
    T = overview_transform(renderer, (W, H))
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 3}, "sky": {"type": "constant"}}
    d.update(renderer.spec.content(mi))
    d["sensor"] = {"type": "perspective", "fov": OVERVIEW_FOV, "fov_axis": "x", "to_world": mi.ScalarTransform4f(T),
                   "film": {"type": "hdrfilm", "width": int(W), "height": int(H), "rfilter": {"type": "box"},
                            "pixel_format": "rgba"},
                   "sampler": {"type": "independent", "sample_count": int(spp)}}
    scene = mi.load_dict(d)
    announce()
    rgba = np.nan_to_num(np.asarray(mi.render(scene, spp=int(spp), seed=int(seed)), dtype=np.float32))
    alpha = _coverage(scene, T, (W, H))  # the sky lights the scene; where no surface is seen, dark grey
    fg = rgba[..., :3][alpha[..., 0] > 0.5]
    white = float(np.percentile(fg, WHITE_PERCENTILE)) if fg.size else 1.0
    img = rgba[..., :3] * alpha + BACKGROUND * white * (1 - alpha)
    cam = renderer.spec.camera
    from .files import _look_at

    M = np.asarray(cam.to_world, np.float64) if cam.to_world is not None else _look_at(cam)
    return draw_plane(tonemap(img, white), T, OVERVIEW_FOV, renderer.plane, camera_at=M[:3, 3])
