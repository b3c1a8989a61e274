"""Baselines: interpolation over light positions, Haar coefficient count, best projection."""

import numpy as np
import pytest

from relume.evaluation import baselines as B


def _linear_in_light_position(m=20, light_shape=(5, 6), seed=0):
    """T[p, l] = a_p + b_p · x_l + c_p · y_l with non-negative values: linear in the light position."""
    rng = np.random.default_rng(seed)
    ly, lx = np.meshgrid(np.arange(light_shape[0]), np.arange(light_shape[1]), indexing="ij")
    a, b, c = rng.uniform(5, 6, m), rng.uniform(0, 0.5, m), rng.uniform(0, 0.5, m)
    return (a[:, None] + b[:, None] * lx.ravel() + c[:, None] * ly.ravel()).astype(np.float32), lx, ly


def test_interpolation_is_exact_on_a_matrix_linear_in_light_position():
    T, _, _ = _linear_in_light_position()
    coords = B.light_coordinates((5, 6))
    sampled = np.array([0, 4, 7, 13, 22, 29, 17])  # includes lights outside each other's hull
    M = B.interpolation_matrix(T[:, sampled], sampled, coords)
    # float32 output of values ~6: round-off ~1e-6 relative
    np.testing.assert_allclose(M, T, rtol=1e-5, atol=1e-5)


def test_interpolation_uses_given_positions_on_a_tilted_plane():
    T, lx, ly = _linear_in_light_position(seed=1)
    # 3-D positions on a tilted plane: x along (1, 0, 1), y along (0, 1, 0), offset.
    pos = np.stack([lx * 0.1 + 3.0, ly * 0.1, lx * 0.1], axis=-1)
    coords = B.light_coordinates((5, 6), pos)
    assert coords.shape == (30, 2)  # the flat direction is dropped
    sampled = np.array([1, 5, 8, 14, 20, 27])
    M = B.interpolation_matrix(T[:, sampled], sampled, coords)
    np.testing.assert_allclose(M, T, rtol=1e-5, atol=1e-5)


def test_interpolation_is_not_exact_on_a_curved_matrix():
    T, lx, ly = _linear_in_light_position()
    T = T * (1 + 0.5 * np.sin(lx.ravel()))[None]
    sampled = np.array([0, 4, 7, 13, 22, 29, 17])
    M = B.interpolation_matrix(T[:, sampled], sampled, B.light_coordinates((5, 6)))
    assert np.abs(M - T).max() > 0.1


def test_interpolation_needs_enough_lights():
    T, _, _ = _linear_in_light_position()
    with pytest.raises(ValueError, match="at least 3"):
        B.interpolate_lights(T[:, :2], np.array([0, 1]), np.array([5]), B.light_coordinates((5, 6)))


def test_haar_constant_rows_need_one_coefficient():
    T = np.ones((7, 64)) * np.arange(1, 8)[:, None]
    assert B.haar_coefficient_count(T, (8, 8)) == 1


def test_haar_transform_is_orthonormal_and_count_monotone():
    rng = np.random.default_rng(0)
    X = rng.random((9, 6 * 5))  # a non-dyadic light grid is zero-padded to 8x8
    C = B._haar_rows(X, (6, 5))
    np.testing.assert_allclose((C**2).sum(1), (X**2).sum(1), rtol=1e-12)
    tail, total = B.haar_tail_energy(X, (6, 5))
    assert tail[0] == pytest.approx(total) and tail[-1] == pytest.approx(0, abs=1e-12)
    assert np.all(np.diff(tail) <= 1e-12)
    assert B.haar_coefficient_count(X, (6, 5), error=0.01) >= B.haar_coefficient_count(X, (6, 5), error=0.05)


def test_haar_one_dimensional_light_list():
    T = np.zeros((3, 16))
    T[:, :8] = 1.0  # a step: one scaling + one detail coefficient at the coarsest level
    assert B.haar_coefficient_count(T, (16,), error=1e-6) == 2


def test_projection_error_is_zero_when_sampled_lights_span_the_columns():
    rng = np.random.default_rng(0)
    T = rng.random((40, 3)) @ rng.random((3, 20))
    assert B.projection_error(T, np.array([1, 5, 9]), np.array([0, 1, 2])) < 1e-10
    assert B.projection_error(T, np.array([1, 5]), np.array([0, 1, 2])) > 1e-3
