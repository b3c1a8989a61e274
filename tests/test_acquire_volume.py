"""The acquisition loop's volume-maximising sample choice (``--selection volume``, issue 7)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.acquire import acquire, capture_batch
from relume.cli import app
from relume.errors import InputError
from relume.kernel import kernel_map, sample_scale
from relume.modelstore import load_model
from relume.rigs import MatrixRig
from relume.store import load_dataset, save_dataset
from relume.synthetic import synthetic_transport

DEV = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "dev.npz"  # as conftest.py


class CountingRig(MatrixRig):
    """A MatrixRig that records every light and pixel it was asked for."""

    def __init__(self, T):
        super().__init__(T)
        object.__setattr__(self, "asked", {"lights": [], "pixels": []})

    def columns(self, lights):
        self.asked["lights"].extend(int(j) for j in lights)
        return super().columns(lights)

    def rows(self, pixels):
        self.asked["pixels"].extend(int(p) for p in pixels)
        return super().rows(pixels)


@pytest.fixture(scope="module")
def small_T():
    return synthetic_transport(image_shape=(12, 16, 3), light_shape=(12, 12), rank=6, shadows=2, seed=2)


def test_volume_loop_samples_each_light_and_pixel_once_and_is_deterministic(small_T):
    rig = CountingRig(small_T)
    result = acquire(rig, eps=1e-9, max_samples=40, gamma=1.0, fit_model=False, selection="volume")
    assert [(it.rows, it.cols) for it in result.history] == [(10, 10), (20, 20), (30, 30), (40, 40)]
    assert len(set(rig.asked["lights"])) == len(rig.asked["lights"]) == 40
    assert len(set(rig.asked["pixels"])) == len(rig.asked["pixels"]) == 40
    again = acquire(MatrixRig(small_T), eps=1e-9, max_samples=40, gamma=1.0, fit_model=False, selection="volume")
    assert np.array_equal(result.samples.lights, again.samples.lights)
    assert np.array_equal(result.samples.pixels, again.samples.pixels)
    paper = acquire(MatrixRig(small_T), eps=1e-9, max_samples=40, gamma=1.0, fit_model=False)
    assert np.array_equal(paper.samples.lights[:10], result.samples.lights[:10])  # the first batch is the paper's
    assert not np.array_equal(paper.samples.lights, result.samples.lights)


def test_volume_choice_is_the_pivoted_qr_of_the_kernel_mapped_rows(small_T):
    """Batch 2's lights are those whose f(R) columns are farthest from the sampled ones' span."""
    rig = MatrixRig(small_T)
    first = capture_batch(rig, None, rows=10, cols=10, seed=0)
    gamma = 0.5
    second = capture_batch(rig, first, rows=10, cols=10, seed=0, iteration=2, selection="volume", gamma=gamma)
    new = np.setdiff1d(second.lights, first.lights)
    fR = kernel_map(first.rows, gamma, sample_scale(first.columns, first.rows), dtype=np.float64)
    Q, _ = np.linalg.qr(fR[:, first.lights])
    residual = fR - Q @ (Q.T @ fR)  # what the sampled lights' columns do not explain
    norms = np.linalg.norm(residual, axis=0)
    norms[first.lights] = -1
    assert int(np.argmax(norms)) in new  # the largest residual is always picked first

    def log_volume(lights):
        return np.linalg.slogdet(residual[:, lights].T @ residual[:, lights])[1]

    free = np.setdiff1d(np.arange(fR.shape[1]), first.lights)
    rng = np.random.default_rng(0)
    random_batches = [log_volume(rng.choice(free, size=10, replace=False)) for _ in range(50)]
    assert log_volume(new) > max(random_batches)


def test_volume_choice_on_a_symmetric_rig():
    rng = np.random.default_rng(0)
    H, W, C = 6, 7, 3
    X = rng.random((C, H * W, 3))
    T = np.einsum("cpk,cqk->pcq", X, X).reshape(H, W, C, H, W).astype(np.float32)
    rig = CountingRig(T)
    result = acquire(rig, eps=1e-9, batch_cols=5, max_samples=15, gamma=1.0, symmetric=True, selection="volume")
    assert rig.asked["pixels"] == [] and len(set(rig.asked["lights"])) == 15
    assert np.array_equal(result.samples.pixels, result.samples.lights)
    M = T.reshape(H * W * C, H * W)
    assert np.linalg.norm(result.model.matrix() - M) / np.linalg.norm(M) < 1e-4  # rank 3 per channel: exact


@pytest.mark.skipif(not DEV.exists(), reason="dev data set not present")
def test_volume_choice_beats_the_papers_on_the_dev_scene():
    """At 100 images each way, over the whole matrix (sampled entries exact; see
    benchmarks/bench_sampling_volume.py): volume 0.041, the paper's choice 0.074 when measured."""
    T = load_dataset(DEV).T
    truth = T.reshape(-1, int(np.prod(T.shape[3:])))
    errors = {}
    for selection in ("paper", "volume"):
        result = acquire(MatrixRig(T), eps=1e-9, max_samples=100, seed=0, selection=selection)
        errors[selection] = np.linalg.norm(result.model.matrix() - truth) / np.linalg.norm(truth)
    assert errors["volume"] < 0.8 * errors["paper"], errors


def test_cli_selection_is_recorded_and_checked(tmp_path, small_T):
    data = tmp_path / "small.npz"
    save_dataset(data, small_T)
    runner = CliRunner()
    out = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{data}", "--gamma", "1", "--max-samples", "20",
                              "--selection", "volume", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["cols"] == 20
    assert load_model(out).info["provenance"]["selection"] == "volume"
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{data}", "--selection", "best", "-o", str(tmp_path / "bad.zarr")])
    assert res.exit_code == 2 and "selection must be one of paper, volume" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad.zarr").exists()
    with pytest.raises(InputError, match="selection"):
        acquire(MatrixRig(small_T), selection="maxvol")
