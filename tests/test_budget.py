"""Equal images (issue 16): `relume evaluate --budget`, relume's default (interpolation or kernel
Nyström, chosen from the samples), interpolation as a stored model, and `relume acquire --target-error`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.checkpoint import Iteration, load_checkpoint, save_checkpoint
from relume.capture.target_loop import TREND_LEVEL, acquire_to_target, estimates_stalled, projected_images, target_stop
from relume.capture.rigs import MatrixRig
from relume.cli import app
from relume.core.interpolation import (interpolation_holdout_error, interpolation_matrix, interpolation_model,
                                       light_coordinates)
from relume.core.method import (DEFAULT_CANDIDATES, ESTIMATE_COMPARISON_SPREAD, choose_method, choose_row_method,
                                interpolation_beats_rows, probe_rows, relume_default, smooth_applies, smooth_gammas)
from relume.core.smooth_nystrom import MAX_SMOOTH_LIGHTS, SMOOTH_GAMMAS
from relume.core.metrics import model_relative_error
from relume.core.samples import Samples
from relume.errors import InputError
from relume.evaluation.synthetic import synthetic_transport
from relume.evaluation.rig_budget import evaluate_budgets
from relume.evaluation.trials import budget_split, images_for_error, parse_budgets
from relume.io.datasets import Dataset, save_dataset
from relume.io.models import load_model, save_model


@pytest.fixture(scope="module")
def small_T():
    return synthetic_transport(image_shape=(12, 16, 3), light_shape=(12, 12), rank=6, shadows=2, seed=2)


@pytest.fixture(scope="module")
def small_path(tmp_path_factory, small_T):
    p = tmp_path_factory.mktemp("budget") / "small.npz"
    save_dataset(p, small_T)
    return p


def _flat(T):
    H, W, C = T.shape[:3]
    return T.reshape(H * W * C, -1)


# ---- interpolation as a Model ----------------------------------------------------------------------

def test_interpolation_model_is_the_baseline_and_survives_a_store(small_T, tmp_path):
    T = _flat(small_T)
    coords = light_coordinates((12, 12))
    lights = np.array([0, 5, 11, 30, 66, 77, 100, 131, 143, 71, 18, 125])
    model = interpolation_model(T[:, lights], lights, small_T.shape[:3], (12, 12), coords)
    np.testing.assert_allclose(model.matrix(), interpolation_matrix(T[:, lights], lights, coords), atol=1e-5)
    assert model.gamma == 1.0 and len(model.pixels) == 0 and model.truncation == "interpolation"
    # the held-out error of nine tenths of the lights (no noise to remove: one measurement of A), then
    # read at the full capture from a second fold count
    assert model.info["comparison_error"] == pytest.approx(interpolation_holdout_error(T[:, lights], lights, coords))
    assert 0.8 - 1e-12 <= model.info["extrapolation_factor"] <= 1.0
    assert model.estimated_error == pytest.approx(model.info["comparison_error"] * model.info["extrapolation_factor"])
    save_model(tmp_path / "i.zarr", model)
    back = load_model(tmp_path / "i.zarr")
    np.testing.assert_array_equal(back.matrix(), model.matrix())
    assert back.estimated_error == pytest.approx(model.estimated_error)
    # relume render relights it like any model
    res = CliRunner().invoke(app, ["render", str(tmp_path / "i.zarr"), "--light-index", "7", "-o", str(tmp_path / "r.exr")])
    assert res.exit_code == 0, res.output
    # in kernel space (γ by the held-out estimate): f⁻¹(f(C) W), still exact at the sampled lights
    kernel = interpolation_model(T[:, lights], lights, small_T.shape[:3], (12, 12), coords, gamma="auto")
    assert kernel.gamma in (1.0, 0.5, 0.25, 0.125)
    assert kernel.info["comparison_error"] == pytest.approx(min(v for v in kernel.info["gamma_scores"].values()))
    np.testing.assert_allclose(kernel.matrix()[:, lights], T[:, lights], rtol=1e-6)


def test_interpolation_holdout_is_nan_without_enough_lights():
    coords = light_coordinates((4, 4))
    assert np.isnan(interpolation_holdout_error(np.ones((6, 3)), np.array([0, 5, 10]), coords))


# ---- the probe and the chooser ---------------------------------------------------------------------

def test_probe_prefers_interpolation_on_smooth_and_rows_on_unstructured_transport():
    rng = np.random.default_rng(0)
    shape = (8, 8)
    coords = light_coordinates(shape)
    m = 20 * 20 * 3
    lights = np.arange(0, 64, 2)
    # Linear in the light position: interpolation is exact, Nyström (rank 3 from few rows) is not better.
    base = rng.random((m, 3))
    smooth = base @ np.vstack([np.ones(64), coords.T + 10.0]) / 20.0
    p = probe_rows(smooth[:, lights], lights, (20, 20, 3), coords, gamma=1.0)
    assert not p.rows_pay and p.interpolation_error < 1e-4
    # Exactly rank 2 with columns that jump from light to light: Nyström is exact, interpolation is not.
    rough = rng.random((m, 2)) @ rng.random((2, 64))
    p = probe_rows(rough[:, lights], lights, (20, 20, 3), coords, gamma=1.0)
    assert p.rows_pay and p.nystrom_error < 1e-3 < p.interpolation_error


def test_the_default_takes_the_exact_row_fit_where_the_transport_is_low_rank():
    """Known answer: an exactly rank-3 transport (linear, noise-free) is reconstructed exactly by a
    row fit from 21 rows and 21 columns and not by interpolating 21 of 144 lights; the default must
    take the row fit, and report its (near zero) estimate."""
    T5 = synthetic_transport(image_shape=(12, 16, 3), light_shape=(12, 12), rank=3, shadows=0, seed=5, gamma0=1.0)
    T = _flat(T5)
    lights, pixels, C = np.arange(0, 144, 7), np.arange(0, 192, 9), 3
    rows = T[(pixels[:, None] * C + np.arange(C)).ravel()]
    s = Samples(np.ascontiguousarray(T[:, lights]), np.ascontiguousarray(rows), pixels, lights, T5.shape[:3], (12, 12))
    model = relume_default(s, light_coordinates((12, 12)), gamma=1.0)
    est = model.candidates
    assert set(est) == {"interpolation", "kernel-nystrom", "smooth-nystrom"}
    assert model.method in ("kernel-nystrom", "smooth-nystrom") and model_relative_error(model, T) < 1e-3
    assert model.estimated_error == pytest.approx(est[model.method]) and est["interpolation"] > 10 * est[model.method]
    with pytest.raises(InputError):
        choose_method({})


def test_the_row_fit_is_the_smoothed_one_unless_kernel_nystrom_is_lower_beyond_the_margin():
    assert choose_row_method({"smooth-nystrom": 0.30, "kernel-nystrom": 0.25}) == "smooth-nystrom"  # 1.2x: within
    assert choose_row_method({"smooth-nystrom": 0.30, "kernel-nystrom": 0.19}) == "kernel-nystrom"  # 1.58x: beyond
    assert choose_row_method({"smooth-nystrom": 1e-4, "kernel-nystrom": 1e-7}) == "kernel-nystrom"  # exact low rank
    assert choose_row_method({"kernel-nystrom": 0.3}) == "kernel-nystrom"
    assert choose_row_method({"smooth-nystrom": float("inf"), "kernel-nystrom": 0.3}) == "kernel-nystrom"
    # Interpolation must beat both row fits' estimates (kernel Nyström's is the one its spread was measured against).
    est = {"interpolation": 0.20, "smooth-nystrom": 0.30, "kernel-nystrom": 0.22}
    assert not interpolation_beats_rows(est, margin=ESTIMATE_COMPARISON_SPREAD)  # 0.20 > 0.22 · 0.86
    assert interpolation_beats_rows(est, margin=0.0)
    assert interpolation_beats_rows({"interpolation": 0.15, "smooth-nystrom": 0.30, "kernel-nystrom": 0.22},
                                    margin=ESTIMATE_COMPARISON_SPREAD)
    assert interpolation_beats_rows({"interpolation": 0.15}, margin=ESTIMATE_COMPARISON_SPREAD)
    # A fixed γ (--gamma 0.5) fixes the smoothed fit's too; the rules leave it its grid.
    assert smooth_gammas(0.5) == (0.5,) and smooth_gammas("auto") == smooth_gammas("paper") == SMOOTH_GAMMAS
    with pytest.raises(InputError, match="gamma must be"):
        smooth_gammas("best")


def test_the_default_fits_kernel_nystrom_where_the_smoothed_fit_does_not_apply(small_T):
    T = _flat(small_T)
    coords = light_coordinates((12, 12))
    lights = np.arange(0, 144, 7)
    C = small_T.shape[2]
    one = np.array([40])
    rows = T[(one[:, None] * C + np.arange(C)).ravel()]
    s = Samples(np.ascontiguousarray(T[:, lights]), np.ascontiguousarray(rows), one, lights, small_T.shape[:3], (12, 12))
    assert not smooth_applies(s)  # one sampled pixel: no held-out choice for the smoothed fit
    assert set(relume_default(s, coords, gamma=1.0).candidates) == {"interpolation", "kernel-nystrom"}
    n = MAX_SMOOTH_LIGHTS + 1  # beyond the dense Laplacian eigenbasis
    wide = Samples(np.zeros((12, 3), np.float32), np.zeros((6, n), np.float32), np.array([0, 1]), np.array([0, 5, 9]),
                   (2, 2, 3), (1, n))
    assert not smooth_applies(wide)
    assert smooth_applies(wide, light_coordinates((1, n)))  # on a grid: the DCT basis, no dense decomposition
    line = light_coordinates((1, n))
    assert not smooth_applies(wide, np.sign(line) * np.abs(line) ** 1.01)  # spacing grows along the line: dense
    assert smooth_applies(Samples(wide.columns, np.zeros((6, 100), np.float32), wide.pixels, wide.lights, (2, 2, 3), (10, 10)))


def _with_estimate(model, value):
    return model.with_info(estimated_error=value)


def test_choose_method_keeps_the_preferred_model_within_the_estimates_spread(small_T):
    T = _flat(small_T)
    coords = light_coordinates((12, 12))
    lights = np.arange(0, 144, 7)

    def cands(interp, nys):
        def make():
            return interpolation_model(T[:, lights], lights, small_T.shape[:3], (12, 12), coords, estimate=False)

        return {"interpolation": _with_estimate(make(), interp), "kernel-nystrom": _with_estimate(make(), nys)}

    m = ESTIMATE_COMPARISON_SPREAD
    assert choose_method(cands(0.95, 1.0))[0] == "interpolation"  # no preference: the least estimate
    assert choose_method(cands(0.95, 1.0), prefer="kernel-nystrom", margin=m)[0] == "kernel-nystrom"
    assert choose_method(cands(0.70, 1.0), prefer="kernel-nystrom", margin=m)[0] == "interpolation"
    name, chosen = choose_method(cands(1.0, 0.9), prefer="interpolation", margin=m)
    assert name == "interpolation" and chosen.method == "interpolation"
    assert chosen.candidates == {"interpolation": 1.0, "kernel-nystrom": 0.9}
    # a preferred model with no estimate is not kept blindly
    assert choose_method(cands(0.9, float("nan")), prefer="kernel-nystrom", margin=m)[0] == "interpolation"
    for kw in ({"prefer": "magic"}, {"margin": -0.1}):
        with pytest.raises(InputError):
            choose_method(cands(1.0, 1.0), **kw)


# ---- evaluate --budget -----------------------------------------------------------------------------

def test_budget_split_and_parse():
    assert budget_split(101) == (50, 51)
    assert parse_budgets("40,20,40") == [20, 40] and parse_budgets("10:30:10") == [10, 20, 30]
    for bad in ("", "ten", "0,5", "-3"):
        with pytest.raises(InputError, match="budget"):
            parse_budgets(bad)


def test_every_method_gets_the_same_images(small_T):
    out = evaluate_budgets(Dataset(T=small_T, path="small.npz"), [40], methods=["interpolation", "kernel-nystrom", "default"],
                           gamma=1.0, trials=1)
    assert out["brute_force_images"] == 144 and out["budget"] is True
    by = {r["method"]: r for r in out["results"]}
    for rec in out["results"]:
        t = rec["trials"][0]
        assert rec["images"] == 40 and t["images"] == 40 and t["rows"] + t["cols"] == 40
        assert np.isfinite(t["estimated_error"]) and t["relative_error"] > 0
    assert (by["interpolation"]["trials"][0]["rows"], by["kernel-nystrom"]["trials"][0]["rows"]) == (0, 20)
    d = by["default"]["trials"][0]
    assert d["method"] in DEFAULT_CANDIDATES and d["probe"]["images"] > 0  # 20 lights: probed
    if d["rows"] == 0:  # it captured exactly what interpolation captured
        assert d["relative_error"] == pytest.approx(by["interpolation"]["mean_relative_error"])
    elif d["method"] == "kernel-nystrom":
        assert d["relative_error"] == pytest.approx(by["kernel-nystrom"]["mean_relative_error"])
    assert images_for_error(out["results"], 1.0) == 40 and images_for_error(out["results"], 0.0) is None


def _symmetric_T(H=8, W=9, C=3, rank=3, seed=0):
    """Symmetric per channel, ``T_ch = X_ch X_chᵀ``, light_shape == (H, W)."""
    X = np.random.default_rng(seed).random((C, H * W, rank))
    return np.einsum("cpk,cqk->pcq", X, X).reshape(H, W, C, H, W).astype(np.float32)


def test_symmetric_budget_spends_each_image_once(tmp_path):
    T = _symmetric_T()
    out = evaluate_budgets(Dataset(T=T, path="sym.npz"), [20], methods=["interpolation", "kernel-nystrom", "default"],
                           gamma=1.0, trials=1, symmetric=True)
    by = {r["method"]: r["trials"][0] for r in out["results"]}
    # every method: the same 20 lights; Nyström's rows are those lights (reciprocity), not 10 + 10
    assert by["interpolation"]["cols"] == by["kernel-nystrom"]["cols"] == 20 and by["interpolation"]["rows"] == 0
    assert by["kernel-nystrom"]["rows"] == 20 and all(t["images"] == 20 for t in by.values())
    assert by["kernel-nystrom"]["relative_error"] < 1e-3  # rank 3 from 20 symmetric samples: exact
    assert by["default"]["method"] == "kernel-nystrom" and by["default"]["probe"] is None
    with pytest.raises(InputError, match="symmetric needs light_shape"):
        evaluate_budgets(Dataset(T=synthetic_transport(image_shape=(6, 6, 3), light_shape=(6, 7), seed=0), path="x.npz"),
                         [20], trials=1, symmetric=True)
    save_dataset(tmp_path / "sym.npz", T)
    res = CliRunner().invoke(app, ["evaluate", str(tmp_path / "sym.npz"), "--budget", "20", "--symmetric",
                                   "--method", "kernel-nystrom", "--gamma", "1", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["results"][0]["trials"][0]["cols"] == 20
    # the smooth fit: the same 20 images, its rows by reciprocity (it was kernel Nyström under its name)
    both = evaluate_budgets(Dataset(T=T, path="sym.npz"), [20], methods=["kernel-nystrom", "smooth-nystrom"],
                            gamma=1.0, trials=1, symmetric=True)
    kn, sm = (r["trials"][0] for r in both["results"])
    assert sm["method"] == "smooth-nystrom" and (sm["rows"], sm["cols"], sm["images"]) == (20, 20, 20)
    assert sm["relative_error"] != kn["relative_error"] and sm["relative_error"] < 0.05


def test_cli_budget_json_and_report(scene_dataset_path, tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["evaluate", str(scene_dataset_path), "--budget", "30", "--method", "interpolation,default",
                              "--report", str(tmp_path / "rep"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert [r["images"] for r in out["results"]] == [30, 30] and out["brute_force_images"] == 256
    assert (tmp_path / "rep" / "fig8.png").stat().st_size > 0
    assert json.loads((tmp_path / "rep" / "results.json").read_text())["results"] == out["results"]
    for args, needle in ((["--budget", "300"], "budget must be"), (["--budget", "30", "--samples", "5"], "exactly one"),
                         (["--budget", "30", "--method", "magic"], "method must be")):
        res = runner.invoke(app, ["evaluate", str(scene_dataset_path), *args])
        assert res.exit_code == 2 and needle in res.stderr and len(res.stderr.strip().splitlines()) == 1


# ---- acquire --target-error ------------------------------------------------------------------------

def test_target_stop_rule():
    def its(*est):
        return tuple(Iteration(k + 1, 0, 10 * (k + 1), 1.0, np.nan, np.nan, 0, 0.0, 0.0, estimated_error=e)
                     for k, e in enumerate(est))
    kw = dict(target_error=0.05, max_images=400, images=100, at_rig_limit=False)
    assert target_stop(its(0.2, 0.04), **kw) == "target-error"
    assert target_stop(its(0.2, 0.1), **kw) is None
    assert target_stop(its(0.2, 0.1), **{**kw, "images": 400}) == "max-images"
    assert target_stop(its(0.2, 0.1, 0.1, 0.1, 0.1), **kw) == "no-improvement"
    assert target_stop(its(0.2, 0.1, 0.1, 0.1, 0.098), **kw) is None
    assert target_stop(its(None, None), **{**kw, "at_rig_limit": True}) == "max-samples"
    # Iterations without an estimate count as iterations: the last three have none below 0.2.
    assert target_stop(its(0.2, None, 0.3, None), **kw) == "no-improvement"
    assert target_stop(its(None, None, None, None), **kw) is None  # nothing before the last three to compare with
    # The noise floor: the estimates' trend against the images left for samples (here 4 went to the
    # default's multiplexing check, beside the 40 columns)
    noisy = tuple(Iteration(k + 1, 0, 10 * (k + 1), 1.0, np.nan, np.nan, 0, 0.0, 0.0, estimated_error=e,
                            estimated_noise=0.2) for k, e in enumerate((0.4, 0.32, 0.27, 0.24)))
    reach = projected_images(noisy, 0.1, level=TREND_LEVEL)[0]
    assert reach < projected_images(noisy, 0.1)[0]  # the steepest trend the points allow reaches it sooner
    limit = dict(target_error=0.1, max_images=int(np.ceil(reach)) + 2, at_rig_limit=False)
    assert target_stop(noisy, images=40, **limit) is None
    assert target_stop(noisy, images=44, **limit) == "noise-floor"
    # Estimates that rise and fall from one batch to the next (noisy held-out scores) say little about
    # the trend: the fit alone does not reach 0.2 within 400 images, its steepest slope at 95 % does,
    # so the rule goes on; a smooth plateau above the target stops.
    def trend(*est):
        return tuple(Iteration(k + 1, 0, 20 * (k + 1), 1.0, np.nan, np.nan, 0, 0.0, 0.0, estimated_error=e,
                               estimated_noise=0.5) for k, e in enumerate(est))
    kw = dict(max_images=400, images=80, at_rig_limit=False)
    jumpy = trend(0.497, 0.302, 0.368, 0.417)
    assert projected_images(jumpy, 0.2)[0] > 400 and target_stop(jumpy, target_error=0.2, **kw) is None
    assert target_stop(trend(0.30, 0.29, 0.285, 0.28), target_error=0.1, **kw) == "noise-floor"
    # The pattern captures' rule is the same function on their estimates.
    assert estimates_stalled([0.2, 0.1, 0.1, 0.1, 0.1]) and not estimates_stalled([0.2, 0.1, 0.1, 0.1, 0.098])


def test_acquire_to_target_forced_methods_and_resume(small_T, tmp_path):
    rig = MatrixRig(small_T)
    interp = acquire_to_target(rig, target_error=1e-6, max_images=40, batch=20, method="interpolation")
    assert interp.stopped == "max-images" and interp.rows == 0 and interp.cols == 40
    assert interp.model.method == "interpolation"
    kn = acquire_to_target(rig, target_error=1e-6, max_images=40, batch=20, method="kernel-nystrom", gamma=1.0)
    assert (kn.rows, kn.cols) == (20, 20) and kn.model.method == "kernel-nystrom"
    loose = acquire_to_target(rig, target_error=0.9, max_images=100, batch=20, gamma=1.0)
    assert loose.stopped == "target-error" and len(loose.history) == 1 and loose.history[0].estimated_error <= 0.9
    # A checkpoint keeps the target rule's fields and resumes to the same end.
    state = type("S", (), {})()
    seen = []
    acquire_to_target(rig, target_error=1e-6, max_images=40, batch=20, method="interpolation",
                      on_iteration=lambda it, st: seen.append(st))
    save_checkpoint(tmp_path / "ck.npz", seen[0])
    back, _ = load_checkpoint(tmp_path / "ck.npz")
    assert back.history[0].estimated_error == seen[0].history[0].estimated_error and back.history[0].method == "interpolation"
    resumed = acquire_to_target(rig, target_error=1e-6, max_images=40, batch=20, method="interpolation", resume=back)
    np.testing.assert_array_equal(resumed.samples.lights, interp.samples.lights)
    del state


def test_cli_acquire_target_rule(small_path, small_T, tmp_path):
    runner = CliRunner()
    out = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--max-images", "40", "--target-error", "0.01",
                              "--gamma", "1", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    assert rec["rule"] == "target-error" and rec["stopped"] in ("max-images", "target-error", "no-improvement")
    assert rec["images"] <= 40 and rec["images"] == rec["rows"] + rec["cols"]
    assert rec["method"] in DEFAULT_CANDIDATES and rec["estimated_error"] > 0
    assert rec["iterations"][-1]["estimated_error"] == pytest.approx(rec["estimated_error"])
    model = load_model(out)
    assert model.info["provenance"]["method"] == rec["method"] and model.info["provenance"]["rule"] == "target-error"
    assert rec["relative_error"] == pytest.approx(model_relative_error(model, _flat(small_T)), rel=1e-5)
    # Forced: the smoothed row fit, half rows and half columns from the start, stored and loaded like any model.
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--max-images", "40", "--method", "smooth-nystrom",
                              "-o", str(tmp_path / "s.zarr"), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    assert rec["method"] == "smooth-nystrom" and rec["rows"] == rec["cols"] == 20
    smooth = load_model(tmp_path / "s.zarr")
    assert smooth.truncation == "smooth" and smooth.info["provenance"]["method"] == "smooth-nystrom"
    assert rec["relative_error"] == pytest.approx(model_relative_error(smooth, _flat(small_T)), rel=1e-5)
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--eps", "0.05", "--target-error", "0.1",
                              "-o", str(tmp_path / "bad.zarr")])
    assert res.exit_code == 2 and "target rule" in res.stderr and not (tmp_path / "bad.zarr").exists()
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{small_path}", "--target-error", "2", "-o", str(tmp_path / "bad.zarr")])
    assert res.exit_code == 2 and "target-error must be" in res.stderr


def test_evaluate_budget_measures_what_acquire_captures_image_for_image(tmp_path):
    """One row policy: ``evaluate --budget B --method default`` spends B images exactly as
    ``acquire --max-images B`` does (the same loop), so it reports the same rows, columns, method
    and estimate as the model acquire stores."""
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(16, 16), rank=5, seed=3)
    save_dataset(tmp_path / "d.npz", T)
    runner = CliRunner()
    res = runner.invoke(app, ["acquire", "--rig", f"dataset:{tmp_path / 'd.npz'}", "--max-images", "80", "--target-error", "1e-6",
                              "-o", str(tmp_path / "m.zarr"), "--json"])
    assert res.exit_code == 0, res.output
    acq = json.loads(res.stdout)
    assert acq["rows"] > 0  # rows were bought: the row policy is what is compared
    res = runner.invoke(app, ["evaluate", str(tmp_path / "d.npz"), "--budget", str(acq["images"]), "--method", "default", "--json"])
    assert res.exit_code == 0, res.output
    trial = json.loads(res.stdout)["results"][0]["trials"][0]
    assert (trial["rows"], trial["cols"], trial["method"]) == (acq["rows"], acq["cols"], acq["method"])
    assert trial["estimated_error"] == pytest.approx(acq["estimated_error"], rel=1e-5)
    assert trial["relative_error"] == pytest.approx(acq["relative_error"], rel=1e-5)
