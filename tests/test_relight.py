"""Relighting (relume.lighting.products): light plane geometry, bilinear point lights, patterns, batches."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from relume import lighting as render
from relume.errors import InputError
from relume.core.linalg import Truncation
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples, uniform_random_samples
from relume.evaluation.synthetic import synthetic_transport

LIGHTS = (8, 10)  # (Ly, Lx)
IMAGE = (12, 16, 3)


@pytest.fixture(scope="module")
def model():
    T = synthetic_transport(image_shape=IMAGE, light_shape=LIGHTS, rank=6, shadows=1, seed=3)
    return fit(uniform_random_samples(MatrixRig(T), 20, seed=0), gamma=0.25, truncation=Truncation("relative", 1e-6))


@pytest.fixture(scope="module")
def dense(model):
    return model.matrix()


def bilinear_transport(image_shape, light_shape, seed=0):
    """``T[p, c, light] = a + b·X + d·Y + e·X·Y`` at each grid light's position: bilinear in position.

    Bilinear interpolation between grid lights is exact for it, so the transport of a light at
    any position inside the grid's centres is known: the same formula at that position.
    """
    rng = np.random.default_rng(seed)
    H, W, C = image_shape
    coef = rng.uniform(0.1, 1.0, (4, H, W, C)).astype(np.float64)
    pos = render.grid_light_positions(light_shape)  # (Ly, Lx, 2)
    X, Y = pos[..., 0], pos[..., 1]
    T = coef[0][..., None, None] + coef[1][..., None, None] * X + coef[2][..., None, None] * Y + coef[3][..., None, None] * X * Y
    return T.astype(np.float32), coef


def test_grid_positions_follow_the_convention():
    pos = render.grid_light_positions((2, 4))
    assert pos.shape == (2, 4, 2)
    np.testing.assert_allclose(pos[1, 3], [3.5 / 4, 1.5 / 2])
    np.testing.assert_allclose(pos[0, 0], [0.5 / 4, 0.5 / 2])


def test_point_light_at_a_grid_position_is_that_light():
    Ly, Lx = LIGHTS
    for ly, lx in [(0, 0), (3, 7), (Ly - 1, Lx - 1)]:
        idx, w = render.bilinear_light_weights((lx + 0.5) / Lx, (ly + 0.5) / Ly, LIGHTS)
        vec = np.zeros(Ly * Lx)
        np.add.at(vec, idx, w)
        assert vec[ly * Lx + lx] == pytest.approx(1.0)
        assert vec.sum() == pytest.approx(1.0)


def test_point_light_midway_between_four_lights_weighs_them_equally():
    Ly, Lx = LIGHTS
    idx, w = render.bilinear_light_weights(3.0 / Lx, 2.0 / Ly, LIGHTS)  # between lx 2,3 and ly 1,2
    assert sorted(idx.tolist()) == sorted([1 * Lx + 2, 1 * Lx + 3, 2 * Lx + 2, 2 * Lx + 3])
    np.testing.assert_allclose(w, 0.25)


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1))
def test_bilinear_weights_are_a_partition_of_unity_reproducing_position(x, y):
    Ly, Lx = LIGHTS
    idx, w = render.bilinear_light_weights(x, y, LIGHTS)
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    pos = render.grid_light_positions(LIGHTS).reshape(-1, 2)
    # Linear precision: the weighted mean of the light positions is the (clamped) position itself.
    clamp = [np.clip(x, 0.5 / Lx, 1 - 0.5 / Lx), np.clip(y, 0.5 / Ly, 1 - 0.5 / Ly)]
    np.testing.assert_allclose(w @ pos[idx], clamp, atol=1e-12)


@pytest.mark.parametrize("xy", [(-0.01, 0.5), (0.5, 1.0001), (2.0, 2.0)])
def test_light_outside_the_plane_is_refused(xy):
    with pytest.raises(InputError, match="light plane"):
        render.bilinear_light_weights(*xy, LIGHTS)


def test_point_lights_need_a_grid():
    with pytest.raises(InputError, match="grid of lights"):
        render.point_lights_vector([render.PointLight(0.5, 0.5)], (40,), 3)


def test_off_grid_light_matches_ground_truth_of_a_transport_smooth_in_position():
    """A point light anywhere inside the grid reproduces the analytic transport at that position."""
    T, coef = bilinear_transport(IMAGE, LIGHTS, seed=1)
    rig = MatrixRig(T)
    H, W, _ = IMAGE
    # T has rank 4 in light space: plain Nyström (γ = 1) with 6 pixels and 6 lights is exact.
    rng = np.random.default_rng(0)
    samples = take_samples(rig, rng.choice(H * W, 6, replace=False), rng.choice(80, 6, replace=False))
    model = fit(samples, gamma=1.0, truncation=Truncation("relative", 1e-6))
    for x, y in [(0.137, 0.71), (0.5, 0.5), (0.83, 0.2), (0.3333, 0.9)]:
        image = render.relight_images(model, render.PointLight(x, y))
        truth = coef[0] + coef[1] * x + coef[2] * y + coef[3] * x * y
        # float32 factors and a rank-4 pseudoinverse: errors ~1e-5 relative.
        np.testing.assert_allclose(image, truth, rtol=2e-4, atol=2e-5)
    # Beyond the outermost centres the light takes the edge lights' weights (clamped position).
    edge = render.relight_images(model, render.PointLight(1.0, 0.0))
    xc, yc = 1 - 0.5 / LIGHTS[1], 0.5 / LIGHTS[0]
    np.testing.assert_allclose(edge, coef[0] + coef[1] * xc + coef[2] * yc + coef[3] * xc * yc, rtol=2e-4, atol=2e-5)


def test_relight_equals_the_dense_light_sum_per_channel(model, dense):
    rng = np.random.default_rng(1)
    L = rng.random((3, 3, model.n)).astype(np.float32)
    got = render.relight_images(model, L, block_rows=27)
    ref = render.transport_product(dense, L, model.image_shape)
    assert got.shape == (3,) + IMAGE
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-6)


def test_coloured_light_scales_each_channel_by_its_own_vector(model, dense):
    light = render.PointLight(0.41, 0.27, (1.0, 0.5, 0.0))
    got = render.relight_images(model, light)
    white = render.relight_images(model, render.PointLight(0.41, 0.27))
    np.testing.assert_allclose(got[..., 0], white[..., 0], rtol=1e-6)
    np.testing.assert_allclose(got[..., 1], 0.5 * white[..., 1], rtol=1e-6)
    assert np.all(got[..., 2] == 0)


def test_white_vector_agrees_with_model_relight(model):
    L = np.random.default_rng(2).random(model.n).astype(np.float32)
    np.testing.assert_allclose(render.relight_images(model, L), model.relight_flat(L).reshape(IMAGE), rtol=1e-5, atol=1e-7)


def test_point_light_reconstructs_only_its_four_columns(model):
    """The interactive path: one point light is a combination of the model's own columns."""
    idx, w = render.bilinear_light_weights(0.52, 0.33, LIGHTS)
    cols = model.columns_at(idx)  # (4, H, W, C)
    np.testing.assert_allclose(render.relight_images(model, render.PointLight(0.52, 0.33)), np.tensordot(w, cols, 1), rtol=1e-5, atol=1e-7)


def test_index_lights(model, dense):
    L = render.index_lights_vector([render.IndexLight(5), render.IndexLight(17, (0.0, 1.0, 2.0))], model.n, 3)
    got = render.relight_images(model, L)
    ref = dense[:, 5].reshape(IMAGE) + dense[:, 17].reshape(IMAGE) * np.array([0.0, 1.0, 2.0], np.float32)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)
    with pytest.raises(InputError, match=r"\[0, 80\)"):
        render.index_lights_vector([render.IndexLight(80)], model.n, 3)


def test_parse_lights():
    assert render.parse_point_light("0.2,0.3") == render.PointLight(0.2, 0.3, (1.0,))
    assert render.parse_point_light("0.2,0.3,1,0,0.5").color == (1.0, 0.0, 0.5)
    assert render.parse_index_light("7,1,2,3") == render.IndexLight(7, (1.0, 2.0, 3.0))
    for bad in ["0.2", "a,b", "0.1,0.2,1,1", "0.1,0.2,-1,0,0", "nan,0.2"]:
        with pytest.raises(InputError):
            render.parse_point_light(bad)
    with pytest.raises(InputError):
        render.parse_index_light("1.5")


# ---- patterns -------------------------------------------------------------------------------

def test_white_pattern_of_any_size_is_the_sum_of_every_column(model, dense):
    for shape in [(8, 10), (37, 23), (3, 4)]:
        got = render.relight_pattern(model, np.ones(shape, np.float32))
        np.testing.assert_allclose(got, dense.sum(1).reshape(IMAGE), rtol=1e-5)


def test_pattern_orientation_row_is_ly_column_is_lx(model, dense):
    P = np.zeros(LIGHTS, np.float32)
    P[2, 7] = 1.0
    np.testing.assert_allclose(render.relight_pattern(model, P), dense[:, 2 * LIGHTS[1] + 7].reshape(IMAGE), rtol=1e-5, atol=1e-7)


def test_pattern_downsampling_averages_areas():
    P = np.arange(16 * 20, dtype=np.float32).reshape(16, 20)
    grid = render.resample_pattern(P, (8, 10))[..., 0]
    np.testing.assert_allclose(grid, P.reshape(8, 2, 10, 2).mean(axis=(1, 3)), rtol=1e-6)
    # Non-integer ratio: total power per unit area is kept (mean preserved).
    Q = np.random.default_rng(0).random((23, 37))
    assert render.resample_pattern(Q, (8, 10)).mean() == pytest.approx(Q.mean(), rel=1e-5)


def test_pattern_upsampling_is_bilinear_at_light_centres():
    ramp = np.linspace(0.0, 1.0, 4)[None, :].repeat(3, 0)  # value = (column centre - 1/8) * 4/3
    grid = render.resample_pattern(ramp, (3, 10))[..., 0]
    centres = (np.arange(10) + 0.5) / 10
    expect = np.clip((centres * 4 - 0.5) / 3, 0, 1)  # linear in source pixel coordinate, clamped
    np.testing.assert_allclose(grid[1], expect, atol=1e-6)


def test_resample_matrix_rows_sum_to_one():
    for s, t in [(5, 3), (3, 5), (7, 7), (1, 4), (4, 1)]:
        np.testing.assert_allclose(render.resample_matrix(s, t).sum(1), 1.0)
    np.testing.assert_allclose(render.resample_matrix(6, 6), np.eye(6))


def test_coloured_pattern_lights_each_channel(model, dense):
    P = np.zeros(LIGHTS + (3,), np.float32)
    P[..., 0] = 1.0  # red everywhere
    P[4, 4, 2] = 2.0  # one blue light at power 2
    got = render.relight_pattern(model, P)
    Tm = dense.reshape(IMAGE + (-1,))
    np.testing.assert_allclose(got[..., 0], Tm[..., 0, :].sum(-1), rtol=1e-5)
    assert np.all(got[..., 1] == 0)
    np.testing.assert_allclose(got[..., 2], 2 * Tm[..., 2, 4 * LIGHTS[1] + 4], rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("bad, match", [
    (np.ones((4, 4, 2)), "channels"),
    (-np.ones((4, 4)), "non-negative"),
    (np.full((4, 4), np.nan), "finite"),
    (np.ones(5), "image"),
])
def test_pattern_of_the_wrong_kind_is_refused(bad, match):
    with pytest.raises(InputError, match=match):
        render.pattern_vector(bad, LIGHTS, 3)


def test_batch_of_patterns_has_a_leading_axis(model):
    Ls = np.stack([render.pattern_vector(np.full((4, 5), v, np.float32), LIGHTS, 3) for v in (1.0, 2.0)])
    out = render.relight_images(model, Ls)
    assert out.shape == (2,) + IMAGE
    np.testing.assert_allclose(out[1], 2 * out[0], rtol=1e-6)


def test_light_vector_shape_is_checked(model):
    with pytest.raises(InputError, match="shape"):
        render.relight_images(model, np.ones(model.n + 1))
    with pytest.raises(InputError, match="shape"):
        render.relight_images(model, np.ones((2, model.n)))


def test_keyframes_interpolate_linearly():
    keys = [(0.0, [render.PointLight(0.0, 0.5)]), (1.0, [render.PointLight(1.0, 0.5, (1.0, 0.0, 0.0))])]
    frames = render.interpolate_keyframes(keys, 5)
    assert [f[0].x for f in frames] == pytest.approx([0, 0.25, 0.5, 0.75, 1.0])
    assert frames[2][0].color == pytest.approx((1.0, 0.5, 0.5))
    with pytest.raises(InputError, match="same number"):
        render.interpolate_keyframes([(0, [render.PointLight(0, 0)]), (1, [])], 3)


def test_light_tiles_sum_to_the_untiled_product(model, dense):
    """Blocks of 30000 rows tile the 80 lights in tiles of 34 (light_tile_size): same sums up to rounding."""
    assert render.light_tile_size(30000) < model.n
    L = np.random.default_rng(4).random((2, 3, model.n)).astype(np.float32)
    tiled = render.relight_images(model, L, block_rows=30000)
    np.testing.assert_allclose(tiled, render.transport_product(dense, L, model.image_shape), rtol=1e-5, atol=1e-6)
    assert len(render.light_tiles(L, None, 34)) == 3


def test_top_level_api_relights_as_the_flat_product(model):
    """The public API's image relighting equals the model's flat product under the same light vector."""
    import relume

    assert all(hasattr(relume, name) for name in relume.__all__) and not hasattr(relume, "relight")
    light = relume.PointLight(0.3, 0.6, (1.0, 0.5, 0.25))
    image = relume.relight_images(model, [light])
    L = render.point_lights_vector([light], model.light_shape, model.n_channels)  # (C, n)
    flat = np.stack([model.relight_flat(L[ch])[ch::model.n_channels] for ch in range(model.n_channels)], axis=-1)
    np.testing.assert_allclose(image, flat.reshape(model.image_shape), rtol=1e-5, atol=1e-7)


def test_light_list_model_takes_index_lights_not_points():
    T = synthetic_transport(image_shape=(6, 8, 3), light_shape=(40,), rank=4, seed=1)
    model = fit(uniform_random_samples(MatrixRig(T), 10, seed=0), gamma=0.25, truncation=Truncation("relative", 1e-6))
    img = render.relight_images(model, render.IndexLight(7, (1.0, 0.0, 1.0)))
    col = model.columns_at([7])[0]
    np.testing.assert_allclose(img[..., 0], col[..., 0], rtol=1e-6)
    assert np.all(img[..., 1] == 0)
    with pytest.raises(InputError, match="light-index"):
        render.relight_images(model, render.PointLight(0.5, 0.5))
    with pytest.raises(InputError, match="grid of lights"):
        render.pattern_vector(np.ones((4, 4)), model.light_shape, 3)
