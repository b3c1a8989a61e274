"""The held-out estimator (relume.holdout): exactness, search, cutoff rule, extrapolation."""

import numpy as np
import pytest

from relume import holdout as H
from relume.rigs import MatrixRig
from relume.sampling import uniform_random_samples
from relume.synthetic import synthetic_transport


def _samples(T, S, seed=0, symmetric=False):
    return uniform_random_samples(MatrixRig(T), S, seed=seed, symmetric=symmetric)


def test_exactly_low_rank_kernel_space_is_predicted_exactly_at_its_gamma():
    # f(T) = T^0.25 has rank 4: with 16 samples the held-out prediction at γ = 0.25 is exact
    # up to float32 round-off of T (values ~1e-1, relative 1e-7, raised to the 4th power ~1e-6).
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=4, gamma0=0.25, seed=1)
    s = _samples(T, 16)
    best = H.best_score(H.holdout_scores(s, 0.25))
    assert best.holdout_error < 1e-3
    # ... and far from exact at γ = 1, where the matrix has full rank.
    assert H.best_score(H.holdout_scores(s, 1.0)).holdout_error > 10 * best.holdout_error


def test_auto_finds_the_linearising_gamma():
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=4, gamma0=0.25, seed=1)
    s = _samples(T, 16)
    est = H.estimate_gamma_holdout(s)
    # The held-out error is V-shaped around the exact γ here (not the smooth bowl of rendered
    # data), so a handful of steps lands near 0.25, not on it.
    assert 0.2 <= est.gamma <= 0.35
    for g in (0.1, 1.0):
        assert est.objective < H.best_score(H.holdout_scores(s, g)).holdout_error
    assert est.evaluations <= 13  # grid of 7 + at most 4 parabolic steps + the extrapolation's fold count
    assert est.truncation.startswith("relative:")


def test_auto_keeps_gamma_one_where_the_matrix_is_linear_low_rank():
    # T itself has rank 3 (γ0 = 1): γ = 1 predicts exactly and auto must not do worse.
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=3, gamma0=1.0, seed=2)
    s = _samples(T, 12)
    est = H.estimate_gamma_holdout(s)
    assert est.objective <= H.select_truncation(s, 1.0).relative_error + 1e-9


def test_symmetric_samples_are_scored():
    H_, W = 6, 8
    rng = np.random.default_rng(0)
    X = rng.random((H_ * W, 3))
    M = (X @ X.T) ** 2  # symmetric, rank 6 after sqrt
    T = np.repeat(M.reshape(H_, W, 1, H_, W), 3, axis=2).astype(np.float32)
    s = _samples(T, 12, symmetric=True)
    best = H.best_score(H.holdout_scores(s, 0.5))
    assert np.isfinite(best.holdout_error) and best.holdout_error < 1e-3
    assert len(best.side_errors) == 1


def test_same_seed_same_estimate():
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=5, shadows=2, seed=3)
    s = _samples(T, 14, seed=4)
    a = H.estimate_gamma_holdout(s, seed=7)
    b = H.estimate_gamma_holdout(s, seed=7)
    assert (a.gamma, a.objective, a.truncation, a.evaluations) == (b.gamma, b.objective, b.truncation, b.evaluations)


def test_cell_weights_of_an_even_sampling_are_equal():
    # Samples at the centres of the four 3x3 quadrants of a 6x6 grid: each stands for its quadrant.
    sampled = np.ravel_multi_index(([1, 1, 4, 4], [1, 4, 1, 4]), (6, 6))
    w = H.cell_weights(sampled, (6, 6), np.random.default_rng(0), power=1.0)
    np.testing.assert_array_equal(w, [9, 9, 9, 9])


def test_cell_weights_favour_isolated_samples_and_are_flattened():
    sampled = np.ravel_multi_index(([0, 0, 1, 5], [0, 1, 0, 5]), (6, 6))  # three in a corner, one alone
    full = H.cell_weights(sampled, (6, 6), np.random.default_rng(0), power=1.0)
    assert full.sum() == 36  # the cells partition the grid
    assert full[3] > full[:3].max()
    np.testing.assert_allclose(H.cell_weights(sampled, (6, 6), np.random.default_rng(0)), full**H.CELL_WEIGHT_POWER)
    np.testing.assert_array_equal(H.cell_weights(sampled, (6, 6), np.random.default_rng(0), power=0.0), [1, 1, 1, 1])


def test_cell_weights_from_a_subset_estimate_the_full_cells():
    rng = np.random.default_rng(2)
    sampled = np.sort(rng.choice(64 * 48, 40, replace=False))
    full = H.cell_weights(sampled, (64, 48), rng, power=1.0)
    sub = H.cell_weights(sampled, (64, 48), rng, power=1.0, limit=1500)
    assert sub.sum() == pytest.approx(full.sum())
    assert np.corrcoef(full, sub)[0, 1] > 0.9


def test_held_out_units_add_up_to_the_sides():
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=5, shadows=2, noise=0.02, seed=3)
    s = _samples(T, 16, seed=1)
    plain, recorded = H.holdout_scores(s, 0.5)[3], H.holdout_scores(s, 0.5, units=True)[3]
    assert plain.units is None
    rows, cols = recorded.units
    assert len(rows) == 16 and len(cols) == 16  # each sampled pixel and light is held out once
    np.testing.assert_allclose([rows[:, 0].sum(), cols[:, 0].sum()], recorded.squared_error, rtol=1e-9)
    np.testing.assert_allclose([rows[:, 1].sum(), cols[:, 1].sum()], recorded.squared_truth, rtol=1e-9)
    assert recorded.squared_error == plain.squared_error


def test_best_score_prefers_the_larger_cutoff_within_tolerance():
    mk = lambda c, e: H.HoldoutScore(c, (e**2,), (1.0,), 1)  # noqa: E731
    scores = [mk(1e-4, 0.100), mk(1e-3, 0.1015), mk(1e-2, 0.103), mk(1e-1, 0.2)]
    assert H.best_score(scores, tolerance=0.02).cutoff == 1e-3  # 0.1015 <= 0.102, 0.103 is not
    assert H.best_score(scores, tolerance=0.0).cutoff == 1e-4


def test_holdout_error_weights_the_two_sides_equally():
    s = H.HoldoutScore(1e-3, (0.01 * 100.0, 0.04 * 1.0), (100.0, 1.0), 10)
    # sides 0.1 and 0.2: rms 0.158..., whatever their truth energies
    assert s.holdout_error == pytest.approx(np.sqrt((0.01 + 0.04) / 2))


@pytest.mark.parametrize("a", [0.0, 0.5, 1.0])
def test_extrapolation_is_exact_on_a_power_law(a):
    # error(φ S) = φ^-a: scores at φ = 0.9 and 0.8 extrapolate to 1 at φ = 1.
    near = H.HoldoutScore(1e-3, (0.9 ** (-2 * a),), (1.0,), 1)
    far = H.HoldoutScore(1e-3, (0.8 ** (-2 * a),), (1.0,), 1)
    assert H.extrapolated_error(near, far, 0.9, 0.8) == pytest.approx(1.0)


def test_extrapolation_exponent_is_clipped():
    near = H.HoldoutScore(1e-3, (1.0,), (1.0,), 1)
    rising = H.HoldoutScore(1e-3, (0.5,), (1.0,), 1)  # a smaller capture doing better: noise, a < 0
    assert H.extrapolated_error(near, rising, 0.9, 0.8) == pytest.approx(1.0)
    cliff = H.HoldoutScore(1e-3, (1e6,), (1.0,), 1)
    lo, hi = H.EXTRAPOLATION_EXPONENT_BOUNDS
    assert H.extrapolated_error(near, cliff, 0.9, 0.8) == pytest.approx(0.9**hi)


def test_minimise_log_gamma_finds_a_smooth_minimum_with_few_evaluations():
    calls = []

    def f(t):
        calls.append(t)
        return (t - np.log(0.4)) ** 2 + 1.0

    t = H.minimise_log_gamma(f, np.log(0.01), np.log(10.0))
    assert abs(t - np.log(0.4)) < H.AUTO_GAMMA_XTOL
    assert len(calls) <= H.AUTO_GAMMA_GRID + H.AUTO_GAMMA_STEPS


def test_minimise_log_gamma_survives_blow_ups():
    f = lambda t: np.inf if t < -3 else (t + 1.0) ** 2  # noqa: E731
    t = H.minimise_log_gamma(f, np.log(0.01), np.log(10.0))
    assert abs(t + 1.0) < 0.3


def test_blow_up_error_is_zero_for_an_exact_reconstruction():
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=4, gamma0=0.25, seed=1)
    s = _samples(T, 16)
    scale = H.sample_scale(s.columns, s.rows)
    assert H.blow_up_error(s, 0.25, 1e-6, scale) == 0.0


def test_blow_up_error_counts_values_above_twice_the_largest_sample():
    # A tiny cutoff at a tiny γ on shadowed data overshoots somewhere; whatever it finds is >= 0
    # and vanishes when the bound is raised past every reconstructed value.
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=6, shadows=3, seed=2)
    s = _samples(T, 12)
    scale = H.sample_scale(s.columns, s.rows)
    e = H.blow_up_error(s, 0.05, 1e-6, scale)
    assert e >= 0.0
    assert H.blow_up_error(s, 0.05, 1e-6, scale * 1e12) == 0.0


def test_select_truncation_estimate_includes_blow_ups():
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(8, 8), rank=6, shadows=3, seed=2)
    s = _samples(T, 12)
    chosen = H.select_truncation(s, 1.0)
    scale = H.sample_scale(s.columns, s.rows)
    assert chosen.relative_error >= H.blow_up_error(s, 1.0, chosen.cutoff, scale) - 1e-12
