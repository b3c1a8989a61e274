"""The viewer without a browser: packing against Model.relight_flat, export_web, the server, the CLI."""

from __future__ import annotations

import http.client
import json
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples, uniform_random_samples
from relume.core.linalg import Truncation
from relume.core.method import fit
from relume.errors import InputError
from relume.evaluation.synthetic import synthetic_transport
from relume.io.datasets import save_dataset
from relume.io.models import save_model
from relume.lighting.lights import PointLight, index_lights_vector, IndexLight, pattern_vector, point_lights_vector
from relume.viewer import export_web, pack_model, relight_packed
from relume.viewer.export import load_packed
from relume.viewer.pack import HALF_TOLERANCE, half_columns_error
from relume.viewer.server import make_server, url_of

#: A bound on how long a step of a subprocess may take before the test calls it hung. It is only a
#: hang guard: every wait below returns as soon as its event happens (a line, a reply, an exit).
HANG_GUARD_S = 300


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a, np.float64) - b) / np.linalg.norm(b))


def grid_model(gamma=0.25, seed=3):
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 10), rank=6, shadows=1, seed=seed)
    return fit(uniform_random_samples(MatrixRig(T), 20, seed=1), gamma=gamma, truncation=Truncation("relative", 1e-6)), T


def symmetric_model():
    H, W, C = 6, 7, 3
    rng = np.random.default_rng(4)
    mats = [(X @ X.T) ** 2 for X in (rng.uniform(0, 1, (H * W, 3)) for _ in range(C))]
    T = np.stack(mats, axis=1).reshape(H, W, C, H, W).astype(np.float32)
    lights = np.array([0, 5, 11, 17, 23, 30, 40])
    return fit(take_samples(MatrixRig(T), lights, lights, symmetric=True), gamma=0.5)


def list_model():
    T = synthetic_transport(image_shape=(10, 12, 3), light_shape=(30,), rank=5, seed=2)
    return fit(uniform_random_samples(MatrixRig(T), 12, seed=0), gamma=0.5, truncation=Truncation("relative", 1e-6))


def flat_relit(model, L):
    """relume render's arithmetic: Model.relight_flat per channel of a (Ch, n) lighting, as an image."""
    L = np.asarray(L, np.float32).reshape(-1, model.n)
    C = model.n_channels
    out = np.empty(model.m, np.float32)
    for ch in range(C):
        out[ch::C] = model.relight_flat(L[ch if L.shape[0] > 1 else 0])[ch::C]
    return out.reshape(model.image_shape)


LIGHTINGS = {
    "grid light": lambda m: point_lights_vector([PointLight(0.25, 0.1875)], m.light_shape, 3),
    "off-grid light": lambda m: point_lights_vector([PointLight(0.31, 0.57)], m.light_shape, 3),
    "two coloured lights": lambda m: point_lights_vector([PointLight(0.1, 0.9, (1, 0.5, 0.2)), PointLight(0.7, 0.2, (0.1, 1, 2))], m.light_shape, 3),
    "pattern": lambda m: pattern_vector(np.random.default_rng(0).random((5, 7, 3)), m.light_shape, 3),
}


@pytest.mark.parametrize("gamma", [0.25, 1.0])
@pytest.mark.parametrize("name", sorted(LIGHTINGS))
def test_packed_arithmetic_is_relight_flat(gamma, name):
    model, _ = grid_model(gamma)
    L = LIGHTINGS[name](model)
    want = flat_relit(model, L)
    assert rel(relight_packed(pack_model(model, half=False), L), want) < 1e-5
    # half-float measured columns: within the tolerance the viewer promises (eq 15 norm)
    assert rel(relight_packed(pack_model(model, half=True), L), want) < 1e-3


def test_both_forms_and_a_symmetric_model():
    low, _ = grid_model(0.25)
    assert pack_model(low).manifest["form"] == "low_rank" and pack_model(low).manifest["k"] == low.rank
    sym = symmetric_model()
    p = pack_model(sym, half=False)
    assert p.manifest["form"] == "direct" and p.manifest["groups"] == 3
    L = np.random.default_rng(1).random((3, sym.n)).astype(np.float32)
    assert rel(relight_packed(p, L), flat_relit(sym, L)) < 1e-5


def test_light_list_model_and_its_widget_positions():
    model = list_model()
    p = pack_model(model, half=False)
    assert p.manifest["light_shape"] == [30] and len(p.manifest["light_positions"]) == 30
    L = index_lights_vector([IndexLight(4, (0.3, 1.0, 2.0)), IndexLight(int(model.lights[0]))], model.n, 3)
    assert rel(relight_packed(p, L), flat_relit(model, L)) < 1e-5


def test_sampled_lights_and_pixels_are_as_measured():
    model, _ = grid_model()
    p = pack_model(model, half=False)
    j = int(model.lights[3])
    L = np.zeros(model.n, np.float32)
    L[j] = 1
    img = relight_packed(p, L).reshape(-1)
    assert np.allclose(img, model.columns[:, 3], rtol=1e-6, atol=0)  # C / scale · scale: an ulp
    H, W, C = model.image_shape
    px = int(model.pixels[0])
    L = point_lights_vector([PointLight(0.33, 0.61)], model.light_shape, 3)
    want = model.rows[:C] @ L[0]
    assert np.allclose(relight_packed(p, L).reshape(H * W, C)[px], want, rtol=1e-6)


def test_half_columns_only_where_their_error_is_small():
    model, _ = grid_model()
    err = half_columns_error(model)
    assert 0 < err < HALF_TOLERANCE and pack_model(model).manifest["columns_dtype"] == "float16"
    assert pack_model(model).arrays["left.bin"].dtype == np.float32  # the left factor never: see docs/viewer.md


def test_a_model_with_more_than_three_channels_is_refused():
    T = synthetic_transport(image_shape=(4, 5, 4), light_shape=(3, 3), rank=2, seed=0)
    model = fit(uniform_random_samples(MatrixRig(T), 4, seed=0), gamma=1.0, truncation=Truncation("relative", 1e-6))
    with pytest.raises(InputError, match="channels must be 1 to 3"):
        pack_model(model)


# ---- export_web --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    model, T = grid_model()
    folder = tmp_path_factory.mktemp("viewer")
    save_model(folder / "m.zarr", model)
    save_dataset(folder / "truth.npz", T)
    return model, folder


def test_export_web_writes_the_folder_and_replaces_only_its_own(stored, tmp_path):
    model, folder = stored
    index = export_web(folder / "m.zarr", tmp_path / "web", truth=folder / "truth.npz")
    assert index == tmp_path / "web" / "index.html" and index.is_file()
    man = json.loads((tmp_path / "web" / "model" / "manifest.json").read_text())
    for name, info in man["files"].items():
        assert (tmp_path / "web" / "model" / name).stat().st_size == info["bytes"]
    assert man["truth"] == {"file": "truth.bin"} and (tmp_path / "web" / "favicon.svg").is_file()
    export_web(folder / "m.zarr", tmp_path / "web")  # its own folder: replaced
    assert json.loads((tmp_path / "web" / "model" / "manifest.json").read_text())["truth"] is None
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.txt").write_text("keep")
    with pytest.raises(InputError, match="--out .* must be absent or a relume web viewer folder"):
        export_web(folder / "m.zarr", tmp_path / "mine")
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["thesis.txt"]


def test_export_web_errors_leave_nothing(stored, tmp_path):
    model, folder = stored
    with pytest.raises(InputError, match="must exist"):
        export_web(tmp_path / "missing.zarr", tmp_path / "web")
    bad = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 9), rank=2, seed=0)
    save_dataset(tmp_path / "bad.npz", bad)
    with pytest.raises(InputError, match="--truth must have the model's shape"):
        export_web(folder / "m.zarr", tmp_path / "web", truth=tmp_path / "bad.npz")
    assert not (tmp_path / "web").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ---- the server ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def server(stored):
    _, folder = stored
    packed = load_packed(folder / "m.zarr")
    srv = make_server(packed, port=0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield srv, packed
    srv.shutdown()
    srv.server_close()


def get(srv, path):
    conn = http.client.HTTPConnection(*srv.server_address[:2], timeout=HANG_GUARD_S)
    conn.request("GET", path)
    r = conn.getresponse()
    return r.status, r.read()


def test_server_sends_the_page_and_the_factors(server):
    srv, packed = server
    assert url_of(srv).startswith("http://127.0.0.1:")
    status, body = get(srv, "/")
    assert status == 200 and b"viewer.js" in body
    assert get(srv, "/favicon.ico")[0] == 200
    assert json.loads(get(srv, "/model/manifest.json")[1])["n"] == 80
    assert get(srv, "/model/left.bin")[1] == packed.file_bytes("left.bin")


@pytest.mark.parametrize("path", ["/../pyproject.toml", "/model/../../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd",
                                  "/static/index.html", "/model/", "//etc/passwd", "/model/m.zarr/zarr.json",
                                  "/..%2fviewer.js", "/viewer/pack.py"])
def test_server_never_serves_outside_its_model_and_assets(server, path):
    srv, _ = server
    status, body = get(srv, path)
    assert status == 404 and b"root:" not in body


def test_server_refuses_a_non_local_host_unless_asked_and_a_port_in_use(server):
    srv, packed = server
    with pytest.raises(InputError, match="--host must be given explicitly"):
        make_server(packed, host="0.0.0.0", port=0)
    with pytest.raises(InputError, match=f"--port {srv.server_address[1]} must be free"):
        make_server(packed, port=srv.server_address[1])


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "relume.cli", *args], capture_output=True, text=True, timeout=300)


def test_cli_errors_are_one_line(stored, tmp_path):
    _, folder = stored
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = run_cli("view", str(folder / "m.zarr"), "--port", str(port), "--no-browser")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and f"--port {port} must be free" in r.stderr
    r = run_cli("export-web", str(tmp_path / "nope.zarr"), "-o", str(tmp_path / "w"))
    assert r.returncode == 2 and r.stderr.startswith("relume: error: model") and r.stderr.strip().count("\n") == 0
    r = run_cli("view", str(folder / "m.zarr"), "--host", "0.0.0.0", "--port", "0", "--no-browser", "--help")
    assert r.returncode == 0 and "--host" in r.stdout


def test_render_png_auto_exposure_and_tone_maps(stored, tmp_path):
    import imageio.v3 as iio

    from relume.io.images import tone_map
    from relume.lighting.jobs import auto_exposure
    from relume.lighting.products import relight_points

    from typer.testing import CliRunner

    from relume.cli import app

    def run_cli(*args):  # in process: the command's own code, without a Python start per call
        r = CliRunner().invoke(app, list(args))
        return subprocess.CompletedProcess(args, r.exit_code, r.stdout, r.output)

    model, folder = stored
    relit = relight_points(model, [PointLight(0.3, 0.3), PointLight(0.7, 0.6)])
    stops = auto_exposure(relit)
    for name in ("srgb", "aces", "linear"):
        r = run_cli("render", str(folder / "m.zarr"), "--light", "0.3,0.3", "--light", "0.7,0.6", "--tonemap", name,
                    "-o", str(tmp_path / f"{name}.png"))
        assert r.returncode == 0, r.stderr
        png = iio.imread(tmp_path / f"{name}.png")
        assert np.abs(png.astype(int) - tone_map(relit, exposure=stops, tonemap=name)).max() <= 1
    assert np.percentile(iio.imread(tmp_path / "srgb.png"), 99) > 200  # auto: not nearly black
    r = run_cli("render", str(folder / "m.zarr"), "--light", "0.3,0.3", "--tonemap", "reinhard", "-o", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "--tonemap must be one of linear, srgb, aces" in r.stderr


def test_view_prints_its_url_serves_and_stops_on_ctrl_c(stored):
    import selectors
    import signal
    import urllib.request

    _, folder = stored
    # SIGINT at its default in the child, as in a terminal: a test runner started in the background
    # (a CI job, `cmd &`) has it ignored, and the child would inherit that and never see the Ctrl-C.
    proc = subprocess.Popen([sys.executable, "-m", "relume.cli", "view", str(folder / "m.zarr"), "--port", "0", "--no-browser"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        with selectors.DefaultSelector() as sel:  # the URL line, however long the start takes
            sel.register(proc.stdout, selectors.EVENT_READ)
            assert sel.select(HANG_GUARD_S), "relume view printed no URL"
        url = proc.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:") and url.endswith("/")
        with urllib.request.urlopen(url + "model/manifest.json", timeout=HANG_GUARD_S) as r:
            assert json.loads(r.read())["format"] == "relume-viewer"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "relume: interrupted; relume view stopped" and "Traceback" not in err


def test_grey_model():
    T = synthetic_transport(image_shape=(6, 8, 1), light_shape=(5, 4), rank=3, seed=1)
    model = fit(uniform_random_samples(MatrixRig(T), 8, seed=0), gamma=0.5, truncation=Truncation("relative", 1e-6))
    L = point_lights_vector([PointLight(0.42, 0.77)], model.light_shape, 1)
    assert rel(relight_packed(pack_model(model, half=False), L), flat_relit(model, L)) < 1e-5


def test_a_dim_sampled_light_keeps_its_precision_in_half_floats():
    from dataclasses import replace

    model, _ = grid_model()
    cols = model.columns.copy()
    cols[:, 2] *= np.float32(1e-6)  # a light that barely reaches the scene: its image sits in half floats' subnormals
    dim = replace(model, columns=cols)
    p = pack_model(dim)
    assert p.manifest["columns_dtype"] == "float16" and half_columns_error(dim) < HALF_TOLERANCE
    L = np.zeros(dim.n, np.float32)
    L[int(dim.lights[2])] = 1
    assert rel(relight_packed(p, L), flat_relit(dim, L)) < 1e-3


def interpolation_model_of(T, lights):
    from relume.core.interpolation import interpolation_model, light_coordinates

    H, W, C = T.shape[:3]
    flat = T.reshape(H * W * C, -1)
    return interpolation_model(flat[:, lights], lights, (H, W, C), T.shape[3:], light_coordinates(T.shape[3:]), estimate=False)


def test_an_interpolation_model_without_rows():
    _, T = grid_model()
    model = interpolation_model_of(T, np.array([0, 9, 33, 44, 70, 79, 15, 62]))
    p = pack_model(model, half=False)
    assert p.manifest["pixels_sampled"] == 0 and p.arrays["rows.bin"].nbytes == 0
    L = point_lights_vector([PointLight(0.31, 0.57), PointLight(0.05, 0.05, (1, 0.5, 0.2))], model.light_shape, 3)
    assert rel(relight_packed(p, L), flat_relit(model, L)) < 1e-5


# ---- a model of light directions: the hemisphere widget ------------------------------------------

@pytest.fixture(scope="module")
def direction_model(tmp_path_factory):
    """``relume fit`` models (HSH order 3 and the default) of a small shiny sphere under 30 directions."""
    import json as _json

    from typer.testing import CliRunner

    from relume.cli import app
    from relume.evaluation.synthetic import hemisphere_directions, shiny_sphere

    folder = tmp_path_factory.mktemp("hemisphere")
    d = hemisphere_directions(30)
    save_dataset(folder / "dome.npz", shiny_sphere(d, size=10), light_positions=d,
                 description=_json.dumps({"lights": "directions", "rows": False}))
    for method in ("hsh3", "default"):
        r = CliRunner().invoke(app, ["fit", str(folder / "dome.npz"), "-o", str(folder / f"{method}.zarr"), "--method", method])
        assert r.exit_code == 0, r.output
    return folder


@pytest.mark.parametrize("method", ["hsh3", "default"])
def test_a_direction_model_packs_a_hemisphere_that_relights_as_render_direction(direction_model, method, tmp_path):
    from relume.io.images import read_exr
    from relume.lighting.direction_lights import DirectionLight
    from relume.lighting.jobs import Lighting, relight_to_image
    from relume.lighting.lights import bilinear_light_weights
    from relume.viewer.hemisphere import HEMISPHERE_GRID, disk_direction, grid_directions

    path = direction_model / f"{method}.zarr"
    packed = load_packed(path)
    man = packed.manifest
    G, first = man["hemisphere"]["grid"], man["hemisphere"]["first"]
    assert (G, first) == (HEMISPHERE_GRID, 30) and man["n"] == 30 + G * G == len(man["light_positions"])
    nodes = grid_directions(G)
    np.testing.assert_allclose(nodes[(G // 2) * G + G // 2], [0, 0, 1], atol=1e-12)  # the zenith is a node

    def render(lights):
        out = tmp_path / f"{len(list(tmp_path.iterdir()))}.exr"
        relight_to_image(path, Lighting(directions=tuple(lights)), out)
        return read_exr(out)

    for u, v in ((0.5, 0.5), (0.71, 0.33)):  # the zenith, then a point between grid directions
        idx, w = bilinear_light_weights(u, v, (G, G))
        L = np.zeros(man["n"], np.float32)
        np.add.at(L, first + idx, w.astype(np.float32))
        want = render(DirectionLight(tuple(nodes[j]), (float(wj),)) for j, wj in zip(idx, w) if wj > 0)
        assert rel(relight_packed(packed, L), want) < 1e-4
    # between grid directions, close to the exact direction (the grid is finer than the lights)
    exact = render([DirectionLight(tuple(disk_direction(0.71, 0.33)[0]))])
    assert rel(relight_packed(packed, L), exact) < 0.05
    # a captured direction sits where the widget shows it
    from relume.io.datasets import load_dataset

    d0 = load_dataset(direction_model / "dome.npz").light_positions[0]
    np.testing.assert_allclose(disk_direction(*man["light_positions"][0])[0], d0, atol=1e-5)


def test_a_direction_model_with_a_truth_keeps_the_list_widget(direction_model):
    packed = load_packed(direction_model / "default.zarr", truth=direction_model / "dome.npz")
    assert "hemisphere" not in packed.manifest and packed.manifest["n"] == 30
