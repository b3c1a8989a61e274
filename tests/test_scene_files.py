"""Mitsuba 3 scene files on the virtual rig (issue 15): the rig from a file and from a dictionary,
the camera and emitters taken from the file, ``plane=auto`` and explicit planes, rows by
reciprocity against columns, the errors (one line naming the file), and render -> acquire ->
relight end to end.

Every scene is written here into a temporary folder: XML with built-in shapes, one ``.obj`` mesh
and one bitmap texture (PNG, by Pillow) in a subfolder, named relative to the file. Tolerances come
from measured noise, as in tests/test_mitsuba_rig.py.
"""

from __future__ import annotations

import hashlib
import json
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("mitsuba")

from relume.cli import app  # noqa: E402
from relume.capture.rigs.mitsuba import MitsubaRig  # noqa: E402
from relume.capture.rigs.registry import open_rig  # noqa: E402
from relume.errors import InputError  # noqa: E402
from relume.scenes.files import (SceneFileWarning, parse_plane, plane_in_view,  # noqa: E402
                                 scene_file_spec, split_options)

W, H = 16, 12
LIGHTS = (4, 4)

SENSOR = """
    <sensor type="{sensor}">
        {fov}
        <transform name="to_world"><lookat origin="0, 1.3, 3.0" target="0, 0.3, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="20"/><integer name="height" value="15"/></film>
    </sensor>"""

#: What each sensor type needs (the perspective camera's field of view; a thin lens's aperture).
SENSOR_FIELDS = {"perspective": '<float name="fov" value="40"/>', "orthographic": "",
                 "thinlens": '<float name="fov" value="40"/><float name="aperture_radius" value="0.05"/>'}

SCENE = """<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    {sensor}
    <bsdf type="diffuse" id="grey"><rgb name="reflectance" value="0.6, 0.6, 0.6"/></bsdf>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="1.2"/></transform>
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance"><string name="filename" value="{texture}"/></texture>
        </bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.4" y="0.3" z="0"/><float name="radius" value="0.3"/>
        <bsdf type="roughconductor"><string name="material" value="Au"/><float name="alpha" value="0.2"/></bsdf>
    </shape>
    <shape type="obj">
        <string name="filename" value="meshes/pyramid.obj"/>
        <transform name="to_world"><translate x="-0.5" y="0" z="0.1"/></transform>
        <ref id="grey"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><translate x="0" y="0.1" z="-0.6"/><scale value="0.1"/></transform>
        <ref id="grey"/>
        <emitter type="area"><rgb name="radiance" value="3, 3, 3"/></emitter>
    </shape>
    {extra}
</scene>
"""

PYRAMID = """v -0.25 0 -0.25
v 0.25 0 -0.25
v 0.25 0 0.25
v -0.25 0 0.25
v 0 0.5 0
f 1 2 5
f 2 3 5
f 3 4 5
f 4 1 5
"""


def write_scene(folder, *, sensor="perspective", texture="textures/checker.png", extra="", name="scene.xml"):
    """A small scene in ``folder``: textured floor, rough gold sphere, an .obj pyramid, a glowing cube."""
    from PIL import Image

    (folder / "textures").mkdir(exist_ok=True)
    (folder / "meshes").mkdir(exist_ok=True)
    checker = (np.indices((8, 8)).sum(0) % 2 * 180 + 40).astype(np.uint8)
    Image.fromarray(np.stack([checker] * 3, -1)).save(folder / "textures" / "checker.png")
    (folder / "meshes" / "pyramid.obj").write_text(PYRAMID)
    path = folder / name
    path.write_text(SCENE.format(sensor=SENSOR.format(sensor=sensor, fov=SENSOR_FIELDS[sensor]), texture=texture, extra=extra))
    return path


@pytest.fixture(scope="module")
def scene_path(tmp_path_factory):
    return write_scene(tmp_path_factory.mktemp("user-scene"))


@pytest.fixture(scope="module")
def rig(scene_path):
    return MitsubaRig.from_file(scene_path, size=(W, H), lights=LIGHTS, spp=8, seed=0)


def digest(folder):
    return {p.name: hashlib.sha1(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_rig_from_a_file_takes_its_camera_and_drops_its_emitters(scene_path, rig):
    before = digest(scene_path.parent)
    assert rig.image_shape == (H, W, 3) and rig.light_shape == (LIGHTS[1], LIGHTS[0])
    spec = rig.renderer.spec
    assert spec.camera.film == (20, 15) and abs(spec.camera.fov - 40) < 1e-4
    assert np.allclose(spec.camera.origin, (0, 1.3, 3.0), atol=1e-5)
    assert spec.column_integrator["max_depth"] == 3 and spec.row_integrator["max_depth"] == 4
    c, r = rig.columns([0, 15]), rig.rows([5 * W + 8])
    assert c.shape == (2, H, W, 3) and r.shape == (1, 3, LIGHTS[1], LIGHTS[0])
    assert np.all(np.isfinite(c)) and c.min() >= 0 and c.sum() > 0 and r.sum() > 0
    # the glowing cube's emitter is gone: the dots are the only light (an unlit scene would be black)
    content = spec.content(__import__("relume.scenes._mitsuba", fromlist=["mitsuba"]).mitsuba())
    assert not any(s.is_emitter() for s in content.values())
    assert MitsubaRig.from_file(scene_path, lights=LIGHTS).image_shape == (15, 20, 3)  # the film's size by default
    assert digest(scene_path.parent) == before  # the user's files are only read


def test_auto_plane_is_above_the_box_and_out_of_view(scene_path, rig):
    r = rig.renderer
    plane = r.plane
    assert np.allclose(plane.frame[:, 2], (0, -1, 0))  # facing down at the scene
    top = 0.6  # the pyramid's apex (0.5) and the sphere's top (0.6) are the highest points
    assert plane.origin[1] > top
    corners = plane.positions().reshape(-1, 3)
    w, h = plane.size
    assert w >= 2.3 and h >= 1.2  # covers the floor's width and what the camera sees of its depth
    scene = r._column_scene()[0]
    assert not plane_in_view(scene, r.spec.camera, r.size, plane.origin, plane.axes, plane.size)
    assert plane_in_view(scene, r.spec.camera, r.size, (0, 0.5, 1.0), ((1, 0, 0), (0, 0, 1), (0, -1, 0)), (2, 2))
    assert corners[:, 1].min() > top and plane.dual_distance > 0
    # the image seen by the camera is lit by the plane (every column adds up to light on the floor)
    assert rig.columns(np.arange(rig.n_lights)).sum(axis=(1, 2, 3)).min() > 0


def test_rows_by_reciprocity_match_columns(rig, scene_path):
    """Rows rendered by the dual setup agree with rows cut from every column, within 2σ of the noise."""
    other = MitsubaRig.from_file(scene_path, size=(W, H), lights=LIGHTS, spp=8, seed=1)
    n = rig.n_lights
    pixels = np.array([6 * W + 8, 9 * W + 4, 8 * W + 12, 10 * W + 6])
    full = [np.moveaxis(x.columns(np.arange(n)), 0, -1)[pixels // W, pixels % W] for x in (rig, other)]  # (k, C, n)
    rows = [x.rows(pixels).reshape(full[0].shape) for x in (rig, other)]

    def noise(a, b):
        return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))

    bound = 2 * np.hypot(noise(*rows), noise(*full))
    err = float(np.linalg.norm(rows[0] - full[0]) / np.linalg.norm(full[0]))
    assert err <= bound, (err, bound)
    assert abs(rows[0].sum() / full[0].sum() - 1) < bound


def test_explicit_plane_and_spec_parsing(scene_path):
    text = f"{scene_path},lights=4x4,plane=0,1.5,0;0,-1,0;0,0,-1;2x1.5,size=16x12,spp=2"
    path, opts = split_options(text, ("lights", "size", "spp", "seed", "plane", "keep_emitters"), label="rig")
    assert path == str(scene_path) and opts["plane"] == "0,1.5,0;0,-1,0;0,0,-1;2x1.5" and opts["size"] == "16x12"
    opened = open_rig("scene:" + text)
    lp = opened.description["light_plane"]
    # square cells of side max(2/4, 1.5/4): the 4x4 grid is 2 x 2, covering the 2 x 1.5 asked for
    assert lp["center"] == [0, 1.5, 0] and lp["extent"] == [2, 2] and lp["axes"][2] == [0, -1, 0]
    assert lp["dot_side"] == pytest.approx(0.5)
    assert opened.light_positions.shape == (4, 4, 3) and np.allclose(opened.light_positions[..., 1], 1.5)
    assert opened.light_positions[0, 0, 2] < opened.light_positions[-1, 0, 2]  # UP -z: the first row at the back
    kw = parse_plane("0 1 0;0 -1 0;1 0 0;1x1")
    assert np.allclose(np.cross(kw["axes"][0], kw["axes"][1]), kw["axes"][2])  # right-handed
    for bad, needle in (("0,1,0;0,-1,0;2x2", "CENTER;NORMAL;UP"), ("0,1;0,-1,0;0,0,1;2x2", "CENTER"),
                        ("0,1,0;0,-1,0;0,-2,0;2x2", "parallel"), ("0,1,0;0,-1,0;0,0,1;2x0", "WIDTHxHEIGHT"),
                        ("0,1,0;0,0,0;0,0,1;2x2", "NORMAL")):
        with pytest.raises(InputError, match=needle):
            parse_plane(bad)
    with pytest.raises(InputError, match="must be used with a scene file"):
        open_rig("scene:shadow,plane=auto")


def test_keep_emitters_adds_a_constant_ambient_term(scene_path, rig):
    kept = MitsubaRig.from_file(scene_path, size=(W, H), lights=LIGHTS, spp=8, seed=0, keep_emitters=True)
    ambient = kept.renderer.ambient_image()
    assert ambient.sum() > 0
    assert np.allclose(kept.columns([3])[0], rig.columns([3])[0] + ambient, rtol=1e-3, atol=1e-6)
    p = 6 * W + 8
    assert np.allclose(kept.rows([p])[0] - rig.rows([p])[0], ambient[6, 8][:, None, None], rtol=1e-3, atol=1e-5)


def test_patterns_on_a_scene_files_plane_with_its_emitters_kept(scene_path):
    """The file's plane (its own frame) as one textured emitter: one lit texel renders that dot's
    column (the emitter samples its texture by value: the same paths, one seed), the kept emitters'
    term once per unit of the pattern's power; one lit pixel of a pixel pattern is that pixel's row."""
    kept = MitsubaRig.from_file(scene_path, size=(W, H), lights=LIGHTS, spp=8, seed=0, keep_emitters=True)
    X = np.zeros((1, LIGHTS[1], LIGHTS[0]), np.float32)
    X[0, 1, 2] = 2.0
    col = kept.columns([1 * LIGHTS[0] + 2])[0]  # the dot's image plus the ambient term
    ambient = kept.renderer.ambient_image()
    got = kept.patterns(X)[0]
    assert np.allclose(got, 2 * col, rtol=1e-3, atol=1e-6)  # tolerances of the keep_emitters test
    assert not np.allclose(got, 2 * col - ambient, rtol=1e-3, atol=1e-6)  # the term counted once would show
    Y = np.zeros((1, H, W), np.float32)
    Y[0, 6, 8] = 1.0
    assert np.allclose(kept.pixel_patterns(Y)[0], kept.rows([6 * W + 8])[0], rtol=1e-3, atol=1e-5)
    assert np.allclose(kept.pixel_patterns(3 * Y)[0], 3 * kept.rows([6 * W + 8])[0], rtol=1e-3, atol=1e-5)


def test_warnings_for_media_and_delta_lights_kept(tmp_path):
    medium = """<shape type="cube"><transform name="to_world"><translate y="0.3"/><scale value="0.2"/></transform>
        <bsdf type="null"/><medium type="homogeneous" name="interior"><float name="sigma_t" value="2"/></medium></shape>
        <emitter type="point"><point name="position" x="0" y="2" z="1"/></emitter>"""
    path = write_scene(tmp_path, extra=medium)
    with pytest.warns(SceneFileWarning, match="participating media"):
        spec = scene_file_spec(str(path))
    assert spec.column_integrator["type"] == "volpath"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene_file_spec(f"{path},keep_emitters=1")
    assert any("delta lights (PointLight)" in str(w.message) for w in caught)


CLOSED_ROOM = """<scene version="3.0.0">
    <sensor type="perspective"><float name="fov" value="90"/>
        <transform name="to_world"><lookat origin="0, 0, 0.9" target="0, 0, -1" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="6"/></film></sensor>
    <shape type="cube"><bsdf type="diffuse"/></shape>
    <shape type="sphere"><point name="center" x="0" y="-0.6" z="-0.3"/><float name="radius" value="0.3"/></shape>
</scene>"""


def test_auto_plane_in_a_closed_room(tmp_path, scene_path):
    """A room the camera stands in, against a wall: no side lights the view from out of it: one line.
    A room the camera looks down into from high: the plane goes inside, under the ceiling."""
    path = tmp_path / "room.xml"
    path.write_text(CLOSED_ROOM)
    rig = MitsubaRig.from_file(path, lights=(2, 2), spp=1)
    with pytest.raises(InputError, match="plane=auto must find a side .* closed scene"):
        rig.image_shape
    explicit = MitsubaRig.from_file(path, lights=(2, 2), spp=1, plane="0,0.9,0;0,-1,0;0,0,-1;1.6x1.6")
    with pytest.warns(SceneFileWarning, match="the camera sees the light plane"):
        assert explicit.light_shape == (2, 2)
    assert 0 < explicit.renderer.plane.dual_distance <= 0.05  # half the 0.1 left under the ceiling
    big = write_scene(tmp_path, name="big_room.xml",
                      extra='<shape type="cube"><transform name="to_world"><scale value="5"/></transform><ref id="grey"/></shape>')
    plane = MitsubaRig.from_file(big, size=(8, 6), lights=(2, 2), spp=1).renderer.plane
    assert 0.6 < plane.origin[1] < 5 and np.allclose(plane.frame[:, 2], (0, -1, 0))  # inside, over the objects


def _one_line(res, *needles):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relume: error:"), res.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize("case", ["missing-texture", "missing-mesh", "syntax", "plugin", "orthographic", "thinlens", "no-file"])
def test_bad_scene_files_give_one_line_naming_the_file(tmp_path, case):
    if case == "missing-texture":
        path, needle = write_scene(tmp_path, texture="textures/nope.png"), "nope.png"
    elif case == "missing-mesh":
        path = write_scene(tmp_path)
        path.write_text(path.read_text().replace("meshes/pyramid.obj", "meshes/gone.obj"))
        needle = "gone.obj"
    elif case == "syntax":
        path = write_scene(tmp_path)
        path.write_text(path.read_text().replace("</scene>", "</scen>"))
        needle = "valid XML"
    elif case == "plugin":
        path, needle = write_scene(tmp_path, extra='<shape type="teapotx"/>'), "teapotx"
    elif case in ("orthographic", "thinlens"):
        path, needle = write_scene(tmp_path, sensor=case), "sensor must be perspective"
    else:
        path, needle = tmp_path / "absent.xml", "no such file"
    before = digest(tmp_path)
    runner = CliRunner()
    res = runner.invoke(app, ["scene", "render", str(path), "--size", "8x6", "--lights", "2x2", "--spp", "1",
                              "-o", str(tmp_path / "gt.npz")])
    _one_line(res, needle, path.name)
    res = runner.invoke(app, ["acquire", "--rig", f"scene:{path},size=8x6,lights=2x2", "-o", str(tmp_path / "m.zarr")])
    _one_line(res, needle, path.name)
    assert digest(tmp_path) == before  # nothing written, nothing changed


BAD_PLANES = {
    "size 1e-30": ("0,1.5,0;0,-1,0;0,0,-1;1e-30x1e-30", "WIDTHxHEIGHT must be two numbers in [1e-06, 1e+06]"),
    "size 1e30": ("0,1.5,0;0,-1,0;0,0,-1;1e30x2", "WIDTHxHEIGHT must be two numbers in [1e-06, 1e+06]"),
    "centre 1e300": ("1e300,1.5,0;0,-1,0;0,0,-1;2x2", "CENTER must be three numbers of at most 1e+06"),
    "centre z 1e7": ("0,1.5,1e7;0,-1,0;0,0,-1;2x2", "CENTER must be three numbers of at most 1e+06"),
    "facing away": ("0,1.5,0;0,1,0;0,0,-1;2x2", "lights none of what the camera sees"),
    "under the floor": ("0,-0.5,0;0,1,0;0,0,-1;2x2", "lights none of what the camera sees"),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANES))
def test_a_plane_that_cannot_light_the_scene_is_one_line_before_rendering(scene_path, tmp_path, case):
    plane, needle = BAD_PLANES[case]
    runner = CliRunner()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow in a cast on the way
        res = runner.invoke(app, ["scene", "render", str(scene_path), "--size", "8x6", "--lights", "2x2", "--spp", "1",
                                  "--plane", plane, "-o", str(tmp_path / "gt.npz")])
    _one_line(res, needle)
    res = runner.invoke(app, ["acquire", "--rig", f"scene:{scene_path},size=8x6,lights=2x2,plane={plane}",
                              "-o", str(tmp_path / "m.zarr")])
    _one_line(res, needle)
    assert list(tmp_path.iterdir()) == []  # no dataset, no partial store, no model


def test_render_acquire_relight_end_to_end(scene_path, tmp_path):
    runner = CliRunner()
    gt = tmp_path / "gt.npz"
    res = runner.invoke(app, ["scene", "render", str(scene_path), "--lights", "4x4", "--size", "16x12", "--spp", "4",
                              "-o", str(gt)])
    assert res.exit_code == 0, res.output
    spec = f"scene:{scene_path},lights=4x4,size=16x12,spp=4"
    model = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", spec, "--truth", str(gt), "--batch", "3", "--max-samples", "3",
                              "--gamma", "paper", "-o", str(model), "--json"])
    assert res.exit_code == 0, res.output
    record = json.loads(res.stdout)
    # 3 + 3 of a 4x4-light matrix: too few for a small error; this checks the pipeline runs end to end
    assert record["rows"] == 3 and record["cols"] == 3 and np.isfinite(record["relative_error"]) and record["relative_error"] > 0
    out = tmp_path / "relit.exr"
    res = runner.invoke(app, ["render", str(model), "--light", "0.3,0.6", "-o", str(out)])
    assert res.exit_code == 0, res.output
    from relume.io.images import read_image

    img = read_image(out)
    assert img.shape[:2] == (12, 16) and np.isfinite(img).all() and img.sum() > 0
    res = runner.invoke(app, ["scene", "preview", str(scene_path), "--lights", "4x4", "--size", "16x12", "--spp", "1",
                              "-o", str(tmp_path / "p.png")])
    assert res.exit_code == 0, res.output
    from PIL import Image

    png = np.asarray(Image.open(tmp_path / "p.png"))
    assert png.shape == (12, 3 * 16 + 4, 3)  # all | centre | plane overview
    from relume.scenes.preview import DOT_RGB, OUTLINE_RGB

    overview = png[:, 2 * 16 + 4:]
    for colour in (OUTLINE_RGB, DOT_RGB):  # the plane's outline and its dots are drawn in the overview
        assert (overview == colour).all(axis=-1).any()
    res = runner.invoke(app, ["scene", "preview", "shadow", "--plane", "auto", "-o", str(tmp_path / "q.png")])
    _one_line(res, "--plane")


def test_rig_from_a_dictionary_cornell_box():
    import mitsuba as mi

    d = mi.cornell_box()
    rig = MitsubaRig.from_dict(d, size=(W, H), lights=(2, 2), spp=4)
    assert "emitter" in d["light"]  # the dictionary is not changed
    plane = rig.renderer.plane
    scene = rig.renderer._column_scene()[0]
    assert not plane_in_view(scene, rig.renderer.spec.camera, rig.size, plane.origin, plane.axes, plane.size)
    assert plane.origin[2] > 3.9  # the open front: behind the camera, facing the box
    assert rig.columns([0]).sum() > 0 and rig.rows([6 * W + 8]).sum() > 0


def test_a_bad_scene_file_is_one_line_in_a_fresh_process(tmp_path):
    """The renderer's variant line is printed before the first render, not when Mitsuba loads: a
    bad scene file in a new process (where Mitsuba loads first) is still one line."""
    import subprocess
    import sys

    path = write_scene(tmp_path, extra='<shape type="teapotx"/>')
    r = subprocess.run([sys.executable, "-m", "relume.cli", "scene", "render", str(path), "--size", "8x6", "--lights", "2x2",
                        "--spp", "1", "-o", str(tmp_path / "gt.npz")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stderr.startswith("relume: error:"), r.stderr
    assert "teapotx" in r.stderr
