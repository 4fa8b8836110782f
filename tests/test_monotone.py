"""One monotone definition: the env's tolerant info["monotone"] (2 e_floor by default),
the strict info["monotone_strict"], and the referee and the report on the same tolerance."""

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from agents.tuners.protocol import EnvConfig
from ilc_gym import ENV_ID, PAPER_GAINS, gains_to_action
from ilc_gym.common.monotone import is_monotone, monotone_step
from ilc_gym.envs.reward import MONOTONE_TOL_FACTOR
from ilc_gym.reproduce.paper import MONO_ATOL

gym.register_envs(ilc_gym)


def run(gains, n: int, **kwargs):
    """(per-step infos, observations) of n trials at constant gains."""
    env = gym.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    infos, obs = [], []
    for _ in range(n):
        o, _, _, _, info = env.step(gains_to_action(gains))
        infos.append(info)
        obs.append(o)
    env.close()
    return infos, obs


def test_paper_gains_read_monotone_although_they_wiggle_at_the_floor():
    infos, obs = run(PAPER_GAINS, 40)
    e = np.array([i["e_max"] for i in infos])
    tol = 2 * gym.make(ENV_ID).unwrapped.core.reward_cfg.e_floor  # follows the env's e_floor
    rises = np.diff(e)
    assert rises.max() > 0  # real wiggles at the integration floor ...
    assert rises.max() <= tol  # ... all within the tolerance
    assert infos[-1]["monotone"] is True and infos[-1]["monotone_strict"] is False
    assert obs[-1][9] == 1.0  # observation feature 9 follows the tolerant flag


def test_a_real_rise_sets_monotone_false_from_that_trial_on():
    # Lp = 8 without Lv: e_1 = 0.248 rad after e_0 = 0.0859 (Fig. 7a's transient)
    infos, obs = run((1, 8, 8, 0), 4)
    e = [i["e_max"] for i in infos]
    assert e[1] - e[0] > 0.1  # a rise of 0.16 rad
    tol = gym.make(ENV_ID).unwrapped.core.monotone_atol  # 2e-6 or 2e-5 rad
    assert e[1] - e[0] > 1e3 * tol  # well above the tolerance
    assert [i["monotone"] for i in infos] == [True, False, False, False]
    assert [i["monotone_strict"] for i in infos] == [True, False, False, False]
    assert [o[9] for o in obs] == [1.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("kwargs", [{}, {"e_floor": 1e-5}, {"monotone_tol": 0.0},
                                    {"monotone_tol": 1e-3}])  # fmt: skip
def test_env_flag_is_is_monotone_of_the_history_with_the_env_tolerance(kwargs):
    infos, _ = run(PAPER_GAINS, 30, **kwargs)
    core = gym.make(ENV_ID, **kwargs).unwrapped.core
    expected_tol = kwargs.get("monotone_tol", MONOTONE_TOL_FACTOR * core.reward_cfg.e_floor)
    assert core.monotone_atol == expected_tol
    e = [i["e_max"] for i in infos]
    for ell, info in enumerate(infos):
        assert info["monotone"] == is_monotone(e[: ell + 1], core.monotone_atol)
        assert info["monotone_strict"] == is_monotone(e[: ell + 1])
    if kwargs.get("monotone_tol") == 0.0:  # tolerance 0 is the strict flag
        assert [i["monotone"] for i in infos] == [i["monotone_strict"] for i in infos]


@pytest.mark.parametrize("bad", [-1e-6, float("nan"), float("inf"), True, "2e-6"])
def test_monotone_tol_must_be_finite_and_non_negative(bad):
    with pytest.raises(ValueError, match="monotone_tol"):
        gym.make(ENV_ID, monotone_tol=bad)


def test_monotone_step_is_the_per_trial_form_of_is_monotone():
    rng = np.random.default_rng(0)
    e = 1e-5 * (1 + rng.standard_normal(200) * 0.1)
    for atol in (0.0, 1e-7, 2e-6):
        flag = True
        for ell in range(len(e)):
            flag = flag and monotone_step(e[ell], e[ell - 1] if ell else None, atol)
            assert flag == is_monotone(e[: ell + 1], atol)


def test_referee_and_report_use_the_env_tolerance():
    core = gym.make(ENV_ID).unwrapped.core
    assert EnvConfig.from_env_kwargs({}).floor_tol == core.monotone_atol
    assert EnvConfig.from_env_kwargs({"monotone_tol": 5e-6}).floor_tol == 5e-6
    assert EnvConfig.from_env_kwargs({"e_floor": 1e-5}).floor_tol == 2e-5
    assert MONO_ATOL == core.monotone_atol  # the report's "tol" verdict
