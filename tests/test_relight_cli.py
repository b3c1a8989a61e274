"""``relume render``, ``compare`` and ``reconstruct`` end to end, and their one-line errors."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.io import images
from relume import lighting as render
from relume.cli import app
from relume.core.linalg import Truncation
from relume.io.models import load_model, save_model
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.io.datasets import load_dataset, save_dataset
from relume.evaluation.synthetic import synthetic_transport

IMAGE, LIGHTS = (12, 16, 3), (8, 10)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    T = synthetic_transport(image_shape=IMAGE, light_shape=LIGHTS, rank=5, seed=2)
    save_dataset(d / "truth.npz", T)
    model = fit(uniform_random_samples(MatrixRig(T), 16, seed=1), gamma=0.25, truncation=Truncation("relative", 1e-6))
    save_model(d / "m.zarr", model)
    return d


def run(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result


def assert_one_line_error(result, match):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relume: error:") and match in lines[0], result.stderr


def test_render_point_lights_to_exr_matches_the_api(files, tmp_path):
    out = tmp_path / "a.exr"
    r = run("render", files / "m.zarr", "--light", "0.3,0.6", "--light", "0.7,0.2,1,0,0", "-o", out)
    assert r.exit_code == 0, r.output
    model = load_model(files / "m.zarr")
    expect = render.relight_images(model, [render.PointLight(0.3, 0.6), render.PointLight(0.7, 0.2, (1.0, 0.0, 0.0))])
    np.testing.assert_array_equal(images.read_exr(out), expect)
    assert r.stdout == ""  # progress and messages on stderr only


def test_render_pattern_png_and_streamed_give_the_same_image(files, tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "p.png", np.full((5, 7, 3), 255, np.uint8))  # all white
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    assert run("render", files / "m.zarr", "--pattern", tmp_path / "p.png", "-o", a).exit_code == 0
    assert run("render", files / "m.zarr", "--pattern", tmp_path / "p.png", "--stream", "-o", b).exit_code == 0
    model = load_model(files / "m.zarr")
    np.testing.assert_array_equal(images.read_exr(a), images.read_exr(b))
    np.testing.assert_allclose(images.read_exr(a), model.matrix().sum(1).reshape(IMAGE), rtol=1e-5)


def test_render_png_with_exposure_and_light_index(files, tmp_path):
    out = tmp_path / "a.png"
    r = run("render", files / "m.zarr", "--light-index", "3", "--exposure", "2", "-o", out)
    assert r.exit_code == 0, r.output
    model = load_model(files / "m.zarr")
    expect = images.tone_map(model.columns_at([3])[0], exposure=2.0)
    got = np.round(images.srgb_encode(images.read_png(out)) * 255).astype(np.uint8)
    np.testing.assert_array_equal(got, expect)


def test_render_sequence_of_keyframes_to_mp4(files, tmp_path):
    seq = tmp_path / "s.json"
    seq.write_text(json.dumps({"fps": 8, "frames": 5, "keyframes": [{"t": 0, "lights": [[0.1, 0.5]]}, {"t": 2, "lights": [[0.9, 0.5, 1, 1, 0]]}]}))
    r = run("render", files / "m.zarr", "--sequence", seq, "-o", tmp_path / "a.mp4")
    assert r.exit_code == 0, r.output
    assert "frame 5/5" in r.stderr
    import imageio.v2 as iio2

    with iio2.get_reader(str(tmp_path / "a.mp4")) as reader:
        assert len([f for f in reader]) == 5


def test_render_sequence_of_patterns_to_numbered_exr(files, tmp_path):
    for k in range(2):
        images.write_exr(tmp_path / f"p{k}.exr", np.full((4, 5, 1), k + 1.0, np.float32))
    seq = tmp_path / "s.json"
    seq.write_text(json.dumps({"fps": 2, "patterns": ["p0.exr", "p1.exr"]}))
    (tmp_path / "frames").mkdir()
    r = run("render", files / "m.zarr", "--sequence", seq, "-o", tmp_path / "frames" / "f_%02d.exr")
    assert r.exit_code == 0, r.output
    f0, f1 = (images.read_exr(tmp_path / "frames" / f"f_{k:02d}.exr") for k in range(2))
    np.testing.assert_allclose(f1, 2 * f0, rtol=1e-6)


def test_compare_writes_the_figure_and_the_eq15_error(files, tmp_path):
    out = tmp_path / "cmp.png"
    r = run("compare", files / "m.zarr", "--truth", files / "truth.npz", "--light", "0.37,0.61", "-o", out, "--json")
    assert r.exit_code == 0, r.output
    err = json.loads(r.stdout)["relative_error"]
    model = load_model(files / "m.zarr")
    T = load_dataset(files / "truth.npz").matrix()
    L = render.point_lights_vector([render.PointLight(0.37, 0.61)], LIGHTS, 3)
    truth, relit = render.transport_product(T, L, IMAGE), render.relight_images(model, L)
    from relume.core.metrics import relative_error
    from relume.core.samples import sampled_rows

    assert err == pytest.approx(relative_error(truth.reshape(-1, 1), relit.reshape(-1, 1), sampled_rows=sampled_rows(model.pixels, 3)))
    assert 0 < err < 0.5
    assert images.read_png(out).shape[1] > 3 * IMAGE[1]


def test_reconstruct_to_zarr_equals_the_model_matrix(files, tmp_path):
    out = tmp_path / "T.zarr"
    r = run("reconstruct", files / "m.zarr", "-o", out)
    assert r.exit_code == 0, r.output
    np.testing.assert_array_equal(load_dataset(out).matrix(), load_model(files / "m.zarr").matrix())


# ---- errors: one line, exit 2, nothing written ------------------------------------------------

def test_unknown_model_version(files, tmp_path):
    import shutil

    import zarr

    shutil.copytree(files / "m.zarr", tmp_path / "v.zarr")
    zarr.open_group(str(tmp_path / "v.zarr"), mode="r+").attrs["version"] = 99
    out = tmp_path / "a.exr"
    assert_one_line_error(run("render", tmp_path / "v.zarr", "--light", "0.5,0.5", "-o", out), "version")
    assert not out.exists()


def test_light_outside_the_plane(files, tmp_path):
    out = tmp_path / "a.exr"
    assert_one_line_error(run("render", files / "m.zarr", "--light", "1.5,0.5", "-o", out), "light plane")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content, match", [("text", ".png or .exr"), ("rgba", "opaque"), ("two", "channels")])
def test_pattern_of_the_wrong_kind(files, tmp_path, content, match):
    import imageio.v3 as iio

    if content == "text":
        p = tmp_path / "p.txt"
        p.write_text("not an image")
    elif content == "rgba":
        p = tmp_path / "p.png"
        a = np.full((3, 3, 4), 255, np.uint8)
        a[..., 3] = 0
        iio.imwrite(p, a)
    else:
        p = tmp_path / "p.exr"
        import OpenEXR

        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                          {"U": np.ones((3, 3), np.float32), "V": np.ones((3, 3), np.float32)}) as f:
            f.write(str(p))
    out = tmp_path / "a.exr"
    assert_one_line_error(run("render", files / "m.zarr", "--pattern", p, "-o", out), match)
    assert not out.exists()


def test_output_in_a_missing_folder(files, tmp_path):
    assert_one_line_error(run("render", files / "m.zarr", "--light", "0.5,0.5", "-o", tmp_path / "no" / "a.png"), "must exist")
    assert_one_line_error(run("reconstruct", files / "m.zarr", "-o", tmp_path / "no" / "T.zarr"), "must exist")


def test_unreachable_scheduler(files, tmp_path):
    out = tmp_path / "a.exr"
    assert_one_line_error(run("render", files / "m.zarr", "--light", "0.5,0.5", "--dask", "tcp://127.0.0.1:9", "-o", out), "could not be reached")
    assert not out.exists()
    assert_one_line_error(run("render", files / "m.zarr", "--light", "0.5,0.5", "--dask", "nowhere", "-o", out), "--dask must be")


def test_no_lighting_and_mixed_sequence(files, tmp_path):
    assert_one_line_error(run("render", files / "m.zarr", "-o", tmp_path / "a.exr"), "needs lighting")
    (tmp_path / "s.json").write_text("{}")
    assert_one_line_error(run("render", files / "m.zarr", "--sequence", tmp_path / "s.json", "--light", "0.5,0.5", "-o", tmp_path / "a.mp4"), "alone")
    assert_one_line_error(run("render", files / "m.zarr", "--sequence", tmp_path / "s.json", "-o", tmp_path / "a.mp4"), "keyframes")


def test_compare_reads_a_zarr_truth_by_rows(files, tmp_path):
    from relume.lighting.jobs import compare_lighting

    ds = load_dataset(files / "truth.npz")
    save_dataset(tmp_path / "truth.zarr", ds.T)
    z = load_dataset(tmp_path / "truth.zarr")
    model = load_model(files / "m.zarr")
    L = render.point_lights_vector([render.PointLight(0.2, 0.9, (1.0, 0.3, 0.0))], LIGHTS, 3)
    a = compare_lighting(model, z.T, L)
    b = compare_lighting(model, ds.matrix(), L)
    np.testing.assert_allclose(a.truth, b.truth, rtol=1e-6)
    assert a.relative_error == pytest.approx(b.relative_error, rel=1e-6)
    from relume.lighting.jobs import dataset_light_sum

    np.testing.assert_allclose(dataset_light_sum(z.T, L, rows_per_read=5), a.truth, rtol=1e-6)


def test_a_very_dim_scene_compares_without_an_exposure_error(tmp_path):
    """A truth whose values are all below 2^-64 (a scene in other units): compare's automatic
    exposure is clamped to the stops --exposure allows, instead of an error about --exposure."""
    T = synthetic_transport(image_shape=IMAGE, light_shape=LIGHTS, rank=5, seed=2) * np.float32(1e-25)
    save_dataset(tmp_path / "t.npz", T)
    save_model(tmp_path / "m.zarr", fit(uniform_random_samples(MatrixRig(T), 16, seed=1), gamma=1.0))
    r = run("compare", tmp_path / "m.zarr", "--truth", tmp_path / "t.npz", "--light", "0.37,0.61", "-o", tmp_path / "c.png")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "c.png").is_file() and "exposure" not in r.stderr
    from relume.lighting.jobs import auto_exposure

    assert auto_exposure(T) == 64.0
