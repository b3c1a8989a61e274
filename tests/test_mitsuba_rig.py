"""The virtual rig at tiny sizes: shapes, dtypes, determinism, non-negativity, linearity,
rows by reciprocity against brute-force rows, and marble's symmetry.

Tolerances come from measured noise: two renders with different seeds estimate one render's
relative noise ``σ = ||a - b|| / (√2 ||(a + b)/2||)``; two independent estimates of the same
quantity then differ by about ``√(σ₁² + σ₂²)``, and the bound is twice that.
"""

import numpy as np
import pytest

from relume.errors import InputError
from relume.capture.rigs import Rig
from relume.capture.rigs.mitsuba import MitsubaRig

W, H = 16, 12
LX, LY = 6, 6
PIXELS = np.array([6 * W + 8, 9 * W + 3, 10 * W + 12, 3 * W + 5, 7 * W + 7, 11 * W + 1])
#: Dr.Jit accumulates samples into pixels with parallel atomic adds, so two renders with one seed
#: agree to float32 rounding of the sum order, not bit for bit (measured: < 1e-7 relative for the
#: path tracer, ~1e-4 for light tracing); this bound is far below the Monte Carlo noise (~1e-1).
SAME_SEED_RTOL = 1e-3


def relative_noise(a, b):
    return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))


def full_matrix(rig):
    cols = rig.columns(np.arange(rig.n_lights))  # (n, H, W, C)
    return np.moveaxis(cols, 0, -1).reshape(rig.image_shape + tuple(rig.light_shape))


@pytest.fixture(scope="module")
def shadow():
    return MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=0)


def test_shapes_and_dtypes(shadow):
    assert isinstance(shadow, Rig)
    assert shadow.image_shape == (H, W, 3) and shadow.light_shape == (LY, LX)
    c = shadow.columns([0, 35])
    r = shadow.rows([0, W * H - 1])
    assert c.shape == (2, H, W, 3) and c.dtype == np.float32
    assert r.shape == (2, 3, LY, LX) and r.dtype == np.float32
    assert shadow.columns([]).shape == (0, H, W, 3)
    with pytest.raises(InputError):
        shadow.columns([36])
    with pytest.raises(InputError):
        shadow.rows([W * H])


def test_determinism_and_frozen_noise(shadow):
    a = shadow.columns([14])[0]
    b = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=0).columns([14])[0]
    assert np.allclose(a, b, rtol=0, atol=SAME_SEED_RTOL * a.max())
    c = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=1).columns([14])[0]
    assert relative_noise(a, c) > 10 * SAME_SEED_RTOL  # another seed: other noise
    ra = shadow.rows([PIXELS[0]])
    rb = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=0).rows([PIXELS[0]])
    assert np.allclose(ra, rb, rtol=0, atol=SAME_SEED_RTOL * ra.max())


def test_independent_noise_seeds_each_light():
    frozen = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=16, seed=0)
    indep = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=16, seed=0, independent_noise=True)
    assert frozen.renderer._seed(3) == frozen.renderer._seed(7) == 0
    assert indep.renderer._seed(3) != indep.renderer._seed(7)
    assert relative_noise(frozen.columns([7])[0], indep.columns([7])[0]) > 10 * SAME_SEED_RTOL


@pytest.mark.parametrize("scene", ["shadow", "interreflection", "caustic", "general", "marble"])
def test_non_negative_and_finite(scene):
    rig = MitsubaRig(scene, size=(8, 6), lights=(3, 3), spp=4, seed=0)
    c = rig.columns([0, rig.n_lights - 1])
    r = rig.rows([0, 47])
    for a in (c, r):
        assert np.all(np.isfinite(a)) and a.min() >= 0
    assert c.sum() > 0


def test_linear_in_light_power(shadow):
    """Doubling the dot's radiance doubles the image (same seed, same paths)."""
    r = shadow.renderer
    base = r.column(20)
    scene, params = r._column_scene()
    key = "dot.emitter.radiance.value"
    original = type(params[key])(params[key])
    try:
        params[key] = original * 2
        params.update()
        doubled = r.column(20)
    finally:
        params[key] = original
        params.update()
    assert np.allclose(doubled, 2 * base, rtol=1e-5, atol=1e-6 * base.max())


def test_superposition_all_lights_is_the_sum_of_columns():
    """The plane lit at once equals the sum of its single-light columns, within noise."""
    rigs = [MitsubaRig("shadow", size=(W, H), lights=(4, 4), spp=16, seed=s) for s in (0, 1)]
    sums = [full_matrix(rig).sum(axis=(3, 4)) for rig in rigs]
    everything = rigs[0].renderer.preview()[0]
    sigma = relative_noise(*sums)
    err = np.linalg.norm(everything - sums[0]) / np.linalg.norm(sums[0])
    assert err <= 2 * np.sqrt(2) * sigma, (err, sigma)


@pytest.mark.parametrize("scene, lights, spp", [("shadow", (LX, LY), 32), ("interreflection", (4, 4), 16)])
def test_rows_by_reciprocity_match_brute_force_rows(scene, lights, spp):
    """Reciprocal rows, scaled by the derived 1/(π A_pix), match rows cut from all columns."""
    rigs = [MitsubaRig(scene, size=(W, H), lights=lights, spp=spp, seed=s) for s in (0, 1)]
    ys, xs = np.divmod(PIXELS, W)
    brute = [full_matrix(rig)[ys, xs] for rig in rigs]  # (k, C, Ly, Lx)
    recip = [rig.rows(PIXELS) for rig in rigs]
    bound = 2 * np.hypot(relative_noise(*brute), relative_noise(*recip))
    err = np.linalg.norm(recip[0] - brute[0]) / np.linalg.norm(brute[0])
    assert err <= bound, (err, bound)
    # the global scale is derived, not fitted: the best fitted scale is 1 within the noise
    fitted = float((recip[0] * brute[0]).sum() / (recip[0] ** 2).sum())
    assert abs(fitted - 1) <= bound, fitted


@pytest.fixture(scope="module")
def marble():
    """Marble at 8x6 px (48 laser spots) rendered with two seeds: ([rig, rig], [T, T])."""
    rigs = [MitsubaRig("marble", size=(8, 6), spp=32, seed=s) for s in (0, 1)]
    return rigs, [full_matrix(rig) for rig in rigs]


def test_marble_is_symmetric_within_noise(marble):
    rigs, Ts = marble
    h, w = 6, 8
    assert rigs[0].light_shape == (h, w) and rigs[0].symmetric
    M = [np.moveaxis(T, 2, -1).reshape(h * w, h * w, 3) for T in Ts]
    sigma = relative_noise(*M)
    asym = np.linalg.norm(M[0] - M[0].transpose(1, 0, 2)) / np.linalg.norm(M[0])
    # M and Mᵀ are two estimates of the same matrix (off the diagonal independent ones)
    assert asym <= 2 * np.sqrt(2) * sigma, (asym, sigma)
    # rows are columns
    assert np.array_equal(rigs[0].rows([5])[0], np.moveaxis(rigs[0].columns([5])[0], -1, 0))
    assert np.isfinite(rigs[0].renderer.surface_points()).all()


def test_marble_patterns_are_weighted_sums_of_its_columns(marble):
    """Marble's light patterns (the spots' plane as one textured emitter inside the slab) match the
    weighted sums of its columns within the noise; its pixel patterns are its light patterns."""
    rigs, Ts = marble
    h, w = 6, 8
    X = np.zeros((1, h, w), np.float32)
    X[0, :, : w // 2] = 1.0  # the left half of the spots
    sums = [np.tensordot(T, X[0], axes=([3, 4], [0, 1])) for T in Ts]  # (H, W, C)
    pats = [rig.patterns(X)[0] for rig in rigs]
    bound = 2 * np.hypot(relative_noise(*sums), relative_noise(*pats))
    err = np.linalg.norm(pats[0] - sums[0]) / np.linalg.norm(sums[0])
    assert err <= bound, (err, bound)
    assert np.allclose(rigs[0].pixel_patterns(X)[0], np.moveaxis(pats[0], -1, 0), rtol=0, atol=SAME_SEED_RTOL * pats[0].max())


def test_caustic_glass_coverage():
    """The mix's weights: a fraction per pixel, 1 inside the glass, 0 on the floor and wall."""
    m = MitsubaRig("caustic", size=(W, H), lights=(LX, LY), spp=4).renderer.glass_coverage()
    assert m.shape == (H, W, 1) and m.min() >= 0 and m.max() <= 1
    assert (m == 1).sum() >= 4 and (m == 0).mean() > 0.5
    assert MitsubaRig("shadow", size=(W, H), spp=4).renderer.glass_coverage().max() == 0


def test_a_list_of_directions():
    """A light stage: distant lights; columns only."""
    dirs = np.array([[0.0, 1.0, 0.0], [0.5, 1.0, 0.3], [-0.4, 0.8, 0.4]])
    rig = MitsubaRig("interreflection", size=(8, 6), spp=16, seed=0, directions=dirs)
    assert rig.light_shape == (3,)
    c = rig.columns([0, 1, 2])
    assert c.shape == (3, 6, 8, 3) and c.min() >= 0 and c[0].sum() > 0
    assert not np.allclose(c[0], c[1])
    with pytest.raises(InputError, match="grid"):
        rig.rows([0])
    with pytest.raises(InputError, match="directions"):
        MitsubaRig("shadow", size=(8, 6), directions=np.zeros((2, 3))).columns([0])


def test_rows_with_few_paths_per_entry_warn_once():
    import warnings

    few = MitsubaRig("shadow", size=(8, 6), lights=(16, 8), spp=4, seed=0)  # 4·48 paths over 128 lights: 2 each
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        few.rows(PIXELS[:1] % 48)
        few.rows(PIXELS[1:2] % 48)
    said = [str(w.message) for w in caught if "path(s) per entry" in str(w.message)]
    assert len(said) == 1 and "2 light path(s) per entry at 16x8 lights" in said[0] and "row_spp=64" in said[0]
    clean = MitsubaRig("shadow", size=(8, 6), lights=(16, 8), spp=4, seed=0, row_spp=16)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        clean.rows(PIXELS[:1] % 48)
    assert not [w for w in caught if "path(s) per entry" in str(w.message)]


def test_a_seed_per_image_measures_each_columns_noise_from_two_passes():
    """Under independent noise a column is two passes of half the paths: the passes' difference
    measures its noise at each pixel, which the clean truth's distance confirms."""
    lights = np.array([3, 14, 21, 30])
    rig = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=0, independent_noise=True)
    cols = rig.columns(lights)
    variance = rig.column_noise(lights)
    assert variance.shape == cols.shape and variance.dtype == np.float32 and variance.min() >= 0
    assert rig.column_noise([5]) is None  # a light it has not rendered
    # a reference with 32x the paths and another seed: its own noise is 1/32 of the captures'
    clean = MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=1024, seed=7).columns(lights)
    actual = float(np.sum((cols.astype(np.float64) - clean) ** 2))
    assert 0.7 < float(np.sum(variance, dtype=np.float64)) / actual < 1.4
    # with one seed for every image the noise is alike from light to light: not each image's own
    assert MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=0).column_noise(lights) is None
