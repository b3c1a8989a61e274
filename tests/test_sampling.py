"""Light selection (uniform on the plane, batch after batch) and k-means pixel selection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from relume.errors import InputError
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import (
    farthest_point_indices,
    grid_positions,
    kmeans_pixels,
    next_lights,
    pixel_features,
    take_samples,
    uniform_random_samples,
)
from relume.evaluation.synthetic import synthetic_transport


def block_counts(lights, light_shape, block):
    """Lights per ``block x block`` tile of the grid."""
    Ly, Lx = light_shape
    ly, lx = np.divmod(np.asarray(lights), Lx)
    tiles = (ly // block) * (Lx // block) + lx // block
    return np.bincount(tiles, minlength=(Ly // block) * (Lx // block))


def test_first_batches_are_stratified_on_power_of_two_grid():
    # The first 2^k scrambled Sobol points form a (0, k, 2)-net: 64 lights on 16x16 put exactly
    # one light in every 2x2 tile, and each further batch of 64 keeps that (two per tile at 128).
    first = next_lights((16, 16), 64, seed=3)
    assert np.all(block_counts(first, (16, 16), 2) == 1)
    second = next_lights((16, 16), 64, taken=first, seed=3)
    union = np.concatenate([first, second])
    assert np.unique(union).size == 128
    assert np.all(block_counts(union, (16, 16), 4) == 8)


def test_batches_never_repeat_and_continue_one_sequence():
    taken = np.zeros(0, np.int64)
    batches = []
    for _ in range(7):
        b = next_lights((12, 10), 10, taken=taken, seed=1)
        assert np.intersect1d(b, taken).size == 0
        taken = np.concatenate([taken, b])
        batches.append(b)
    # Batch after batch is the same as one long draw: the union is a prefix of one sequence.
    assert np.array_equal(np.concatenate(batches), next_lights((12, 10), 70, seed=1))
    # The whole grid can be taken, every cell once.
    rest = next_lights((12, 10), 120 - 70, taken=taken, seed=1)
    assert np.array_equal(np.sort(np.concatenate([taken, rest])), np.arange(120))


def test_union_is_more_uniform_than_random_on_odd_grid():
    # On a 35x35 grid (the paper's validation grid, not a power of two) the union of batches has a
    # lower centred discrepancy than every one of 20 uniform random draws of the same size.
    shape = (35, 35)
    taken = np.zeros(0, np.int64)
    for _ in range(10):
        taken = np.concatenate([taken, next_lights(shape, 10, taken=taken, seed=0)])
    pos = grid_positions(shape)
    ours = qmc.discrepancy(pos[taken])
    rng = np.random.default_rng(0)
    randoms = [qmc.discrepancy(pos[rng.choice(35 * 35, 100, replace=False)]) for _ in range(20)]
    assert ours < min(randoms)


def test_next_lights_errors_and_determinism():
    assert np.array_equal(next_lights((8, 8), 5, seed=7), next_lights((8, 8), 5, seed=7))
    assert not np.array_equal(next_lights((8, 8), 5, seed=7), next_lights((8, 8), 5, seed=8))
    with pytest.raises(InputError, match="lights wanted"):
        next_lights((4, 4), 17)
    with pytest.raises(InputError, match="lights wanted"):
        next_lights((4, 4), 10, taken=np.arange(8))


def test_farthest_point_for_light_lists():
    # Directions on a circle: farthest-point sampling of 4 from 36 gives 4 points 90 degrees apart.
    angles = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(36)], 1)
    idx = next_lights((36,), 4, seed=0, light_positions=dirs)
    steps = np.sort(np.diff(np.sort(idx)).tolist() + [36 - np.ptp(idx)])
    assert np.array_equal(steps, [9, 9, 9, 9])
    more = next_lights((36,), 4, taken=idx, seed=0, light_positions=dirs)
    assert np.intersect1d(more, idx).size == 0
    union = np.sort(np.concatenate([idx, more]))
    gaps = np.diff(np.concatenate([union, [union[0] + 36]]))
    assert gaps.max() <= 5  # 8 of 36 spread: no gap above 36/8 rounded up
    # Without positions a light list is spread along its index.
    line = next_lights((20,), 3, seed=0)
    assert np.unique(line).size == 3 and (0 in line or 19 in line)


def test_farthest_point_respects_taken():
    pos = np.arange(10, dtype=float)[:, None]
    got = farthest_point_indices(pos, 2, taken=[0])
    assert got[0] == 9 and got[1] in (4, 5)


def test_kmeans_pixels_picks_one_per_cluster_and_excludes_taken():
    # Three well separated groups of pixels: 3 pixels, one per group; then 3 more, never repeated.
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0], [5.0, 5.0], [10.0, 0.0]])
    group = np.repeat(np.arange(3), 40)
    X = (centres[group] + 0.1 * rng.standard_normal((120, 2))).astype(np.float32)
    first = kmeans_pixels(X, 3, seed=0)
    assert sorted(group[first]) == [0, 1, 2]
    for g, p in zip(group[first], first):  # each is the member nearest its group's mean
        members = np.flatnonzero(group == g)
        mean = X[members].mean(0)
        assert np.linalg.norm(X[p] - mean) <= np.sort(np.linalg.norm(X[members] - mean, axis=1))[2] + 1e-6
    second = kmeans_pixels(X, 3, taken=first, seed=0)
    assert np.intersect1d(first, second).size == 0
    assert np.unique(second).size == 3
    everything = kmeans_pixels(X, 120 - 6, taken=np.concatenate([first, second]), seed=0)
    assert np.array_equal(np.sort(np.concatenate([first, second, everything])), np.arange(120))


def test_kmeans_pixels_on_many_pixels_uses_minibatch():
    rng = np.random.default_rng(1)
    X = rng.random((70000, 8)).astype(np.float32)
    taken = np.arange(0, 70000, 7000)
    got = kmeans_pixels(X, 10, taken=taken, seed=0)
    assert got.size == 10 and np.unique(got).size == 10 and np.intersect1d(got, taken).size == 0


def test_pixel_features_pack_channels():
    cols = np.arange(2 * 3 * 4, dtype=np.float32).reshape(6, 4)  # 2 pixels, C=3, c=4
    f = pixel_features(cols, 3)
    assert f.shape == (2, 12)
    assert np.array_equal(f[1], cols[3:6].ravel())


def test_existing_functions_still_work():
    T = synthetic_transport(image_shape=(6, 8, 3), light_shape=(4, 4), rank=3, seed=0)
    rig = MatrixRig(T)
    s = uniform_random_samples(rig, 5, seed=0).validate()
    assert s.columns.shape == (6 * 8 * 3, 5) and s.rows.shape == (15, 16)
    t = take_samples(rig, [1, 2], [3], symmetric=False).validate()
    assert np.array_equal(t.columns[:, 0], T.reshape(-1, 16)[:, 3])
