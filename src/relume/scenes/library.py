"""The built-in scenes: procedural geometry only, one effect of the paper's Figure 6 each.

Every grid scene shares one frame (y up, floor at ``y = 0``, objects within ``|x|, |z| <= 1``,
below the light plane of :mod:`relume.scenes.lightplane` at ``y = 2``) and one camera in front,
below the plane and looking slightly down, so the plane itself is out of view (only mirror
images of the dots are seen). ``marble`` has no light plane: its lights are laser spots on the
points its pixels see (``light_shape == (H, W)``).

Each :class:`SceneSpec` names the Mitsuba integrator that renders its columns and the one that
renders its rows (the dual setup, :mod:`relume.scenes.renderer`), with what each leaves out.
"""

from __future__ import annotations

from ..errors import InputError
from .spec import Camera, SceneSpec


FRONT = Camera(origin=(0.0, 1.0, 3.4), target=(0.0, 0.45, 0.0), fov=38.0)
#: Higher and steeper, for the floor's shadows (still below the plane and not seeing it).
ABOVE = Camera(origin=(0.0, 1.6, 2.6), target=(0.0, 0.1, 0.0), fov=40.0)


def _rgb(v):
    return {"type": "rgb", "value": list(v) if isinstance(v, (tuple, list)) else [v, v, v]}


def _diffuse(v):
    return {"type": "diffuse", "reflectance": _rgb(v)}


def _floor(mi, reflectance=0.7, half=1.6):
    T = mi.ScalarTransform4f
    return {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale(half), "bsdf": _diffuse(reflectance)}


def _box(mi, center, half, bsdf):
    T = mi.ScalarTransform4f
    return {"type": "cube", "to_world": T().translate(list(center)).scale(list(half)), "bsdf": bsdf}


def _sphere(center, radius, bsdf):
    return {"type": "sphere", "center": list(center), "radius": radius, "bsdf": bsdf}


GLASS = {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0}


def shadow_content(mi) -> dict:
    """A two-layer grille of thin bars and a fence of thin posts over a white floor."""
    T = mi.ScalarTransform4f
    shapes = {"floor": _floor(mi, 0.75)}
    white = _diffuse(0.8)
    n = 9
    for i in range(n):  # crossed bars at two heights: a fine, light-dependent shadow pattern
        t = -0.72 + 1.44 * i / (n - 1)
        shapes[f"bar_x{i}"] = _box(mi, (0.0, 0.78, t), (0.8, 0.012, 0.012), white)
        shapes[f"bar_z{i}"] = _box(mi, (t, 0.84, 0.0), (0.012, 0.012, 0.8), white)
    for i in range(7):  # thin vertical posts in front
        x = -0.6 + 0.2 * i
        shapes[f"post{i}"] = {"type": "cylinder", "radius": 0.015, "p0": [x, 0.0, 0.75], "p1": [x, 0.45, 0.75], "bsdf": white}
    shapes["ball"] = _sphere((0.35, 0.22, -0.25), 0.22, _diffuse((0.7, 0.6, 0.5)))
    shapes["block"] = {"type": "cube", "to_world": T().translate([-0.45, 0.15, -0.2]).rotate([0, 1, 0], 30).scale(0.15),
                       "bsdf": _diffuse((0.5, 0.6, 0.7))}
    return shapes


def interreflection_content(mi) -> dict:
    """An open box (no ceiling, no front) with red and green walls and white objects."""
    T = mi.ScalarTransform4f
    h = 1.0  # walls rise to the light plane (y = 2): nothing stands above it
    return {
        "floor": _box(mi, (0.0, -0.01, 0.0), (1.0, 0.01, 1.0), _diffuse(0.75)),
        "back": _box(mi, (0.0, h, -1.01), (1.0, h, 0.01), _diffuse(0.75)),
        "left": _box(mi, (-1.01, h, 0.0), (0.01, h, 1.0), _diffuse((0.75, 0.06, 0.05))),
        "right": _box(mi, (1.01, h, 0.0), (0.01, h, 1.0), _diffuse((0.08, 0.7, 0.1))),
        "tall": {"type": "cube", "to_world": T().translate([-0.35, 0.45, -0.3]).rotate([0, 1, 0], 20).scale([0.22, 0.45, 0.22]),
                 "bsdf": _diffuse(0.8)},
        "ball": _sphere((0.4, 0.3, 0.2), 0.3, _diffuse(0.8)),
    }


def caustic_content(mi) -> dict:
    """Glass spheres and a glass puck focusing light onto a diffuse floor, before a back wall."""
    T = mi.ScalarTransform4f
    return {
        "floor": _floor(mi, 0.7),
        "back": _box(mi, (0.0, 1.0, -1.01), (1.6, 1.0, 0.01), _diffuse(0.6)),
        "lens": _sphere((-0.4, 0.55, 0.0), 0.3, GLASS),
        "bead": _sphere((0.45, 0.4, -0.2), 0.2, GLASS),
        "puck": {"type": "cylinder", "radius": 0.22, "p0": [0.15, 0.5, 0.5], "p1": [0.15, 0.62, 0.5], "bsdf": GLASS},
        "puck_top": {"type": "disk", "to_world": T().translate([0.15, 0.62, 0.5]).rotate([1, 0, 0], -90).scale(0.22), "bsdf": GLASS},
        "puck_bottom": {"type": "disk", "to_world": T().translate([0.15, 0.5, 0.5]).rotate([1, 0, 0], 90).scale(0.22), "bsdf": GLASS},
    }


def general_content(mi) -> dict:
    """Glossy gold, glass, diffuse objects on a checkerboard floor, and a cube of fog."""
    T = mi.ScalarTransform4f
    floor = _floor(mi, 0.7)
    floor["bsdf"] = {"type": "diffuse", "reflectance": {"type": "checkerboard", "color0": _rgb(0.25), "color1": _rgb(0.75),
                                                          "to_uv": mi.ScalarTransform4f().scale([8, 8, 1])}}
    return {
        "floor": floor,
        "gold": _sphere((-0.5, 0.28, 0.05), 0.28, {"type": "roughconductor", "material": "Au", "alpha": 0.12}),
        "glass": _sphere((0.05, 0.25, 0.5), 0.25, GLASS),
        "block": {"type": "cube", "to_world": T().translate([0.55, 0.2, -0.35]).rotate([0, 1, 0], 35).scale(0.2),
                  "bsdf": _diffuse((0.2, 0.35, 0.7))},
        "fog": {"type": "cube", "to_world": T().translate([0.05, 0.3, -0.45]).scale([0.3, 0.3, 0.25]), "bsdf": {"type": "null"},
                "interior": {"type": "homogeneous", "albedo": _rgb((0.9, 0.85, 0.7)), "sigma_t": 4.0}},
    }


#: Id of marble's medium, shared by the slab and the laser spot that sits inside it.
MARBLE_MEDIUM = "marble_medium"
#: Marble's extinction coefficient (isotropic phase function, so the reduced one σt' is the same).
MARBLE_SIGMA_T = 8.0
#: Depth of the laser spot's patch: one transport mean free path, 1/σt', where the diffusion
#: theory of Jensen et al. 2001 (whose R_d Goesele et al. 2004 fit to such measurements) places
#: the source equivalent to a beam entering at the surface.
MARBLE_SPOT_DEPTH = 1.0 / MARBLE_SIGMA_T


def marble_content(mi) -> dict:
    """A slab of scattering material under a thin Lambertian diffuser skin, larger than the view.

    The top face is at ``y = 0``; light leaves through a diffuse transmitter (the dual setup's
    BSDF), spread over the hemisphere. The laser spots sit at :data:`MARBLE_SPOT_DEPTH` inside
    (the render module places them). The slab is homogeneous and three times wider than the view,
    so the transport from a spot to a pixel depends on their offset only, the same both ways:
    the matrix is symmetric within the Monte Carlo noise.
    """
    from ._difftrans import register

    T = mi.ScalarTransform4f
    medium = {"type": "homogeneous", "albedo": _rgb((0.97, 0.93, 0.85)), "sigma_t": MARBLE_SIGMA_T}
    return {
        MARBLE_MEDIUM: medium,
        "slab": {"type": "cube", "to_world": T().translate([0.0, -0.25, 0.0]).scale([1.5, 0.25, 1.5]),
                 "bsdf": {"type": register(), "transmittance": 1.0}, "interior": {"type": "ref", "id": MARBLE_MEDIUM}},
    }


_NO_DELTA_COLUMN = ("path tracer with next-event estimation to the dot: every path (no delta surfaces in the scene); "
                    "Russian roulette off, max_depth {d}")
_PTRACER_ROW = ("dual light tracer (ptracer) from the pixel's laser to the diffuser: every surface path up to the depth, "
                "including paths through delta glass on either side; it does not see participating media (a medium's "
                "null boundary is treated as empty space)")

SCENES: dict[str, SceneSpec] = {}


def _add(spec: SceneSpec) -> None:
    SCENES[spec.name] = spec


_add(SceneSpec(
    name="shadow", summary="fine occluders (a grille of bars, thin posts) casting detailed shadows on a white floor",
    content=shadow_content, camera=ABOVE,
    column_integrator={"type": "path", "max_depth": 3, "rr_depth": 3},
    row_integrator={"type": "ptracer", "max_depth": 4, "rr_depth": 4},
    column_estimator=_NO_DELTA_COLUMN.format(d=3) + " (direct light and one bounce)",
    row_estimator=_PTRACER_ROW, tags=("shadow",)))
_add(SceneSpec(
    name="interreflection", summary="an open box with red and green walls: strong colour bleeding",
    content=interreflection_content, camera=FRONT,
    column_integrator={"type": "path", "max_depth": 6, "rr_depth": 6},
    row_integrator={"type": "ptracer", "max_depth": 7, "rr_depth": 7},
    column_estimator=_NO_DELTA_COLUMN.format(d=6) + " (up to five bounces)",
    row_estimator=_PTRACER_ROW, tags=("interreflection",)))
_add(SceneSpec(
    name="caustic", summary="glass spheres and a glass puck focusing light into caustics on a diffuse floor",
    content=caustic_content, camera=FRONT,
    column_integrator={"type": "ptracer", "max_depth": 8, "rr_depth": 8},
    glass_view_integrator={"type": "path", "max_depth": 8, "rr_depth": 8},
    row_integrator={"type": "ptracer", "max_depth": 9, "rr_depth": 9},
    column_estimator=("a mix by pixel: where the pixel sees a diffuse surface first, the light tracer (ptracer) from the "
                      "dot, connected to the camera at every non-delta vertex (caustics and diffuse paths); where it sees "
                      "glass first, the path tracer with next-event estimation (what is seen through and mirrored in the "
                      "glass, lit directly or after diffuse bounces), blended by the pixel's glass coverage (4x4 rays). "
                      "Left out: caustics seen through glass (dot -> glass -> diffuse -> glass -> camera), which the path "
                      "tracer reaches only by rare BSDF hits of the tiny dot"),
    row_estimator=_PTRACER_ROW + "; so rows also hold the caustics seen through glass that columns leave out",
    tags=("caustic",)))
_add(SceneSpec(
    name="general", summary="glossy gold, glass, diffuse objects on a checkerboard and a cube of fog",
    content=general_content, camera=FRONT,
    column_integrator={"type": "volpath", "max_depth": 8, "rr_depth": 8},
    row_integrator={"type": "ptracer", "max_depth": 9, "rr_depth": 9},
    column_estimator=("volumetric path tracer with next-event estimation to the dot: diffuse, glossy, glass-seen and fog "
                      "paths; caustics (dot -> glass -> diffuse) are reached only by a BSDF-sampled hit of the tiny dot, "
                      "so they are nearly absent and, where found, noisy"),
    row_estimator=_PTRACER_ROW + "; so rows hold the caustics but not the fog's scattering", tags=("general",)))
_add(SceneSpec(
    name="marble", summary="a slab of scattering material seen from above, lit by a laser spot (symmetric transport)",
    content=marble_content, camera=Camera(origin=(0.0, 2.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov=32.0),
    column_integrator={"type": "volpath", "max_depth": 48, "rr_depth": 48},
    row_integrator=None,
    column_estimator=("volumetric path tracer; the laser beam entering at the point pixel j sees is modelled by the "
                      "diffusion theory's equivalent source: a unit-power Lambertian patch (pixel j's footprint) one "
                      "transport mean free path (1/8) under the top face, emitting down into the slab, reached by "
                      "next-event estimation from every scattering vertex; multiple scattering up to depth 48; light "
                      "leaves through a Lambertian skin (no Fresnel). Left out: the beam's first mean free path, i.e. "
                      "the single-scattering spike where entry and exit coincide (not part of R_d, and a pixel-sized "
                      "delta on the diagonal that no sampled column predicts)"),
    row_estimator="rows are columns: in the homogeneous slab, larger than the view, T[p, j] depends on the offset of p and j only",
    symmetric=True, tags=("subsurface",), spot_depth=MARBLE_SPOT_DEPTH))


def scene_version(spec: SceneSpec) -> str:
    """A short hash of everything that defines a scene's renders (geometry code, camera,
    integrators), so cached ground truth of an older version of a scene is not reused."""
    import hashlib
    import inspect

    if spec.version is not None:
        return spec.version
    text = "|".join([inspect.getsource(spec.content), repr(spec.camera), repr(spec.column_integrator),
                     repr(spec.row_integrator), repr(spec.glass_view_integrator)]
                    + ([] if spec.spot_depth is None else [repr(spec.spot_depth)]))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def get_scene(name: str) -> SceneSpec:
    """The scene called ``name``, or a Mitsuba scene file's reference ``PATH[,plane=...,keep_emitters=1]``
    (:func:`relume.scenes.files.scene_file_spec`); InputError listing the names otherwise."""
    if name in SCENES:
        return SCENES[name]
    from .files import is_scene_file_reference, scene_file_spec

    if is_scene_file_reference(name):
        return scene_file_spec(name)
    raise InputError(f"scene must be one of {', '.join(SCENES)} or a Mitsuba scene file (.xml) that exists, got {name!r}")
