"""``make demo``'s pieces at a tiny size: acquisition on the virtual rig, validation by test lights, outputs."""

import numpy as np
import pytest

from relume.errors import InputError
from relume.evaluation.demo import DemoSettings, TimedRig, run_demo, validation_set_path

pytest.importorskip("mitsuba")

TINY = DemoSettings(size=(16, 12), lights=(8, 8), spp=4, batch=5, max_samples=15, test_lights=12, gamma=0.5)


def test_demo_acquires_validates_and_reruns(tmp_path, capsys):
    s = DemoSettings(**{**TINY.__dict__, "cache_dir": str(tmp_path / "cache")})
    out = tmp_path / "demo"
    summary = run_demo(str(out), s)
    printed = capsys.readouterr().out
    # the loop rendered what it asked for: r rows and c columns, nothing from a full truth
    assert summary["images"] == summary["rows"] + summary["columns"] <= 2 * s.max_samples
    kn, ip = summary["kernel_nystrom"], summary["interpolation"]
    for e in (kn, ip):
        lo, hi = e["relative_error_interval"]
        assert lo <= e["relative_error"] <= hi
        assert 1 <= e["test_lights"] <= s.test_lights  # test lights the loop sampled are left out
    assert kn["entries"] == ip["entries"]  # the two are measured on the same entries
    eq = summary["interpolation_equal_images"]  # interpolation with as many images as the capture used
    assert eq["entries"] == kn["entries"]
    lo, hi = eq["relative_error_interval"]
    assert lo <= eq["relative_error"] <= hi
    assert f"interpolation of {summary['images']} column images" in printed
    assert summary["brute_force"]["renders"] == 64
    assert summary["brute_force"]["seconds"] == pytest.approx(64 * summary["seconds_per_column"])
    for f in summary["figures"]:
        assert (tmp_path / "demo" / f.split("/")[-1]).stat().st_size > 0
    assert (out / "model.zarr").is_dir()
    assert (out / "viewer" / "index.html").exists()  # the viewer ships with relume: always exported
    assert f"relume view {out / 'model.zarr'}" in printed
    for word in ("images used", "95 % interval", "interpolation", "brute force"):
        assert word in printed
    assert validation_set_path(s).exists()
    again = run_demo(str(out), s)  # outputs are relume's: replaced; the test set comes from the cache
    assert again["seconds"]["validation_set"] == 0.0
    assert again["kernel_nystrom"]["relative_error"] == pytest.approx(kn["relative_error"], rel=1e-5)


def test_demo_refuses_a_foreign_model_path(tmp_path):
    s = DemoSettings(**{**TINY.__dict__, "cache_dir": str(tmp_path / "cache")})
    (tmp_path / "demo" / "model.zarr").mkdir(parents=True)
    (tmp_path / "demo" / "model.zarr" / "thesis.txt").write_text("mine")
    with pytest.raises(InputError, match="model.zarr"):
        run_demo(str(tmp_path / "demo"), s)
    assert not validation_set_path(s).exists()  # refused before any rendering


def test_timed_rig_counts_columns_and_rows_apart():
    from relume.capture.rigs import MatrixRig

    rig = TimedRig(MatrixRig(np.ones((2, 3, 1, 4), np.float32)))
    rig.columns([0, 1])
    rig.rows([2])
    assert rig.count == {"columns": 2, "rows": 1}
    assert rig.per("columns") >= 0 and np.isnan(TimedRig(rig.rig).per("rows"))
