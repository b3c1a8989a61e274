"""Equal images on a rig against a partial truth (issue 17): `relume evaluate --rig SPEC --truth PATH
--budget B`, every budget method rendering on demand through one cache, eq 15 with its interval."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.core.interpolation import interpolation_model
from relume.core.metrics import model_relative_error
from relume.cli import app
from relume.errors import InputError
from relume.capture.acquisition import check_truth_for_rig
from relume.evaluation.rig_budget import CachingRig, evaluate_budgets_on_rig, evaluate_sweep_on_rig
from relume.evaluation.rig_budget import evaluate_budgets
from relume.capture.pattern_capture import PATTERN_METHODS
from relume.core.rti_fits import RTI_METHODS
from relume.evaluation.trials import BUDGET_METHODS, evaluate_sweep, light_coordinates_of
from relume.io.datasets import Dataset, PartialTruth, save_dataset, save_partial_truth

#: The budget methods that capture single lights' columns and pixels' rows (the RTI fits need a list
#: of light directions, tests/test_rti_fits.py; the pattern methods capture patterns, tests/test_pattern_methods.py).
SAMPLE_METHODS = tuple(m for m in BUDGET_METHODS if m not in RTI_METHODS + PATTERN_METHODS)
BUDGETS = [20, 40]


def cut_partial(ds: Dataset, K: int, P: int, *, seed: int = 7, description=None) -> PartialTruth:
    """K random columns and P random rows of a full dataset, as a partial truth."""
    H, W, C = ds.image_shape
    n = int(np.prod(ds.light_shape))
    rng = np.random.default_rng(seed)
    lights = np.sort(rng.choice(n, K, replace=False))
    pixels = np.sort(rng.choice(H * W, P, replace=False))
    T = np.asarray(ds.T, dtype=np.float32)
    cols = np.ascontiguousarray(T.reshape(H, W, C, n)[..., lights])
    rows = np.ascontiguousarray(T.reshape(H * W, C, *ds.light_shape)[pixels])
    return PartialTruth(cols, lights, rows, pixels, tuple(ds.light_shape), ds.light_positions,
                        ds.description if description is None else description)


class RecordingRig:
    """A MatrixRig that remembers every index it was asked to render."""

    def __init__(self, T):
        self.inner = MatrixRig(T)
        self.image_shape, self.light_shape = self.inner.image_shape, self.inner.light_shape
        self.column_calls: list[int] = []
        self.row_calls: list[int] = []

    def columns(self, lights):
        self.column_calls += [int(i) for i in lights]
        return self.inner.columns(lights)

    def rows(self, pixels):
        self.row_calls += [int(p) for p in pixels]
        return self.inner.rows(pixels)


@pytest.fixture(scope="module")
def runs(scene_dataset):
    """Every budget method at 20 and 40 images on the rendered dataset's rig: against the full truth
    (the simulated captures of evaluate_budgets) and against a partial truth cut from it."""
    pt = cut_partial(scene_dataset, 96, 24)
    rig = RecordingRig(scene_dataset.T)
    partial = evaluate_budgets_on_rig(rig, pt, BUDGETS, methods=SAMPLE_METHODS, light_positions=scene_dataset.light_positions)
    full = evaluate_budgets(scene_dataset, BUDGETS, methods=SAMPLE_METHODS)
    return {"partial": partial, "full": full, "rig": rig, "pt": pt}


def test_partial_eq15_is_within_its_interval_of_the_full_eq15(runs):
    """The same captures (the rig is the dataset's matrix): the partial truth's eq 15 estimates the
    full eq 15, and its 95 % interval holds it for nearly every method and budget."""
    part, full = runs["partial"].result["results"], runs["full"]["results"]
    assert [(r["method"], r["images"]) for r in part] == [(r["method"], r["images"]) for r in full]
    held = 0
    for p, f in zip(part, full):
        t = p["trials"][0]
        assert t["method"] == f["trials"][0]["method"] and t["rows"] == f["trials"][0]["rows"]  # the same capture
        lo, hi = t["relative_error_interval"]
        assert lo <= t["relative_error"] <= hi and p["relative_error_interval"] == [lo, hi]
        assert t["partial_truth"]["test_lights"] <= 96 and t["partial_truth"]["test_pixels"] <= 24
        held += lo <= f["mean_relative_error"] <= hi
        assert abs(t["relative_error"] - f["mean_relative_error"]) <= 0.25 * f["mean_relative_error"]
    assert held >= 0.9 * len(part)


def test_full_truth_on_a_rig_is_evaluate_budgets(scene_dataset, runs):
    """With the whole matrix as truth the rig run is the simulated one, number for number."""
    ev = evaluate_budgets_on_rig(MatrixRig(scene_dataset.T), scene_dataset, [20], methods=["interpolation", "kernel-nystrom"],
                                 light_positions=scene_dataset.light_positions)
    want = {r["method"]: r["mean_relative_error"] for r in runs["full"]["results"] if r["images"] == 20}
    for r in ev.result["results"]:
        assert r["mean_relative_error"] == pytest.approx(want[r["method"]], rel=1e-9)
        assert "relative_error_interval" not in r and "relative_error_interval" not in r["trials"][0]
    assert ev.result["truth"]["partial"] is False


def test_every_image_is_rendered_once(runs):
    rig, rendered = runs["rig"], runs["partial"].result["rendered"]
    assert len(rig.column_calls) == len(set(rig.column_calls)) == rendered["columns"]
    assert len(rig.row_calls) == len(set(rig.row_calls)) == rendered["rows"]
    assert rendered["images"] == rendered["columns"] + rendered["rows"]
    # 5 methods at 20 and 40 images ask for far more than they render: 40 Sobol lights serve every method
    assert rendered["columns"] == 40 and rendered["asked"] > 3 * rendered["images"]
    cache = CachingRig(MatrixRig(np.arange(24, dtype=np.float32).reshape(2, 3, 1, 4)))
    np.testing.assert_array_equal(cache.columns([3, 1, 3]), MatrixRig(cache.rig.T).columns([3, 1, 3]))
    assert cache.record()["columns"] == 2 and cache.record()["asked"] == 3


def test_a_caching_rig_preloaded_with_anothers_images_renders_none_of_them():
    T = np.arange(24, dtype=np.float32).reshape(2, 3, 1, 4)  # 2x3 px, 1 channel, 4 lights
    first = CachingRig(MatrixRig(T))
    first.columns([0, 2]), first.rows([1])
    columns, rows = first.images()
    assert sorted(columns) == [0, 2] and sorted(rows) == [1]
    second = CachingRig(MatrixRig(T))
    second.preload(columns, rows)
    again = second.columns([2, 0]), second.rows([1])
    assert second.rendering_seconds == 0.0 and second.record()["asked"] == 3
    np.testing.assert_array_equal(again[0], MatrixRig(T).columns([2, 0]))
    np.testing.assert_array_equal(again[1], MatrixRig(T).rows([1]))
    second.columns([1])  # not preloaded: rendered
    assert second.rendered_columns == 3
    with pytest.raises(InputError, match=r"preloaded column 7 must have an index in \[0, 4\) and shape \(2, 3, 1\)"):
        second.preload(columns={7: np.zeros((2, 3, 1))})
    with pytest.raises(InputError, match=r"preloaded row 0 must have .* shape \(1, 4\), got shape \(4,\)"):
        second.preload(rows={0: np.zeros(4)})


def test_a_truth_of_another_matrix_is_refused(scene_dataset):
    rig = MatrixRig(scene_dataset.T)
    pt = cut_partial(scene_dataset, 8, 0)
    other = PartialTruth(pt.columns, pt.lights[pt.lights < 128], pt.rows[:, :, :8], pt.pixels, (8, 16))
    other = PartialTruth(pt.columns[..., : other.lights.size], other.lights, other.rows, other.pixels, (8, 16))
    with pytest.raises(InputError, match=r"--truth 'x' must match the rig's image .* and lights \(16, 16\), got .*lights \(8, 16\)"):
        check_truth_for_rig(other, rig, where="--truth 'x'")
    small = PartialTruth(pt.columns[:, :40], pt.lights, pt.rows, pt.pixels, pt.light_shape)
    with pytest.raises(InputError, match=r"must match the rig's image \(H, W, C\) = \(36, 48, 3\) .*got image \(36, 40, 3\)"):
        check_truth_for_rig(small, rig, where="--truth 'x'")
    shadow = cut_partial(scene_dataset, 8, 0, description=json.dumps({"scene": "shadow", "spp": 4}))
    with pytest.raises(InputError, match="must be rendered from the rig's scene 'interreflection', got scene 'shadow'"):
        check_truth_for_rig(shadow, rig, where="--truth 'x'", rig_description={"scene": "interreflection", "spp": 128})
    # other sampler settings (spp, seed) of the same scene: an independent measurement, accepted
    check_truth_for_rig(cut_partial(scene_dataset, 8, 0, description=json.dumps({"scene": "interreflection", "spp": 4, "seed": 9})),
                        rig, where="--truth 'x'", rig_description={"scene": "interreflection", "spp": 128, "seed": 0})


def test_cli_rig_budget_against_a_partial_truth(scene_dataset, scene_dataset_path, tmp_path):
    truth = tmp_path / "truth.npz"
    save_partial_truth(truth, cut_partial(scene_dataset, 64, 0))
    runner = CliRunner()
    rig = f"dataset:{scene_dataset_path}"
    res = runner.invoke(app, ["evaluate", "--rig", rig, "--truth", str(truth), "--budget", "20",
                              "--method", "interpolation,default", "--report", str(tmp_path / "rep"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["truth"] == {"path": str(truth), "partial": True, "test_lights": 64, "test_pixels": 0}
    assert out["rendered"]["columns"] == 20 and out["rendered"]["rows"] in (0, 10)
    for r in out["results"]:
        lo, hi = r["relative_error_interval"]
        assert lo <= r["mean_relative_error"] <= hi
    files = {p.name for p in (tmp_path / "rep").iterdir()}
    assert {"report.html", "results.json", "fig8.png", "light_images.png", "light_differences.png"} <= files
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "The truth is partial" in page and "64 test lights and 0 test pixels" in page and "95 % interval" in page
    assert json.loads((tmp_path / "rep" / "results.json").read_text())["results"][0]["relative_error_interval"] == out["results"][0]["relative_error_interval"]
    # the plain table says the interval and what was rendered
    res = runner.invoke(app, ["evaluate", "--rig", rig, "--truth", str(truth), "--budget", "20", "--method", "interpolation"])
    assert res.exit_code == 0, res.output
    assert "partial truth, 64 test lights" in res.stdout and "rendered 20 columns + 0 rows = 20 images" in res.stdout
    # section 5.1's random samples on the rig
    res = runner.invoke(app, ["evaluate", "--rig", rig, "--truth", str(truth), "--samples", "20", "--method", "kernel-nystrom,interpolation", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert [r["samples"] for r in out["results"]] == [20, 20] and out["rendered"]["images"] == 40
    assert all(len(r["relative_error_interval"]) == 2 for r in out["results"])


@pytest.mark.parametrize("args, message", [
    (["--budget", "20"], "give a DATASET or --rig SPEC"),
    (["--rig", "RIG", "--samples", "20", "--symmetric"], "--symmetric is for a DATASET"),
    (["DATASET", "--truth", "TRUTH", "--budget", "20"], "--truth is for --rig"),
    (["--rig", "RIG", "--truth", "WRONG", "--budget", "20"], "--truth 'WRONG' must match the rig's image"),
])
def test_cli_rig_errors(scene_dataset, scene_dataset_path, tmp_path, args, message):
    wrong = tmp_path / "wrong.npz"
    small = Dataset(np.asarray(scene_dataset.T)[:, :, :, :8, :8])
    save_partial_truth(wrong, cut_partial(small, 8, 0))
    subs = {"RIG": f"dataset:{scene_dataset_path}", "DATASET": str(scene_dataset_path), "TRUTH": str(wrong), "WRONG": str(wrong)}
    args = [subs.get(a, a) for a in args]
    message = message.replace("WRONG", str(wrong))
    res = CliRunner().invoke(app, ["evaluate", *args])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relume: error: ") and message in lines[0], res.stderr


def test_sweep_on_a_rig_is_the_simulated_sweep(scene_dataset):
    """--sweep on a rig: the captures of evaluate_sweep (number for number against the full truth),
    interpolation as a model (nothing m x n), and against a partial truth eq 15 with its interval."""
    methods = ["kernel-nystrom", "interpolation"]
    want = evaluate_sweep(scene_dataset, [30], methods=methods)["results"]
    full = evaluate_sweep_on_rig(MatrixRig(scene_dataset.T), scene_dataset, [30], methods=methods,
                                 light_positions=scene_dataset.light_positions).result["results"]
    # interpolation on a rig is the spline as a model, clamped to [0, margin * scale] as every model
    # (evaluate_sweep scores the unclamped m x n spline): the same 30 lights, fitted here directly
    lights = uniform_random_samples(MatrixRig(scene_dataset.T), 30, seed=0).lights
    H, W, C = scene_dataset.image_shape
    cols = MatrixRig(scene_dataset.T).columns(lights).reshape(30, H * W * C).T
    spline = interpolation_model(np.ascontiguousarray(cols), lights, (H, W, C), scene_dataset.light_shape,
                                 light_coordinates_of(scene_dataset))
    want[1] = {**want[1], "mean_relative_error": model_relative_error(spline, scene_dataset.matrix())}
    for a, b in zip(full, want):
        assert (a["method"], a["samples"]) == (b["method"], b["samples"])
        assert a["mean_relative_error"] == pytest.approx(b["mean_relative_error"], rel=1e-6)
        assert a["trials"][0]["rank_fA"] == b["trials"][0]["rank_fA"]
    ev = evaluate_sweep_on_rig(RecordingRig(scene_dataset.T), cut_partial(scene_dataset, 96, 24), [30], methods=methods,
                               light_positions=scene_dataset.light_positions)
    assert ev.result["rendered"] == {**ev.result["rendered"], "columns": 30, "rows": 30, "images": 60}
    for a, b in zip(ev.result["results"], want):
        lo, hi = a["relative_error_interval"]
        assert lo <= b["mean_relative_error"] <= hi and a["images"] == (60 if a["method"] == "kernel-nystrom" else 30)
    assert set(ev.images) == {"kernel-nystrom", "interpolation", "truth"}


def test_cli_scene_rig_other_sampler_settings_are_allowed_other_shapes_not(tmp_path):
    """The virtual rig end to end at a toy size: a truth rendered at 4 spp, seed 0 scores a rig at
    2 spp, seed 3 (an independent measurement of the same matrix); another light grid is refused."""
    pytest.importorskip("mitsuba")
    truth = tmp_path / "t.npz"
    runner = CliRunner()
    res = runner.invoke(app, ["scene", "render", "shadow", "--lights", "8x8", "--size", "8x6", "--spp", "4",
                              "--test-lights", "16", "-o", str(truth)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["evaluate", "--rig", "scene:shadow,lights=8x8,size=8x6,spp=2,seed=3", "--truth", str(truth),
                              "--budget", "8", "--method", "interpolation", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["rendered"] == {**out["rendered"], "columns": 8, "rows": 0, "images": 8}
    assert all(np.isfinite(r["relative_error_interval"]).all() for r in out["results"])
    res = runner.invoke(app, ["evaluate", "--rig", "scene:shadow,lights=8x4,size=8x6,spp=2", "--truth", str(truth), "--budget", "8"])
    assert res.exit_code == 2
    assert res.stderr.strip() == (f"relume: error: --truth {str(truth)!r} must match the rig's image (H, W, C) = (6, 8, 3) "
                                  "and lights (4, 8), got image (6, 8, 3) and lights (8, 8)")
    res = runner.invoke(app, ["evaluate", "--rig", "scene:shadow,lights=8x8,size=8x6", "--budget", "8"])
    assert res.exit_code == 2 and "needs --truth PATH" in res.stderr


def test_acquire_refuses_a_truth_of_another_scene(tmp_path):
    """`relume acquire --truth` shares the check: a truth rendered from another scene is refused before any render."""
    pytest.importorskip("mitsuba")
    truth = tmp_path / "t.npz"
    runner = CliRunner()
    res = runner.invoke(app, ["scene", "render", "interreflection", "--lights", "8x8", "--size", "8x6", "--spp", "2",
                              "--test-lights", "4", "-o", str(truth)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["acquire", "--rig", "scene:shadow,lights=8x8,size=8x6,spp=2", "--truth", str(truth),
                              "--max-images", "8", "-o", str(tmp_path / "m.zarr")])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip() == (f"relume: error: truth {str(truth)!r} must be rendered from the rig's scene 'shadow', "
                                  "got scene 'interreflection'")
    assert not (tmp_path / "m.zarr").exists()


def test_symmetric_rig_budget_is_the_symmetric_dataset_budget(tmp_path):
    """A symmetric rig (lights = pixels) spends every image as a column and a row, as
    ``evaluate DATASET --budget --symmetric`` does; its sweep is refused."""
    H, W, C = 8, 9, 3
    X = np.random.default_rng(0).random((C, H * W, 3))
    T = np.einsum("cpk,cqk->pcq", X, X).reshape(H, W, C, H, W).astype(np.float32)
    path = tmp_path / "sym.npz"
    save_dataset(path, T, description=json.dumps({"symmetric": True}))
    runner = CliRunner()
    res = runner.invoke(app, ["evaluate", "--rig", f"dataset:{path}", "--budget", "20", "--method",
                              "interpolation,kernel-nystrom", "--gamma", "1", "--json"])
    assert res.exit_code == 0, res.output
    on_rig = {r["method"]: r["trials"][0] for r in json.loads(res.stdout)["results"]}
    simulated = evaluate_budgets(Dataset(T=T, path=str(path)), [20], methods=["interpolation", "kernel-nystrom"],
                                 gamma=1.0, trials=1, symmetric=True)
    for r in simulated["results"]:
        t = on_rig[r["method"]]
        assert (t["rows"], t["cols"]) == (r["trials"][0]["rows"], r["trials"][0]["cols"])
        assert t["relative_error"] == pytest.approx(r["trials"][0]["relative_error"], rel=1e-6)
    assert on_rig["kernel-nystrom"]["rows"] == on_rig["kernel-nystrom"]["cols"] == 20
    res = runner.invoke(app, ["evaluate", "--rig", f"dataset:{path}", "--samples", "10"])
    assert res.exit_code == 2 and "must not be symmetric" in res.stderr, res.output
