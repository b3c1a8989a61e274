"""The noise-aware held-out estimate (issue 28): the captures' noise measured on the block A, which
rows and columns both measure, removed from the held-out scores of eq 15; and the target rule that
stops on the clean error, or says "noise floor"."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from relume.core.samples import Samples
from relume.errors import InputError
from relume.capture.checkpoint import AcquisitionState, Iteration, load_checkpoint, save_checkpoint
from relume.capture.rigs import MatrixRig
from relume.capture.sample_sets import merge_samples
from relume.capture.sampling import take_samples
from relume.capture.target_loop import STOPPED_NOISE_FLOOR, STOPPED_TARGET, acquire_to_target, noise_floor
from relume.core.interpolation import interpolation_model, light_coordinates
from relume.core.method import kernel_nystrom, relume_default
from relume.core.metrics import model_relative_error
from relume.evaluation.synthetic import NoisyRig
from relume.core.noise_estimate import (BlockNoise, block_noise, fold_standard_error, noise_aware_estimate,
                                        noise_free_error, split_block_noise)

H, W, C, L = 12, 16, 3, 12


def relative_noise(T, sigma):
    return sigma / float(np.sqrt(np.mean(np.asarray(T, np.float64) ** 2)))


def test_block_noise_measures_one_measurement_noise_from_two():
    rng = np.random.default_rng(0)
    A = rng.random((60, 40)) + 1.0
    sigma = 0.3
    got = block_noise(A + sigma * rng.standard_normal(A.shape), A + sigma * rng.standard_normal(A.shape))
    want = sigma**2 * A.size / np.sum(A**2)
    assert abs(got.relative - want) < 0.1 * want and 0 < got.standard_error < 0.1 * want
    assert block_noise(A, A).relative == 0.0  # one measurement twice: no noise seen


def test_split_block_noise_tells_the_noisier_measurement():
    rng = np.random.default_rng(1)
    A = rng.random((80, 50)) + 1.0
    Ac, Ar = A + 0.1 * rng.standard_normal(A.shape), A + 0.4 * rng.standard_normal(A.shape)
    P = A + 0.05 * rng.standard_normal(A.shape)  # a prediction that saw neither measurement
    cols, rows = split_block_noise(block_noise(Ac, Ar), float(np.sum((P - Ac) ** 2)), float(np.sum((P - Ar) ** 2)))
    energy = np.sum(A**2)
    assert cols.relative == pytest.approx(0.01 * A.size / energy, rel=0.25)
    assert rows.relative == pytest.approx(0.16 * A.size / energy, rel=0.1)


def test_noise_free_error_inverts_the_noise_of_the_targets():
    err, rho = 0.1, 0.04
    measured = np.sqrt((err**2 + rho) / (1 + rho))  # E|t̂ - t - ν|² / E|t + ν|²
    assert noise_free_error(measured, rho) == pytest.approx(err, rel=1e-9)
    assert noise_free_error(0.3, 0.0) == 0.3  # no noise measured: the held-out estimate unchanged
    assert noise_free_error(0.1, 0.5) == 0.0  # below what independent noise allows: clipped, not negative


def test_fold_standard_error_is_the_folds_spread():
    T = np.ones((10, 1))
    assert fold_standard_error(np.full((10, 1), 0.04), T) == pytest.approx(0.0, abs=1e-12)
    E = np.random.default_rng(2).uniform(0.01, 0.07, (10, 1))
    se = fold_standard_error(E, T)
    h = np.sqrt(E.mean())
    # the delta method's standard error of sqrt(mean): sd(E) / sqrt(K) / (2 h)
    assert se == pytest.approx(E.std(ddof=1) / np.sqrt(10) / (2 * h), rel=0.15)
    est = noise_aware_estimate(h, se / h, BlockNoise(0.0, 0.0, 0))
    assert est.interval[0] < h < est.interval[1] and est.error == h


def test_kernel_nystrom_estimates_the_clean_error_and_the_noise(smooth_T):
    sigma = 0.15
    rho = relative_noise(smooth_T, sigma)
    rng = np.random.default_rng(4)
    pixels, lights = np.sort(rng.choice(H * W, 30, replace=False)), np.sort(rng.choice(L * L, 30, replace=False))
    model = kernel_nystrom(take_samples(NoisyRig(smooth_T, sigma), pixels, lights), gamma=1.0, seed=0)
    clean = model_relative_error(model, smooth_T.reshape(H * W * C, L * L))
    assert model.estimated_noise == pytest.approx(rho, rel=0.15)
    assert model.info["holdout_error"] > 1.5 * clean  # the held-out estimate counts the noise as error
    assert clean / 1.5 <= model.estimated_error <= 1.5 * clean
    lo, hi = model.estimated_error_interval
    assert lo <= model.estimated_error <= hi


class TwoPassRig:
    """A rig over a known transport that measures each column twice, as the virtual rig's two passes
    (:meth:`relume.scenes.renderer.SceneRenderer.column_and_noise`): a column is the mean of two
    noisy passes, and ``column_noise`` the passes' squared half-difference; ``fireflies`` is the
    chance that an entry of a pass carries a Monte Carlo firefly (up to 50x the transport's mean).
    Rows carry Gaussian noise of ``sigma``."""

    def __init__(self, T, sigma: float, fireflies: float = 0.0, seed: int = 0):
        self.T = np.asarray(T, np.float64)
        self.sigma, self.fireflies = sigma, fireflies
        self.rng = np.random.default_rng(seed)
        self.image_shape, self.light_shape = self.T.shape[:3], self.T.shape[3:]
        self._noise = {}

    def _pass(self, x):
        spikes = self.rng.random(x.shape) < self.fireflies
        return x + self.sigma * np.sqrt(2) * self.rng.standard_normal(x.shape) + spikes * 50.0 * self.rng.random(x.shape)

    def columns(self, lights):
        out = []
        for j in lights:
            x = self.T.reshape(H, W, C, -1)[..., int(j)]
            a, b = self._pass(x), self._pass(x)
            self._noise[int(j)] = ((a - b) ** 2 / 4).astype(np.float32)
            out.append(np.maximum((a + b) / 2, 0))
        return np.stack(out).astype(np.float32)

    def column_noise(self, lights):
        return np.stack([self._noise[int(j)] for j in lights])

    def rows(self, pixels):
        x = self.T.reshape(H * W, C, *self.light_shape)[np.asarray(pixels)]
        return np.maximum(x + self.sigma * self.rng.standard_normal(x.shape), 0).astype(np.float32)


def _draw(seed: int):
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(H * W, 30, replace=False)), np.sort(rng.choice(L * L, 30, replace=False))


def test_a_capture_of_columns_alone_removes_the_noise_its_rig_measured(smooth_T):
    """Without rows nothing measures ``A`` twice; a rig that measures each column's noise (two
    passes) gives interpolation's estimate the clean error where the held-out one counts the noise."""
    sigma = 0.15
    pixels, lights = _draw(11)
    s = take_samples(TwoPassRig(smooth_T, sigma, seed=1), pixels, lights)
    s = replace(s, rows=np.zeros((0, L * L), np.float32), pixels=np.zeros(0, np.int64))  # columns alone
    assert s.column_noise.shape == s.columns.shape
    model = relume_default(s, light_coordinates((L, L)), seed=0)
    clean = model_relative_error(model, smooth_T.reshape(H * W * C, L * L))
    assert model.estimated_noise == pytest.approx(relative_noise(smooth_T, sigma), rel=0.2)
    assert clean / 1.25 <= model.estimated_error <= 1.25 * clean
    unmeasured = relume_default(replace(s, column_noise=None), light_coordinates((L, L)), seed=0)
    assert unmeasured.estimated_noise == 0.0 and unmeasured.estimated_error > 1.2 * clean  # the noise counted as error


def test_fireflies_where_the_rows_do_not_look_are_removed_from_the_estimate(smooth_T):
    """Fireflies at unsampled pixels are in the held-out columns' targets, never in ``A``: the noise
    measured on ``A`` misses them and the estimate is pessimistic; each column's measured noise,
    read where the columns side scores, removes them (4 captures, each its own draw and noise)."""
    truth = smooth_T.reshape(H * W * C, L * L)
    measured, unmeasured = [], []
    for seed in range(4):
        pixels, lights = _draw(11 + seed)
        s = take_samples(TwoPassRig(smooth_T, 0.15, fireflies=0.002, seed=seed), pixels, lights)
        model = kernel_nystrom(s, gamma=1.0, seed=0)
        clean = model_relative_error(model, truth)
        measured.append(model.estimated_error / clean)
        unmeasured.append(kernel_nystrom(replace(s, column_noise=None), gamma=1.0, seed=0).estimated_error / clean)
    assert all(1 / 1.5 <= r <= 1.5 for r in measured), measured
    assert np.mean(unmeasured) > 1.5 and sum(r > 1.4 for r in unmeasured) >= 3, unmeasured


def test_interpolations_estimate_leaves_out_the_pixels_whose_rows_it_keeps(smooth_T):
    """Eq 15 leaves out the sampled pixels' rows, which a capture with rows keeps as measured: a
    handful of pixels that no interpolation over the light plane predicts (here a term that
    changes sign from light to light, 30x the rest) must not set interpolation's estimate when
    they are the sampled ones."""
    rng = np.random.default_rng(6)
    T = smooth_T.reshape(H * W, C, L * L).astype(np.float64)
    pixels = np.sort(rng.choice(H * W, 8, replace=False))
    T[pixels] += 30.0 * (1 + np.cos(np.pi * np.arange(L * L)))[None, None] * rng.random((8, C, 1))
    T = T.reshape(H, W, C, L, L).astype(np.float32)
    lights = _draw(13)[1]
    s = take_samples(MatrixRig(T), pixels, lights)
    model = interpolation_model(s.columns, s.lights, (H, W, C), (L, L), light_coordinates((L, L)), rows=s.rows,
                                pixels=s.pixels, seed=0)
    true = model_relative_error(model, T.reshape(H * W * C, L * L))
    assert true / 2 <= model.estimated_error <= 2 * true  # (1.6x here, a small error from 30 lights)
    every_pixel = interpolation_model(s.columns, s.lights, (H, W, C), (L, L), light_coordinates((L, L)), seed=0)
    assert every_pixel.estimated_error > 20 * true  # the kept pixels scored (90x): not eq 15's block


def test_a_checkpoint_and_a_merge_keep_the_columns_noise(smooth_T, tmp_path):
    rig = TwoPassRig(smooth_T, 0.15, seed=2)
    pixels, lights = _draw(12)
    first, second = take_samples(rig, pixels[:10], lights[:15]), take_samples(rig, pixels[10:], lights[15:])
    merged = merge_samples(first, second)
    np.testing.assert_array_equal(merged.column_noise, np.hstack([first.column_noise, second.column_noise]))
    save_checkpoint(tmp_path / "ck.npz", AcquisitionState(merged, (Iteration(1, 30, 30, 0.1, 1.0, 0.5, 20, 0.0, 0.0),)))
    state, _ = load_checkpoint(tmp_path / "ck.npz")
    np.testing.assert_array_equal(state.samples.column_noise, merged.column_noise)
    assert merge_samples(first, replace(second, column_noise=None)).column_noise is None  # not measured for all
    with pytest.raises(InputError, match="column_noise must have shape"):
        replace(merged, column_noise=merged.column_noise[:, 1:]).validate()
    points = np.arange(4)
    columns = np.ones((H * W * C, 4), np.float32)
    with pytest.raises(InputError, match="symmetric samples have no column_noise"):
        Samples(columns, None, points, points, (H, W, C), (H, W), True, column_noise=columns).validate()


def test_a_dataset_whose_rows_and_columns_share_their_noise_keeps_the_held_out_estimate(smooth_T):
    noisy = NoisyRig(smooth_T, 0.15).columns(np.arange(L * L))  # one noisy render: rows and columns alike
    rig = MatrixRig(np.ascontiguousarray(noisy.transpose(1, 2, 3, 0).reshape(H, W, C, L, L)))
    rng = np.random.default_rng(4)
    s = take_samples(rig, np.sort(rng.choice(H * W, 30, replace=False)), np.sort(rng.choice(L * L, 30, replace=False)))
    model = relume_default(s, light_coordinates((L, L)), gamma=1.0, seed=0)
    assert model.estimated_noise == 0.0
    # nothing removed: the held-out error (extrapolated to the full capture where the fit does)
    assert model.estimated_error == pytest.approx(model.info["holdout_error"] * model.info.get("extrapolation_factor", 1.0),
                                                  rel=1e-12)


def test_the_target_rule_stops_on_the_clean_error(smooth_T):
    sigma, target = 0.3, 0.04  # one capture's noise about 0.1: above the target
    truth = smooth_T.reshape(H * W * C, L * L)
    a = acquire_to_target(NoisyRig(smooth_T, sigma, seed=1), target_error=target, max_images=200, batch=20,
                          method="kernel-nystrom", gamma=1.0)
    clean = model_relative_error(a.model, truth)
    assert a.stopped == STOPPED_TARGET and a.images < 200
    assert a.history[-1].estimated_error <= target and clean <= 1.25 * target
    # the held-out estimate against the noisy entries would not have stopped: it is above the noise
    assert a.model.info["holdout_error"] > 2 * target
    assert a.history[-1].estimated_noise == pytest.approx(relative_noise(smooth_T, sigma), rel=0.2)


def test_a_target_below_the_noise_floor_says_so(smooth_T):
    a = acquire_to_target(NoisyRig(smooth_T, 0.5, seed=2), target_error=0.001, max_images=200, batch=20,
                          method="kernel-nystrom", gamma=1.0)
    assert a.stopped == STOPPED_NOISE_FLOOR and a.images < 200  # stopped early: 200 images would not reach it
    assert a.history[-1].estimated_noise > 0.001
    floor = noise_floor(a.history, 200)
    assert 0.001 < floor <= min(it.estimated_error for it in a.history)
    # what 200 images give is above the target too, and near the floor said
    b = acquire_to_target(NoisyRig(smooth_T, 0.5, seed=2), target_error=0.001, max_images=200, batch=20,
                          method="kernel-nystrom", gamma=1.0, stop_on_estimate=False)
    clean = model_relative_error(b.model, smooth_T.reshape(H * W * C, L * L))
    assert clean > 0.001 and floor / 1.5 <= clean <= 1.5 * floor


# ---- the default's choice by paired folds (issue 28, item 2)

def test_paired_difference_cancels_what_every_fold_shares():
    from relume.core.method import paired_difference

    rng = np.random.default_rng(7)
    hard = rng.uniform(0.5, 5.0, 8)  # folds differ a lot in difficulty, the same for both candidates
    T = np.full(8, 100.0)
    a, b = hard * 1.10, hard * 1.0
    d, se = paired_difference(a, b, T)
    assert d > 0 and d > 5 * se  # a steady 10 % gap is told apart through the folds' spread
    d2, se2 = paired_difference(b, b, T)
    assert d2 == 0.0 and se2 == 0.0


def test_choose_paired_takes_the_least_error_or_among_ties_the_most_certain():
    from relume.core.method import choose_paired

    T = np.full(6, 1.0)
    steady = np.full(6, 0.04)
    erratic = np.array([0.01, 0.07, 0.02, 0.06, 0.03, 0.05])  # the same mean: cannot be told apart
    worse = np.full(6, 0.09)
    name, detail = choose_paired({"erratic": erratic, "steady": steady, "worse": worse}, T)
    assert name == "steady" and detail["worse"]["difference"] > detail["worse"]["standard_error"]
    name, _ = choose_paired({"erratic": erratic * 0.5, "steady": steady}, T)  # clearly better, if erratic
    assert name == "erratic"


def test_the_default_takes_kernel_nystrom_on_an_exactly_low_rank_transport():
    from relume.core.method import relume_default

    rng = np.random.default_rng(0)
    T = (rng.random((H * W * C, 3)) @ rng.random((3, L * L))).astype(np.float32).reshape(H, W, C, L, L)
    r = np.random.default_rng(1)
    s = take_samples(MatrixRig(T), np.sort(r.choice(H * W, 20, replace=False)), np.sort(r.choice(L * L, 20, replace=False)))
    model = relume_default(s, light_coordinates((L, L)), gamma=1.0, seed=0)
    paired = model.info["paired"]
    assert model.method == "kernel-nystrom"
    assert paired["kernel-nystrom"]["error"] < 1e-3 < paired["interpolation"]["error"]


def test_the_noise_splits_standard_error_is_its_spread_over_draws():
    from relume.core.noise_estimate import split_standard_errors

    rng = np.random.default_rng(5)
    clean = rng.random((40, 30)) + 1.0
    rho_c, ses, scaled = [], [], []
    for _ in range(150):
        Ac = clean + 0.1 * rng.standard_normal(clean.shape)
        Ar = clean + 0.3 * rng.standard_normal(clean.shape)  # the rows the noisier measurement
        P = clean + 0.05 * rng.standard_normal(clean.shape)  # a prediction that saw neither
        s_c, s_r = np.sum((P - Ac) ** 2, axis=1), np.sum((P - Ar) ** 2, axis=1)
        cols, rows = split_block_noise(block_noise(Ac, Ar), float(s_c.sum()), float(s_r.sum()))
        rho_c.append(cols.relative)
        scaled.append(cols.standard_error)  # the block's standard error scaled with the share
        ses.append(split_standard_errors(Ac, Ar, s_c, s_r)[0])
    spread = float(np.std(rho_c))
    assert 0.6 < np.mean(ses) / spread < 1.6, (np.mean(ses), spread)
    assert np.mean(scaled) < 0.5 * spread  # the share-scaled one misses the split's own noise
