"""Your own scene: a Mitsuba 3 scene file (or a ``mi.load_dict`` dictionary) on the virtual rig (issue 15).

A scene file becomes a :class:`~relume.scenes.library.SceneSpec` like the built-in scenes, so the
renderer, the ``scene:`` rig, ground truth and previews take it unchanged:

- **Shapes**: everything in the file but its sensors, its integrator and (by default) its emitters,
  loaded by Mitsuba itself with the file's folder first on the file resolver, so textures and
  meshes named relative to the file are found as ``mi.load_file`` finds them. The file is only read.
- **Camera**: the file's first sensor, which must be ``perspective`` (a pinhole: the dual setup puts
  the laser there); its ``to_world``, its horizontal field of view and its film size (the image
  size unless another is asked for). An orthographic or thin-lens sensor is refused.
- **Emitters**: removed (the transport is the light plane's alone), or kept with
  ``keep_emitters`` as a constant ambient term: their image is rendered once and added to every
  column (and its pixel to every row), ``T' = T + a 1ᵀ``, one more rank-one part that the method
  reconstructs like any other.
- **Estimators**: as the built-in scenes: a path tracer for columns (``volpath`` if the file has
  media; a light tracer mixed with the path tracer where pixels see glass if it has delta BSDFs, as
  ``caustic``), a light tracer (``ptracer``) for rows, one bounce deeper (the diffuser's vertex).
  The depth is the file integrator's ``max_depth`` when it is in ``[1, MAX_DEPTH]``, else
  :data:`DEFAULT_MAX_DEPTH`.
- **The light plane**: ``plane=auto`` (:func:`auto_plane`) or ``CENTER;NORMAL;UP;WxH``
  (:func:`parse_plane`).

References: a scene file is named by its path, with options after commas,
``PATH[,plane=...][,keep_emitters=1]``. A plane's vectors are written with commas too
(``plane=0,1.9,0;0,-1,0;0,0,-1;2x2``): a plane value runs to the next ``,KEY=`` of a known option
(:func:`split_options`), so the text stays unambiguous.
"""

from __future__ import annotations

import hashlib
import math
import re
import warnings
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import InputError, require
from ._mitsuba import mitsuba
from .spec import Camera, SceneSpec

#: Options of a scene file's reference (the ``scene:`` rig adds lights, size, spp and seed).
FILE_OPTIONS = ("plane", "keep_emitters")
#: Bounce depth of the columns when the file's integrator gives none (or an unbounded one).
DEFAULT_MAX_DEPTH = 8
#: The deepest ``max_depth`` taken from a file (Russian roulette is off up to the depth, so a
#: file's ``-1``, unbounded, would never end; 64 bounces leave < 1e-6 of a 0.8-albedo scene's light).
MAX_DEPTH = 64
#: Sensor plugins (their XML tag is ``sensor``); emitters and integrators have their own tags.
SENSOR_TYPES = {"perspective", "orthographic", "thinlens", "radiancemeter", "irradiancemeter", "distant", "batch"}
EMITTER_TYPES = {"area", "point", "spot", "directional", "directionalarea", "envmap", "constant", "projector", "sunsky"}
INTEGRATOR_TYPES = {"path", "volpath", "volpathmis", "direct", "ptracer", "aov", "moment", "stokes", "depth",
                    "prb", "prb_basic", "prbvolpath", "direct_projective", "prb_projective"}
MEDIUM_TYPES = {"homogeneous", "heterogeneous"}

# --- plane=auto (module notes of auto_plane) ---
#: Rays across the camera's film (per side) when finding what it sees and whether it sees the plane.
VIEW_RAYS = (64, 48)
#: First gap between the box and the plane, as a fraction of the box's diagonal; then ×GAP_GROWTH.
PLANE_GAP = 0.05
GAP_GROWTH = 1.5
#: The farthest a plane is moved out (in box diagonals) to leave the camera's view.
MAX_GAP = 12.0
#: A placement must light at least this fraction of the points the camera sees (a direct line
#: from the point, on its lit side, to one of the plane's 3x3 sample points).
LIT_FRACTION = 0.5
#: The dual camera stands at most half the clearance behind the plane (nothing between it and
#: the diffuser) and at most half the plane's width (a 90 degree view).
DUAL_CLEARANCE = 0.5
#: Relative offset of shadow-ray origins off surfaces (of the box's diagonal).
RAY_EPSILON = 1e-4
#: An explicit plane's side lengths lie in [PLANE_MIN_SIZE, PLANE_MAX_SIZE] scene units and its
#: centre's coordinates within ±PLANE_MAX_COORD: beyond them a dot's area or position under- or
#: overflows the renderer's float32 (a 1e-30 plane rendered all zeros, a centre at 1e300 overflowed).
PLANE_MIN_SIZE, PLANE_MAX_SIZE, PLANE_MAX_COORD = 1e-6, 1e6, 1e6


class SceneFileWarning(UserWarning):
    """A scene file that renders, with a caveat the user should know (media, delta lights kept)."""


# --------------------------------------------------------------------- references
def split_options(text: str, keys, *, label: str | None = None, commas=("plane",)) -> tuple[str, dict[str, str]]:
    """``"PATH,key=value,..."`` -> ``(PATH, {key: value})``.

    A comma starts an option only when ``KEY=`` of a known key follows. Before the first option a
    part belongs to the path (a path may hold commas); after an option in ``commas`` (``plane``,
    whose vectors hold commas) it belongs to that option's value. Anything else, with ``label``
    given, is refused (an unknown key, or text that is not ``key=value``).
    """
    keys = tuple(keys)
    head, options, current = [], {}, None
    for part in str(text).split(","):
        key, eq, value = part.partition("=")
        if eq and key.strip() in keys:
            current = key.strip()
            require(current not in options, f"{label or repr(text)}: option {current} must be given once, got it twice")
            options[current] = value.strip()
        elif current is None and not (label and head and eq):
            head.append(part)
        elif current in commas and not eq:
            options[current] += "," + part
        else:
            require(label is None, f"{label}: options must be key=value with key one of {', '.join(keys)}, got {part!r}")
            if current is None:
                head.append(part)
            else:
                options[current] += "," + part
    return ",".join(head).strip(), options


def is_scene_file_reference(text) -> bool:
    """Whether ``text`` names a scene file (``.xml``, or an existing file) rather than a built-in scene."""
    if not isinstance(text, str) or not text:
        return False
    path, _ = split_options(text, FILE_OPTIONS)
    return path.lower().endswith(".xml") or Path(path).is_file()


def scene_reference(path, *, plane: str = "auto", keep_emitters: bool = False) -> str:
    """The reference ``ABSPATH[,plane=...][,keep_emitters=1]`` (what ``SceneRenderer`` and ground truth take)."""
    text = str(Path(path).expanduser().resolve())
    if plane and plane != "auto":
        text += f",plane={plane}"
    if keep_emitters:
        text += ",keep_emitters=1"
    return text


def parse_flag(value: str, name: str) -> bool:
    require(value in ("0", "1"), f"{name} must be 0 or 1, got {value!r}")
    return value == "1"


_SPECS: dict = {}


def scene_file_spec(reference: str) -> SceneSpec:
    """The spec of the scene file named by ``reference`` (cached while the file is unchanged)."""
    path, options = split_options(reference, FILE_OPTIONS)
    p = Path(path).expanduser()
    require(p.is_file(), f"scene file must be a readable Mitsuba scene file, got {path!r} (no such file)")
    keep = parse_flag(options.get("keep_emitters", "0"), "keep_emitters")
    plane = options.get("plane", "auto") or "auto"
    key = (str(p.resolve()), p.stat().st_mtime_ns, plane, keep)
    if key not in _SPECS:
        _SPECS.clear()
        _SPECS[key] = _load(_XmlSource(p.resolve()), scene_reference(p, plane=plane, keep_emitters=keep), plane, keep)
    return _SPECS[key]


def scene_dict_spec(scene: dict, *, plane: str = "auto", keep_emitters: bool = False, name: str = "scene-dict") -> SceneSpec:
    """A spec from a ``mi.load_dict``-style dictionary (the dictionary is not changed)."""
    require(isinstance(scene, dict) and scene.get("type") == "scene",
            f"scene dictionary must be a dict with type 'scene', got {type(scene).__name__}")
    return _load(_DictSource(scene, name), name, plane, keep_emitters)


# --------------------------------------------------------------------- sources
def _clean(message: str) -> str:
    """Mitsuba's error without its ``[file.cpp:123]`` prefixes, on one line."""
    text = re.sub(r"\[[A-Za-z0-9_]+\.cpp:\d+\]\s*", "", str(message))
    return " ".join(text.split())


@contextmanager
def _resolver(folder: Path | None):
    """Mitsuba's file resolver with ``folder`` first (how ``mi.load_file`` finds relative paths)."""
    mi = mitsuba()
    if folder is None:
        yield
        return
    fr = mi.file_resolver() if hasattr(mi, "file_resolver") else mi.Thread.thread().file_resolver()
    saved = [str(fr[i]) for i in range(len(fr))]
    fr.prepend(str(folder))
    try:
        yield
    finally:
        fr.clear()
        for s in saved:
            fr.append(s)


class _XmlSource:
    """A scene file: the full scene (to read its sensor), and its content without sensors and integrators."""

    def __init__(self, path: Path):
        self.path, self.folder, self.label = path, path.parent, f"scene file {str(path)!r}"
        try:
            self.tree = ET.parse(path)
        except ET.ParseError as exc:
            raise InputError(f"{self.label} must be valid XML: {exc}") from exc
        except OSError as exc:
            raise InputError(f"{self.label} must be readable: {exc.strerror or exc}") from exc
        root = self.tree.getroot()
        require(root.tag == "scene", f"{self.label} must have <scene> as its root element, got <{root.tag}>")

    def full(self):
        mi = mitsuba()
        try:
            return mi.load_file(str(self.path))
        except Exception as exc:  # Mitsuba's parser: a missing texture or mesh, an unknown plugin, a bad value
            raise InputError(f"{self.label} cannot be loaded: {_clean(exc)}") from exc

    def integrator_depth(self) -> int | None:
        for el in self.tree.getroot().iter("integrator"):
            for child in el:
                if child.get("name") == "max_depth":
                    value = child.get("value", "")
                    if value.startswith("$"):  # a <default> parameter
                        for d in self.tree.getroot().iter("default"):
                            if d.get("name") == value[1:]:
                                value = d.get("value", "")
                    try:
                        return int(value)
                    except ValueError:
                        return None
        return None

    def has_media(self) -> bool:
        return any(True for _ in self.tree.getroot().iter("medium"))

    def stripped(self, keep_emitters: bool):
        """The scene without sensors, integrators (and emitters): a loaded Mitsuba scene."""
        mi = mitsuba()
        root = ET.fromstring(ET.tostring(self.tree.getroot()))
        for parent in list(root.iter()):
            for child in list(parent):
                if child.tag in ("sensor", "integrator") or (child.tag == "emitter" and not keep_emitters):
                    parent.remove(child)
        with _resolver(self.folder):
            try:
                return mi.load_string(ET.tostring(root, encoding="unicode"))
            except Exception as exc:
                raise InputError(f"{self.label} cannot be loaded: {_clean(exc)}") from exc

    def version_text(self) -> bytes:
        """The file's bytes and those of every file it names (textures, meshes) that exists."""
        h = hashlib.sha1(self.path.read_bytes())
        for el in self.tree.getroot().iter():
            if el.get("name") == "filename" and el.get("value"):
                f = (self.folder / el.get("value"))
                if f.is_file():
                    h.update(f.read_bytes())
        return h.hexdigest().encode()


class _DictSource:
    """A ``mi.load_dict`` dictionary."""

    def __init__(self, scene: dict, name: str):
        self.scene, self.folder, self.label = scene, None, f"scene dictionary {name!r}"

    def full(self):
        mi = mitsuba()
        try:
            return mi.load_dict(self.scene)
        except Exception as exc:
            raise InputError(f"{self.label} cannot be loaded: {_clean(exc)}") from exc

    def integrator_depth(self) -> int | None:
        for key, v in self.scene.items():
            if isinstance(v, dict) and (key == "integrator" or v.get("type") in INTEGRATOR_TYPES):
                depth = v.get("max_depth")
                return int(depth) if isinstance(depth, (int, np.integer)) else None
        return None

    def has_media(self) -> bool:
        def walk(v):
            if isinstance(v, dict):
                return v.get("type") in MEDIUM_TYPES or any(walk(x) for x in v.values())
            return type(v).__name__.endswith("Medium")
        return walk(self.scene)

    def stripped(self, keep_emitters: bool):
        mi = mitsuba()

        def keep(key, v) -> bool:
            t = v.get("type") if isinstance(v, dict) else None
            if key == "integrator" or t in SENSOR_TYPES or t in INTEGRATOR_TYPES:
                return False
            if isinstance(v, (mi.Sensor, mi.Integrator)):
                return False
            if not keep_emitters and (t in EMITTER_TYPES or isinstance(v, mi.Emitter)):
                return False
            return True

        def strip(d: dict) -> dict:
            out = {}
            for key, v in d.items():
                if not keep(key, v):
                    continue
                out[key] = strip(v) if isinstance(v, dict) else v
            return out

        d = {k: v for k, v in strip(self.scene).items()}
        d["type"] = "scene"
        try:
            return mi.load_dict(d)
        except Exception as exc:
            raise InputError(f"{self.label} cannot be loaded: {_clean(exc)}") from exc

    def version_text(self) -> bytes:
        return hashlib.sha1(repr(sorted(self.scene.items(), key=lambda kv: kv[0])).encode()).hexdigest().encode()


# --------------------------------------------------------------------- the spec
def _kind(obj) -> str:
    """Mitsuba's class name of a plugin instance (``PerspectiveCamera``, ``PointLight``)."""
    return str(obj).split("[", 1)[0].strip()


def _camera(full, label: str) -> Camera:
    """The file's first sensor as a :class:`Camera` (perspective only)."""
    mi = mitsuba()
    sensors = full.sensors()
    require(len(sensors) >= 1, f"{label} must have a sensor (a perspective camera), got none")
    sensor = sensors[0]
    kind = _kind(sensor)
    reasons = {"OrthographicCamera": "an orthographic camera has no pinhole, where rows by reciprocity put the laser",
               "ThinLensCamera": "a thin-lens camera has an aperture, not a pinhole, where rows by reciprocity put the laser"}
    require(kind == "PerspectiveCamera",
            f"{label} sensor must be perspective ({reasons.get(kind, 'rows by reciprocity put a laser at its pinhole')}), got {kind}")
    if len(sensors) > 1:
        warnings.warn(f"{label} has {len(sensors)} sensors: the first is the camera", SceneFileWarning, stacklevel=3)
    params = mi.traverse(sensor)
    for key in ("principal_point_offset_x", "principal_point_offset_y"):
        if key in params:
            require(abs(float(np.asarray(params[key]).ravel()[0])) < 1e-9,
                    f"{label} sensor must have no principal point offset (the laser has none), got {key}={float(np.asarray(params[key]).ravel()[0])}")
    M = np.asarray(params["to_world"].matrix, dtype=np.float64).reshape(4, 4)
    fov = float(np.asarray(params["x_fov"]).ravel()[0])
    W, H = (int(v) for v in sensor.film().size())
    def floats(v):
        return tuple(float(x) for x in v)

    return Camera(origin=floats(M[:3, 3]), target=floats(M[:3, 3] + M[:3, 2]), up=floats(M[:3, 1]), fov=fov,
                  to_world=tuple(floats(r) for r in M), film=(W, H))


def _has_delta_bsdf(scene) -> bool:
    mi = mitsuba()
    for shape in scene.shapes():
        bsdf = shape.bsdf()
        # a null BSDF (a medium's boundary) is "delta" to Mitsuba but bends no light
        if bsdf is not None and any(mi.has_flag(bsdf.flags(), f) for f in (mi.BSDFFlags.DeltaReflection, mi.BSDFFlags.DeltaTransmission)):
            return True
    return False


def _load(source, name: str, plane: str, keep_emitters: bool) -> SceneSpec:
    """Everything a file scene needs, checked now (one clear line for what is wrong)."""
    mi = mitsuba()
    full = source.full()
    camera = _camera(full, source.label)
    content_scene = source.stripped(keep_emitters=False)
    require(len(content_scene.shapes()) >= 1, f"{source.label} must have at least one shape, got none")
    media = source.has_media()
    delta = _has_delta_bsdf(content_scene)
    if media:
        warnings.warn(f"{source.label} has participating media: rows by reciprocity (a light tracer) do not see them "
                      f"(a medium's boundary is empty space to it), so rows leave the media's scattering out; "
                      f"columns (volpath) hold it", SceneFileWarning, stacklevel=3)
    if keep_emitters:
        kinds = [_kind(e) for e in full.emitters()]
        deltas = [k for k, e in zip(kinds, full.emitters()) if mi.has_flag(e.flags(), mi.EmitterFlags.Delta)]
        require(bool(kinds), f"keep_emitters=1 needs emitters in {source.label}, got none")
        if deltas:
            warnings.warn(f"{source.label}: keep_emitters=1 with delta lights ({', '.join(sorted(set(deltas)))}): the "
                          f"ambient term is their image from the camera (path tracer, not by reciprocity), where "
                          f"light from them through delta surfaces (glass, mirrors) is missing", SceneFileWarning, stacklevel=3)
    depth = source.integrator_depth()
    d = depth if depth is not None and 1 <= depth <= MAX_DEPTH else DEFAULT_MAX_DEPTH
    depth_note = (f"max_depth {d} (the file's)" if depth is not None and 1 <= depth <= MAX_DEPTH
                  else f"max_depth {d} (relume's default; the file gives {depth if depth is not None else 'none'})")
    row = {"type": "ptracer", "max_depth": d + 1, "rr_depth": d + 1}
    glass = None
    if media:  # as the built-in general: volpath sees the media (and reaches caustics only by chance)
        column = {"type": "volpath", "max_depth": d, "rr_depth": d}
        col_text = "volumetric path tracer with next-event estimation to the dot, " + depth_note
    elif delta:
        column = {"type": "ptracer", "max_depth": d, "rr_depth": d}
        glass = {"type": "path", "max_depth": d, "rr_depth": d}
        col_text = ("a mix by pixel as for caustic: the light tracer from the dot where the pixel sees a non-delta surface "
                    "first, the path tracer where it sees glass or a mirror, " + depth_note)
    else:
        column = {"type": "path", "max_depth": d, "rr_depth": d}
        col_text = "path tracer with next-event estimation to the dot, Russian roulette off, " + depth_note
    row_text = ("dual light tracer (ptracer) from the pixel's laser to the diffuser, one bounce deeper; it does not see "
                "participating media")

    def content(mi_, keep=False):
        loaded = source.stripped(keep_emitters=keep)
        d_ = {f"shape_{i}": s for i, s in enumerate(loaded.shapes())}
        if keep:  # emitters not attached to shapes (an environment, a point light)
            for i, e in enumerate(loaded.emitters()):
                if _kind(e) != "AreaLight":
                    d_[f"emitter_{i}"] = e
        return d_

    version = hashlib.sha1(source.version_text() + repr((plane, keep_emitters, "files-1")).encode()).hexdigest()[:12]
    place = _placer(content, camera, plane, source.label)
    return SceneSpec(name=name, summary=f"{source.label}", content=content, camera=camera,
                     column_integrator=column, row_integrator=row, column_estimator=col_text, row_estimator=row_text,
                     glass_view_integrator=glass, place_plane=place,
                     ambient=(lambda mi_: content(mi_, keep=True)) if keep_emitters else None, version=version,
                     tags=("file",))


# --------------------------------------------------------------------- the plane
def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    require(np.all(np.isfinite(v)) and n > 0, f"{what} must be a finite non-zero vector, got {v.tolist()}")
    return v / n


def frame_of(normal, up) -> tuple:
    """``(e_x, e_y, n)`` from the direction the dots shine (``normal``) and the grid's ``up`` (the
    side of its first row, ``ly = 0``): ``e_y = -up`` made orthogonal to ``n``, ``e_x = e_y × n``."""
    n = _unit(normal, "plane NORMAL")
    u = np.asarray(up, dtype=np.float64)
    u = u - np.dot(u, n) * n
    require(np.linalg.norm(u) > 1e-6 * max(1.0, float(np.linalg.norm(up))),
            f"plane UP must not be parallel to NORMAL, got UP {list(map(float, up))} and NORMAL {n.tolist()}")
    e_y = -u / np.linalg.norm(u)
    e_x = np.cross(e_y, n)
    return tuple(tuple(float(x) for x in v) for v in (e_x, e_y, n))


def parse_plane(text: str) -> dict:
    """``CENTER;NORMAL;UP;WxH`` (vectors ``x,y,z`` or ``x y z``, scene units) -> LightPlane keywords.

    NORMAL is the direction the dots shine (towards the scene), UP the side of the grid's first
    row (``ly = 0``) on the plane, WxH its extent along ``e_x`` and ``e_y``.
    """
    parts = str(text).split(";")
    example = "0,1.9,0;0,-1,0;0,0,-1;2x2"
    require(len(parts) == 4, f"plane must be auto or CENTER;NORMAL;UP;WIDTHxHEIGHT (e.g. {example}), got {text!r}")

    def vec(s: str, what: str):
        try:
            v = [float(x) for x in s.replace(",", " ").split()]
        except ValueError:
            v = []
        require(len(v) == 3 and all(math.isfinite(x) for x in v),
                f"plane {what} must be three numbers x,y,z (e.g. {example}), got {s!r}")
        return v

    center, normal, up = vec(parts[0], "CENTER"), vec(parts[1], "NORMAL"), vec(parts[2], "UP")
    require(all(abs(x) <= PLANE_MAX_COORD for x in center),
            f"plane CENTER must be three numbers of at most {PLANE_MAX_COORD:g} in size (scene units), got {parts[0]!r}")
    wh = parts[3].lower().split("x")
    try:
        w, h = (float(x) for x in wh)
    except ValueError:
        w = h = float("nan")
    require(len(wh) == 2 and all(PLANE_MIN_SIZE <= v <= PLANE_MAX_SIZE for v in (w, h)),
            f"plane WIDTHxHEIGHT must be two numbers in [{PLANE_MIN_SIZE:g}, {PLANE_MAX_SIZE:g}] (scene units, "
            f"e.g. 2x1.5), got {parts[3]!r}")
    return {"center": tuple(center), "axes": frame_of(normal, up), "extent": (w, h)}


def _intersect(scene, origins, dirs, maxt=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First hits of rays ``(k, 3)``: distance (inf where none), point ``(k, 3)``, geometric normal ``(k, 3)``."""
    mi = mitsuba()
    o, dv = np.asarray(origins, np.float64), np.asarray(dirs, np.float64)
    k = len(o)
    t, p, n = np.full(k, np.inf), np.zeros((k, 3)), np.zeros((k, 3))
    if k == 0:
        return t, p, n
    mt = np.full(k, np.inf) if maxt is None else np.broadcast_to(np.asarray(maxt, np.float64), (k,))
    if mi.variant().startswith("scalar"):
        for i in range(k):
            ray = mi.Ray3f(mi.Point3f(*o[i]), mi.Vector3f(*dv[i]))
            if np.isfinite(mt[i]):
                ray.maxt = float(mt[i])
            si = scene.ray_intersect(ray)
            if si.is_valid():
                t[i], p[i], n[i] = float(si.t), np.array(si.p), np.array(si.n)
        return t, p, n
    ray = mi.Ray3f(mi.Point3f(*(o[:, j].astype(np.float32) for j in range(3))),
                   mi.Vector3f(*(dv[:, j].astype(np.float32) for j in range(3))))
    ray.maxt = mi.Float(np.where(np.isfinite(mt), mt, 3e38).astype(np.float32))
    si = scene.ray_intersect(ray)
    valid = np.array(si.is_valid()).astype(bool)
    t[valid] = np.array(si.t)[valid]
    p[:] = np.array(si.p).reshape(3, -1).T
    n[:] = np.array(si.n).reshape(3, -1).T
    return t, p, n


def camera_rays(camera: Camera, size, counts=VIEW_RAYS) -> tuple[np.ndarray, np.ndarray]:
    """Rays through a grid over the film, edges included: origins and unit directions, ``(k, 3)``."""
    W, H = size
    M = np.asarray(camera.to_world, dtype=np.float64) if camera.to_world is not None else _look_at(camera)
    tx = math.tan(math.radians(camera.fov) / 2)
    ty = tx * H / W
    X, Y = np.meshgrid(np.linspace(-tx, tx, counts[0]), np.linspace(-ty, ty, counts[1]))
    local = np.stack([X.ravel(), Y.ravel(), np.ones(X.size)], axis=1)
    d = local @ M[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(M[:3, 3], d.shape).copy(), d


def _look_at(camera: Camera) -> np.ndarray:
    o, t, up = (np.asarray(v, np.float64) for v in (camera.origin, camera.target, camera.up))
    z = (t - o) / np.linalg.norm(t - o)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = x, y, z, o
    return M


def plane_in_view(scene, camera: Camera, size, center, axes, extent) -> bool:
    """Whether the camera sees any of the rectangle (occluders taken into account), ``VIEW_RAYS`` rays."""
    o, d = camera_rays(camera, size)
    c, n = np.asarray(center, np.float64), np.asarray(axes[2], np.float64)
    ex, ey = np.asarray(axes[0], np.float64), np.asarray(axes[1], np.float64)
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((c - o) @ n) / denom
    q = o + t[:, None] * d
    inside = (np.abs((q - c) @ ex) <= extent[0] / 2) & (np.abs((q - c) @ ey) <= extent[1] / 2) & (t > 0) & np.isfinite(t)
    if not inside.any():
        return False
    hit_t, _, _ = _intersect(scene, o[inside], d[inside])
    return bool(np.any(t[inside] < hit_t))


def _sample_points(center, axes, extent, k: int = 3) -> np.ndarray:
    """``k x k`` points over the rectangle (corners at 90 % of the half extents), ``(k², 3)``."""
    u = np.linspace(-0.45, 0.45, k)
    U, V = np.meshgrid(u * extent[0], u * extent[1])
    ex, ey = np.asarray(axes[0]), np.asarray(axes[1])
    return np.asarray(center) + U.ravel()[:, None] * ex + V.ravel()[:, None] * ey


def lit_fraction(scene, points, normals, center, axes, extent, eps: float) -> float:
    """Fraction of ``points`` (with normals facing the camera) that see one of the plane's sample
    points on its lit side (in front of ``n``) through nothing."""
    Q = _sample_points(center, axes, extent)
    n = np.asarray(axes[2], np.float64)
    lit = np.zeros(len(points), bool)
    for q in Q:
        v = q - points
        dist = np.linalg.norm(v, axis=1)
        v = v / dist[:, None]
        ok = ((v * normals).sum(1) > 0) & ((-v) @ n > 0) & ~lit
        if ok.any():
            t, _, _ = _intersect(scene, points[ok] + eps * v[ok], v[ok], maxt=dist[ok] * (1 - 1e-4) - eps)
            idx = np.flatnonzero(ok)
            lit[idx[~np.isfinite(t)]] = True
    return float(lit.mean()) if len(points) else 0.0


def clearance(scene, center, axes, extent, eps: float) -> float:
    """Free distance behind the plane (against ``n``) over its 3x3 sample points (inf if nothing)."""
    Q = _sample_points(center, axes, extent)
    back = -np.asarray(axes[2], np.float64)
    t, _, _ = _intersect(scene, Q + eps * back, np.broadcast_to(back, Q.shape))
    return float(t.min())


def dual_distance(scene, center, axes, extent, eps: float) -> float:
    """Where the dual camera stands behind the plane: ``min(w / 2, DUAL_CLEARANCE · clearance)``."""
    free = clearance(scene, center, axes, extent, eps)
    return float(min(max(extent) / 2, DUAL_CLEARANCE * free))


def _seen(scene, camera, size):
    """What the camera sees: points ``(k, 3)`` and their normals turned towards it."""
    o, d = camera_rays(camera, size)
    t, p, n = _intersect(scene, o, d)
    ok = np.isfinite(t)
    p, n, d = p[ok], n[ok], d[ok]
    flip = (n * d).sum(1) > 0
    n[flip] *= -1
    return p, n


def auto_plane(scene, camera: Camera, size) -> dict:
    """``plane=auto``: over the box of what the camera sees, facing it, out of the camera's view.

    The box is the bounding box of the surface points the camera's rays hit (a ground plane out of
    view does not make it huge). The sides tried, in order: the top (against the world axis
    nearest to the camera's up), then the others by how much they face the camera (the side the
    camera looks from first). On a side, the plane is parallel to the box's face, covers its
    cross-section, faces the box, and starts ``PLANE_GAP`` box diagonals out; it moves out by
    ``GAP_GROWTH`` until the camera does not see it (up to ``MAX_GAP`` diagonals; passing behind the
    camera is allowed). It is taken if it then lights at least ``LIT_FRACTION`` of the points the
    camera sees (an unobstructed line to one of its 3x3 sample points). A closed scene (no side
    passes: a ceiling, walls and a front) is refused with a line asking for ``plane=...``.

    Returns
    -------
    dict
        LightPlane keywords (``center``, ``axes``, ``extent``, ``dual_distance``) and ``how``, a sentence.
    """
    P, N = _seen(scene, camera, size)
    require(len(P) > 0, "plane=auto needs the camera to see the scene, got no surface in its view")
    lo, hi = P.min(0), P.max(0)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, 1e-6)
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    eps = RAY_EPSILON * diag
    cam = np.asarray(camera.to_world if camera.to_world is not None else _look_at(camera), np.float64)
    cam_up, cam_fwd, cam_pos = cam[:3, 1], cam[:3, 2], cam[:3, 3]
    up_axis = int(np.argmax(np.abs(cam_up)))
    top = np.zeros(3)
    top[up_axis] = np.sign(cam_up[up_axis]) or 1.0
    to_cam = cam_pos - centre
    faces = [top] + sorted((s * np.eye(3)[i] for i in range(3) for s in (1.0, -1.0) if not (s * np.eye(3)[i] == top).all()),
                           key=lambda a: -float(a @ to_cam))
    rng = np.random.default_rng(0)
    sub = rng.choice(len(P), size=min(len(P), 600), replace=False)
    P, N = P[sub], N[sub]
    tried = []
    for a in faces:
        axis = int(np.argmax(np.abs(a)))
        others = [i for i in range(3) if i != axis]
        # the grid's up (its first row's side): the camera's forward along the plane, else its up
        f = cam_fwd - (cam_fwd @ a) * a
        up = _snapped(f if np.linalg.norm(f) > 0.3 else cam_up, others)
        axes = frame_of(-a, up)
        ext_x = 2 * half[int(np.argmax(np.abs(axes[0])))]
        ext_y = 2 * half[int(np.argmax(np.abs(axes[1])))]
        extent = (float(ext_x), float(ext_y))
        gap = PLANE_GAP * diag
        placed = None
        while gap <= MAX_GAP * diag:
            c = centre + a * (half[axis] + gap)
            if not plane_in_view(scene, camera, size, c, axes, extent):
                placed = c
                break
            gap *= GAP_GROWTH
        name = _side_name(a)
        if placed is None:
            tried.append(f"{name}: always in view")
            continue
        lit = lit_fraction(scene, P, N, placed, axes, extent, eps)
        if lit < LIT_FRACTION:
            tried.append(f"{name}: lights {lit:.0%} of the view")
            continue
        dd = dual_distance(scene, placed, axes, extent, eps)
        how = (f"plane=auto: {name} of the box the camera sees, {gap / diag:.2f} box diagonals out, "
               f"{extent[0]:.3g} x {extent[1]:.3g}, out of the camera's view, lighting {lit:.0%} of what it sees")
        return {"center": tuple(map(float, placed)), "axes": axes, "extent": extent, "dual_distance": dd, "how": how}
    raise InputError("plane=auto must find a side of the scene that lights what the camera sees from out of its view "
                     f"(a closed scene?), got {'; '.join(tried)}: give the plane, e.g. inside under the ceiling, "
                     "plane=CX,CY,CZ;NX,NY,NZ;UX,UY,UZ;WxH")


def _snapped(v, axes_idx) -> np.ndarray:
    """The axis among ``axes_idx`` nearest to ``v``, with its sign."""
    i = axes_idx[int(np.argmax([abs(v[j]) for j in axes_idx]))]
    w = np.zeros(3)
    w[i] = np.sign(v[i]) or 1.0
    return w


def _side_name(a) -> str:
    i = int(np.argmax(np.abs(a)))
    return f"the {'+' if a[i] > 0 else '-'}{'xyz'[i]} side"


def _content_scene(content, camera: Camera, size):
    """The shapes with the camera (no emitters): for placing and checking planes."""
    mi = mitsuba()
    d = {"type": "scene"}
    d.update(content(mi))
    return mi.load_dict(d)


def _check_lights_the_view(scene, points, normals, kw: dict, eps: float) -> None:
    """Refuse an explicit plane that lights none of what the camera sees (:func:`lit_fraction` over
    up to 600 of its points): one facing away from the scene, or hidden behind a surface."""
    sub = np.random.default_rng(0).choice(len(points), size=min(len(points), 600), replace=False)
    lit = lit_fraction(scene, points[sub], normals[sub], kw["center"], kw["axes"], kw["extent"], eps) if len(sub) else 0.0
    require(lit > 0, "plane lights none of what the camera sees (no seen surface faces it along an open line): "
                     "it faces away from the scene or lies behind a surface; turn NORMAL towards the scene or move it")


def _placer(content, camera: Camera, plane: str, label: str):
    """``(W, H) -> LightPlane keywords`` for ``plane`` (``auto`` or explicit), checked once per size."""
    explicit = None if plane == "auto" else parse_plane(plane)  # a bad plane is refused now
    cache: dict = {}

    def place(size) -> dict:
        size = tuple(int(v) for v in size)
        if size not in cache:
            scene = _content_scene(content, camera, size)
            if explicit is None:
                kw = auto_plane(scene, camera, size)
            else:
                kw = dict(explicit)
                P, N = _seen(scene, camera, size)
                diag = float(np.linalg.norm(P.max(0) - P.min(0))) if len(P) else 1.0
                eps = RAY_EPSILON * (diag or 1.0)
                _check_lights_the_view(scene, P, N, kw, eps)
                free = clearance(scene, kw["center"], kw["axes"], kw["extent"], eps)
                require(free > 4 * eps, f"plane must have free space behind it (against NORMAL) for the dual camera, "
                                        f"got a surface {free:.3g} behind it: move it or turn NORMAL")
                kw["dual_distance"] = dual_distance(scene, kw["center"], kw["axes"], kw["extent"], eps)
                if plane_in_view(scene, camera, size, kw["center"], kw["axes"], kw["extent"]):
                    warnings.warn(f"{label}: the camera sees the light plane: columns hold the dots seen directly "
                                  f"(bright, one pixel-sized spot per light, a high-rank part that the few sampled "
                                  f"rows and columns cannot predict)", SceneFileWarning, stacklevel=2)
                kw["how"] = f"plane={plane}"
            cache[size] = kw
        kw = dict(cache[size])
        kw.pop("how", None)
        return kw

    place.describe = lambda size: (place(size), cache[tuple(int(v) for v in size)]["how"])[1]
    return place


__all__ = ["scene_file_spec", "scene_dict_spec", "scene_reference", "is_scene_file_reference", "split_options",
           "parse_plane", "frame_of", "auto_plane", "plane_in_view", "lit_fraction", "camera_rays", "SceneFileWarning",
           "FILE_OPTIONS"]
