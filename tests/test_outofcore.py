"""Out-of-core relighting (relume.lighting.outofcore): streamed windows give the in-memory bits, in bounded memory."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from relume import lighting as render
from relume.lighting import outofcore
from relume.core.linalg import Truncation
from relume.io.models import save_model
from relume.core.method import fit
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.evaluation.synthetic_models import lowrank_samples


@pytest.fixture(scope="module")
def stored(make_stored_model):
    return make_stored_model(4)


@pytest.mark.parametrize("window_rows, block_rows", [(96, 24), (100, 33), (10 ** 6, 48)])
def test_streamed_relight_is_bit_identical_to_in_memory(stored, window_rows, block_rows):
    model, path = stored
    L = np.random.default_rng(0).random((3, 3, model.n)).astype(np.float32)
    ref = render.relight_images(model, L, block_rows=block_rows)
    got = outofcore.relight_stored(path, L, window_rows=window_rows, block_rows=block_rows)
    np.testing.assert_array_equal(got, ref)


def test_streamed_point_light_and_defaults(stored):
    model, path = stored
    light = render.PointLight(0.61, 0.44, (0.2, 1.0, 0.5))
    np.testing.assert_array_equal(outofcore.relight_stored(path, light, window_rows=150), render.relight_images(model, light))


def test_window_model_rows_are_the_models_rows(stored):
    model, path = stored
    source = outofcore.open_stored_model(path)
    C = model.n_channels
    a, b = 30 * C, 77 * C  # holds some sampled pixels, starts mid-image
    assert np.any((model.pixels >= 30) & (model.pixels < 77))
    window = outofcore.window_model(source, a, b)
    np.testing.assert_array_equal(window.block(0, b - a), model.block(a, b))
    # The rank-k form of Q is made once, when the store is opened, and shared by every window.
    from relume.core.nystrom import rank_k_factors

    assert source.factors is not None and window.factors is source.factors
    np.testing.assert_array_equal(source.factors[1], rank_k_factors(model.coefficients, model.rank)[1])


def test_reconstruct_to_zarr_streams_whole_image_rows(stored, tmp_path):
    from relume.io.datasets import load_dataset

    model, path = stored
    outofcore.reconstruct_to_zarr(path, tmp_path / "T.zarr", block_rows=30)
    ds = load_dataset(tmp_path / "T.zarr")
    assert ds.T.shape == (12, 16, 3, 8, 10)
    np.testing.assert_array_equal(ds.matrix(), model.matrix())


def test_lowrank_samples_match_a_dense_synthetic_matrix():
    """The factor-only generator's C and R are columns and rows of one matrix (A agrees)."""
    s = lowrank_samples(image_shape=(6, 8, 3), light_shape=(5, 6), pixels=7, lights=9, rank=4, seed=1, row_chunk=50)
    np.testing.assert_allclose(s.rows[:, s.lights], s.columns[s.row_index], rtol=1e-5, atol=1e-7)
    s.validate()


LIMIT_MIB = 768

CHILD = textwrap.dedent("""
    import resource, sys
    import numpy as np
    limit = {limit} << 20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    from relume.lighting import outofcore
    src = outofcore.open_stored_model(sys.argv[1])
    try:
        np.ones((src.m, src.n), np.float32)
        print("DENSE-FITS")
    except MemoryError:
        print("DENSE-REFUSED")
    L = np.load(sys.argv[2])
    np.save(sys.argv[3], outofcore.relight_stored(src, L, window_rows=4096, workers=2))
""")


def test_streamed_relight_under_a_memory_limit_far_below_the_dense_matrix(tmp_path):
    """768 MiB of address space; the dense matrix would need 2.8 GiB; the result is the in-memory one."""
    samples = lowrank_samples(image_shape=(96, 128, 3), light_shape=(128, 160), pixels=24, lights=24, rank=6, gamma0=0.5, seed=0)
    model = fit(samples, gamma=0.5, truncation=Truncation("relative", 1e-6))
    dense_bytes = model.m * model.n * 4
    assert dense_bytes > 3.5 * (LIMIT_MIB << 20)
    save_model(tmp_path / "big.zarr", model)
    L = np.random.default_rng(0).random((2, 3, model.n)).astype(np.float32)
    np.save(tmp_path / "L.npy", L)
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(limit=LIMIT_MIB))
    # Address space, not memory, is limited: keep what threads reserve independent of the core count
    # (glibc reserves 64 MiB per malloc arena, OpenBLAS a buffer per thread).
    env = dict(os.environ, MALLOC_ARENA_MAX="2", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(script), str(tmp_path / "big.zarr"), str(tmp_path / "L.npy"), str(tmp_path / "out.npy")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "DENSE-REFUSED" in proc.stdout  # the limit is real: m x n cannot even be allocated
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), render.relight_images(model, L))


def test_streamed_light_tiles_are_bit_identical(stored):
    model, path = stored
    L = np.random.default_rng(5).random((1, 3, model.n)).astype(np.float32)
    np.testing.assert_array_equal(outofcore.relight_stored(path, L, block_rows=30000), render.relight_images(model, L, block_rows=30000))


def symmetric_transport(H=6, W=8, C=3, rank=3, seed=0):
    """Each channel a symmetric (H·W, H·W) matrix (U Uᵀ)^2 with U ≥ 0: light (ly, lx) is surface point (y, x)."""
    rng = np.random.default_rng(seed)
    T = np.empty((H * W, C, H * W), np.float32)
    for ch in range(C):
        U = rng.random((H * W, rank))
        X = U @ U.T
        T[:, ch, :] = (X / X.max()) ** 2
    return T.reshape(H, W, C, H, W)


def test_symmetric_model_streams_bit_identically(tmp_path):
    T = symmetric_transport()
    model = fit(uniform_random_samples(MatrixRig(T), 12, seed=0, symmetric=True), gamma=0.5, truncation=Truncation("relative", 1e-6))
    assert model.symmetric and model.coefficients.shape[0] == 3
    save_model(tmp_path / "s.zarr", model)
    L = np.random.default_rng(1).random((2, 3, model.n)).astype(np.float32)
    ref = render.relight_images(model, L, block_rows=12)
    np.testing.assert_allclose(ref, render.transport_product(model.matrix(), L, model.image_shape), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(outofcore.relight_stored(tmp_path / "s.zarr", L, block_rows=12, window_rows=36), ref)
