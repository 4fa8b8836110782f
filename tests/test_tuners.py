"""Tuners keep to their trial budget, the heuristic is deterministic, grid search is exact."""

from __future__ import annotations

import numpy as np
import pytest

import ilc_gym
from agents.base import BudgetedSimulator, BudgetExceeded, EnvConfig, TuningResult
from agents.evaluate import evaluate
from agents.grid import GridTuner, grid_levels, grid_points, levels_for_budget
from agents.heuristic import HeuristicTuner
from agents.optuna_tuner import OptunaTuner

# a coarse grid and short runs keep each tuner well under a second
ENV = {"n_samples": 201, "budget": 10}


def test_budgeted_simulator_refuses_a_run_that_would_overspend():
    bsim = BudgetedSimulator(EnvConfig.from_env_kwargs(ENV), budget=25)
    bsim.run((1, 8, 2, 8))
    bsim.run((1, 8, 2, 8))
    assert bsim.spent == 20
    with pytest.raises(BudgetExceeded):
        bsim.run((1, 8, 2, 8))
    with pytest.raises(BudgetExceeded):
        bsim.run_batch(np.ones((1, 4)))
    assert bsim.spent == 20


@pytest.mark.parametrize(
    "tuner",
    [HeuristicTuner(), GridTuner(), OptunaTuner("tpe"), OptunaTuner("cmaes")],
    ids=lambda t: t.name,
)
@pytest.mark.parametrize("budget", [10, 35, 120])
def test_tuner_never_spends_more_than_its_budget(tuner, budget):
    res = tuner.tune(budget, 0, ENV)
    assert isinstance(res, TuningResult)
    assert 0 < res.trials_spent <= budget
    assert sum(e["n_trials"] for e in res.log) == res.trials_spent
    assert res.e_max.shape == (10,)


def test_tuner_with_a_budget_below_one_run_raises():
    with pytest.raises(BudgetExceeded):
        HeuristicTuner().tune(9, 0, ENV)


def test_heuristic_is_deterministic_and_its_result_reproduces_on_evaluation():
    a = HeuristicTuner().tune(2000, 0, ENV)
    b = HeuristicTuner().tune(2000, 1, ENV)
    assert a.to_dict(include_wall_time=False) | {"seed": 0} == b.to_dict(
        include_wall_time=False
    ) | {"seed": 0}
    ev = evaluate(a, ENV)
    np.testing.assert_array_equal(ev["e_max"], a.e_max)


def test_heuristic_on_the_default_env_picks_documented_gains():
    """Default env (n = 1001, 40 trials): the staged rule picks (2, 8, 1, 8), paper (1, 8, 2, 8)."""
    res = HeuristicTuner().tune(2000, 0, {})
    np.testing.assert_array_equal(res.gains, [2.0, 8.0, 1.0, 8.0])
    assert res.trials_spent == 18 * 40
    assert res.extra["accepted"]
    np.testing.assert_allclose(res.e_max[0], 0.0725, atol=1e-4)


def test_grid_levels_are_zero_plus_log_bin_centres():
    np.testing.assert_allclose(grid_levels(4), [0.0, 0.5, 2.0, 8.0], rtol=1e-12)
    assert levels_for_budget(2000, 40) == (3, 4, 2, 2)  # 48 runs <= 50


def test_grid_search_finds_the_brute_force_best_of_a_small_grid():
    levels = (2, 3, 2, 2)
    res = GridTuner(levels=levels).tune(24 * 10, 0, ENV)
    cfg = EnvConfig.from_env_kwargs(ENV)
    sim = cfg.make_simulator()
    scores = []
    for g in grid_points(levels):
        r = sim.run(g, 10)
        scores.append(cfg.score(r.e_max, r.diverged_at))
    best = grid_points(levels)[int(np.argmax(scores))]
    np.testing.assert_array_equal(res.gains, best)
    assert res.trials_spent == 240
    np.testing.assert_allclose(evaluate(res, ENV)["episode_return"], max(scores), rtol=1e-12)


def test_optuna_same_seed_gives_the_same_result_with_sqlite_storage(tmp_path):
    a = OptunaTuner("tpe", out_dir=tmp_path).tune(100, 3, ENV)
    b = OptunaTuner("tpe", out_dir=tmp_path).tune(100, 3, ENV)
    assert (tmp_path / "optuna.db").exists()
    np.testing.assert_array_equal(a.gains, b.gains)
    assert a.trials_spent == b.trials_spent == 100


def test_evaluate_scores_gains_and_flags_floor_wiggle_as_tolerant_monotone():
    ev = evaluate((1, 8, 2, 8), {})
    np.testing.assert_allclose(ev["final_e_max"], 4.11e-6, rtol=1e-2)
    assert not ev["monotone"] and ev["monotone_tol"]
    np.testing.assert_allclose(ev["peak_e_max"], ev["e0"], rtol=0)


def test_invalid_runs_are_refused_before_anything_is_charged():
    bsim = BudgetedSimulator(EnvConfig.from_env_kwargs({"n_samples": 201, "budget": 5}), 10)
    with pytest.raises(ValueError, match="n_trials"):
        bsim.run((1, 8, 2, 8), -100)
    with pytest.raises(ValueError, match="Lp"):
        bsim.run((1, 8, -2, 8))
    with pytest.raises(ValueError, match="gains"):
        bsim.run_batch(np.ones((2, 3)))
    assert bsim.spent == 0 and bsim.remaining == 10


def test_policy_evaluation_runs_the_whole_horizon_past_the_registered_time_limit():
    # the registered TimeLimit is 40 trials; a 45-trial evaluation must not be cut at 40
    from agents.evaluate import rollout_policy

    class Constant:
        def predict(self, obs, deterministic=True):
            return ilc_gym.gains_to_action((1, 8, 2, 8)), None

    e, schedule, div = rollout_policy(Constant(), {"budget": 45, "n_samples": 201})
    assert div is None and e.shape == (45,) and schedule.shape == (45, 4)
    assert e[-1] < 1e-3  # a real trial, not the divergence-bound padding
