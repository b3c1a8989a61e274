"""The engine (issue 2): exact recovery, the kernel, blockwise products, bad inputs."""

from dataclasses import replace

import numpy as np
import pytest

from relume import InputError, Samples, Truncation, fit, kernel_nystrom
from relume.core.nystrom import nystrom_matrix, symmetric_nystrom_matrix
from relume.core.metrics import model_relative_error, rank_at_energy, relative_error
from relume.capture.rigs import MatrixRig
from relume.capture.sampling import take_samples, uniform_random_samples
from relume.core.samples import sampled_rows
from relume.evaluation.synthetic import synthetic_transport


def low_rank_transport(H=12, W=16, C=3, Ly=8, Lx=8, rank=5, seed=0):
    """A non-negative rank-``rank`` transport array: radiance is never negative."""
    rng = np.random.default_rng(seed)
    U = rng.uniform(0, 1, (H * W * C, rank))
    V = rng.uniform(0, 1, (rank, Ly * Lx))
    return (U @ V).astype(np.float32).reshape(H, W, C, Ly, Lx)


def power_law_transport(gamma0=0.25, rank=8, seed=0, H=24, W=32, C=3, Ly=16, Lx=16):
    """``T = X^{1/γ0}`` with X a non-negative (uniform factors) rank-``rank`` matrix, max 1."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (H * W * C, rank)) @ rng.uniform(0, 1, (rank, Ly * Lx))
    X /= X.max()
    return (X ** (1.0 / gamma0)).astype(np.float32).reshape(H, W, C, Ly, Lx)


@pytest.mark.parametrize("rank,samples", [(3, 3), (5, 5), (5, 8), (8, 20)])
def test_exact_recovery_of_low_rank_matrices_at_gamma_1(rank, samples):
    # With r, c >= d the generalized Nyström method is exact (eq 5); float32 storage bounds it at 1e-5.
    T = low_rank_transport(rank=rank, seed=rank)
    s = uniform_random_samples(MatrixRig(T), samples, seed=1)
    model = fit(s, gamma=1.0, truncation=Truncation("relative", 1e-6))
    assert model_relative_error(model, T.reshape(-1, 64)) < 1e-5


@pytest.mark.parametrize("rank,samples", [(3, 5), (5, 8), (8, 20)])
def test_default_truncation_keeps_exact_recovery(rank, samples):
    # The held-out rule needs each fold's remaining samples to span the rank (r, c > d).
    T = low_rank_transport(rank=rank, seed=rank)
    s = uniform_random_samples(MatrixRig(T), samples, seed=1)
    assert model_relative_error(fit(s, gamma=1.0), T.reshape(-1, 64)) < 1e-5


def test_sampled_entries_come_back_exactly_as_measured():
    T = synthetic_transport(image_shape=(8, 10, 3), light_shape=(6, 6), rank=6, seed=2, shadows=2)
    s = uniform_random_samples(MatrixRig(T), 5, seed=0)
    K = fit(s, gamma=0.3, truncation=Truncation("relative", 1e-2)).matrix()
    flat = T.reshape(-1, 36)
    assert np.array_equal(K[:, s.lights], flat[:, s.lights])
    assert np.array_equal(K[s.row_index], flat[s.row_index])


@pytest.mark.parametrize("seed", [0, 1])
def test_kernel_with_the_true_gamma_recovers_exactly(seed):
    # f(T) = T^γ0 = X has rank 8: the kernel Nyström method with γ = γ0 is exact (eq 8).
    T = power_law_transport(seed=seed)
    s = uniform_random_samples(MatrixRig(T), 20, seed=0)
    model = fit(s, gamma=0.25)
    assert model_relative_error(model, T.reshape(-1, 256)) < 1e-5


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_gamma_beats_plain_nystrom_on_power_law_data(seed):
    # The figures for a plain transcription: error 4-7e-3, 11-18x below Nyström, γ̂ 0.28-0.31.
    T = power_law_transport(seed=seed)
    truth = T.reshape(-1, 256)
    s = uniform_random_samples(MatrixRig(T), 20, seed=0)
    kn = kernel_nystrom(s, gamma="paper")
    n = kernel_nystrom(s, gamma=1.0)
    e_kn, e_n = model_relative_error(kn, truth), model_relative_error(n, truth)
    assert 0.25 < kn.gamma < 0.35
    assert e_kn < 1e-2
    assert e_kn * 5 <= e_n


def test_golden_section_matches_a_dense_grid_of_the_paper_objective():
    from relume.core.kernel import estimate_gamma_paper, paper_objective, slope_histogram

    T = power_law_transport(seed=0)
    s = uniform_random_samples(MatrixRig(T), 20, seed=0)
    A = s.intersection
    est = estimate_gamma_paper(A, scale=float(max(s.columns.max(), s.rows.max())))
    An = A / max(s.columns.max(), s.rows.max())
    hist = slope_histogram(An)
    grid = np.exp(np.linspace(np.log(1e-3), np.log(1e3), 4001))
    values = [paper_objective(An, g, hist)[0] for g in grid]
    best = grid[int(np.argmin(values))]
    assert abs(est.gamma / best - 1) < 0.01
    assert est.evaluations > 10 and est.method == "paper"
    assert np.isclose(est.objective, est.rank_factor * est.slope, rtol=1e-9)


def test_paper_objective_is_biased_towards_one():
    # Documented behaviour of eq 14 as written (issue 2): γ̂ sits between γ0 and 1.
    for gamma0, lo, hi in ((0.5, 0.4, 0.55), (2.0, 1.4, 1.95)):
        T = power_law_transport(gamma0=gamma0, seed=0)
        s = uniform_random_samples(MatrixRig(T), 20, seed=0)
        assert lo < kernel_nystrom(s, gamma="paper").gamma < hi


def test_auto_gamma_on_power_law_data_is_close_to_the_truth():
    T = power_law_transport(seed=0)
    s = uniform_random_samples(MatrixRig(T), 20, seed=0)
    model = kernel_nystrom(s)  # the default: held-out γ and cutoff
    assert model_relative_error(model, T.reshape(-1, 256)) < 1e-2
    assert 0.2 < model.gamma < 0.32


def test_default_truncation_is_as_good_as_a_relative_cutoff_on_rendered_data(scene_dataset):
    # Measured (docs/ideas.md, 4 seeds at S = 40, 100, 150): with the kernel the held-out
    # cutoff beats a fixed 1e-2 by 5 % on average; for plain Nyström, whose best fixed cutoff on this
    # scene is 1e-2 itself, it is 2.3 % worse, all of it at S = 40, where the held-out folds (36
    # samples) favour heavier truncation than the full 40 need. The Nyström bound says so. (Those
    # figures are of the former development data; on the rendered test scene the held-out cutoff's
    # mean error is 0.979 of the fixed one's with the kernel and 0.989 for plain Nyström.)
    rig, truth = MatrixRig(scene_dataset.T), scene_dataset.matrix()
    for gamma, allowance in ((0.4, 1.0), (1.0, 1.03)):
        default, fixed = [], []
        for S in (40, 100, 150):
            for seed in range(4):
                s = uniform_random_samples(rig, S, seed=seed)
                default.append(model_relative_error(fit(s, gamma=gamma), truth))
                fixed.append(model_relative_error(fit(s, gamma=gamma, truncation=Truncation("relative", 1e-2)), truth))
        assert np.mean(default) <= allowance * np.mean(fixed), (gamma, np.mean(default), np.mean(fixed))


def test_tiny_cutoff_blows_up_with_the_kernel_on_noisy_data_but_the_default_does_not(scene_dataset):
    rig, truth = MatrixRig(scene_dataset.T), scene_dataset.matrix()
    s = uniform_random_samples(rig, 70, seed=0)
    tiny_model, default_model = fit(s, gamma=0.27, truncation=Truncation("relative", 1e-6)), fit(s, gamma=0.27)
    # Unbounded, f⁻¹ of the inverted noise is the blow-up itself (measured: several hundred per cent on
    # the former development data, 1.59 on the rendered test scene) ...
    assert model_relative_error(replace(tiny_model, margin=np.inf), truth) > 1.0
    # ... which the reconstruction bound (8 t_max) clips: 35 entries here; the default needs no clipping.
    tiny, default = model_relative_error(tiny_model, truth), model_relative_error(default_model, truth)
    assert tiny_model.clipped_entries > 0 and default_model.clipped_entries == 0
    assert default < 0.2 < tiny  # measured 0.129 and 0.878


def test_symmetric_nystrom_on_psd_matrices():
    rng = np.random.default_rng(3)
    X = rng.uniform(0, 1, (40, 4))
    T = X @ X.T  # symmetric PSD, rank 4
    idx = np.array([1, 7, 12, 20, 33])
    est = symmetric_nystrom_matrix(T[:, idx], T[np.ix_(idx, idx)])
    assert np.allclose(est, T, rtol=1e-9, atol=1e-9)
    assert np.allclose(est, est.T)


def test_symmetric_model_from_columns_only():
    # A symmetric (H·W x H·W) matrix per channel, with light_shape == (H, W), rank 3 after x^0.5.
    H, W, C = 6, 7, 3
    rng = np.random.default_rng(4)
    mats = []
    for ch in range(C):
        X = rng.uniform(0, 1, (H * W, 3))
        mats.append((X @ X.T) ** 2)  # f(T) = T^0.5 is PSD of rank 3
    T = np.stack(mats, axis=1).reshape(H, W, C, H, W).astype(np.float32)
    lights = np.array([0, 5, 11, 17, 23, 30, 40])
    s = take_samples(MatrixRig(T), lights, lights, symmetric=True)
    model = fit(s, gamma=0.5)
    assert model.coefficients.shape == (C, len(lights), H * W)
    assert model_relative_error(model, T.reshape(-1, H * W)) < 1e-4


def test_blockwise_products_equal_the_dense_reconstruction():
    T = synthetic_transport(image_shape=(10, 12, 3), light_shape=(6, 7), rank=5, seed=5, shadows=2)
    H, W, C, n = 10, 12, 3, 42
    s = uniform_random_samples(MatrixRig(T), 6, seed=2)
    model = fit(s, gamma=0.3)
    dense = model.matrix()
    assert dense.shape == (H * W * C, n) and dense.dtype == np.float32
    assert np.array_equal(model.block(7, 50), dense[7:50])
    lights = np.array([0, 5, int(s.lights[0]), 41])
    assert np.allclose(model.block(0, H * W * C, lights), dense[:, lights], rtol=1e-6, atol=1e-7)
    cols = model.columns_at(lights)
    assert cols.shape == (4, H, W, C)
    assert np.allclose(cols.reshape(4, -1).T, dense[:, lights], rtol=1e-6, atol=1e-7)
    rows = model.rows_at([3, 50])
    assert rows.shape == (2, C, 6, 7)
    assert np.allclose(rows.reshape(2 * C, n), dense[sampled_rows(np.array([3, 50]), C)], rtol=1e-6, atol=1e-7)
    L = np.random.default_rng(0).uniform(0, 1, (n, 5)).astype(np.float32)
    assert np.allclose(model.relight_flat(L), dense @ L, rtol=1e-5, atol=1e-6)
    assert np.allclose(model.relight_flat(L[:, 0]), dense @ L[:, 0], rtol=1e-5, atol=1e-6)


def test_rank_k_blocks_equal_the_direct_product():
    """Blocks use Q = V Z when the pseudoinverse's rank k is below c; same values to float32 rounding."""
    from dataclasses import replace

    from relume.core.kernel import inverse_kernel_map
    from relume.core.nystrom import rank_k_factors

    T = power_law_transport(rank=4, seed=3)
    s = uniform_random_samples(MatrixRig(T), 40, seed=0)
    model = fit(s, gamma=0.25, truncation=Truncation("relative", 1e-4))
    assert 4 <= model.rank < 40
    V, Z = rank_k_factors(model.coefficients, model.rank)
    assert V.shape == (40, model.rank) and Z.shape == (model.rank, model.n)
    direct = replace(model, rank=0)  # rank unknown: the direct product f(C) Q
    assert rank_k_factors(direct.coefficients, direct.rank) is None
    K, D = model.matrix(), direct.matrix()
    assert np.linalg.norm(K - D) / np.linalg.norm(D) < 1e-5
    unclamped = inverse_kernel_map(model.kernel_columns @ model.coefficients[0], model.gamma, 1.0)
    free = np.setdiff1d(np.arange(model.n), model.lights)
    assert np.allclose(K[:, free][~np.isin(np.arange(model.m), s.row_index)],
                       unclamped[:, free][~np.isin(np.arange(model.m), s.row_index)], rtol=1e-4, atol=1e-6)
    lights = np.array([1, 2, 3])  # a few lights: L[rows] · Z[:, lights]
    assert np.allclose(model.block(0, 100, lights), K[:100, lights], rtol=1e-5, atol=1e-7)


def test_light_lists_work_like_grids():
    T = low_rank_transport(Ly=1, Lx=30, rank=4).reshape(12, 16, 3, 30)
    s = uniform_random_samples(MatrixRig(T), 6, seed=0)
    model = fit(s)
    assert model.light_shape == (30,)
    assert model_relative_error(model, T.reshape(-1, 30)) < 1e-5


def test_metrics():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0, 1, (20, 10))
    est = truth.copy()
    est[5, 3] += 1.0
    # The changed entry is outside the samples: error = 1 / ||B||.
    mask_rows, mask_cols = np.array([0, 1]), np.array([9])
    B = np.delete(np.delete(truth, mask_rows, 0), mask_cols, 1)
    assert np.isclose(relative_error(truth, est, sampled_rows=mask_rows, sampled_lights=mask_cols), 1 / np.linalg.norm(B))
    # ...and an error inside the sampled rows does not count (eq 15 is over B only).
    est2 = truth.copy()
    est2[0, 0] += 5
    assert relative_error(truth, est2, sampled_rows=mask_rows, sampled_lights=mask_cols) == 0
    s = np.array([3.0, 2.0, 1.0, 0.5])
    X = np.diag(s)
    # energy: 9, 13, 14, 14.25 of 14.25 -> 95 % needs 3 values
    assert rank_at_energy(X) == 3
    assert rank_at_energy(X, 0.5) == 1
    assert rank_at_energy(np.zeros((3, 3))) == 0


def good_samples():
    T = low_rank_transport()
    return uniform_random_samples(MatrixRig(T), 4, seed=0)


@pytest.mark.parametrize(
    "change,words",
    [
        (lambda s: {"columns": s.columns[:-1]}, "columns must have shape"),
        (lambda s: {"rows": s.rows[:, :-1]}, "rows must have shape"),
        (lambda s: {"columns": np.where(s.columns > 0.5, np.nan, s.columns).astype(np.float32)}, "columns must be finite"),
        (lambda s: {"rows": -s.rows}, "rows must be non-negative"),
        (lambda s: {"lights": s.lights + 1000}, "lights must be in [0, 64)"),
        (lambda s: {"pixels": np.array([0, 0, 1, 2])}, "pixels must not repeat"),
        (lambda s: {"columns": np.zeros_like(s.columns), "rows": np.zeros_like(s.rows)}, "samples must contain a positive value"),
    ],
)
def test_bad_samples_raise_one_clear_error(change, words):
    s = good_samples()
    bad = Samples(**{**s.__dict__, **change(s)})
    with pytest.raises(InputError, match=words.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        fit(bad)


@pytest.mark.parametrize("gamma", [0, -1, float("nan"), float("inf")])
def test_bad_gamma(gamma):
    with pytest.raises(InputError, match="gamma must be"):
        fit(good_samples(), gamma=gamma)


def test_bad_truncation_and_blocks():
    with pytest.raises(InputError, match="truncation rule must be one of"):
        Truncation("smallest", 1)
    with pytest.raises(InputError, match="energy truncation must be in"):
        Truncation("energy", 2)
    with pytest.raises(InputError, match="truncation must be RULE:VALUE"):
        Truncation.parse("1e-3")
    model = fit(good_samples())
    with pytest.raises(InputError, match="block rows must satisfy"):
        model.block(10, 5)
    with pytest.raises(InputError, match="lights must be in"):
        model.columns_at([64])
    with pytest.raises(InputError, match="lights must have shape"):
        model.relight_flat(np.ones(63))


def test_nystrom_matrix_dense_formula():
    rng = np.random.default_rng(1)
    T = rng.uniform(0, 1, (30, 3)) @ rng.uniform(0, 1, (3, 25))
    rows, cols = np.array([2, 9, 17, 28]), np.array([0, 4, 11, 19])
    est = nystrom_matrix(T[:, cols], T[np.ix_(rows, cols)], T[rows])
    assert np.allclose(est, T, atol=1e-9)
