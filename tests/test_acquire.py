"""The adaptive capture loop (Figure 3), its CLI and the model it writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.checkpoint import load_checkpoint, save_checkpoint
from relume.capture.paper_loop import acquire, stopping_statistics
from relume.cli import app
from relume.errors import InputError
from relume.core.kernel import kernel_map, rank_factor
from relume.core.method import estimate_gamma, kernel_nystrom
from relume.core.metrics import model_relative_error
from relume.io.models import load_model
from relume.capture.rigs import MatrixRig
from relume.capture.rigs.registry import open_rig
from relume.io.datasets import save_dataset
from relume.evaluation.synthetic import synthetic_transport

JSON_KEYS = {"rig", "iterations", "stopped", "rows", "cols", "images", "gamma", "model", "relative_error", "bound",
             "clipped_entries", "rule", "method", "estimated_error", "estimated_noise", "estimated_error_interval", "noise_floor"}


@pytest.fixture(scope="module")
def small_T():
    return synthetic_transport(image_shape=(12, 16, 3), light_shape=(12, 12), rank=6, shadows=2, seed=2)


@pytest.fixture(scope="module")
def small_path(tmp_path_factory, small_T):
    p = tmp_path_factory.mktemp("data") / "small.npz"
    save_dataset(p, small_T)
    return p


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


def test_loop_stops_and_history_is_consistent(small_T):
    rig = CountingRig(small_T)
    result = acquire(rig, eps=0.05, gamma="paper", seed=0)
    assert result.stopped == "threshold"
    h = result.history
    # r and c grow by one batch per iteration; the rule failed before the last and held there.
    assert [it.iteration for it in h] == list(range(1, len(h) + 1))
    assert [it.rows for it in h] == [10 * k for k in range(1, len(h) + 1)]
    assert [it.cols for it in h] == [10 * k for k in range(1, len(h) + 1)]
    assert all(it.ratio >= 0.05 for it in h[:-1]) and h[-1].ratio < 0.05
    for it in h:
        assert it.ratio == pytest.approx(it.rank_factor / min(it.rows, it.cols))
        assert 1 <= it.rank_fA <= min(it.rows * 3, it.cols) and it.seconds >= it.capture_seconds >= 0
    # Every light and pixel was captured once, and the samples are what the rig gave.
    assert len(set(rig.asked["lights"])) == len(rig.asked["lights"]) == result.cols
    assert len(set(rig.asked["pixels"])) == len(rig.asked["pixels"]) == result.rows
    s = result.samples.validate()
    flat = small_T.reshape(-1, 144)
    assert np.array_equal(s.columns, flat[:, s.lights])
    assert np.array_equal(s.rows, flat[s.row_index])
    # The last iteration's statistics are the stopping rule recomputed on the final samples.
    est = estimate_gamma(s, "paper")
    assert h[-1].gamma == pytest.approx(est.gamma)
    fA = kernel_map(s.intersection, est.gamma, float(max(s.columns.max(), s.rows.max())), dtype=np.float64)
    assert h[-1].rank_factor == pytest.approx(rank_factor(fA))
    assert result.images == result.rows + result.cols


def test_max_samples_budget_and_trimmed_batches(small_T):
    result = acquire(MatrixRig(small_T), eps=1e-6, max_samples=25, gamma=1.0, fit_model=False)
    assert result.stopped == "max-samples"
    assert [(it.rows, it.cols) for it in result.history] == [(10, 10), (20, 20), (25, 25)]
    assert result.model is None


def test_rig_size_bounds_the_loop():
    T = synthetic_transport(image_shape=(4, 5, 3), light_shape=(3, 4), rank=2, seed=0)
    result = acquire(MatrixRig(T), eps=1e-9, batch_rows=5, batch_cols=5, gamma=1.0, fit_model=False)
    assert result.stopped == "max-samples"
    assert result.cols == 11 and result.rows == 15  # one light and some pixels stay unsampled


def symmetric_transport(H=6, W=7, C=3, rank=3, seed=0):
    """A symmetric matrix per channel, ``T_ch = X_ch X_chᵀ`` of rank ``rank``, light_shape == (H, W)."""
    X = np.random.default_rng(seed).random((C, H * W, rank))
    return np.einsum("cpk,cqk->pcq", X, X).reshape(H, W, C, H, W).astype(np.float32)


def test_symmetric_rig_samples_columns_only():
    rig = CountingRig(symmetric_transport())
    result = acquire(rig, eps=0.05, batch_cols=5, gamma=1.0, symmetric=True)
    assert rig.asked["pixels"] == []
    assert result.samples.symmetric and np.array_equal(result.samples.pixels, result.samples.lights)
    assert result.images == result.cols
    assert all(it.rows == it.cols for it in result.history)
    with pytest.raises(InputError, match="symmetric rig must have light_shape"):
        acquire(MatrixRig(synthetic_transport(image_shape=(4, 4, 3), light_shape=(3, 3), seed=0)), symmetric=True)


def test_model_is_the_engines_reconstruction_of_the_samples(small_T):
    result = acquire(MatrixRig(small_T), gamma="paper", seed=0)
    direct = kernel_nystrom(result.samples, gamma="paper", seed=0)
    assert result.model.gamma == direct.gamma
    np.testing.assert_array_equal(result.model.matrix(), direct.matrix())


def test_resume_continues_as_uninterrupted(small_T, tmp_path):
    full = acquire(MatrixRig(small_T), eps=0.02, max_samples=40, gamma=1.0, fit_model=False)
    seen = []

    def stop_after_two(it, state):
        seen.append(state)
        if it.iteration == 2:
            save_checkpoint(tmp_path / "ck.npz", state, settings={"seed": 0})
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        acquire(MatrixRig(small_T), eps=0.02, max_samples=40, gamma=1.0, fit_model=False, on_iteration=stop_after_two)
    state, settings = load_checkpoint(tmp_path / "ck.npz")
    assert settings == {"seed": 0} and len(state.history) == 2
    resumed = acquire(MatrixRig(small_T), eps=0.02, max_samples=40, gamma=1.0, fit_model=False, resume=state)
    assert [it.rows for it in resumed.history] == [it.rows for it in full.history]
    assert [it.ratio for it in resumed.history] == pytest.approx([it.ratio for it in full.history])
    assert np.array_equal(resumed.samples.lights, full.samples.lights)
    assert np.array_equal(resumed.samples.pixels, full.samples.pixels)


def test_bad_arguments():
    rig = MatrixRig(synthetic_transport(image_shape=(4, 4, 3), light_shape=(3, 3), seed=0))
    for kwargs, match in (({"batch_cols": 0}, "batch of lights"), ({"eps": 0}, "eps"), ({"max_samples": 0}, "max-samples"),
                          ({"gamma": "best"}, "gamma")):
        with pytest.raises(InputError, match=match):
            acquire(rig, **kwargs)


def test_cli_json_contract_and_model_on_disk(small_path, small_T, tmp_path):
    out = tmp_path / "model.zarr"
    res = CliRunner().invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--gamma", "paper", "--eps", "0.05", "-o",
                                   str(out), "--json"])
    assert res.exit_code == 0, res.output
    record = json.loads(res.stdout)
    assert set(record) == JSON_KEYS
    assert record["stopped"] == "threshold" and record["model"] == str(out)
    assert record["rule"] == "paper" and record["method"] == "kernel-nystrom" and record["estimated_error"] > 0
    assert record["images"] == record["rows"] + record["cols"]
    last = record["iterations"][-1]
    assert (last["rows"], last["cols"]) == (record["rows"], record["cols"]) and last["ratio"] < 0.05
    assert out.is_dir() and sorted(p.name for p in tmp_path.iterdir()) == ["model.zarr"]  # no temporary left
    model = load_model(out)
    assert model.gamma == pytest.approx(record["gamma"])
    assert len(model.pixels) == record["rows"] and len(model.lights) == record["cols"]
    assert [it["rows"] for it in model.info["history"]] == [it["rows"] for it in record["iterations"]]
    assert model.info["provenance"]["rig"] == f"dataset:{small_path}"
    truth = small_T.reshape(model.m, model.n)
    assert record["relative_error"] == pytest.approx(model_relative_error(model, truth), rel=1e-6)
    # The stored model reproduces the engine's reconstruction of the same samples.
    again = acquire(MatrixRig(small_T), gamma="paper", seed=0, fit_model=True)
    np.testing.assert_allclose(model.matrix(), again.model.matrix(), rtol=0, atol=0)


def test_cli_truth_and_errors(small_path, tmp_path):
    runner = CliRunner()
    out = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--truth", str(small_path), "--gamma", "1",
                              "--max-samples", "20", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    record = json.loads(res.stdout)
    assert record["stopped"] in ("threshold", "max-samples") and record["relative_error"] > 0
    for args, needle in (
        (["--rig", "nowhere:x"], "rig must be SCHEME:VALUE"),
        (["--rig", f"dataset:{tmp_path / 'missing.npz'}"], "must exist"),
        (["--rig", f"dataset:{small_path}", "--eps", "-1"], "eps"),
        (["--rig", f"dataset:{small_path}", "--gamma", "best"], "gamma"),
        (["--rig", "scene:shadow,colour=red"], "options must be key=value"),
    ):
        res = runner.invoke(app, ["acquire", *args, "-o", str(tmp_path / "bad.zarr")])
        assert res.exit_code == 2, res.output
        assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.zarr").exists()


def test_cli_checkpoint_resume(small_path, tmp_path):
    runner = CliRunner()
    ck = tmp_path / "loop.npz"
    args = ["acquire", "--rig", f"dataset:{small_path}", "--gamma", "1", "--eps", "0.05", "--checkpoint", str(ck), "--json"]
    first = runner.invoke(app, args + ["-o", str(tmp_path / "a.zarr")])
    assert first.exit_code == 0, first.output
    second = runner.invoke(app, args + ["-o", str(tmp_path / "b.zarr")])
    assert second.exit_code == 0 and "resuming from" in second.stderr
    a, b = json.loads(first.stdout), json.loads(second.stdout)
    assert a["iterations"] == b["iterations"] and a["relative_error"] == b["relative_error"]
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--seed", "5", "--eps", "0.05", "--checkpoint",
                              str(ck), "-o", str(tmp_path / "c.zarr")])
    assert res.exit_code == 2 and "same rig and settings" in res.stderr


def test_cli_resumes_a_checkpoint_that_records_the_papers_selection(small_path, tmp_path):
    """Checkpoints written before the volume choice was removed record ``selection``: "paper" resumes,
    "volume" is refused in one line naming the checkpoint."""
    runner = CliRunner()
    ck = tmp_path / "loop.npz"
    args = ["acquire", "--rig", f"dataset:{small_path}", "--gamma", "1", "--eps", "0.05", "--checkpoint", str(ck), "--json"]
    first = runner.invoke(app, args + ["-o", str(tmp_path / "a.zarr")])
    assert first.exit_code == 0, first.output
    state, settings = load_checkpoint(ck)
    assert "selection" not in settings
    save_checkpoint(ck, state, settings={**settings, "selection": "paper"})
    second = runner.invoke(app, args + ["-o", str(tmp_path / "b.zarr")])
    assert second.exit_code == 0 and "resuming from" in second.stderr, second.output
    assert json.loads(first.stdout)["iterations"] == json.loads(second.stdout)["iterations"]
    save_checkpoint(ck, state, settings={**settings, "selection": "volume"})
    res = runner.invoke(app, args + ["-o", str(tmp_path / "c.zarr")])
    assert res.exit_code == 2 and "volume-maximising sample choice" in res.stderr and str(ck) in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "c.zarr").exists()


def test_registry_dataset_and_scene_spec(small_path):
    opened = open_rig(f"dataset:{small_path}")
    assert opened.rig.image_shape == (12, 16, 3) and not opened.symmetric
    assert opened.truth().shape == (12 * 16 * 3, 144)


def test_rendered_dataset_stops_by_the_paper_rule(scene_dataset):
    T = scene_dataset.T
    result = acquire(MatrixRig(T), gamma="paper", seed=0)
    assert result.stopped == "threshold" and result.cols <= 100
    error = model_relative_error(result.model, T.reshape(result.model.m, -1))
    assert 0 < error < 0.5
    stats = stopping_statistics(result.samples)
    assert stats.ratio == pytest.approx(result.history[-1].ratio)
