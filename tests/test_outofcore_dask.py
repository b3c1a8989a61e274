"""Relighting and reconstruction on a Dask LocalCluster equal the local path (streamed or in memory) bit for
bit, for the same ``block_rows``: the workers run other BLAS thread counts and windows of rows, which
must not change a single bit."""

import numpy as np
import pytest

from relume import lighting as render
from relume.errors import InputError

distributed = pytest.importorskip("distributed")
from relume.lighting import distributed as rdist  # noqa: E402


@pytest.fixture(scope="module")
def stored(make_stored_model):
    return make_stored_model(5)


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True, silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_dask_relight_from_the_store_equals_local(stored, client):
    model, path = stored
    L = np.random.default_rng(0).random((2, 3, model.n)).astype(np.float32)
    ref = render.relight_images(model, L, block_rows=30)
    got = rdist.relight_dask(path, L, client, block_rows=30, window_rows=120)
    np.testing.assert_array_equal(got, ref)


def test_dask_relight_of_an_in_memory_model_and_a_point_light(stored, client):
    model, _ = stored
    light = render.PointLight(0.25, 0.8)
    np.testing.assert_array_equal(rdist.relight_dask(model, light, client, window_rows=99), render.relight_images(model, light))


def test_dask_reconstruction_writes_the_same_dataset(stored, client, tmp_path):
    from relume.lighting.outofcore import reconstruct_to_zarr
    from relume.io.datasets import load_dataset

    model, path = stored
    rdist.reconstruct_dask(path, tmp_path / "a.zarr", client, block_rows=30)
    reconstruct_to_zarr(path, tmp_path / "b.zarr", block_rows=30)      # streamed from the store
    reconstruct_to_zarr(model, tmp_path / "c.zarr", block_rows=30)     # the model in memory
    a, b, c = (load_dataset(tmp_path / f"{x}.zarr") for x in "abc")
    np.testing.assert_array_equal(a.matrix(), b.matrix())
    np.testing.assert_array_equal(a.matrix(), c.matrix())


@pytest.mark.parametrize("spec, kind", [("local", ("local", 2)), ("local:3", ("local", 3)), ("tcp://h:8786", ("remote", "tcp://h:8786"))])
def test_parse_dask_spec(spec, kind):
    assert rdist.parse_dask_spec(spec) == kind


@pytest.mark.parametrize("spec", ["local:0", "local:x", "h:8786", "tcp://nohost"])
def test_bad_dask_spec(spec):
    with pytest.raises(InputError, match="--dask"):
        rdist.parse_dask_spec(spec)


def test_unreachable_scheduler_is_one_clear_error():
    with pytest.raises(InputError, match="could not be reached"):
        with rdist.dask_client("tcp://127.0.0.1:9"):
            pass


def test_cli_render_on_a_local_cluster_equals_local(stored, tmp_path):
    from typer.testing import CliRunner

    from relume.io import images
    from relume.cli import app

    model, path = stored
    out = tmp_path / "a.exr"
    r = CliRunner().invoke(app, ["render", str(path), "--light", "0.4,0.4", "--light", "0.9,0.1,0,1,0", "--dask", "local:2", "-o", str(out)])
    assert r.exit_code == 0, r.output
    expect = render.relight_images(model, [render.PointLight(0.4, 0.4), render.PointLight(0.9, 0.1, (0.0, 1.0, 0.0))])
    np.testing.assert_array_equal(images.read_exr(out), expect)


def test_dask_read_of_a_damaged_chunk_is_one_input_error(stored, client, tmp_path):
    """A columns chunk garbled after the store was opened: the worker's read raises InputError
    naming the store and the chunk (not the codec's RuntimeError)."""
    import shutil

    from relume.lighting.outofcore import open_stored_model

    p = tmp_path / "m.zarr"
    shutil.copytree(stored[1], p)
    source = open_stored_model(p)
    (p / "columns" / "c" / "0" / "0").write_bytes(b"\x28\xb5\x2f\xfd garbage")
    with pytest.raises(InputError, match="columns could not be decoded at chunk 'c/0/0'"):
        rdist.relight_dask(source, np.ones((1, source.n), np.float32), client, window_rows=120)
