"""``relume acquire`` on the virtual Mitsuba rig (``scene:``), rows by reciprocity, ``--truth``."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from relume.cli import app

pytest.importorskip("mitsuba")

SPEC = "scene:shadow,lights=4x4,size=8x6,spp=4"


def test_acquire_on_a_scene_with_its_ground_truth(tmp_path):
    runner = CliRunner()
    gt = tmp_path / "gt.npz"
    res = runner.invoke(app, ["scene", "render", "shadow", "--lights", "4x4", "--size", "8x6", "--spp", "4", "-o", str(gt)])
    assert res.exit_code == 0, res.output
    out = tmp_path / "m.zarr"
    res = runner.invoke(app, ["acquire", "--rig", SPEC, "--truth", str(gt), "--batch", "3", "--max-samples", "6",
                              "--gamma", "paper", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    record = json.loads(res.stdout)
    assert set(record) == {"rig", "iterations", "stopped", "rows", "cols", "images", "gamma", "model", "relative_error"}
    assert record["rig"] == SPEC and record["cols"] <= 6 and record["images"] == record["rows"] + record["cols"]
    assert record["stopped"] in ("threshold", "max-samples")
    assert 0 < record["relative_error"] < 1 and out.is_dir()


def test_scene_spec_errors():
    runner = CliRunner()
    for spec, needle in (("scene:nosuchscene", "nosuchscene"), ("scene:shadow,lights=0x4", "lights"),
                         ("scene:shadow,spp=many", "spp")):
        res = runner.invoke(app, ["acquire", "--rig", spec, "-o", "unused.zarr"])
        assert res.exit_code == 2, res.output
        assert needle in res.stderr and len(res.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(not __import__("os").environ.get("RELUME_SLOW"), reason="renders 104 images (~30 s of CPU); set RELUME_SLOW=1")
def test_scene_rows_by_reciprocity_match_the_ground_truth_as_a_dataset(tmp_path):
    """The issue's check: acquiring a scene through its rows by reciprocity, measured against its
    brute-force ground truth, is within 1.5x + 0.02 of acquiring that ground truth as a dataset with
    the same settings (measured: 0.271 vs 0.197 at this size, docs/acquisition.md)."""
    runner = CliRunner()
    gt = tmp_path / "gt.npz"
    res = runner.invoke(app, ["scene", "render", "shadow", "--lights", "8x8", "--size", "24x18", "--spp", "16", "-o", str(gt)])
    assert res.exit_code == 0, res.output
    errors = []
    for spec in ("scene:shadow,lights=8x8,size=24x18,spp=16", f"dataset:{gt}"):
        res = runner.invoke(app, ["acquire", "--rig", spec, "--truth", str(gt), "--batch", "5", "--max-samples", "20",
                                  "--gamma", "paper", "-o", str(tmp_path / "m.zarr"), "--json"])
        assert res.exit_code == 0, res.output
        errors.append(json.loads(res.stdout)["relative_error"])
    scene_error, dataset_error = errors
    assert scene_error <= 1.5 * dataset_error + 0.02, errors
