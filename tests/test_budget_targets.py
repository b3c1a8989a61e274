"""The user's question under `relume evaluate --budget` (issue 28, "Show it"): per method, the images
needed to reach 10 % and 5 % eq 15 error; and the report's Figure 8 with the held-out estimate beside
the true error (its interval where the records carry one)."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from relume.cli import app
from relume.evaluation.report import budget_html, estimate_interval, figure8_images, write_budget_report
from relume.evaluation.synthetic import synthetic_transport
from relume.evaluation.trials import ERROR_TARGETS, images_to_reach
from relume.io.datasets import save_dataset


def _rec(method, images, error, estimate=0.1, **extra):
    return {"method": method, "images": images, "mean_relative_error": error, "mean_estimated_error": estimate,
            "trials": [{"relative_error": error, "estimated_error": estimate, "method": method}], **extra}


RECORDS = [_rec("interpolation", 100, 0.20), _rec("default", 100, 0.12),
           _rec("interpolation", 200, 0.09), _rec("default", 200, 0.04),
           _rec("interpolation", 300, 0.11), _rec("default", 300, 0.03)]


def test_images_to_reach_takes_the_fewest_budget_and_says_where_none_did():
    need = images_to_reach(RECORDS)
    assert list(need) == ["interpolation", "default"]  # the records' order of methods
    assert need["interpolation"]["images"] == {0.10: 200, 0.05: None}  # 200 reaches 10 %; 300 is worse again
    assert need["interpolation"]["lowest_error"] == 0.09 and need["interpolation"]["lowest_at"] == 200
    assert need["default"]["images"] == {0.10: 200, 0.05: 200}
    assert images_to_reach(RECORDS, targets=(0.5,))["interpolation"]["images"] == {0.5: 100}
    assert ERROR_TARGETS == (0.10, 0.05)


def test_estimate_interval_reads_the_record_then_its_trials_defensively():
    assert estimate_interval(_rec("m", 10, 0.1, estimated_error_interval=[0.05, 0.2])) == (0.05, 0.2)
    rec = _rec("m", 10, 0.1)
    assert estimate_interval(rec) is None  # records from before the estimator had an interval
    rec["trials"] = [{"estimated_error_interval": (0.1, 0.3)}, {"estimate_interval": [0.05, 0.2]}]
    assert estimate_interval(rec) == (0.05, 0.3)  # the union of the trials'
    rec["trials"].append({})
    assert estimate_interval(rec) is None  # one trial without: no interval drawn
    assert estimate_interval(_rec("m", 10, 0.1, estimated_error_interval=[np.nan, 0.2])) is None
    assert estimate_interval(_rec("m", 10, 0.1, estimated_error_interval="wide")) is None


def test_budget_report_shows_images_needed_and_the_estimate(tmp_path):
    with_iv = [{**r, "estimated_error_interval": [0.5 * r["mean_estimated_error"], 2 * r["mean_estimated_error"]]}
               for r in RECORDS]
    result = {"dataset": "d.npz", "budget": True, "brute_force_images": 1024, "results": with_iv}
    page = budget_html(result, {"fig8": figure8_images(result)})
    assert "Images needed" in page and "not reached within the budgets" in page and "10 % error" in page
    plain = {**result, "results": RECORDS}  # without intervals the figure is drawn all the same
    png = figure8_images(plain)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png != figure8_images(result)
    out = write_budget_report(result, tmp_path / "rep")
    assert out is result and (tmp_path / "rep" / "fig8.png").stat().st_size > 0
    assert "Images needed" in (tmp_path / "rep" / "report.html").read_text()


@pytest.fixture(scope="module")
def small_path(tmp_path_factory):
    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(12, 12), rank=6, shadows=2, seed=2)
    p = tmp_path_factory.mktemp("targets") / "small.npz"
    save_dataset(p, T)
    return p


def test_cli_budget_prints_the_images_each_method_needs(small_path):
    res = CliRunner().invoke(app, ["evaluate", str(small_path), "--budget", "20,40", "--method",
                                   "interpolation,kernel-nystrom"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("images needed for eq 15 error"))
    assert "(20, 40)" in lines[head]
    need = {line.split()[0]: line for line in lines[head + 1:head + 3]}
    # rank 6 from 20 rows and 20 columns: kernel Nyström is exact at 40 images (error ~1e-4)
    assert "10 %: 40 images; 5 %: 40 images" in need["kernel-nystrom"]
    # interpolation of 40 of 144 lights stays near 10 % (0.099 measured): 5 % is out of reach
    assert "5 %: not reached within the budgets; lowest" in need["interpolation"]
