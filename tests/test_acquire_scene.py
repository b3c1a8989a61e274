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
    assert set(record) == {"rig", "iterations", "stopped", "rows", "cols", "images", "gamma", "model", "relative_error",
                           "bound", "clipped_entries", "rule", "method", "estimated_error", "estimated_error_interval",
                           "estimated_noise", "noise_floor"}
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


def _scene_rows_vs_dataset(tmp_path, *, lights: str, size: str, spp: int, batch: int, max_samples: int) -> tuple[float, float]:
    """eq 15 of acquiring ``shadow`` through its rows by reciprocity (``scene:``) and of acquiring its
    brute-force ground truth as a dataset, with the same settings, both measured against that truth.

    The columns are the same renders (frozen seed), so both loops see the same ``A`` and choose the
    same lights and γ; only the rows differ: rendered by reciprocity or cut from every column."""
    runner = CliRunner()
    gt = tmp_path / "gt.npz"
    res = runner.invoke(app, ["scene", "render", "shadow", "--lights", lights, "--size", size, "--spp", str(spp), "-o", str(gt)])
    assert res.exit_code == 0, res.output
    records = []
    for name, spec in (("scene", f"scene:shadow,lights={lights},size={size},spp={spp}"), ("dataset", f"dataset:{gt}")):
        res = runner.invoke(app, ["acquire", "--rig", spec, "--truth", str(gt), "--batch", str(batch), "--max-samples",
                                  str(max_samples), "--gamma", "paper", "-o", str(tmp_path / f"{name}.zarr"), "--json"])
        assert res.exit_code == 0, res.output
        records.append(json.loads(res.stdout))
    scene, dataset = records
    assert (scene["rows"], scene["cols"], scene["gamma"]) == (dataset["rows"], dataset["cols"], dataset["gamma"])
    return scene["relative_error"], dataset["relative_error"]


def test_scene_rows_by_reciprocity_match_the_ground_truth_as_a_dataset_small(tmp_path):
    """The issue's check in a cheap form: through rows by reciprocity, eq 15 is within 1.5x + 0.02 of
    acquiring the brute-force ground truth as a dataset. Fewer lights than the full form (6x6, 12
    samples each way: 36 + 24 renders instead of 64 + 40), the same image and spp: at a tinier image
    or fewer spp the reciprocal rows' Monte Carlo noise, independent of the columns' frozen noise
    that the ground truth shares, decides the comparison (16x12 px at 8 spp fails it,
    docs/acquisition.md), and a row entry here gets 16·432/36 = 192 light paths (108 in the full
    form). Measured with --seed 0-3: ratios 1.15-1.30."""
    scene_error, dataset_error = _scene_rows_vs_dataset(tmp_path, lights="6x6", size="24x18", spp=16, batch=4, max_samples=12)
    assert 0 < dataset_error < 1
    assert scene_error <= 1.5 * dataset_error + 0.02, (scene_error, dataset_error)


@pytest.mark.slow  # the full form of the test above: RELUME_SLOW=1 (conftest.py)
def test_scene_rows_by_reciprocity_match_the_ground_truth_as_a_dataset(tmp_path):
    """The issue's check at 8x8 lights (104 renders): within 1.5x + 0.02 (measured: 0.271 vs 0.197
    at this size, docs/acquisition.md)."""
    scene_error, dataset_error = _scene_rows_vs_dataset(tmp_path, lights="8x8", size="24x18", spp=16, batch=5, max_samples=20)
    assert scene_error <= 1.5 * dataset_error + 0.02, (scene_error, dataset_error)
