"""relume evaluate: the evaluation record's JSON contract, sweeps, methods, errors."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.cli import app
from relume.errors import InputError
from relume.evaluation.trials import adaptive_stop, evaluate_sweep, parse_methods, parse_sweep
from relume.io.datasets import Dataset, save_dataset
from relume.evaluation.synthetic import synthetic_transport

TRIAL_KEYS = {"seed", "relative_error", "gamma", "rank_fA", "seconds", "estimated_error"}
RECORD_KEYS = {"dataset", "method", "samples", "trials", "mean_relative_error"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    T = synthetic_transport(image_shape=(8, 10, 3), light_shape=(6, 6), rank=3, shadows=1, seed=0)
    path = tmp_path_factory.mktemp("ds") / "tiny.npz"
    save_dataset(path, T)
    return path, T


def _run(*args):
    return CliRunner().invoke(app, ["evaluate", *map(str, args)])


def _check_record(rec, method, samples, trials):
    assert RECORD_KEYS <= set(rec)
    assert rec["method"] == method and rec["samples"] == samples and len(rec["trials"]) == trials
    for t in rec["trials"]:
        assert TRIAL_KEYS <= set(t)
    assert rec["mean_relative_error"] == pytest.approx(np.mean([t["relative_error"] for t in rec["trials"]]))


def test_single_count_prints_the_record(tiny):
    path, _ = tiny
    res = _run(path, "--samples", 8, "--json")
    assert res.exit_code == 0, res.output
    rec = json.loads(res.stdout)
    _check_record(rec, "kernel-nystrom", 8, 1)
    assert rec["dataset"] == "tiny.npz"
    t = rec["trials"][0]
    assert t["estimated_error"] > 0 and t["gamma"] > 0


def test_sweep_prints_results_for_each_count_and_method(tiny):
    path, _ = tiny
    res = _run(path, "--sweep", "6:10:4", "--method", "kernel-nystrom,nystrom,interpolation", "--trials", 2, "--json")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out) == {"dataset", "results"}
    assert [(r["samples"], r["method"]) for r in out["results"]] == [
        (S, m) for S in (6, 10) for m in ("kernel-nystrom", "nystrom", "interpolation")]
    for r in out["results"]:
        _check_record(r, r["method"], r["samples"], 2)
        for t in r["trials"]:  # JSON has no NaN: every value is a number or null
            assert all(v is None or isinstance(v, (int, float, str)) for v in t.values())
    # the interpolation baseline uses the sampled lights only
    interp = [r for r in out["results"] if r["method"] == "interpolation"][0]
    assert interp["trials"][0]["images"] == 6


def test_methods_see_the_same_samples_for_the_same_seed(tiny):
    _, T = tiny
    ds = Dataset(T=T, path="x.npz")
    out = evaluate_sweep(ds, [9], methods=["kernel-nystrom", "nystrom"], gamma=1.0, trials=2, seed=3)
    a, b = out["results"]
    assert [t["relative_error"] for t in a["trials"]] == [t["relative_error"] for t in b["trials"]]
    assert [t["seed"] for t in a["trials"]] == [3, 4]


@pytest.mark.parametrize("args, needle", [
    (["--samples", 8, "--sweep", "4:8:2"], "exactly one of"),
    ([], "exactly one of"),
    (["--sweep", "8:4:2"], "START <= STOP"),
    (["--sweep", "a:b"], "START:STOP:STEP"),
    (["--samples", 36], "samples must be"),
    (["--samples", 8, "--method", "svd"], "method must be one of"),
    (["--samples", 8, "--symmetric"], "--symmetric needs"),
])
def test_bad_arguments_give_one_line_and_exit_2(tiny, args, needle):
    path, _ = tiny
    res = _run(path, *args)
    assert res.exit_code == 2
    assert needle in res.stderr and res.stderr.count("\n") == 1


def test_missing_dataset_is_an_input_error(tmp_path):
    res = _run(tmp_path / "nope.npz", "--samples", 4)
    assert res.exit_code == 2 and res.stderr.startswith("relume: error:")


def test_parse_sweep_is_inclusive():
    assert parse_sweep("20:100:20") == [20, 40, 60, 80, 100]
    assert parse_sweep("20:90:20") == [20, 40, 60, 80]
    assert parse_sweep("7") == [7]
    with pytest.raises(InputError):
        parse_sweep("0:5:1")


def test_parse_methods():
    assert parse_methods("nystrom, interpolation") == ["nystrom", "interpolation"]
    with pytest.raises(InputError):
        parse_methods("nystrom,nystrom")


def test_adaptive_stop_is_the_first_count_below_epsilon():
    rec = lambda S, er: {"samples": S, "trials": [{"rank_factor": er}]}  # noqa: E731
    assert adaptive_stop([rec(20, 2.0), rec(40, 2.1), rec(60, 2.4)]) == 60  # 2.1/40 = 0.0525, 2.4/60 = 0.04
    assert adaptive_stop([rec(20, 2.0)]) is None


def test_symmetric_dataset_is_evaluated_from_columns_only():
    rng = np.random.default_rng(0)
    X = rng.random((6 * 8, 3))
    M = (X @ X.T) ** 2
    T = np.repeat(M.reshape(6, 8, 1, 6, 8), 3, axis=2).astype(np.float32)
    out = evaluate_sweep(Dataset(T=T, path="sym.npz"), [10], methods=["kernel-nystrom", "interpolation"], symmetric=True)
    kn, interp = out["results"]
    t = kn["trials"][0]
    assert t["images"] == 10  # columns only
    assert t["relative_error"] < 1e-3  # f(T) = T^0.5 has rank 6 < 10: recovered up to round-off
    assert interp["trials"][0]["relative_error"] > 10 * t["relative_error"]
