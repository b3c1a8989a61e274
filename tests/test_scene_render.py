"""Ground-truth renders: datasets on disk, resume after an interruption, the cache, dask."""

import json

import numpy as np
import pytest

from relume.scenes.ground_truth import RenderJob, render_ground_truth
from relume.io.datasets import load_dataset

JOB = RenderJob("shadow", (8, 6), (4, 3), spp=8, seed=0)
#: Same seed, parallel float accumulation: see tests/test_mitsuba_rig.py (SAME_SEED_RTOL).
SAME_SEED_RTOL = 1e-3


class Stop(Exception):
    pass


def test_render_writes_a_valid_dataset(tmp_path):
    out = tmp_path / "gt.npz"
    rep = render_ground_truth(out, JOB)
    assert (rep.columns, rep.rendered, rep.cached) == (12, 12, False)
    ds = load_dataset(out)
    assert ds.T.shape == (6, 8, 3, 3, 4) and ds.T.dtype == np.float32
    assert ds.light_positions.shape == (3, 4, 3)
    desc = json.loads(ds.description)
    assert desc["scene"] == "shadow" and desc["render"]["spp"] == 8
    assert desc["light_plane"]["dot_side"] == pytest.approx(0.5)
    assert not (tmp_path / "gt.npz.partial.zarr").exists()
    # a second run with the same parameters is the cache
    assert render_ground_truth(out, JOB).cached
    # other parameters render again
    assert not render_ground_truth(out, RenderJob("shadow", (8, 6), (4, 3), spp=8, seed=1)).cached


def test_interrupted_render_resumes(tmp_path):
    out = tmp_path / "gt.zarr"
    seen = []

    def stop_after_two_batches(done, total):
        seen.append(done)
        if done >= 8:
            raise Stop

    with pytest.raises(Stop):
        render_ground_truth(out, JOB, progress=stop_after_two_batches)
    assert not out.exists() and (tmp_path / "gt.zarr.partial.zarr").exists()
    rep = render_ground_truth(out, JOB)
    assert rep.rendered == 4  # only the last row of lights was left
    resumed = np.asarray(load_dataset(out).T[...])
    whole = tmp_path / "whole.npz"
    render_ground_truth(whole, JOB)
    full = load_dataset(whole).T
    assert np.allclose(resumed, full, rtol=0, atol=SAME_SEED_RTOL * full.max())
    assert resumed[..., 2, :].max() > 0


def test_dask_local_cluster_gives_the_same_result(tmp_path):
    pytest.importorskip("distributed")
    local = tmp_path / "local.npz"
    dist = tmp_path / "dask.npz"
    render_ground_truth(local, JOB)
    rep = render_ground_truth(dist, JOB, dask="local:2")
    assert rep.rendered == 12
    a, b = load_dataset(local).T, load_dataset(dist).T
    assert np.allclose(a, b, rtol=0, atol=SAME_SEED_RTOL * a.max())


def test_cli_render(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "m.npz"
    r = subprocess.run([sys.executable, "-m", "relume.cli", "scene", "render", "marble", "--size", "4x3", "--spp", "4",
                        "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""  # data to files, logs to stderr
    ds = load_dataset(out)
    assert ds.T.shape == (3, 4, 3, 3, 4)
