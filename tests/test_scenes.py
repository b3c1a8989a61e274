"""The light plane, the scene library and the ``relume scene`` command line (no rendering here
except a tiny preview)."""

import subprocess
import sys

import numpy as np
import pytest

from relume.errors import InputError
from relume.scenes import EXTENT, HEIGHT, SCENES, LightPlane, get_scene, pixel_area, row_scale
from relume.sizes import parse_size as parse_grid


def test_light_plane_geometry():
    p = LightPlane(4, 2)
    assert p.light_shape == (2, 4)
    assert p.cell == pytest.approx(EXTENT / 4)
    assert p.size == pytest.approx((2.0, 1.0))
    pos = p.positions()
    assert pos.shape == (2, 4, 3)
    assert np.allclose(pos[..., 1], HEIGHT)
    # cells tile the plane: centres half a cell in from the edges, one cell apart
    assert np.allclose(pos[0, :, 0], [-0.75, -0.25, 0.25, 0.75])
    assert np.allclose(pos[:, 0, 2], [-0.25, 0.25])
    assert np.allclose(p.position(5), pos[1, 1])
    # unit power: Φ = π L A
    assert np.pi * p.radiance * p.cell**2 == pytest.approx(1.0)


@pytest.mark.parametrize("lx, ly", [(0, 4), (4, 0), (-1, 2), (5000, 1)])
def test_light_plane_rejects_bad_grids(lx, ly):
    with pytest.raises(InputError, match="lights"):
        LightPlane(lx, ly)


def test_light_plane_accepts_large_grids():
    assert LightPlane(256, 256).positions().shape == (256, 256, 3)
    assert LightPlane(1, 1).cell == EXTENT


def test_parse_grid():
    assert parse_grid("32x16") == (32, 16)
    assert parse_grid("7X3") == (7, 3)
    for bad in ("0x4", "4", "ax3", "3x-1", "2x2x2", ""):
        with pytest.raises(InputError):
            parse_grid(bad)


def test_scene_library():
    assert set(SCENES) == {"caustic", "shadow", "interreflection", "general", "marble"}
    assert get_scene("marble").symmetric and get_scene("marble").row_integrator is None
    for name, spec in SCENES.items():
        assert spec.column_estimator and spec.row_estimator, name
        if not spec.symmetric:
            assert spec.row_integrator["type"] == "ptracer"
    with pytest.raises(InputError, match="scene must be one of"):
        get_scene("teapot")


def test_row_scale_is_the_inverse_of_pi_times_pixel_area():
    # fov 90°: the film plane at z = 1 is 2 units wide; 4 pixels of 0.5 x 0.5
    assert pixel_area(90.0, 4) == pytest.approx(0.25)
    assert row_scale(90.0, 4) == pytest.approx(1 / (np.pi * 0.25))


def _relume(*args):
    return subprocess.run([sys.executable, "-m", "relume.cli", *args], capture_output=True, text=True, timeout=300)


def test_scene_list():
    r = _relume("scene", "list")
    assert r.returncode == 0
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert names == list(SCENES)


@pytest.mark.parametrize("args", [
    ["scene", "render", "teapot", "-o", "x.npz"],
    ["scene", "render", "shadow", "--lights", "0x4", "-o", "x.npz"],
    ["scene", "render", "shadow", "--size", "0x12", "-o", "x.npz"],
    ["scene", "render", "shadow", "--size", "16", "-o", "x.npz"],
    ["scene", "render", "shadow", "--spp", "0", "-o", "x.npz"],
    ["scene", "render", "shadow", "-o", "no/such/folder/x.npz"],
    ["scene", "preview", "teapot", "-o", "x.png"],
])
def test_bad_arguments_give_one_line_and_exit_2(args, tmp_path):
    r = subprocess.run([sys.executable, "-m", "relume.cli", *args], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("relume: error:"), r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_preview_writes_a_png(tmp_path):
    out = tmp_path / "p.png"
    r = _relume("scene", "preview", "shadow", "-o", str(out), "--size", "16x12", "--lights", "4x4", "--spp", "4")
    assert r.returncode == 0, r.stderr
    from PIL import Image

    img = np.asarray(Image.open(out))
    assert img.shape == (12, 2 * 16 + 2, 3) and img.dtype == np.uint8
    assert img.max() > 0
