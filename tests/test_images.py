"""Image I/O at the edge (relume.io.images): EXR, PNG, MP4, numbered sequences, atomic writes."""

import os

import numpy as np
import pytest

from relume.io import durable, images
from relume.errors import InputError


def test_srgb_round_trip_and_known_values():
    x = np.linspace(0, 1, 1001, dtype=np.float32)
    np.testing.assert_allclose(images.srgb_decode(images.srgb_encode(x)), x, atol=2e-6)
    assert images.srgb_decode(np.float32(128 / 255)) == pytest.approx(0.21586, abs=1e-4)
    assert images.srgb_encode(np.float32(0.5)) == pytest.approx(0.73536, abs=1e-4)


def test_tone_map_exposure_in_stops():
    img = np.full((2, 2, 3), 0.25, np.float32)
    assert images.tone_map(img, exposure=2.0).max() == 255  # 0.25 * 4 = 1
    assert images.tone_map(img, exposure=0.0)[0, 0, 0] == round(float(images.srgb_encode(np.float32(0.25))) * 255)


@pytest.mark.parametrize("stops", [1e308, -1e308, 65.0, float("nan"), float("inf")])
def test_tone_map_refuses_an_exposure_beyond_its_range_through_the_api(stops):
    with pytest.raises(InputError, match=r"exposure must be a number of stops in \[-64, 64\]"):
        images.tone_map(np.full((2, 2, 3), 0.25, np.float32), exposure=stops)
    assert images.tone_map(np.full((1, 1, 1), 7.0, np.float32)).max() == 255  # clipped


def test_exr_round_trip_is_exact_and_a_real_exr(tmp_path):
    img = (np.random.default_rng(0).random((5, 7, 3)) * 100).astype(np.float32)
    path = tmp_path / "a.exr"
    images.write_exr(path, img)
    assert path.read_bytes()[:4] == b"\x76\x2f\x31\x01"  # OpenEXR magic, not a TIFF
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as f:
        chans = f.channels()
        assert sorted(chans) == ["B", "G", "R"]  # no alpha
        assert chans["R"].pixels.dtype == np.float32
    np.testing.assert_array_equal(images.read_exr(path), img)
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]  # no temporary left


def test_png_write_read_is_tone_mapped_srgb(tmp_path):
    img = np.zeros((4, 6, 3), np.float32)
    img[0, 0] = [1.0, 0.5, 0.0]
    path = tmp_path / "a.png"
    images.write_png(path, img)
    back = images.read_png(path)
    assert back.shape == (4, 6, 3)
    np.testing.assert_allclose(back[0, 0], [1.0, 0.5, 0.0], atol=3e-3)  # 8-bit quantisation in sRGB


def test_png_255_is_one_and_16_bit_is_supported(tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "w.png", np.full((3, 3), 255, np.uint8))
    assert np.all(images.read_image(tmp_path / "w.png") == 1.0)
    iio.imwrite(tmp_path / "h.png", np.full((3, 3), 65535, np.uint16))
    assert np.all(images.read_image(tmp_path / "h.png") == 1.0)


def test_translucent_png_is_refused(tmp_path):
    import imageio.v3 as iio

    a = np.full((2, 2, 4), 255, np.uint8)
    a[0, 0, 3] = 10
    iio.imwrite(tmp_path / "t.png", a)
    with pytest.raises(InputError, match="opaque"):
        images.read_image(tmp_path / "t.png")
    a[0, 0, 3] = 255
    iio.imwrite(tmp_path / "o.png", a)
    assert images.read_image(tmp_path / "o.png").shape == (2, 2, 3)


def test_unreadable_images_are_refused(tmp_path):
    (tmp_path / "x.exr").write_bytes(b"not an exr")
    (tmp_path / "x.png").write_bytes(b"not a png")
    (tmp_path / "x.txt").write_text("hello")
    for name, match in [("x.exr", "OpenEXR"), ("x.png", "PNG"), ("x.txt", ".png or .exr"), ("none.png", "exist")]:
        with pytest.raises(InputError, match=match):
            images.read_image(tmp_path / name)


def test_output_in_a_missing_folder_or_with_an_unknown_suffix_is_refused(tmp_path):
    with pytest.raises(InputError, match="must exist"):
        images.write_image(tmp_path / "missing" / "a.exr", np.zeros((2, 2, 3)))
    with pytest.raises(InputError, match="must end with"):
        images.write_image(tmp_path / "a.jpg", np.zeros((2, 2, 3)))


def test_atomic_output_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.png"
    with pytest.raises(RuntimeError):
        with durable.atomic_output(target) as tmp:
            open(tmp, "wb").write(b"half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_gives_the_usual_file_mode(tmp_path):
    images.write_png(tmp_path / "a.png", np.zeros((2, 2, 3)))
    assert os.stat(tmp_path / "a.png").st_mode & 0o777 == 0o666 & ~durable.current_umask()


@pytest.mark.parametrize("size", [(36, 48), (35, 47)])  # odd sizes need 4:4:4
def test_mp4_keeps_the_frame_size_and_count(tmp_path, size):
    import imageio.v2 as iio2

    path = tmp_path / "a.mp4"
    H, W = size
    with images.FrameWriter(path, fps=10) as w:
        for k in range(4):
            w.write(np.full((H, W, 3), k / 4, np.float32))
    with iio2.get_reader(str(path)) as r:
        frames = [f for f in r]
    assert len(frames) == 4 and frames[0].shape == (H, W, 3)
    assert frames[3].mean() > frames[1].mean()
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]


def test_failed_video_leaves_no_file(tmp_path):
    path = tmp_path / "a.mp4"
    with pytest.raises(RuntimeError):
        with images.FrameWriter(path) as w:
            w.write(np.zeros((8, 8, 3), np.float32))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_numbered_sequence(tmp_path):
    with images.FrameWriter(tmp_path / "f_%03d.exr") as w:
        for k in range(3):
            w.write(np.full((2, 3, 3), k, np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f_000.exr", "f_001.exr", "f_002.exr"]
    assert images.read_exr(tmp_path / "f_002.exr")[0, 0, 0] == 2.0
    with pytest.raises(InputError, match="numbered"):
        images.FrameWriter(tmp_path / "plain.png")
