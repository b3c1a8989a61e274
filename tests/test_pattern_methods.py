"""Capture under light patterns (issue 29): the products of a dataset rig, and the methods that use
them (Hadamard multiplexing, optical Arnoldi, compressive sensing) on tiny matrices whose answer is known."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import relume.capture.rigs.matrix as matrix_module
from relume.capture.compressive import capture_compressive, wavelet_atoms
from relume.capture.pattern_capture import capture_patterns
from relume.capture.rigs import MatrixRig
from relume.cli import app
from relume.core.arnoldi import arnoldi_model
from relume.core.hadamard import capture_hadamard, full_pattern_count, hadamard_patterns
from relume.core.metrics import model_relative_error
from relume.core.pattern_models import SignedProducts
from relume.errors import InputError
from relume.evaluation.rig_budget import CachingRig, evaluate_budgets
from relume.io.datasets import Dataset, save_dataset

#: float32 products of entries ~1 summed over 64-200 terms: eq 15 of an exact method stays below 1e-5.
EXACT = 1e-5


def _flat(T):
    H, W, C = T.shape[:3]
    return T.reshape(H * W * C, -1).astype(np.float64)


def _low_rank_plus_sparse(seed=0, rank=4):
    """8x8 px x 8x8 lights, RGB: a non-negative rank-4 transport plus a few bright entries."""
    rng = np.random.default_rng(seed)
    T = rng.random((8 * 8 * 3, rank)) @ rng.random((rank, 64))
    T[rng.random(T.shape) < 0.02] += 5.0
    return T.reshape(8, 8, 3, 8, 8).astype(np.float32)


class CountingRig:
    """A matrix rig that counts the images it is asked for (one per pattern)."""

    def __init__(self, T):
        self.rig, self.images = MatrixRig(T), 0
        self.image_shape, self.light_shape = self.rig.image_shape, self.rig.light_shape

    def patterns(self, X):
        self.images += len(X)
        return self.rig.patterns(X)

    def pixel_patterns(self, Y):
        self.images += len(Y)
        return self.rig.pixel_patterns(Y)


# ---- the products ---------------------------------------------------------------------------------
def test_matrix_rig_products_are_the_matrix_products(tmp_path, monkeypatch):
    import zarr

    T = _low_rank_plus_sparse()
    rng = np.random.default_rng(1)
    X, Y = rng.random((5, 8, 8)), rng.random((4, 8, 8))
    flat = _flat(T)
    want_x = (flat @ X.reshape(5, -1).T).T.reshape(5, 8, 8, 3)
    want_y = np.einsum("kyx,yxcn->kcn", Y, T.reshape(8, 8, 3, 64).astype(np.float64)).reshape(4, 3, 8, 8)
    z = zarr.open_array(str(tmp_path / "T.zarr"), mode="w", shape=T.shape, chunks=(3, 8, 3, 8, 8), dtype="float32")
    z[:] = T
    monkeypatch.setattr(matrix_module, "PRODUCT_SLAB_BYTES", 8 * 8 * 3 * 64 * 8 * 3)  # 3 image rows a slab: 3 slabs
    for rig in (MatrixRig(T), MatrixRig(z)):
        assert np.allclose(rig.patterns(X), want_x, rtol=1e-6)
        assert np.allclose(rig.pixel_patterns(Y), want_y, rtol=1e-6)
    # a pattern is the sum of the columns it weights
    assert np.allclose(MatrixRig(T).patterns(np.eye(64)[[3, 9]].reshape(2, 8, 8)), MatrixRig(T).columns([3, 9]))
    with pytest.raises(InputError, match="non-negative"):
        MatrixRig(T).patterns(-X)
    with pytest.raises(InputError, match="shape"):
        MatrixRig(T).pixel_patterns(X.reshape(5, 64))


def test_caching_rig_renders_each_pattern_once_and_refuses_a_rig_without_patterns():
    T = _low_rank_plus_sparse()
    counting = CountingRig(T)
    cached = CachingRig(counting)
    X = np.random.default_rng(2).random((3, 8, 8))
    first = cached.patterns(X)
    again = cached.patterns(np.concatenate([X[1:], X[:1]]))
    assert counting.images == 3 and np.array_equal(again[-1], first[0])
    assert cached.record()["patterns"] == 3
    with pytest.raises(InputError, match="light patterns"):
        CachingRig(object()).patterns(X)


def test_signed_products_cost_what_they_cost_optically():
    A = np.random.default_rng(3).random((6, 5))
    for signed, cost in (("offset", [1, 1, 1]), ("split", [2, 2, 2])):
        calls = []
        sp = SignedProducts(lambda X: (calls.append(len(X)), X @ A.T)[1], 5, signed)
        for x in np.random.default_rng(4).standard_normal((3, 5)):
            assert np.allclose(sp(x), A @ x)
        # the offset is the all-on image, taken once and shared
        assert sp.images == sum(calls) == sum(cost) + (1 if signed == "offset" else 0)
    sp = SignedProducts(lambda X: X @ A.T, 5)
    assert sp.cost(np.ones(5)) == 1 and sp.cost(-np.arange(5.0)) == 2
    sp(np.ones(5))  # a constant pattern is the offset
    assert sp.cost(-np.arange(5.0)) == 1


# ---- Hadamard -------------------------------------------------------------------------------------
@pytest.mark.parametrize("light_shape", [(8, 8), (6, 5)])
def test_hadamard_is_exact_from_a_full_set_of_binary_patterns(light_shape):
    rng = np.random.default_rng(5)
    T = rng.random((4, 5, 3) + light_shape).astype(np.float32)
    hp = hadamard_patterns(light_shape, full_pattern_count(light_shape))
    assert set(np.unique(hp.patterns)) <= {0.0, 1.0} and np.all(hp.patterns[0] == 1)
    model = capture_hadamard(MatrixRig(T).patterns, (4, 5, 3), light_shape, full_pattern_count(light_shape))
    assert model.from_patterns and model.images == full_pattern_count(light_shape)
    assert model_relative_error(model, _flat(T)) < EXACT


def test_hadamard_with_fewer_images_is_the_low_pass_projection():
    """A transport whose rows lie in the first k Walsh functions is recovered from k images; one outside is not."""
    rng = np.random.default_rng(6)
    walsh = hadamard_patterns((8, 8), 16).walsh
    T = (20.0 + rng.random((4 * 4 * 3, 16)) @ walsh).reshape(4, 4, 3, 8, 8).astype(np.float32)  # > 20 - 16
    assert model_relative_error(capture_hadamard(MatrixRig(T).patterns, (4, 4, 3), (8, 8), 16), _flat(T)) < EXACT
    assert model_relative_error(capture_hadamard(MatrixRig(T).patterns, (4, 4, 3), (8, 8), 12), _flat(T)) > 1e-3


# ---- Arnoldi --------------------------------------------------------------------------------------
def test_arnoldi_is_exact_at_rank_k_and_counts_its_images():
    rng = np.random.default_rng(7)
    k = 4
    T = (rng.random((8 * 8 * 3, k)) @ rng.random((k, 64))).reshape(8, 8, 3, 8, 8).astype(np.float32)
    # k + 1 light patterns (the first is the all-on pattern, not in T's row space), k + 1 pixel
    # patterns, the pixel side's offset image: 2k + 3
    for images, exact in ((2 * k + 3, True), (2 * k - 1, False)):
        rig = CountingRig(T)
        model = capture_patterns(rig, "arnoldi", images)
        assert model.images == rig.images <= images
        err = model_relative_error(model, _flat(T))
        assert (err < EXACT) if exact else (err > 1e-3), (images, err)
    split = CountingRig(T)
    model = capture_patterns(split, "arnoldi", 2 * k + 3, signed="split")
    assert model.images == split.images <= 2 * k + 3
    assert model.info["light_patterns"] < k + 1  # two images a signed pattern: fewer patterns


class EightBitRig(CountingRig):
    """A matrix rig whose projectors show 8-bit images, ``round(255 x) / 255``, as a capture session's do."""

    pattern_levels = None  # set per test: what the iteration is told

    def patterns(self, X):
        return super().patterns(np.round(255 * np.asarray(X, np.float64)) / 255)

    def pixel_patterns(self, Y):
        return super().pixel_patterns(np.round(255 * np.asarray(Y, np.float64)) / 255)


@pytest.mark.parametrize("signed", ["offset", "split"])
def test_arnoldi_builds_its_model_from_the_8_bit_patterns_shown(signed):
    """A projector shows each Krylov vector rounded to 8 bits: told the levels, the iteration takes
    the vector shown as the basis's next one, its product exact; not told, it reads each image as
    the product of a vector that was not shown. Either way the rounded vectors leave the Krylov
    spaces by about 1/255 of a level, which bounds how exact rank k can be (about 5e-4 here)."""
    rng = np.random.default_rng(7)
    k = 4
    T = (rng.random((8 * 8 * 3, k)) @ rng.random((k, 64))).reshape(8, 8, 3, 8, 8).astype(np.float32)
    told, untold = EightBitRig(T), EightBitRig(T)
    told.pattern_levels = 255
    images = 2 * k + 3 if signed == "offset" else 4 * k + 4
    err = model_relative_error(capture_patterns(told, "arnoldi", images, signed=signed), _flat(T))
    err_untold = model_relative_error(capture_patterns(untold, "arnoldi", images, signed=signed), _flat(T))
    assert err < 0.8 * err_untold and err < 1e-3, (err, err_untold)  # measured: 0.75x (offset), 0.65x (split)
    products = SignedProducts(lambda X: X @ np.eye(5), 5, levels=4)
    y = products(np.array([0.3, -0.2, 1.0, 0.05, -1.0]))
    np.testing.assert_allclose(y, products.applied)  # the product is the applied vector's, exactly
    assert not np.allclose(products.applied, [0.3, -0.2, 1.0, 0.05, -1.0])


def test_lanczos_on_a_symmetric_transport_uses_light_patterns_only():
    rng = np.random.default_rng(8)
    k, C = 5, 3
    L = rng.random((64, k))
    T = np.stack([L @ np.diag(rng.random(k) + 0.5) @ L.T for _ in range(C)], axis=1).reshape(8, 8, C, 8, 8).astype(np.float32)
    rig = CountingRig(T)
    model = capture_patterns(rig, "arnoldi", k + 1, symmetric=True)
    assert model.images == rig.images == k + 1 and model.info["pixel_patterns"] == 0
    assert model_relative_error(model, _flat(T)) < EXACT
    with pytest.raises(InputError, match="dual setup"):
        arnoldi_model(lambda X: X, (8, 8, 3), (8, 8), 10)


# ---- compressive ----------------------------------------------------------------------------------
def test_compressive_recovers_a_wavelet_sparse_transport():
    """Every row is 4-sparse in the Haar basis (its mean and 3 details): recovered from 32 of 64 patterns."""
    rng = np.random.default_rng(9)
    atoms = wavelet_atoms((8, 8)).toarray()  # held sparse
    assert np.allclose(atoms @ atoms.T, np.eye(64))  # orthonormal on a power-of-two grid
    A = np.zeros((8 * 8 * 3, 64))
    A[:, 0] = 8.0  # the mean: every entry 1
    for row in A:
        row[rng.choice(np.arange(1, 64), 3, replace=False)] = rng.uniform(-0.3, 0.3, 3)  # keeps entries > 0
    T = (A @ atoms).reshape(8, 8, 3, 8, 8).astype(np.float32)
    model = capture_compressive(MatrixRig(T).patterns, (8, 8, 3), (8, 8), 32, seed=0)
    assert model.images == 32 and model.info["sparsity"] >= 4
    assert model_relative_error(model, _flat(T)) < EXACT
    assert model_relative_error(capture_compressive(MatrixRig(T).patterns, (8, 8, 3), (8, 8), 32, sparsity=2), _flat(T)) > 1e-3


def test_compressive_pursues_on_the_dictionary_as_on_its_gram_matrix(monkeypatch):
    """Above GRAM_MAX_ATOMS (many lights) the pursuit runs on the dictionary itself: the same model."""
    from relume.capture import compressive

    rng = np.random.default_rng(5)
    T = rng.uniform(0.0, 1.0, (6, 5, 3, 8, 8)).astype(np.float32) * (rng.random((6, 5, 3, 8, 8)) < 0.2)
    gram = capture_compressive(MatrixRig(T).patterns, (6, 5, 3), (8, 8), 24, seed=1)
    monkeypatch.setattr(compressive, "GRAM_MAX_ATOMS", 0)
    plain = capture_compressive(MatrixRig(T).patterns, (6, 5, 3), (8, 8), 24, seed=1)
    assert plain.info["sparsity"] == gram.info["sparsity"]
    assert np.allclose(plain.columns_at(np.arange(64)), gram.columns_at(np.arange(64)), atol=1e-5)


def test_wavelet_atoms_synthesise_as_pywavelets_on_grids_of_any_side():
    """Coefficients times the (sparse) atoms is pywavelets' reconstruction cut to the grid, powers of two or not."""
    import pywt

    rng = np.random.default_rng(4)
    for shape in [(6, 10), (1, 12), (16, 8)]:
        axes = (0, 1) if shape[0] > 1 else (1,)
        arr, slices = pywt.coeffs_to_array(pywt.wavedecn(np.zeros(shape), "haar", mode="periodization", axes=axes), axes=axes)
        c = rng.standard_normal(arr.shape)
        rec = pywt.waverecn(pywt.array_to_coeffs(c, slices, output_format="wavedecn"), "haar", mode="periodization", axes=axes)
        atoms = wavelet_atoms(shape)
        assert atoms.shape == (c.size, int(np.prod(shape))) and atoms.nnz < atoms.shape[0] * atoms.shape[1] / 2
        assert np.allclose(c.ravel() @ atoms, rec[: shape[0], : shape[1]].ravel())


# ---- equal images and the command line ------------------------------------------------------------
def test_budget_trials_count_the_images_each_pattern_method_took(tmp_path):
    T = _low_rank_plus_sparse()
    out = evaluate_budgets(Dataset(T=T, path="t.npz"), [20], methods=["hadamard", "arnoldi", "compressive"], trials=1)
    for rec in out["results"]:
        (trial,) = rec["trials"]
        assert trial["images"] <= 20 and trial["rows"] == trial["cols"] == 0 and np.isfinite(trial["relative_error"])
    assert {r["method"]: r["trials"][0]["images"] for r in out["results"]}["hadamard"] == 20
    save_dataset(tmp_path / "t.npz", T)
    res = CliRunner().invoke(app, ["evaluate", str(tmp_path / "t.npz"), "--budget", "20,40",
                                   "--method", "arnoldi,compressive,hadamard,interpolation", "--json"])
    assert res.exit_code == 0, res.output
    got = json.loads(res.stdout)["results"]
    assert sorted({r["method"] for r in got}) == ["arnoldi", "compressive", "hadamard", "interpolation"]
    arnoldi = {r["images"]: r["mean_relative_error"] for r in got if r["method"] == "arnoldi"}
    assert arnoldi[40] < arnoldi[20]  # more images, a larger Krylov space


def test_a_noisy_rig_adds_the_same_noise_to_patterns_as_to_columns():
    from relume.evaluation.synthetic import NoisyRig

    T = _low_rank_plus_sparse()
    X = np.random.default_rng(1).random((5, 8, 8))
    Y = np.random.default_rng(2).random((5, 8, 8))
    exact = MatrixRig(T)
    np.testing.assert_allclose(NoisyRig(T, 0.0).patterns(X), exact.patterns(X), rtol=1e-6)
    np.testing.assert_allclose(NoisyRig(T, 0.0).pixel_patterns(Y), exact.pixel_patterns(Y), rtol=1e-6)
    # sigma 0.01 against products of ~30 (64 entries ~1, weighted ~0.5): nothing clipped at 0, so the
    # differences are the noise itself; its sample sd over 960 values is within 10 % of sigma (sd of the
    # estimate: sigma / sqrt(2 * 960) = 2.3 %)
    rig = NoisyRig(T, 0.01, seed=3)
    d = rig.patterns(X).astype(np.float64) - exact.patterns(X)
    assert 0.009 < d.std() < 0.011 and abs(d.mean()) < 0.002
    assert not np.array_equal(rig.patterns(X), rig.patterns(X))  # a new draw on every image


def test_the_budget_report_draws_the_pattern_methods_beside_the_others(tmp_path):
    from relume.evaluation.report import figure8_images, figure8_style

    T = _low_rank_plus_sparse()
    save_dataset(tmp_path / "t.npz", T)
    res = CliRunner().invoke(app, ["evaluate", str(tmp_path / "t.npz"), "--budget", "16,32",
                                   "--method", "interpolation,kernel-nystrom,hadamard,arnoldi,compressive",
                                   "--report", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    result = json.loads((tmp_path / "rep" / "results.json").read_text())
    drawn = {r["method"] for r in result["results"]}
    assert drawn == {"interpolation", "kernel-nystrom", "hadamard", "arnoldi", "compressive"}
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "arnoldi, compressive, hadamard capture under light patterns" in page
    assert all(f"<td>{m}</td><td>32</td>" in page for m in drawn)
    assert figure8_style("hadamard") == ("^--", "hadamard (light patterns): true error")
    assert figure8_style("interpolation") == ("o-", "interpolation: true error")
    without = {**result, "results": [r for r in result["results"] if r["method"] not in ("hadamard", "arnoldi", "compressive")]}
    assert figure8_images(result) == (tmp_path / "rep" / "fig8.png").read_bytes()  # the same records draw the same figure,
    assert figure8_images(without) != figure8_images(result)  # and without the pattern curves another one


def test_signed_products_show_every_pattern_at_the_full_range():
    """A pattern whose largest value is below 1 is shown scaled to 1 and its image scaled back: the
    product is the same, and the rig is never asked for less light than it can give."""
    from relume.core.pattern_models import SignedProducts

    rng = np.random.default_rng(0)
    T = rng.random((5, 16))
    asked = []

    def measure(X):
        asked.append(X.max(axis=1))
        return X @ T.T

    sp = SignedProducts(measure, 16)
    x = rng.standard_normal(16) * 0.05  # a Krylov-like vector: signed, small entries
    assert np.allclose(sp(x), T @ x)
    assert np.allclose(np.concatenate(asked), 1.0) and sp.images == 2  # x - min(x) and the all-on offset
