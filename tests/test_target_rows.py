"""The target rule (`relume acquire`, issue 16) stops buying rows the rig's measurements show do not pay.

The columns-only probe cannot see how noisy a rig's rows are (a reciprocal render at 1024x768
lights has about one path per entry); once the measured rows are in and relume's default still
chooses interpolation, the next batches go to columns, also after a resume."""

from __future__ import annotations

import numpy as np
import pytest

from relume.capture.checkpoint import load_checkpoint, save_checkpoint
from relume.capture.target_loop import acquire_to_target, aligned, fit_current, rows_refuted
from relume.core.interpolation import light_coordinates
from relume.capture.rigs import MatrixRig


def relative_error(estimate, truth) -> float:
    return float(np.linalg.norm(np.asarray(estimate) - truth) / np.linalg.norm(truth))


class NoisyRowsRig:
    """A matrix rig whose rows carry multiplicative Monte Carlo-like noise (relative std ``noise``)."""

    def __init__(self, T, noise: float, seed: int = 0):
        self.rig = MatrixRig(T)
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)
        self.image_shape, self.light_shape = self.rig.image_shape, self.rig.light_shape
        self.n_lights, self.n_pixels = self.rig.n_lights, self.rig.n_pixels

    def columns(self, lights):
        return self.rig.columns(lights)

    def rows(self, pixels):
        clean = self.rig.rows(pixels)
        k = 1.0 / self.noise**2  # a gamma variate of mean 1 and standard deviation `noise`
        return (clean * self.rng.gamma(k, 1.0 / k, clean.shape)).astype(np.float32)


@pytest.fixture(scope="module")
def rough_T():
    """Exactly rank 3 with columns that jump from light to light: rows pay, interpolation does not."""
    rng = np.random.default_rng(0)
    return (rng.random((12 * 16 * 3, 3)) @ rng.random((3, 144))).astype(np.float32).reshape(12, 16, 3, 12, 12)


def test_clean_rows_are_bought_and_kept(rough_T):
    a = acquire_to_target(MatrixRig(rough_T), target_error=1e-6, max_images=60, batch=20, gamma=1.0)
    assert a.rows == 20 and a.model.method == "kernel-nystrom"
    assert a.history[-1].estimated_error < 1e-3


def test_noisy_rows_are_bought_once_then_columns(rough_T, tmp_path):
    rig = NoisyRowsRig(rough_T, noise=8.0)  # so noisy that the smoothed fit loses to interpolation too (2.0 it survives, 0.33 against 0.48)
    seen = []
    # to 100 images whatever the estimate (a target far below the rows' noise would stop at the noise floor)
    a = acquire_to_target(rig, target_error=1e-6, max_images=100, batch=20, gamma=1.0,
                          on_iteration=lambda it, st: seen.append(st), stop_on_estimate=False)
    # The probe on 20 columns said rows pay; the 20 measured rows lost to interpolation; the other 60 images are columns.
    assert [(h.rows, h.cols) for h in a.history] == [(0, 20), (20, 20), (20, 40), (20, 60), (20, 80)]
    assert [h.method for h in a.history[1:]] == ["interpolation"] * 4
    # The refuted rows are not thrown away: the final model is chosen among every candidate on the final
    # samples (a row fit, with 80 columns), and it is no worse against the truth than interpolation.
    coordinates = light_coordinates(rough_T.shape[3:])
    interpolated = fit_current(aligned(a.samples), coordinates, method="default", gamma=1.0, refuted=True)
    assert interpolated.method == "interpolation" and a.model.method in ("smooth-nystrom", "kernel-nystrom")
    truth = rough_T.reshape(-1, 144)
    assert relative_error(a.model.matrix(), truth) <= relative_error(interpolated.matrix(), truth)
    assert rows_refuted(seen[1].samples, seen[1].history[-1].method, method="default")
    # A resumed capture keeps the verdict: no more rows after the checkpoint of the refuting iteration.
    save_checkpoint(tmp_path / "ck.npz", seen[1])
    back, _ = load_checkpoint(tmp_path / "ck.npz")
    resumed = acquire_to_target(rig, target_error=1e-6, max_images=100, batch=20, gamma=1.0, resume=back,
                                stop_on_estimate=False)
    assert resumed.rows == 20 and resumed.cols == 80


def test_rows_refuted_only_for_the_default_with_measured_rows(rough_T):
    a = acquire_to_target(MatrixRig(rough_T), target_error=1e-6, max_images=20, batch=20, gamma=1.0)
    assert a.rows == 0 and not rows_refuted(a.samples, "interpolation", method="default")
    assert not rows_refuted(None, "interpolation", method="default")
    b = acquire_to_target(MatrixRig(rough_T), target_error=1e-6, max_images=40, batch=20, gamma=1.0)
    assert b.rows == 20
    assert rows_refuted(b.samples, "interpolation", method="default")
    assert not rows_refuted(b.samples, "kernel-nystrom", method="default")
    assert not rows_refuted(b.samples, "interpolation", method="kernel-nystrom")


def test_budget_default_spends_refuted_rows_on_columns(rough_T):
    from relume.evaluation.trials import run_budget_trial

    truth = rough_T.reshape(12 * 16 * 3, -1)
    coords = light_coordinates((12, 12))
    clean = run_budget_trial(MatrixRig(rough_T), truth, 100, method="default", gamma=1.0, coordinates=coords)
    assert (clean.rows, clean.cols, clean.method) == (50, 50, "kernel-nystrom") and clean.relative_error < 1e-3
    noisy = run_budget_trial(NoisyRowsRig(rough_T, noise=8.0), truth, 100, method="default", gamma=1.0, coordinates=coords)
    # 20 rows bought and refuted; the other 30 images went to columns: 20 + 80 = 100 images, and the final
    # model is chosen among every candidate on them, not the interpolation the loop fell back to.
    assert (noisy.rows, noisy.cols) == (20, 80)
    assert noisy.method in ("smooth-nystrom", "kernel-nystrom")  # a row fit, as acquire's capture above ends on
