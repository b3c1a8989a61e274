"""The viewer in a real browser: headless Chromium (apt ``chromium``) driven by playwright.

The page's linear values, read back from its float framebuffer (``window.relume.debug.linear``),
match ``relume render`` of the same model (:func:`relume.lighting.jobs.relight_to_image`, the
function behind the command, written to EXR and read back) within 1e-3 relative (eq 15's norm
ratio): the half-float measured columns contribute below 2e-4 (docs/viewer.md). One browser for
the module; the pages are served by ``relume view``'s server and, for the export, by a plain static
file server.
"""

from __future__ import annotations

import functools
import http.server
import threading
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
#: The flags that work headless here (shared/ECOSYSTEM.md): software WebGL2 (ANGLE on SwiftShader).
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader"]
#: The viewer's promise against relume render (eq 15 norm ratio; the half-float columns' share is measured in docs/viewer.md).
TOLERANCE = 1e-3

if not CHROMIUM.exists():
    pytest.skip(f"the browser tests need Chromium at {CHROMIUM} (make env installs it with apt-get when root)", allow_module_level=True)
from playwright import sync_api  # noqa: E402 - the test extra installs it; only a missing browser skips


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a, np.float64) - b) / np.linalg.norm(b))


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def _serve(server):
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return f"http://127.0.0.1:{server.server_address[1]}/"


def symmetric_model():
    """A symmetric (subsurface) model, one set of coefficients per channel: 7x6 px, lights = pixels."""
    from test_viewer import symmetric_model as made  # the one tests/test_viewer.py checks the packing of

    return made()


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """Models, their stores and exports, and the URLs serving them."""
    from relume.capture.rigs import MatrixRig
    from relume.capture.sampling import uniform_random_samples
    from relume.core.linalg import Truncation
    from relume.core.method import fit
    from relume.evaluation.synthetic import synthetic_transport
    from relume.io.datasets import save_dataset
    from relume.io.models import save_model
    from relume.viewer import export_web
    from relume.viewer.export import load_packed
    from relume.viewer.server import make_server

    folder = tmp_path_factory.mktemp("viewer-browser")
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=3)
    grid = fit(uniform_random_samples(MatrixRig(T), 20, seed=1), gamma=0.25, truncation=Truncation("relative", 1e-6))
    save_model(folder / "grid.zarr", grid)
    noise = np.random.default_rng(5).standard_normal(T.shape).astype(np.float32)
    save_dataset(folder / "truth.npz", T * (1 + np.float32(0.05) * noise) ** 2)  # a truth the model misses by ~10 %
    TL = synthetic_transport(image_shape=(10, 12, 3), light_shape=(30,), rank=5, seed=2)
    dome = fit(uniform_random_samples(MatrixRig(TL), 12, seed=0), gamma=0.5, truncation=Truncation("relative", 1e-6))
    save_model(folder / "dome.zarr", dome)
    sym = symmetric_model()
    save_model(folder / "sym.zarr", sym)
    export_web(folder / "grid.zarr", folder / "web")
    export_web(folder / "dome.zarr", folder / "dome-web")
    export_web(folder / "sym.zarr", folder / "sym-web")
    TG = synthetic_transport(image_shape=(6, 8, 1), light_shape=(5, 4), rank=3, seed=1)
    grey = fit(uniform_random_samples(MatrixRig(TG), 8, seed=0), gamma=0.5, truncation=Truncation("relative", 1e-6))
    save_model(folder / "grey.zarr", grey)
    export_web(folder / "grey.zarr", folder / "grey-web")
    from relume.core.interpolation import interpolation_model, light_coordinates

    flat = T.reshape(12 * 16 * 3, 80)
    lights = np.array([0, 9, 33, 44, 70, 79, 15, 62])
    interp = interpolation_model(flat[:, lights], lights, (12, 16, 3), (8, 10), light_coordinates((8, 10)), estimate=False)
    save_model(folder / "interp.zarr", interp)
    export_web(folder / "interp.zarr", folder / "interp-web")
    servers = [make_server(load_packed(folder / "grid.zarr", truth=folder / "truth.npz"), port=0)]
    urls = {"view": _serve(servers[0])}
    for name in ("web", "dome-web", "sym-web", "grey-web", "interp-web"):
        servers.append(http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(folder / name))))
        urls[name] = _serve(servers[-1])
    yield {"folder": folder, "urls": urls, "grid": grid, "dome": dome, "sym": sym, "grey": grey, "interp": interp}
    for s in servers:
        s.shutdown()
        s.server_close()


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
        yield b
        b.close()


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(url)
    page.evaluate("window.relume.debug.ready")
    return page, errors


@pytest.fixture(scope="module")
def pages(browser, site):
    opened = {name: open_page(browser, url) for name, url in site["urls"].items()}
    yield opened
    for page, _ in opened.values():
        page.close()


def linear(page, shape):
    return np.array(page.evaluate("window.relume.debug.linear()"), dtype=np.float32).reshape(shape)


def rendered(site, name, tmp_path, **lighting):
    """``relume render`` of a stored model to EXR, read back."""
    from relume.io.images import read_exr
    from relume.lighting.jobs import Lighting, relight_to_image

    out = tmp_path / f"r{len(list(tmp_path.iterdir()))}.exr"
    relight_to_image(site["folder"] / name, Lighting(**lighting), out)
    return read_exr(out)


def point(x, y, color=(1.0,)):
    from relume.lighting.lights import PointLight

    return PointLight(x, y, tuple(color))


CASES = {
    "grid light": [dict(x=0.25, y=0.1875)],
    "off-grid light": [dict(x=0.31, y=0.57)],
    "two coloured lights": [dict(x=0.1, y=0.9, color=[1, 0.5, 0.2]), dict(x=0.7, y=0.2, color=[0.1, 1, 2])],
}


@pytest.mark.parametrize("where", ["view", "web"])
def test_linear_values_match_relume_render(pages, site, tmp_path, where):
    page, errors = pages[where]
    shape = site["grid"].image_shape
    for name, lights in CASES.items():
        page.evaluate("l => window.relume.debug.setLights(l)", lights)
        want = rendered(site, "grid.zarr", tmp_path, lights=tuple(point(l["x"], l["y"], l.get("color", [1.0])) for l in lights))
        got = linear(page, shape)
        assert rel(got, want) < TOLERANCE, name
        assert np.abs(got - want).max() < TOLERANCE * np.abs(want).max(), name
    assert page.evaluate("window.relume.debug.renderer()")
    assert errors == []


def test_painted_pattern_matches_relume_render_of_it(pages, site, tmp_path):
    from relume.io.images import write_exr

    page, errors = pages["view"]
    page.evaluate("window.relume.debug.setLights([])")
    page.check("#brush")
    box = page.locator("#plane").bounding_box()
    page.mouse.move(box["x"] + 0.3 * box["width"], box["y"] + 0.4 * box["height"])
    page.mouse.down()
    page.mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.5 * box["height"], steps=5)
    page.mouse.up()
    page.uncheck("#brush")
    page.evaluate("window.relume.debug.idle()")
    pat = page.evaluate("window.relume.debug.pattern()")
    grid = np.array(pat["data"], dtype=np.float32).reshape(pat["h"], pat["w"], pat["k"])
    assert (pat["h"], pat["w"]) == (8, 10) and 3 <= np.count_nonzero(grid[:, :, 0]) < 80
    write_exr(tmp_path / "pattern.exr", grid)
    want = rendered(site, "grid.zarr", tmp_path, pattern=str(tmp_path / "pattern.exr"))
    assert rel(linear(page, site["grid"].image_shape), want) < TOLERANCE
    assert errors == []


def test_dragging_in_the_widget_moves_the_light(pages, site, tmp_path):
    page, errors = pages["web"]
    page.evaluate("window.relume.debug.setLights([{x: 0.5, y: 0.5}])")
    before = linear(page, site["grid"].image_shape)
    box = page.locator("#plane").bounding_box()
    page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
    page.mouse.down()
    page.mouse.move(box["x"] + 0.8 * box["width"], box["y"] + 0.25 * box["height"], steps=8)
    page.mouse.up()
    page.evaluate("window.relume.debug.idle()")
    light = page.evaluate("window.relume.debug.lightsState()")[0]
    px = 1.0 / box["width"]  # one CSS pixel of the widget
    assert abs(light["x"] - 0.8) < 2 * px and abs(light["y"] - 0.25) < 2 * px
    got = linear(page, site["grid"].image_shape)
    assert rel(got, before) > 0.05  # the image followed the light
    want = rendered(site, "grid.zarr", tmp_path, lights=(point(light["x"], light["y"]),))
    assert rel(got, want) < TOLERANCE
    assert errors == []


def test_light_list_model(pages, site, tmp_path):
    from relume.lighting.lights import IndexLight

    page, errors = pages["dome-web"]
    sampled = int(site["dome"].lights[0])
    lights = [dict(index=4, color=[0.3, 1.0, 2.0]), dict(index=sampled)]
    page.evaluate("l => window.relume.debug.setLights(l)", lights)
    want = rendered(site, "dome.zarr", tmp_path, indices=(IndexLight(4, (0.3, 1.0, 2.0)), IndexLight(sampled)))
    assert rel(linear(page, site["dome"].image_shape), want) < TOLERANCE
    assert len(page.evaluate("window.relume.state.man.light_positions")) == 30
    assert errors == []


def test_truth_error_and_tone_maps_match_relume(pages, site, tmp_path):
    from relume.io.datasets import load_dataset
    from relume.io.images import tone_map
    from relume.lighting.jobs import compare_lighting
    from relume.lighting.lights import point_lights_vector

    page, errors = pages["view"]
    page.evaluate("window.relume.debug.setLights([{x: 0.31, y: 0.57}])")
    page.evaluate("window.relume.debug.idle()")
    model = site["grid"]
    truth = load_dataset(site["folder"] / "truth.npz")
    cmp = compare_lighting(model, np.asarray(truth.T), point_lights_vector([point(0.31, 0.57)], model.light_shape, 3))
    img = linear(page, model.image_shape)
    # eq 15 over the unsampled pixels moves by at most |relit_page - relit| / |truth| (triangle inequality)
    unsampled = np.ones(model.image_shape[:2], bool)
    unsampled.reshape(-1)[model.pixels] = False
    slack = np.linalg.norm(img - cmp.relit) / np.linalg.norm(cmp.truth[unsampled])
    got = page.evaluate("window.relume.debug.error()")
    assert cmp.relative_error > 0.01 and abs(got - cmp.relative_error) <= slack * (1 + 1e-3) + 1e-6
    for code, name in enumerate(["linear", "srgb", "aces"]):
        page.evaluate(f"window.relume.debug.setTonemap({code}); window.relume.debug.setExposure(1.5)")
        shot = np.array(page.evaluate("window.relume.debug.shot()"), dtype=np.int16).reshape(model.image_shape[:2] + (4,))
        assert np.abs(shot[:, :, :3] - tone_map(img, exposure=1.5, tonemap=name)).max() <= 1, name
    for mode, shown in ((1, cmp.truth), (2, np.abs(img - cmp.truth) * 10)):  # truth, difference x10
        page.evaluate(f"window.relume.debug.setMode({mode})")
        shot = np.array(page.evaluate("window.relume.debug.shot()"), dtype=np.int16).reshape(model.image_shape[:2] + (4,))
        assert np.abs(shot[:, :, :3] - tone_map(shown, exposure=1.5, tonemap="aces")).max() <= 1, mode
    page.evaluate("window.relume.debug.setMode(0)")
    with page.expect_download() as download:  # "save PNG": the view at the model's resolution
        page.click("#save-png")
    download.value.save_as(tmp_path / "view.png")
    import imageio.v3 as iio

    shot = np.array(page.evaluate("window.relume.debug.shot()"), dtype=np.uint8).reshape(model.image_shape[:2] + (4,))
    assert np.array_equal(iio.imread(tmp_path / "view.png")[:, :, :3], shot[:, :, :3])
    assert errors == []


def test_paged_columns_and_a_full_plane_area_light(browser, site, tmp_path):
    from relume.io.images import write_exr

    page, errors = open_page(browser, site["urls"]["web"] + "?column_layers=3")
    grid = np.random.default_rng(2).uniform(0.2, 1.0, (8, 10, 3)).astype(np.float32)  # every light on
    page.evaluate("p => window.relume.debug.setLights([]).then(() => window.relume.debug.setPattern(p))",
                  {"h": 8, "w": 10, "k": 3, "data": grid.ravel().tolist()})
    pages_used = page.evaluate("window.relume.debug.columnPages()")
    assert pages_used["layers"] == 3 and pages_used["uploads"] >= 20  # all 20 sampled columns through 3 layers
    # evaluated progressively, in passes sized to the GPU's speed, with the progress bar shown full at the end
    assert page.evaluate("window.relume.state.passCount") >= 7
    assert page.is_visible("#relight-progress") and page.evaluate("document.getElementById('relight-progress').value") == 1
    write_exr(tmp_path / "plane.exr", grid)
    want = rendered(site, "grid.zarr", tmp_path, pattern=str(tmp_path / "plane.exr"))
    assert rel(linear(page, site["grid"].image_shape), want) < TOLERANCE
    assert errors == []
    page.close()


def test_probe_shows_the_linear_value_and_the_wheel_zooms_about_the_cursor(pages, site):
    page, errors = pages["web"]
    page.evaluate("window.relume.debug.setLights([{x: 0.4, y: 0.6}])")
    img = linear(page, site["grid"].image_shape)
    box = page.locator("#image").bounding_box()
    st = page.evaluate("({zoom: window.relume.state.zoom, pan: window.relume.state.pan, w: document.getElementById('image').width})")
    s = st["w"] / box["width"]  # canvas pixels per CSS pixel
    x, y = 5, 7  # an image pixel, and the CSS point at its centre
    cx = box["x"] + ((x + 0.5 - st["pan"][0]) * st["zoom"]) / s
    cy = box["y"] + ((y + 0.5 - st["pan"][1]) * st["zoom"]) / s
    page.mouse.move(cx, cy)
    text = page.inner_text("#probe")
    assert text.startswith(f"pixel ({x}, {y})")
    shown = [float(v) for v in text.split("linear ")[1].split()]
    assert np.allclose(shown, img[y, x], rtol=1e-4)
    page.mouse.wheel(0, -400)
    page.evaluate("window.relume.debug.idle()")
    assert page.evaluate("window.relume.state.zoom") > 1.5 * st["zoom"]
    page.mouse.move(cx + 1, cy)
    page.mouse.move(cx, cy)
    assert page.inner_text("#probe").startswith(f"pixel ({x}, {y})")  # the pixel under the cursor stayed
    page.dblclick("#image")
    assert errors == []


def test_pattern_image_sequences_and_keyframes(pages, site, tmp_path):
    import json

    import imageio.v3 as iio

    from relume.lighting.lights import load_sequence

    page, errors = pages["web"]
    page.evaluate("window.relume.debug.setLights([])")
    png = np.random.default_rng(7).integers(0, 256, (5, 6, 3), dtype=np.uint8)  # coarser than the 8x10 grid: bilinear
    iio.imwrite(tmp_path / "pattern.png", png)
    page.set_input_files("#pattern-file", str(tmp_path / "pattern.png"))
    page.wait_for_function("window.relume.state.pattern !== null")
    page.evaluate("window.relume.debug.idle()")
    want = rendered(site, "grid.zarr", tmp_path, pattern=str(tmp_path / "pattern.png"))
    assert rel(linear(page, site["grid"].image_shape), want) < TOLERANCE
    # keyframes saved from the page are a --sequence file relume reads
    page.evaluate("window.relume.debug.setLights([{x: 0.2, y: 0.3}, {x: 0.9, y: 0.1, color: [1, 0.5, 0.25]}])")
    page.click("#add-keyframe")
    page.evaluate("window.relume.debug.setLights([{x: 0.6, y: 0.8}, {x: 0.1, y: 0.5, color: [0, 1, 2]}])")
    page.click("#add-keyframe")
    with page.expect_download() as download:
        page.click("#save-keyframes")
    download.value.save_as(tmp_path / "seq.json")
    anim = load_sequence(tmp_path / "seq.json")
    assert len(anim.frames) == 25 and (anim.frames[0][1].x, anim.frames[-1][1].color) == (0.9, (0.0, 1.0, 2.0))
    # the page interpolates a sequence as relume render does, and plays it
    frames = page.evaluate("s => window.relume.debug.parseSequence(s)", json.loads((tmp_path / "seq.json").read_text()))
    got = np.array([[l["x"], l["y"]] + list(np.broadcast_to(l["color"], 3)) for f in frames for l in f])
    ref = np.array([[l.x, l.y] + list(np.broadcast_to(l.color, 3)) for f in anim.frames for l in f])
    assert np.allclose(got, ref, rtol=0, atol=1e-12)
    page.evaluate("s => window.relume.debug.playSequence(s)", json.loads((tmp_path / "seq.json").read_text()))
    page.evaluate("window.relume.debug.stopSequence()")
    x = page.evaluate("window.relume.debug.lightsState()")[0]["x"]  # frame 0, or a later one if the timer ticked
    assert any(abs(x - f[0].x) < 1e-12 for f in anim.frames)
    assert errors == []


def test_interpolation_model_with_no_sampled_pixels(pages, site, tmp_path):
    page, errors = pages["interp-web"]
    page.evaluate("window.relume.debug.setLights([{x: 0.31, y: 0.57}, {x: 0.05, y: 0.05, color: [1, 0.5, 0.2]}])")
    want = rendered(site, "interp.zarr", tmp_path, lights=(point(0.31, 0.57), point(0.05, 0.05, [1, 0.5, 0.2])))
    assert rel(linear(page, site["interp"].image_shape), want) < TOLERANCE
    assert errors == []


def test_grey_model(pages, site, tmp_path):
    page, errors = pages["grey-web"]
    page.evaluate("window.relume.debug.setLights([{x: 0.42, y: 0.77, color: [2.0]}])")
    want = rendered(site, "grey.zarr", tmp_path, lights=(point(0.42, 0.77, [2.0]),))
    assert rel(linear(page, site["grey"].image_shape), want) < TOLERANCE
    assert errors == []


def test_symmetric_model_per_channel_coefficients(pages, site, tmp_path):
    page, errors = pages["sym-web"]
    assert page.evaluate("window.relume.state.man.groups") == 3
    lights = [dict(x=0.37, y=0.58, color=[1.0, 0.6, 0.3]), dict(x=0.9, y=0.1)]
    page.evaluate("l => window.relume.debug.setLights(l)", lights)
    want = rendered(site, "sym.zarr", tmp_path, lights=tuple(point(l["x"], l["y"], l.get("color", [1.0])) for l in lights))
    assert rel(linear(page, site["sym"].image_shape), want) < TOLERANCE
    assert errors == []


@pytest.fixture(scope="module")
def hemisphere_page(browser, tmp_path_factory):
    """The export of a ``relume fit`` model (HSH order 3) of a shiny sphere under 30 directions, open in the browser."""
    import json

    from typer.testing import CliRunner

    from relume.cli import app
    from relume.evaluation.synthetic import hemisphere_directions, shiny_sphere
    from relume.io.datasets import save_dataset
    from relume.viewer import export_web

    folder = tmp_path_factory.mktemp("hemisphere-browser")
    d = hemisphere_directions(30)
    save_dataset(folder / "dome.npz", shiny_sphere(d, size=12), light_positions=d,
                 description=json.dumps({"lights": "directions", "rows": False}))
    r = CliRunner().invoke(app, ["fit", str(folder / "dome.npz"), "-o", str(folder / "m.zarr"), "--method", "hsh3"])
    assert r.exit_code == 0, r.output
    export_web(folder / "m.zarr", folder / "web")
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(folder / "web")))
    page, errors = open_page(browser, _serve(server))
    yield folder, page, errors
    page.close()
    server.shutdown()
    server.server_close()


def test_hemisphere_widget_of_a_direction_model(hemisphere_page, tmp_path):
    """A model of light directions: the widget is the hemisphere seen from the camera; a light
    dragged over it is relit as relume render --direction at the grid directions around it."""
    from relume.io.images import read_exr
    from relume.lighting.direction_lights import DirectionLight
    from relume.lighting.jobs import Lighting, relight_to_image
    from relume.lighting.lights import bilinear_light_weights
    from relume.viewer.hemisphere import grid_directions

    folder, page, errors = hemisphere_page
    man = page.evaluate("window.relume.state.man")
    G = man["hemisphere"]["grid"]
    shape = tuple(man["image_shape"])

    def render(lights):
        out = tmp_path / f"{len(list(tmp_path.iterdir()))}.exr"
        relight_to_image(folder / "m.zarr", Lighting(directions=tuple(lights)), out)
        return read_exr(out)

    page.evaluate("window.relume.debug.setLights([{x: 0.5, y: 0.5}])")  # the zenith
    assert "direction 0.0000,0.0000,1.0000" in page.locator("#light-pos").text_content()
    assert rel(linear(page, shape), render([DirectionLight((0.0, 0.0, 1.0))])) < TOLERANCE
    box = page.locator("#plane").bounding_box()
    page.mouse.move(box["x"] + 0.5 * box["width"], box["y"] + 0.5 * box["height"])
    page.mouse.down()
    page.mouse.move(box["x"] + 0.72 * box["width"], box["y"] + 0.3 * box["height"], steps=6)
    page.mouse.up()
    page.evaluate("window.relume.debug.idle()")
    light = page.evaluate("window.relume.debug.lightsState()")[0]
    assert abs(light["x"] - 0.72) < 0.01 and abs(light["y"] - 0.3) < 0.01
    idx, w = bilinear_light_weights(light["x"], light["y"], (G, G))
    nodes = grid_directions(G)
    want = render([DirectionLight(tuple(nodes[j]), (float(wj),)) for j, wj in zip(idx, w) if wj > 0])
    assert rel(linear(page, shape), want) < TOLERANCE
    assert errors == []
