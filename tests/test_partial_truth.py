"""Partial truth: test lights (and pixels) only, eq 15 over them, and its bootstrap interval."""

import json

import numpy as np
import pytest

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.core.method import kernel_nystrom
from relume.core.metrics import bootstrap_ratio_interval, model_partial_error, model_relative_error, partial_relative_error
from relume.errors import InputError
from relume.io.datasets import PartialTruth, is_partial_truth, load_partial_truth, save_dataset, save_partial_truth


def _partial(rng, H=6, W=8, C=3, light_shape=(4, 5), K=6, P=2):
    n = int(np.prod(light_shape))
    lights = np.sort(rng.choice(n, K, replace=False))
    pixels = np.sort(rng.choice(H * W, P, replace=False))
    return PartialTruth(rng.random((H, W, C, K), dtype=np.float32), lights,
                        rng.random((P, C) + light_shape, dtype=np.float32), pixels, light_shape)


@pytest.mark.parametrize("suffix", [".npz", ".zarr"])
def test_partial_truth_round_trip(tmp_path, suffix):
    pt = _partial(np.random.default_rng(0))
    path = tmp_path / f"t{suffix}"
    save_partial_truth(path, pt)
    assert is_partial_truth(path)
    back = load_partial_truth(path)
    np.testing.assert_array_equal(back.columns, pt.columns)
    np.testing.assert_array_equal(back.rows, pt.rows)
    np.testing.assert_array_equal(back.lights, pt.lights)
    np.testing.assert_array_equal(back.pixels, pt.pixels)
    assert back.light_shape == pt.light_shape and back.image_shape == (6, 8, 3)
    save_partial_truth(path, pt)  # relume's own output: replaced without --force


def test_partial_truth_refuses_bad_members(tmp_path):
    pt = _partial(np.random.default_rng(1))
    bad = PartialTruth(pt.columns, np.r_[pt.lights[:-1], pt.lights[0]], pt.rows, pt.pixels, pt.light_shape)
    with pytest.raises(InputError, match="test_lights must not repeat"):
        save_partial_truth(tmp_path / "a.npz", bad)
    bad = PartialTruth(pt.columns, pt.lights, pt.rows[:, :2], pt.pixels, pt.light_shape)
    with pytest.raises(InputError, match="test_rows must have shape"):
        save_partial_truth(tmp_path / "b.npz", bad)
    neg = pt.columns.copy()
    neg[0, 0, 0, 0] = -1
    with pytest.raises(InputError, match="non-negative"):
        save_partial_truth(tmp_path / "c.npz", PartialTruth(neg, pt.lights, pt.rows, pt.pixels, pt.light_shape))
    save_dataset(tmp_path / "full.npz", np.ones((2, 2, 1, 3), np.float32))
    assert not is_partial_truth(tmp_path / "full.npz")
    with pytest.raises(InputError, match="must be a partial truth"):
        load_partial_truth(tmp_path / "full.npz")


def test_every_light_a_test_light_gives_the_full_eq15(scene_dataset):
    """With every light a test light, eq 15 over the partial truth is the full eq 15."""
    model = kernel_nystrom(uniform_random_samples(MatrixRig(scene_dataset.T), 40, seed=0), gamma=0.5, seed=0)
    T = scene_dataset.matrix()
    n = T.shape[1]
    pt = PartialTruth(np.asarray(scene_dataset.T).reshape(model.image_shape + (n,)), np.arange(n),
                      np.zeros((0, 3) + model.light_shape, np.float32), np.zeros(0, np.int64), model.light_shape)
    got = model_partial_error(model, pt)
    assert got["relative_error"] == pytest.approx(model_relative_error(model, T), rel=1e-9)
    assert got["test_lights"] == n - len(model.lights)
    lo, hi = got["relative_error_interval"]
    assert lo <= got["relative_error"] <= hi


def test_test_rows_add_their_entries_once(scene_dataset):
    """Rows at test lights are not counted twice: all lights and all pixels as tests = the full eq 15."""
    model = kernel_nystrom(uniform_random_samples(MatrixRig(scene_dataset.T), 30, seed=1), gamma=0.5, seed=1)
    T = scene_dataset.matrix()
    m, n = T.shape
    H, W, C = model.image_shape
    lights = np.arange(0, n, 2)  # half the lights as test lights, every pixel as a test pixel
    pixels = np.arange(H * W)
    R = model.matrix()
    got = partial_relative_error(T[:, lights], R[:, lights], lights, T, R, pixels, n_channels=C,
                                 sampled_pixels=model.pixels, sampled_lights=model.lights)
    assert got["relative_error"] == pytest.approx(model_relative_error(model, T), rel=1e-9)


def test_interval_holds_the_full_eq15(scene_dataset):
    """The 95 % bootstrap interval over K random test lights holds the full eq 15 in >= 90 % of trials."""
    T = scene_dataset.matrix()
    m, n = T.shape
    model = kernel_nystrom(uniform_random_samples(MatrixRig(scene_dataset.T), 40, seed=2), gamma="paper", seed=2)
    full = model_relative_error(model, T)
    R = model.matrix()
    unsampled = np.setdiff1d(np.arange(n), model.lights)
    rng = np.random.default_rng(0)
    trials, held = 60, 0
    for t in range(trials):
        lights = np.sort(rng.choice(unsampled, 40, replace=False))
        got = partial_relative_error(T[:, lights], R[:, lights], lights, n_channels=3, sampled_pixels=model.pixels,
                                     sampled_lights=model.lights, resamples=1000, seed=t)
        lo, hi = got["relative_error_interval"]
        held += lo <= full <= hi
    assert held / trials >= 0.90, (held, trials, full)


def test_bootstrap_interval_of_one_unit_is_the_estimate():
    lo, hi = bootstrap_ratio_interval([(np.array([4.0]), np.array([16.0]))])
    assert lo == hi == pytest.approx(0.5)


def _cli(args):
    from relume.cli import main

    with pytest.raises(SystemExit) as e:
        main(args)
    return e.value.code


def test_scene_render_test_lights_and_acquire_against_them(tmp_path, capsys):
    """`scene render --test-lights K --test-pixels P` renders the rig's own columns and rows at
    its recorded indices, and `acquire --truth` reports eq 15 with an interval against it."""
    from relume.capture.rigs.mitsuba import MitsubaRig

    out = tmp_path / "truth.npz"
    assert _cli(["scene", "render", "shadow", "--lights", "6x5", "--size", "12x9", "--spp", "4", "--test-lights", "7",
                 "--test-pixels", "2", "-o", str(out)]) in (0, None)
    pt = load_partial_truth(out)
    assert pt.columns.shape == (9, 12, 3, 7) and pt.rows.shape == (2, 3, 5, 6) and pt.light_shape == (5, 6)
    rig = MitsubaRig("shadow", size=(12, 9), lights=(6, 5), spp=4)
    np.testing.assert_allclose(np.moveaxis(rig.columns(pt.lights), 0, -1), pt.columns, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(rig.rows(pt.pixels), pt.rows, rtol=1e-3, atol=1e-6)
    assert json.loads(pt.description)["partial"]["test_lights"] == 7
    capsys.readouterr()
    code = _cli(["acquire", "--rig", "scene:shadow,lights=6x5,size=12x9,spp=4", "--batch", "4", "--max-samples", "8",
                 "--gamma", "0.5", "--truth", str(out), "-o", str(tmp_path / "m.zarr"), "--json"])
    assert code in (0, None)
    record = json.loads(capsys.readouterr().out)
    lo, hi = record["relative_error_interval"]
    assert lo <= record["relative_error"] <= hi
    assert 1 <= record["partial_truth"]["test_lights"] <= 7  # sampled test lights are left out
    # compare: a test light against its rendered column, and eq 15 over the whole partial truth
    fig = tmp_path / "c.png"
    assert _cli(["compare", str(tmp_path / "m.zarr"), "--truth", str(out), "--light-index", str(int(pt.lights[0])),
                 "-o", str(fig), "--json"]) in (0, None)
    shown = json.loads(capsys.readouterr().out)
    assert shown["matrix_relative_error"] == pytest.approx(record["relative_error"], rel=1e-6)
    assert shown["matrix_relative_error_interval"] == pytest.approx(record["relative_error_interval"], rel=1e-6)
    other = int(np.setdiff1d(np.arange(30), pt.lights)[0])
    assert _cli(["compare", str(tmp_path / "m.zarr"), "--truth", str(out), "--light-index", str(other), "-o", str(fig),
                 "--force"]) == 2
    assert "test lights only" in capsys.readouterr().err


def test_test_pixels_need_test_lights(tmp_path, capsys):
    assert _cli(["scene", "render", "shadow", "--test-pixels", "2", "-o", str(tmp_path / "t.npz")]) == 2
    assert "--test-pixels needs --test-lights" in capsys.readouterr().err


def test_row_spp_lowers_the_per_entry_noise_of_rows():
    """At many lights the equal-paths rule gives one path per dual pixel (per entry); row_spp raises it."""
    from relume.capture.rigs.registry import open_rig

    def noise(extra):
        a, b = (open_rig(f"scene:shadow,lights=64x48,size=8x6,spp=4,seed={s}{extra}").rig.rows([27])[0] for s in (0, 1))
        return float(np.linalg.norm(a - b) / np.linalg.norm(a + b))

    default, more = noise(""), noise(",row_spp=64")
    assert more < default / 3  # 1 -> 64 paths per entry: noise / 8 in expectation


def test_independent_noise_in_the_rig_spec_gives_each_image_its_own_seed():
    """``independent_noise=1`` seeds light j with 1 + j: the same light renders the same image
    again, and not the image of the frozen rig (seed 0 for every light)."""
    from relume.capture.rigs.registry import open_rig

    frozen = open_rig("scene:shadow,lights=8x8,size=8x6,spp=2").rig
    independent = open_rig("scene:shadow,lights=8x8,size=8x6,spp=2,independent_noise=1").rig
    assert independent.independent_noise and not frozen.independent_noise
    a, b = independent.columns([3, 3])
    assert np.array_equal(a, b)  # a light's seed is fixed: renders are reproducible
    assert not np.array_equal(frozen.columns([3])[0], a)  # light 3 has seed 0 + 1 + 3, not 0
    with pytest.raises(InputError, match="independent_noise must be 0 or 1"):
        open_rig("scene:shadow,lights=8x8,size=8x6,independent_noise=yes")
