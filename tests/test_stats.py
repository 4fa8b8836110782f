"""agents.study.stats: aggregates on hand-computed data, bootstrap coverage, determinism."""

import numpy as np
import pytest
from scipy import stats as sps

from agents.study import stats


def test_iqm_of_hand_computed_data():
    # 8 scores: cut int(0.25 * 8) = 2 from each end, mean of 3, 4, 5, 6 = 4.5
    x = np.array([[100.0], [1.0], [3.0], [4.0], [5.0], [6.0], [-50.0], [2.0]])
    assert stats.iqm(x) == pytest.approx(3.5)  # sorted: -50 1 2 3 4 5 6 100 -> 2 3 4 5
    np.testing.assert_allclose(stats.iqm(x), sps.trim_mean(x, 0.25, axis=None), rtol=1e-15)


def test_iqm_pools_runs_and_tasks_like_trim_mean():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(13, 5))
    np.testing.assert_allclose(stats.iqm(x), sps.trim_mean(x, 0.25, axis=None), rtol=1e-14)


def test_mean_median_optimality_gap_by_hand():
    x = np.array([[1.0, 10.0, 4.0], [3.0, 20.0, 6.0]])  # task means 2, 15, 5
    assert stats.mean(x) == pytest.approx(22.0 / 3)
    assert stats.median(x) == pytest.approx(5.0)
    # gamma 5: min(x, 5) = [[1, 5, 4], [3, 5, 5]] -> mean 23/6
    assert stats.optimality_gap(x, 5.0) == pytest.approx(5.0 - 23.0 / 6)


def test_probability_of_improvement_counts_ties_half():
    x = np.array([1.0, 2.0, 3.0])
    y = np.array([2.0, 2.0])
    # pairs (x > y): 3>2 twice = 2; ties: 2=2 twice = 2 -> (2 + 0.5 * 2) / 6
    assert stats.probability_of_improvement(x, y) == pytest.approx(0.5)
    assert stats.probability_of_improvement(x + 10, y) == 1.0


def test_bootstrap_is_deterministic_given_seed():
    x = np.random.default_rng(0).normal(size=(10, 3))
    a = stats.stratified_bootstrap_ci(x, stats.iqm, reps=300, seed=7)
    b = stats.stratified_bootstrap_ci(x, stats.iqm, reps=300, seed=7)
    c = stats.stratified_bootstrap_ci(x, stats.iqm, reps=300, seed=8)
    assert a == b
    assert a != c
    assert a[1] <= a[0] <= a[2]


def test_bootstrap_keeps_each_task_in_its_stratum():
    # task 0 is all 0, task 1 is all 100: any replicate that mixed strata would move
    # the mean off 50; stratified resampling keeps it at exactly 50
    x = np.column_stack([np.zeros(6), np.full(6, 100.0)])
    est, lo, hi = stats.stratified_bootstrap_ci(x, stats.mean, reps=200, seed=0)
    assert (est, lo, hi) == (50.0, 50.0, 50.0)


def test_bootstrap_interval_covers_known_mean_at_nominal_rate():
    # 400 synthetic studies of 30 runs x 2 tasks, N(mu_task, 1): the 95 % percentile
    # interval of the mean covers the true mean (0.5) in 95 % +- 3.5 % of them. The
    # percentile bootstrap under-covers a little at this n (about 94 %: its variance is
    # (n-1)/n of the true one, and z replaces t); the binomial standard error at 400
    # replications is 1.1 %, so 3.5 % is about 3 standard errors.
    rng = np.random.default_rng(12)
    mu = np.array([0.0, 1.0])
    n_rep, hits = 400, 0
    for i in range(n_rep):
        x = mu + rng.normal(size=(30, 2))
        _, lo, hi = stats.stratified_bootstrap_ci(x, stats.mean, reps=500, seed=i)
        hits += lo <= mu.mean() <= hi
    assert abs(hits / n_rep - 0.95) <= 0.035, hits / n_rep


def test_performance_profile_fraction_above_tau():
    x = np.array([[1.0, 2.0], [3.0, 4.0]])
    prof, lo, hi = stats.performance_profile(x, [0.0, 1.0, 2.5, 4.0], reps=100, seed=0)
    np.testing.assert_allclose(prof, [1.0, 0.75, 0.5, 0.0])
    assert np.all(lo <= prof + 1e-12) and np.all(prof <= hi + 1e-12)


def test_aggregate_table_has_every_method_and_aggregate():
    rng = np.random.default_rng(1)
    tab = stats.aggregate_table({"a": rng.normal(size=(10, 2)), "b": rng.normal(size=10)},
                                reps=100)  # fmt: skip
    assert set(tab) == {"a", "b"}
    assert set(tab["a"]) == set(stats.AGGREGATES)


def test_scores_must_be_finite():
    with pytest.raises(ValueError, match="finite"):
        stats.iqm([1.0, np.nan])
