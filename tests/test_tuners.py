"""Tuners see the task through the env, keep to their trial budget and report env returns."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from agents.tuners.budget import BudgetedEnv, episode_seed
from agents.tuners.evaluate import evaluate
from agents.tuners.grid import GridTuner, grid_levels, grid_points, levels_for_budget
from agents.tuners.heuristic import HeuristicTuner, ladder
from agents.tuners.optuna_tuner import OptunaTuner
from agents.tuners.protocol import BudgetExceeded, EnvConfig, TuningResult, task_constants

# a coarse grid and short runs keep each tuner well under a second
ENV = {"n_samples": 201, "budget": 10}
NOISY = {**ENV, "measurement_noise": [1e-4, 1e-3]}
NON_RL = [HeuristicTuner(), GridTuner(), OptunaTuner("tpe"), OptunaTuner("cmaes")]


def env_return(gains, env_kwargs, seed):
    """The reference: one episode of the single env, constant absolute action."""
    kw = dict(env_kwargs)
    env_id = kw.pop("env_id", "TT3000ILC-v0")
    env = gym.make(env_id, max_episode_steps=kw["budget"], **kw)
    a = ilc_gym.gains_to_action(gains, env.unwrapped.core.space)
    env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(a)
        total += r
        done = term or trunc
    env.close()
    return total


def test_budgeted_env_refuses_a_batch_that_would_overspend_before_running_it():
    with BudgetedEnv(ENV, budget=25, seed=0) as benv:
        benv.evaluate([(1, 8, 2, 8)])
        benv.evaluate([(1, 8, 2, 8)])
        assert benv.spent == 20
        with pytest.raises(BudgetExceeded):
            benv.evaluate([(1, 8, 2, 8)])
        with pytest.raises(BudgetExceeded):
            benv.evaluate(np.ones((2, 4)))
        assert benv.spent == 20 and benv.n_episodes == 2


def test_invalid_gains_are_refused_before_anything_is_charged():
    with BudgetedEnv(ENV, 100) as benv:
        with pytest.raises(ValueError, match="Lp"):
            benv.evaluate([(1, 8, -2, 8)])
        with pytest.raises(ValueError, match="shape"):
            benv.evaluate(np.ones((2, 3)))
        with pytest.raises(ValueError, match="g_max"):
            benv.evaluate([(1, 8, 2, 21)])  # above the env's action box
        assert benv.spent == 0 and benv.n_episodes == 0


def test_episode_k_resets_with_the_documented_seed_and_returns_the_env_return():
    gains = np.array([[1, 8, 2, 8], [0.5, 4, 1, 2], [2, 2, 8, 8]], dtype=float)
    with BudgetedEnv(NOISY, 60, seed=7) as benv:
        _, entries = benv.evaluate(gains)  # three sub-envs of the batched env
    assert [e["episode_seed"] for e in entries] == [episode_seed(7, k) for k in range(3)]
    for g, e in zip(gains, entries, strict=True):
        np.testing.assert_allclose(e["score"], env_return(g, NOISY, e["episode_seed"]), rtol=1e-12)
    assert len({episode_seed(s, k) for s in range(20) for k in range(50)}) == 1000


@pytest.mark.parametrize("tuner", NON_RL, ids=lambda t: t.name)
@pytest.mark.parametrize("budget", [10, 35, 120])
def test_tuner_spends_exactly_what_it_reports_and_never_more_than_its_budget(tuner, budget):
    res = tuner.tune(budget, 0, ENV)
    assert isinstance(res, TuningResult)
    assert 0 < res.trials_spent <= budget
    assert sum(e["n_trials"] for e in res.log) == res.trials_spent
    assert res.log[-1]["trials_spent"] == res.trials_spent
    assert res.e_max.shape == (10,)


@pytest.mark.parametrize("tuner", NON_RL, ids=lambda t: t.name)
def test_tuner_return_is_the_env_return_for_the_same_gains_and_seed(tuner):
    """On a noisy env: the best episode's return, replayed on the env and by the referee."""
    res = tuner.tune(120, 3, NOISY)
    best = max(res.log, key=lambda e: e["score"])
    if tuner.name != "heuristic":  # the heuristic returns its procedure's choice
        assert res.gains.tolist() == best["gains"]
    chosen = next(e for e in res.log if e["gains"] == res.gains.tolist())
    seed = res.extra["episode_seed"]
    assert seed == chosen["episode_seed"]
    np.testing.assert_allclose(chosen["score"], env_return(res.gains, NOISY, seed), rtol=1e-12)
    ev = evaluate(res, NOISY, eval_seed=seed)
    assert ev["episode_return"] == chosen["score"]
    np.testing.assert_array_equal(ev["e_max"], res.e_max)


def test_a_noisy_env_option_reaches_the_search():
    quiet = GridTuner(levels=(1, 2, 2, 2)).tune(80, 0, ENV)
    noisy = GridTuner(levels=(1, 2, 2, 2)).tune(80, 0, NOISY)
    assert [e["gains"] for e in quiet.log] == [e["gains"] for e in noisy.log]
    assert all(q["score"] != n["score"] for q, n in zip(quiet.log, noisy.log, strict=True))
    again = GridTuner(levels=(1, 2, 2, 2)).tune(80, 0, NOISY)  # same seed, same draws
    assert [e["score"] for e in again.log] == [e["score"] for e in noisy.log]


def test_tuner_with_a_budget_below_one_run_raises():
    with pytest.raises(BudgetExceeded):
        HeuristicTuner().tune(9, 0, ENV)


def test_heuristic_is_deterministic_and_its_result_reproduces_on_evaluation():
    a = HeuristicTuner().tune(2000, 0, ENV)
    b = HeuristicTuner().tune(2000, 0, ENV)
    assert a.to_dict(include_wall_time=False) == b.to_dict(include_wall_time=False)
    c = HeuristicTuner().tune(2000, 1, ENV)  # the nominal env has no random draws
    np.testing.assert_array_equal(c.gains, a.gains)
    np.testing.assert_array_equal(c.e_max, a.e_max)
    ev = evaluate(a, ENV)
    np.testing.assert_array_equal(ev["e_max"], a.e_max)


def test_heuristic_ladders_double_from_the_papers_rungs_up_to_the_envs_g_max():
    assert ladder((0.3, 0.6, 0.9, 1.0, 2.0), 20.0) == (0.3, 0.6, 0.9, 1.0, 2.0, 4, 8, 16, 20)
    assert ladder((1.0, 2.0, 4.0, 8.0), 5000.0)[-3:] == (2048, 4096, 5000)
    res = HeuristicTuner().tune(20, 0, {**ENV, "g_max": 100.0})
    assert res.extra["ladders"][1][-2:] == [64.0, 100.0]


def test_heuristic_on_the_default_env_picks_documented_gains():
    """Default env (n = 1001, 40 trials): every gain climbs to the top of the box, the
    optimum of this idealized task (issue 9); Kp passes the paper's 1 on the way."""
    res = HeuristicTuner().tune(2000, 0, {})
    np.testing.assert_array_equal(res.gains, [20.0, 20.0, 20.0, 20.0])
    assert res.trials_spent == 29 * 40
    assert [1.0, 20.0, 0.0, 0.0] in [e["gains"] for e in res.log]
    assert res.extra["accepted"] and not res.extra["out_of_budget"]
    np.testing.assert_allclose(res.e_max[0], 0.02554, atol=1e-5)


def test_tuners_run_on_another_registered_env():
    kw = {"env_id": "Vertical2LinkILC-v0", **ENV}
    for tuner in (HeuristicTuner(), GridTuner(), OptunaTuner("tpe")):
        res = tuner.tune(120, 0, kw)
        chosen = next(e for e in res.log if e["gains"] == res.gains.tolist())
        assert evaluate(res, kw)["episode_return"] == chosen["score"]
        assert chosen["score"] != evaluate(res, ENV)["episode_return"]  # not the TT3000


def test_grid_levels_are_zero_plus_log_bin_centres():
    np.testing.assert_allclose(grid_levels(4), [0.0, 0.5, 2.0, 8.0], rtol=1e-12)
    assert levels_for_budget(2000, 40) == (3, 4, 2, 2)  # 48 runs <= 50


def test_grid_search_finds_the_brute_force_best_of_a_small_grid():
    levels = (2, 3, 2, 2)
    res = GridTuner(levels=levels).tune(24 * 10, 0, ENV)
    scores = [env_return(g, ENV, 0) for g in grid_points(levels)]
    best = grid_points(levels)[int(np.argmax(scores))]
    np.testing.assert_array_equal(res.gains, best)
    assert res.trials_spent == 240
    np.testing.assert_allclose([e["score"] for e in res.log], scores, rtol=1e-12)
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


def test_policy_evaluation_runs_the_whole_horizon_past_the_registered_time_limit():
    # the registered TimeLimit is 40 trials; a 45-trial evaluation must not be cut at 40
    from agents.tuners.evaluate import rollout_policy

    class Constant:
        def predict(self, obs, deterministic=True):
            return ilc_gym.gains_to_action((1, 8, 2, 8)), None

    e, schedule, div = rollout_policy(Constant(), {"budget": 45, "n_samples": 201})
    assert div is None and e.shape == (45,) and schedule.shape == (45, 4)
    assert e[-1] < 1e-3  # a real trial, not the divergence-bound padding


@pytest.mark.parametrize("mode", ["SameStep", "NextStep"])
def test_play_reads_episodes_the_same_under_either_autoreset_mode(mode):
    """Gymnasium's own sync vector env in both modes gives the batched env's episodes,
    including one that ends early (zero gains break the 'limits' preset at trial 0)."""
    from gymnasium.vector import AutoresetMode

    from agents.tuners.budget import make_vec, replay
    from agents.tuners.presets import resolve_env_kwargs

    cfg = EnvConfig.from_env_kwargs(resolve_env_kwargs("limits", NOISY))
    space, _, bound = task_constants(cfg)
    gains = np.array([[0, 0, 0, 0], [1, 8, 2, 8], [2, 2, 8, 8]], dtype=float)
    seeds = [episode_seed(0, k) for k in range(3)]
    batched = make_vec(cfg, 3)
    sync = gym.make_vec(
        cfg.env_id, 3, vectorization_mode="sync", max_episode_steps=cfg.horizon,
        vector_kwargs={"autoreset_mode": AutoresetMode(mode)}, **cfg.env_kwargs,
    )  # fmt: skip
    try:
        a = replay(batched, space, gains, seeds, cfg.horizon, bound)
        b = replay(sync, space, gains, seeds, cfg.horizon, bound)
    finally:
        batched.close()
        sync.close()
    assert a.end.tolist() == b.end.tolist() == [0, -1, 1]
    for field in ("returns", "e_max", "gains", "diverged", "saturated"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


def test_tuners_run_on_the_sampled_data_task_and_the_heuristic_climbs_to_its_g_max():
    kw = {"env_id": "TT3000DigitalILC-v0", "budget": 4}
    res = HeuristicTuner().tune(40, 0, kw)  # 10 short episodes: the first feedback rungs
    g_max = task_constants(EnvConfig.from_env_kwargs(kw))[0].g_max
    assert all(lad[-1] == g_max for lad in res.extra["ladders"]) and g_max > 1000
    for tuner in (res, GridTuner(levels=(1, 2, 1, 1)).tune(8, 0, kw), OptunaTuner().tune(8, 0, kw)):
        chosen = next(e for e in tuner.log if e["gains"] == tuner.gains.tolist())
        ev = evaluate(tuner, kw, eval_seed=tuner.extra["episode_seed"])
        assert ev["episode_return"] == chosen["score"] and tuner.trials_spent <= 40
