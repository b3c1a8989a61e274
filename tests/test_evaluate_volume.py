"""Volume-maximising sample choice (relume.capture.volume_sampling)."""

import numpy as np

from relume.capture.volume_sampling import next_lights_by_volume, next_pixels_by_volume


def test_next_light_is_the_one_outside_the_sampled_span():
    rng = np.random.default_rng(0)
    basis = rng.random((12, 2))
    fR = np.concatenate([basis, basis @ rng.random((2, 5)), rng.random((12, 1))], axis=1)  # lights 0-1 taken, 2-6 in span, 7 new
    assert next_lights_by_volume(fR, np.array([0, 1]), 1).tolist() == [7]
    picked = next_lights_by_volume(fR, np.array([0, 1]), 3)
    assert 7 in picked and len(set(picked.tolist())) == 3 and not set(picked.tolist()) & {0, 1}


def test_next_pixel_is_the_one_outside_the_sampled_rows_span():
    rng = np.random.default_rng(1)
    C = 3
    base = rng.random((2, C * 4))  # two sampled pixels' feature vectors (C channels x 4 lights)
    F = np.concatenate([base, rng.random((5, 2)) @ base, rng.random((1, C * 4))])  # pixel 7 is new
    fC = F.reshape(8, C, 4).reshape(8 * C, 4)  # rows p*C + ch
    assert next_pixels_by_volume(fC, C, np.array([0, 1]), 1).tolist() == [7]
