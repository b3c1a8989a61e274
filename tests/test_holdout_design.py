"""Kernel Nyström's held-out estimate scored as its reconstruction predicts: on a capture that
measured the block A twice (a rig's: rows noisier than columns), each fold reads A from the columns,
as the reconstruction does, and the estimate the default compares is kept beside it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples
from relume.core.holdout import measures_A_twice, reconstruction_score, relative_fold_se, select_truncation
from relume.core.holdout_scoring import HoldoutScore, holdout_plan, holdout_scores
from relume.core.method import kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.errors import InputError
from relume.evaluation.synthetic import NoisyRig

H, W, C, L = 12, 16, 3, 12


def draw(seed=4, count=30):
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(H * W, count, replace=False)), np.sort(rng.choice(L * L, count, replace=False))


def rig_capture(T, column_sigma, row_sigma, seed=4):
    """Columns with noise ``column_sigma``, rows with their own, larger, noise (a rig's rows: one pixel under every light)."""
    pixels, lights = draw(seed)
    s = take_samples(NoisyRig(T, column_sigma, seed=1), pixels, lights)
    rows = take_samples(NoisyRig(T, row_sigma, seed=2), pixels, lights).rows
    return replace(s, rows=rows)


def test_one_measurement_of_A_scores_alike_in_either_design(smooth_T):
    pixels, lights = draw()
    s = take_samples(MatrixRig(smooth_T), pixels, lights)
    assert not measures_A_twice(s)
    a, b = (holdout_scores(s, 1.0, cutoffs=(1e-3,), seed=0, design=d)[0] for d in ("rows", "columns"))
    assert a.squared_error == pytest.approx(b.squared_error, rel=1e-9)
    model = kernel_nystrom(s, gamma=1.0, seed=0)
    assert "comparison_error" not in model.info  # nothing rescored: the estimate is the search's


def test_the_design_is_checked(smooth_T):
    pixels, lights = draw()
    with pytest.raises(InputError, match="design must be one of"):
        holdout_plan(take_samples(MatrixRig(smooth_T), pixels, lights), design="both")


def test_noisy_rows_no_longer_make_the_estimate_pessimistic(smooth_T):
    s = rig_capture(smooth_T, 0.05, 0.3)  # relative noise 0.016 in the columns, 0.097 in the rows
    assert measures_A_twice(s)
    chosen = select_truncation(s, 1.0, seed=0)
    columns = reconstruction_score(s, 1.0, chosen.cutoff, seed=0)
    # the held-out pixels predicted from their rows' noisy entries err more than from their columns'
    assert columns.side_errors[0] < 0.97 * chosen.side_errors[0]
    model = kernel_nystrom(s, gamma=1.0, seed=0)
    clean = model_relative_error(model, smooth_T.reshape(H * W * C, L * L))
    searched = model.info["comparison_error"]
    assert abs(np.log(model.estimated_error / clean)) < abs(np.log(searched / clean))
    lo, hi = model.estimated_error_interval
    assert lo <= clean <= hi


def test_the_interval_counts_the_subsets_draw_beside_the_folds():
    folds = (np.array([[0.010, 0.012], [0.011, 0.010], [0.012, 0.011], [0.009, 0.012]]), np.ones((4, 2)))
    whole = HoldoutScore(1e-3, (0.042, 0.045), (4.0, 4.0), 100, fold_sums=folds, standard_errors=(0.0, 0.0))
    drawn = replace(whole, standard_errors=(0.02, 0.0))  # the rows side scored on a random subset of lights
    assert relative_fold_se(whole) > 0
    assert relative_fold_se(drawn) > 1.2 * relative_fold_se(whole)
    assert relative_fold_se(drawn) ** 2 == pytest.approx(relative_fold_se(whole) ** 2 + (drawn.standard_error / drawn.holdout_error) ** 2)
