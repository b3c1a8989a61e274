"""`relume acquire --method hadamard|arnoldi|compressive` (issue 29): a pattern capture on a dataset rig,
stored as a model that `relume render`, `reconstruct` and the viewer take, and its held-out estimate."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.pattern_capture import capture_patterns, capture_patterns_estimated, pattern_probe_estimate
from relume.capture.rigs import MatrixRig
from relume.cli import app
from relume.core.metrics import model_relative_error
from relume.core.pattern_models import probe_count, probe_patterns
from relume.io.datasets import load_dataset, save_dataset
from relume.io.images import read_exr
from relume.io.models import load_model, save_model
from relume.viewer.export import load_packed
from relume.viewer.pack import relight_packed


def _transport(seed=0, rank=3):
    """8x6 px x 8x8 lights, RGB: a smooth non-negative rank-3 transport (every method does well)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:8, 0:8] / 7.0
    basis = np.stack([np.ones((8, 8)), x, y, x * y][:rank]).reshape(rank, 64)
    T = rng.random((6 * 8 * 3, rank)) @ basis + 0.05
    return T.reshape(6, 8, 3, 8, 8).astype(np.float32)


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("patterns") / "T.npz"
    save_dataset(p, _transport())
    return p


def _flat(T):
    H, W, C = T.shape[:3]
    return T.reshape(H * W * C, -1).astype(np.float64)


@pytest.mark.parametrize("method", ["hadamard", "arnoldi", "compressive"])
def test_acquire_method_stores_a_model_that_renders_reconstructs_and_views(dataset_path, tmp_path, method):
    runner = CliRunner()
    model = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{dataset_path}", "--method", method, "--max-images", "40",
                              "-o", str(model), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    assert rec["method"] == method and rec["rule"] == "patterns" and rec["rows"] == 0 and rec["cols"] == 0
    assert 2 <= rec["images"] <= 40
    truth = _flat(load_dataset(dataset_path).T)
    loaded = load_model(model)
    assert loaded.from_patterns and loaded.info["provenance"]["method"] == method
    error = model_relative_error(loaded, truth)
    assert rec["relative_error"] == pytest.approx(error, rel=1e-4)
    assert error < 0.15, error  # a smooth rank-3 transport from 40 of its 64 lights' worth of images
    # the held-out estimate, without the truth, is stored and of the right size
    assert rec["estimated_error"] is not None and loaded.estimated_error == pytest.approx(rec["estimated_error"])
    assert error / 3 <= rec["estimated_error"] <= 3 * error + 0.01, (rec["estimated_error"], error)
    # relume render: the image under light 9 is the model's column 9
    res = runner.invoke(app, ["render", str(model), "--light-index", "9", "-o", str(tmp_path / "r.exr")])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(read_exr(tmp_path / "r.exr"), loaded.columns_at([9])[0], rtol=1e-5, atol=1e-6)
    # relume reconstruct: the whole matrix, streamed from the store
    res = runner.invoke(app, ["reconstruct", str(model), "-o", str(tmp_path / "T.zarr")])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(load_dataset(tmp_path / "T.zarr").matrix(), loaded.matrix(), rtol=1e-5, atol=1e-6)
    # the viewer's packed factors relight as the model does (no sampled column to overwrite anything)
    packed = load_packed(model)
    assert packed.manifest["lights"] == [] and packed.arrays["columns.bin"].shape[0] == 0
    w = np.zeros(64, np.float32)
    w[[3, 40]] = [1.0, 0.5]
    want = loaded.relight_flat(w).reshape(loaded.image_shape)
    np.testing.assert_allclose(relight_packed(packed, w), want, rtol=1e-4, atol=1e-5)


def test_acquire_method_refuses_the_loops_options(dataset_path, tmp_path):
    res = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{dataset_path}", "--method", "hadamard",
                                   "--target-error", "0.1", "-o", str(tmp_path / "m.zarr")])
    assert res.exit_code == 2 and "--target-error" in res.output and not (tmp_path / "m.zarr").exists()
    res = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{dataset_path}", "--method", "nope", "-o", str(tmp_path / "m.zarr")])
    assert res.exit_code == 2 and "hadamard" in res.output


def test_pattern_model_store_keeps_its_bound_and_signed_factors(dataset_path, tmp_path):
    rig = MatrixRig(load_dataset(dataset_path).T)
    model = capture_patterns(rig, "arnoldi", 20)
    assert model.columns.min() < 0  # Krylov factors are signed: the store must not refuse them
    save_model(tmp_path / "a.zarr", model)
    back = load_model(tmp_path / "a.zarr")
    assert back.margin == model.margin and back.scale == model.scale
    np.testing.assert_allclose(back.matrix(), model.matrix(), rtol=1e-6, atol=1e-7)


def test_probe_estimate_estimates_eq15_without_the_truth():
    """Ward (2009): ‖(T̂ - T) s‖ over random ±1 probes (each ``2 T b - T 1`` from the images) against
    ‖T‖ is eq 15, up to the probes' spread."""
    T = _transport(seed=3, rank=4) + 0.3 * np.random.default_rng(4).random((6, 8, 3, 8, 8)).astype(np.float32)
    truth = _flat(T)  # rank 4 plus a full-rank part that neither method captures at these budgets
    rig = MatrixRig(T)
    for method, images in (("hadamard", 12), ("arnoldi", 8)):
        model = capture_patterns(rig, method, images)
        true = model_relative_error(model, truth)
        probes = probe_patterns((8, 8), 40, seed=1)
        all_on = rig.patterns(np.ones((1, 8, 8))).reshape(-1)
        est, _ = pattern_probe_estimate(model, probes, rig.patterns(probes).reshape(40, -1), all_on=all_on)
        assert true > 0.01 and abs(np.log(est / true)) < np.log(1.3), (method, est, true)


def test_estimated_capture_counts_its_probes_within_the_budget(dataset_path):
    rig = MatrixRig(load_dataset(dataset_path).T)
    model = capture_patterns_estimated(rig, "hadamard", 40)
    assert model.info["probes"] == probe_count(40) and model.images == 40
    assert np.isfinite(model.estimated_error)
