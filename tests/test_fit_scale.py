"""A fit whose cost does not grow with m x n (issue 17): the held-out scoring and the blow-up check
on random subsets of unsampled rows and lights, against the full computation on small data."""

import numpy as np
import pytest

from relume.capture.rigs import MatrixRig
from relume.capture.sampling import uniform_random_samples
from relume.core import blow_up as B, holdout as H, holdout_scoring as HS, subsampling as SS
from relume.core.kernel import kernel_map
from relume.core.linalg import HOLDOUT_CUTOFFS, Truncation, truncated_pinv
from relume.core.nystrom import kernel_coefficients
from relume.evaluation.synthetic import synthetic_transport
from relume.evaluation.synthetic_models import lowrank_samples

#: Standard errors allowed between a subset estimate and the full one. Each check is one fixed,
#: seeded draw (deterministic), so a bound of 4 fails only on a wrong standard error or a biased
#: draw, not by chance (a correct one exceeds 4 with probability 6e-5).
Z_BOUND = 4.0


def _scene_samples(scene_dataset, S=60, seed=0):
    return uniform_random_samples(MatrixRig(np.asarray(getattr(scene_dataset, "T", scene_dataset))), S, seed=seed)


@pytest.mark.parametrize("gamma", [0.4, 1.0])
def test_subset_scores_agree_with_the_full_computation_on_the_rendered_scene(scene_dataset, gamma):
    s = _scene_samples(scene_dataset)
    full = HS.holdout_scores(s, gamma, rows=None, lights=None)
    sub = HS.holdout_scores(s, gamma, rows=600, lights=40)  # of 5004 unsampled rows, 196 unsampled lights
    assert all(x.standard_errors == (0.0, 0.0) for x in full)
    best_full, best_sub = HS.best_score(full), HS.best_score(sub)
    # The choice: the same cutoff, or one whose full error is within the rule's tolerance plus the
    # subset's stated precision of the best.
    exact_of = {x.cutoff: x.holdout_error for x in full}
    assert exact_of[best_sub.cutoff] <= best_full.holdout_error * (1 + HS.CUTOFF_TOLERANCE) + Z_BOUND * best_sub.standard_error
    # The estimates: every side within its stated precision, at every cutoff that does not blow up.
    checked = 0
    for f, x in zip(full, sub):
        if not np.isfinite(f.holdout_error) or f.holdout_error > 10:
            continue
        for e_full, e_sub, se in zip(f.side_errors, x.side_errors, x.standard_errors):
            assert se > 0
            assert abs(e_sub - e_full) <= Z_BOUND * se, (x.cutoff, e_sub, e_full, se)
            checked += 1
    assert checked >= 10


def test_the_stated_standard_error_matches_the_scatter_of_the_subset_estimates(scene_dataset):
    # Over seeds (each its own fold split and draws), (subset - full) / stated se has rms about 1.
    z = []
    for seed in range(6):
        s = _scene_samples(scene_dataset, seed=seed)
        full = HS.best_score(HS.holdout_scores(s, 0.5, seed=seed, rows=None, lights=None))
        sub = next(x for x in HS.holdout_scores(s, 0.5, seed=seed, rows=400, lights=40) if x.cutoff == full.cutoff)
        z += [(a - b) / se for a, b, se in zip(sub.side_errors, full.side_errors, sub.standard_errors)]
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.3 < rms < 2.0, z  # measured 1.2-1.3 (benchmarks/bench_fit_scale.py precision)


def test_default_fit_choices_match_the_exact_computation(scene_dataset):
    # At the defaults the columns side already draws (4445 of 5004 unsampled rows): the γ, the
    # cutoff and the estimate match the computation over every unsampled entry.
    s = _scene_samples(scene_dataset)
    sub, exact = H.estimate_gamma_holdout(s), H.estimate_gamma_holdout(s, exact=True)
    assert sub.truncation == exact.truncation
    assert abs(np.log(sub.gamma / exact.gamma)) <= 2 * H.AUTO_GAMMA_XTOL
    assert abs(sub.objective - exact.objective) <= 3 * SS.SUBSET_PRECISION * exact.objective


@pytest.mark.parametrize("S, seed, gamma, cutoff", [(30, 0, 0.1, 1e-6), (16, 1, 0.3, 1e-5)])
def test_blow_up_estimate_agrees_with_the_whole_block(S, seed, gamma, cutoff):
    # 3 % noise inverted to (near) round-off blows up (the case blow_up_error exists for), at a few
    # entries: a grid of 150 rows by 30 lights drawn from the ~2200 x 230 unsampled ones would miss
    # them, the pairs whose norms allow a blow-up hold them all.
    T = synthetic_transport(image_shape=(24, 32, 3), light_shape=(16, 16), rank=5, shadows=2, noise=0.03, seed=3)
    s = uniform_random_samples(MatrixRig(T), S, seed=seed)
    full, full_se = B.blow_up_estimate(s, gamma, cutoff, s.scale, rows=None, lights=None)
    value, se = B.blow_up_estimate(s, gamma, cutoff, s.scale, rows=150, lights=30)
    assert full > 0.1 and full_se == 0.0
    # within the stated error, or float round-off (the pairs at the norms' threshold)
    assert se > 0 and abs(value - full) <= Z_BOUND * se + 1e-5 * full, (value, full, se)
    assert B.blow_up_estimate(s, gamma, 1e-2, s.scale, rows=150, lights=30) == (0.0, 0.0)


def test_subsets_are_deterministic_given_the_seed(scene_dataset):
    s = _scene_samples(scene_dataset)
    a, b = (HS.holdout_scores(s, 0.5, seed=3, rows=300, lights=40) for _ in range(2))
    assert [(x.squared_error, x.standard_errors) for x in a] == [(x.squared_error, x.standard_errors) for x in b]
    c = HS.holdout_scores(s, 0.5, seed=4, rows=300, lights=40)
    assert [x.squared_error for x in a] != [x.squared_error for x in c]
    assert B.blow_up_estimate(s, 0.3, 1e-6, s.scale, seed=1, rows=100, lights=30) == \
        B.blow_up_estimate(s, 0.3, 1e-6, s.scale, seed=1, rows=100, lights=30)


def test_the_entries_scored_do_not_grow_with_the_matrix():
    # The same r and c at 4x larger m and n (both above the subsets): the held-out scoring reads the same number of entries.
    small = lowrank_samples(image_shape=(48, 64, 3), light_shape=(96, 128), pixels=20, lights=20, rank=4, seed=0)
    large = lowrank_samples(image_shape=(96, 128, 3), light_shape=(192, 256), pixels=20, lights=20, rank=4, seed=0)
    entries = [HS.holdout_scores(x, 0.5, cutoffs=(1e-3,))[0].entries for x in (small, large)]
    r_rows, c = 20 * 3, 20
    assert entries[0] == entries[1] <= r_rows * (SS.HOLDOUT_LIGHTS + c) + SS.HOLDOUT_ROWS * c


def test_draw_units_weights_make_an_unbiased_total():
    rng = np.random.default_rng(0)
    energy = rng.gamma(0.3, 1.0, 5000)
    candidates = np.arange(5000)
    totals = []
    for seed in range(200):
        units, weights, drawn = SS.draw_units(candidates, energy, 100, np.random.default_rng(seed))
        assert drawn and np.all(np.diff(units) >= 0)
        totals.append(np.sum(weights * energy[units]))
    # Sampling in proportion to the energy (mixed with 10 % uniform) estimates its total closely.
    assert np.mean(totals) == pytest.approx(energy.sum(), rel=0.01)
    units, weights, drawn = SS.draw_units(candidates[:50], energy, 100, rng)
    assert not drawn and np.array_equal(units, candidates[:50]) and np.all(weights == 1)


def test_subset_size_follows_the_stated_precision():
    assert SS.subset_size(2.0, 0.01) == 10000  # (κ / 2δ)²
    assert SS.HOLDOUT_LIGHTS == SS.subset_size(SS.UNIT_SPREAD_LIGHTS)
    assert SS.HOLDOUT_ROWS == SS.subset_size(SS.UNIT_SPREAD_ROWS)


def test_coefficients_fitted_in_light_slabs_equal_the_whole_product():
    rng = np.random.default_rng(1)
    n = 70000  # more than one slab of 65536 lights
    R = rng.uniform(0, 1, (6, n)).astype(np.float32)
    fA = kernel_map(R[:, :4], 0.5, 1.0, dtype=np.float64)
    Q, kept = kernel_coefficients(fA, R, 0.5, 1.0, Truncation("relative", 1e-6))
    W, k = truncated_pinv(fA, Truncation("relative", 1e-6))
    np.testing.assert_allclose(Q, W @ kernel_map(R, 0.5, 1.0, dtype=np.float64), rtol=1e-6, atol=1e-6)
    assert kept == k and Q.dtype == np.float32 and Q.shape == (4, n)


def test_ratio_standard_error_of_a_blow_up_does_not_overflow():
    # Held-out errors of a blow-up are finite but huge (f⁻¹ = x^100 at γ = 0.01): the variance of
    # the drawn units' errors must not square them past the float64 range (it did: "overflow
    # encountered in square" from numpy's var, at 1024x768 lights). se scales with the errors.
    rng = np.random.default_rng(0)
    a, b = rng.gamma(0.5, 1.0, 200), rng.gamma(0.5, 1.0, 200)
    E, T = 3.0 * a.sum(), 2.0 * b.sum()
    base = SS.ratio_standard_error(E, T, a, b, None)
    with np.errstate(all="raise"):
        huge = SS.ratio_standard_error(1e200 * E, T, 1e200 * a, b, None)
        assert huge == pytest.approx(1e200 * base, rel=1e-12)
        assert SS.ratio_standard_error(1e300 * E, 1e-10 * T, 1e300 * a, b, 5000) == np.inf  # beyond float64: inf, quietly
    assert 0 < base < np.inf


def test_held_out_scoring_of_noise_dominated_rows_is_quiet_and_scores_blow_ups_as_infinite():
    # Rows as the virtual rig renders them at 1024x768 lights (one path per dual-camera pixel): an
    # unbiased but mostly-zero shot noise of the transport. Small γ inverts that noise to values
    # past the float32 range; the scoring must say inf for them, without a RuntimeWarning.
    import warnings

    from relume.core.samples import Samples

    T = synthetic_transport(image_shape=(12, 16, 3), light_shape=(32, 32), rank=4, shadows=2, seed=5)
    clean = uniform_random_samples(MatrixRig(T), 24, seed=0)
    rng = np.random.default_rng(1)
    hits = rng.random(clean.rows.shape) < 0.1  # 90 % zeros, as measured on the shadow scene (92 %)
    noisy = np.where(hits, clean.rows / 0.1, 0.0).astype(np.float32)
    s = Samples(clean.columns, noisy, clean.pixels, clean.lights, clean.image_shape, clean.light_shape)
    gammas = (0.01, 0.3, 1.0, 3.0, 10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scores = {g: HS.best_score(HS.holdout_scores(s, g)).holdout_error for g in gammas}
    assert scores[0.01] == np.inf
    # Why γ can run to its bound there (docs/engine.md): no γ predicts the held-out entries much
    # better than predicting zero (error 1), so the least error is where the kernel flattens the
    # predictions most; the same transport with clean rows is predicted to a few per cent.
    assert min(scores.values()) > 0.8 and scores[10.0] < scores[1.0]
    assert min(HS.best_score(HS.holdout_scores(clean, g)).holdout_error for g in gammas) < 0.05


def test_grid_points_cut_short_change_nothing(scene_dataset, monkeypatch):
    # The γ search stops a grid point's scoring once its folds prove it above the grid's least error;
    # the choice, the estimate and the count of evaluations are those of scoring every fold.
    s = _scene_samples(scene_dataset, S=40)
    cut = H.estimate_gamma_holdout(s)
    whole = H.minimise_log_gamma
    monkeypatch.setattr(H, "minimise_log_gamma", lambda f, lo, hi, bounded_objective=None, **k: whole(f, lo, hi, **k))
    full = H.estimate_gamma_holdout(s)
    assert (cut.gamma, cut.truncation, cut.objective, cut.evaluations) == (full.gamma, full.truncation, full.objective, full.evaluations)


def test_holdout_error_bound_is_below_the_error_and_cuts_short_only_above_the_ceiling(scene_dataset):
    s = _scene_samples(scene_dataset, S=40)
    plan = HS.holdout_plan(s)
    scores = HS.holdout_scores(s, 0.3, plan=plan)
    least = min(x.holdout_error for x in scores)
    se = np.array([x.squared_error for x in scores]).T  # (sides, cutoffs)
    assert HS.holdout_error_bound(se, np.array(scores[0].squared_truth)) == pytest.approx(least, rel=1e-12)
    best = HS.best_score(scores).holdout_error
    kw = dict(cutoffs=HOLDOUT_CUTOFFS, units=False)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as holdout_scores runs them
        result, value = HS.score_plan(plan, 0.3, ceiling=best, **kw)  # never above its own error: scored whole
        assert result is not None and value == best
        assert [x.squared_error for x in result] == [x.squared_error for x in scores]
        result, bound = HS.score_plan(plan, 0.3, ceiling=0.2 * least, **kw)
    assert result is None and 0.2 * least < bound <= least
