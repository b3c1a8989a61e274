"""The virtual rig under patterns (issue 29): light patterns ``T x`` (the whole light plane as one
emitter with a texel per dot) against the weighted sum of the dots' columns, pixel patterns
``yᵀ T`` (the laser showing the pattern) against the weighted sum of the rows, the refusals.

Tolerances come from measured noise, as in tests/test_mitsuba_rig.py: two renders with different
seeds estimate each side's relative noise σ; two independent estimates of one quantity differ by
about ``√(σ₁² + σ₂²)``, and the bound is twice that. Each such test also checks that the bound can
fail: the pattern flipped along the plane's depth lies outside it.
"""

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from relume.capture.rigs import DualPatternRig, PatternRig  # noqa: E402
from relume.capture.rigs.mitsuba import MitsubaRig  # noqa: E402
from relume.errors import InputError  # noqa: E402

W, H = 16, 12
LX, LY = 6, 6
#: Renders with one seed agree to float32 rounding of Dr.Jit's parallel accumulation, not bit for
#: bit (tests/test_mitsuba_rig.py measured < 1e-7 relative for the path tracer, ~1e-4 for light
#: tracing); far below the Monte Carlo noise (~1e-1).
SAME_SEED_RTOL = 1e-3


def relative_noise(a, b):
    return float(np.linalg.norm(a - b) / (np.sqrt(2) * np.linalg.norm((a + b) / 2)))


def relative_error(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def light_patterns(light_shape, seed=0):
    """A dense random pattern and the near half of the plane (rows ly < Ly/2) at unit power."""
    X = np.zeros((2,) + tuple(light_shape), np.float32)
    X[0] = np.random.default_rng(seed).random(light_shape)
    X[1, : light_shape[0] // 2] = 1.0
    return X


def weighted(X, samples):
    """``Σ_j X[i, j] samples[j]``: (k,) + light_shape weights over (n, ...) samples."""
    return np.tensordot(X.reshape(len(X), -1).astype(np.float64), samples.astype(np.float64), axes=(1, 0))


@pytest.fixture(scope="module")
def shadows():
    """``shadow`` at 16x12 px and 6x6 lights with two seeds, and each one's full set of columns."""
    rigs = [MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=32, seed=s) for s in (0, 1)]
    return rigs, [rig.columns(np.arange(rig.n_lights)) for rig in rigs]


def test_shapes_and_refusals(shadows):
    rig = shadows[0][0]
    assert isinstance(rig, PatternRig) and isinstance(rig, DualPatternRig)
    X = light_patterns(rig.light_shape)
    p = rig.patterns(X)
    assert p.shape == (2, H, W, 3) and p.dtype == np.float32 and p.min() >= 0 and p.sum() > 0
    q = rig.pixel_patterns(np.ones((1, H, W)))
    assert q.shape == (1, 3, LY, LX) and q.dtype == np.float32 and q.sum() > 0
    assert rig.patterns(np.zeros((0, LY, LX))).shape == (0, H, W, 3)
    assert rig.pixel_patterns(np.zeros((0, H, W))).shape == (0, 3, LY, LX)
    assert not rig.patterns(np.zeros((1, LY, LX))).any()  # no light, no image (nothing rendered)
    with pytest.raises(InputError, match=r"patterns must be non-negative .*x\+ and x-.*got -0\.5 in pattern 1"):
        rig.patterns(np.stack([X[0], X[1] - 0.5]))
    with pytest.raises(InputError, match=r"patterns must have shape \(k,\) \+ \(6, 6\), got \(6, 6\)"):
        rig.patterns(X[0])
    with pytest.raises(InputError, match="finite"):
        rig.patterns(np.full((1, LY, LX), np.nan))
    with pytest.raises(InputError, match="must be at most"):  # finite, but its radiance overflows float32
        rig.patterns(np.full((1, LY, LX), 3e38))
    with pytest.raises(InputError, match=r"pixel patterns must have shape \(k,\) \+ \(12, 16\)"):
        rig.pixel_patterns(np.ones((1, W, H)))
    with pytest.raises(InputError, match="pixel patterns must be non-negative"):
        rig.pixel_patterns(-np.ones((1, H, W)))
    stage = MitsubaRig("shadow", size=(8, 6), spp=4, directions=np.array([[0.0, 1.0, 0.0], [0.3, 1.0, 0.0]]))
    for call, arg in ((stage.patterns, np.ones((1, 2))), (stage.pixel_patterns, np.ones((1, 6, 8)))):
        with pytest.raises(InputError, match="light plane's grid"):
            call(arg)


#: Samples per pixel of the pattern renders compared with sums of columns: a pattern is one render,
#: so 8x a column's spp costs 8 columns, and its noise (measured: 0.19 relative at 32 spp for the
#: half plane) falls below that of the 18-column sum (0.12), so the bound (2√(σ₁² + σ₂²), then
#: about 0.28) separates the half plane from its mirror image (0.42 apart).
PATTERN_SPP = 256


def test_a_pattern_is_the_weighted_sum_of_the_dots_columns(shadows):
    rigs, cols = shadows
    X = light_patterns(rigs[0].light_shape)
    sums = [weighted(X, c) for c in cols]
    pats = [MitsubaRig("shadow", size=(W, H), lights=(LX, LY), spp=PATTERN_SPP, seed=s).patterns(X) for s in (0, 1)]
    flipped = weighted(X[:, ::-1], cols[0])  # the plane's depth reversed: a wrong texel layout
    for i in range(len(X)):
        bound = 2 * np.hypot(relative_noise(sums[0][i], sums[1][i]), relative_noise(pats[0][i], pats[1][i]))
        err = relative_error(pats[0][i], sums[0][i])
        assert err <= bound, (i, err, bound)
        assert abs(pats[0][i].sum() / sums[0][i].sum() - 1) <= bound  # the power is the pattern's, not rescaled
    assert relative_error(pats[0][1], flipped[1]) > bound  # the test can tell the half planes apart


def test_a_one_dot_pattern_renders_that_dots_column(shadows):
    """The area emitter samples its texture by value, so one lit texel is sampled as the dot over
    that cell: with one seed the two renders trace the same paths (up to float rounding)."""
    rigs, cols = shadows
    for j in (0, 14, LX * LY - 1):
        X = np.zeros((1, LY, LX), np.float32)
        X.reshape(-1)[j] = 1.0
        got = rigs[0].patterns(X)[0]
        assert np.allclose(got, cols[0][j], rtol=0, atol=SAME_SEED_RTOL * cols[0][j].max()), j
        assert np.allclose(rigs[0].patterns(3 * X)[0], 3 * got, rtol=1e-5, atol=1e-6 * got.max())  # linear in power


def test_a_pixel_pattern_is_the_weighted_sum_of_rows():
    w, h = 8, 6
    rigs = [MitsubaRig("shadow", size=(w, h), lights=(4, 4), spp=64, seed=s) for s in (0, 1)]
    Y = np.zeros((2, h, w), np.float32)
    Y[1, 1:4, 1:3] = 1.0  # a block on the left of the image
    lit = Y[1] + Y[1, :, ::-1] > 0  # it and its mirror image: 12 pixels, whose rows are all a sum needs
    Y[0][lit] = np.random.default_rng(1).random(int(lit.sum()))
    pixels = np.flatnonzero(lit)
    rows = [np.zeros((w * h, 3, 4, 4), np.float32) for _ in rigs]
    for r, rig in zip(rows, rigs):
        r[pixels] = rig.rows(pixels)
    sums = [weighted(Y, r) for r in rows]
    pats = [rig.pixel_patterns(Y) for rig in rigs]
    for i in range(len(Y)):
        bound = 2 * np.hypot(relative_noise(sums[0][i], sums[1][i]), relative_noise(pats[0][i], pats[1][i]))
        err = relative_error(pats[0][i], sums[0][i])
        assert err <= bound, (i, err, bound)
    assert relative_error(pats[0][1], weighted(Y[:, :, ::-1], rows[0])[1]) > bound  # left and right told apart
    # one lit pixel is that pixel's row, and the projector's sampling is by value: 2y gives twice the reading
    e = np.zeros((1, h, w), np.float32)
    e[0, 2, 5] = 1.0
    one = rigs[0].pixel_patterns(e)[0]
    assert np.allclose(one, rows[0][2 * w + 5], rtol=0, atol=SAME_SEED_RTOL * one.max())
    assert np.allclose(rigs[0].pixel_patterns(2 * Y[:1])[0], 2 * pats[0][0], rtol=1e-5, atol=1e-6 * pats[0][0].max())


def test_independent_noise_gives_each_pattern_its_seed():
    """Frozen noise: every pattern renders with the rig's seed (2x gives exactly twice the image).
    Independent noise: a seed drawn from the pattern's values, so the same pattern again is the same
    image and another pattern (2x) has other noise."""
    X = light_patterns((3, 3))[:1]
    frozen = MitsubaRig("shadow", size=(8, 6), lights=(3, 3), spp=8, seed=0)
    a, b = frozen.patterns(np.concatenate([X, 2 * X]))
    assert np.allclose(b, 2 * a, rtol=1e-5, atol=1e-6 * b.max())
    indep = MitsubaRig("shadow", size=(8, 6), lights=(3, 3), spp=8, seed=0, independent_noise=True)
    a, again, b = indep.patterns(np.concatenate([X, X, 2 * X]))
    assert np.allclose(again, a, rtol=0, atol=SAME_SEED_RTOL * a.max())
    assert relative_noise(b / 2, a) > 10 * SAME_SEED_RTOL
