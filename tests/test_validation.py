"""Every numeric setting is range-checked in one place (``ilc_gym.common.validate``).

A table of bad inputs must each raise ValueError or TypeError naming the parameter;
every accepted extreme setting must keep obs, reward and info finite.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from ilc_gym import ENV_ID, GainSpace, ILCSimulator, gains_to_action, run_ilc
from ilc_gym.common.validate import ENV_RANGES, ParameterTypeError, check_int, check_real
from ilc_gym.envs.ilc_env import TT3000ILCEnv
from ilc_gym.envs.reward import RewardConfig

FAST = {"n_samples": 101}

#: for each scalar env kwarg: values that must be refused
_BAD_SCALARS = {
    "budget": [0, -1, 2.5, True, "40", None, 10**7, np.float64(3.0)],
    "n_samples": [5, 0, 101.0, True, "101", 10**8],
    "friction_eps": [0.0, -1.0, math.nan, math.inf, 1e-300, 1e3, True, "0.01"],
    "divergence_bound": [0.0, -1.0, 1e308, math.inf, math.nan, 1e5, False, "1e3"],
    "e_floor": [1e-310, 0.0, -1e-6, math.inf, math.nan, 2.0, True, "1e-6"],
    "w_mono": [1e308, -1.0, math.nan, math.inf, 1e4, True, "1"],
    "rise_cap": [1e308, 0.0, -1.0, math.nan, math.inf, True, "10"],
    "g_max": [1e306, 0.0, -20.0, math.inf, math.nan, True, "20"],
    "decades": [1e308, 400, 0.0, -3.0, math.nan, math.inf, True, "3"],
    "increment_scale": [0.0, -0.1, 3.0, math.nan, True, "0.1"],
    "mismatch_spread": [1.0, -0.1, math.nan, math.inf, True, "0.1"],
    "mismatch_heldout_n": [0, -1, 2.0, True, 10**6],
    "terminate_on_limit": [1, 0, "yes", None],
    "action_mode": ["foo", None, 1],
    "mismatch_split": ["test", None],
    "friction": ["foo", None],
    "operator": ["next", None],
    "coulomb_argument": ["angle"],
}
_BAD_ARRAYS = {
    "torque_limits": [
        [1.0, -1.0],
        [0.0, 1.0],
        [math.inf, 1.0],
        [math.nan, 1.0],
        [1.0],
        "x",
        [1e308, 1.0],
        [True, True],
    ],
    "joint_limits": [
        [[0.0, -1.0], [0.0, 1.0]],
        [[0.0, math.nan], [0.0, 1.0]],
        [0.0, 1.0],
        [[-1e308, 0.0], [0.0, 1.0]],
    ],
    "load_torque": [[math.nan, 0.0], [1e308, 0.0], [0.0], "x"],
    "measurement_noise": [[-1.0, 0.0], [math.nan, 0.0], [1e300, 0.0], [1.0], "x"],
    "initial_state_noise": [[-1.0, 0.0], [math.inf, 0.0], [1e300, 0.0], [0.0, 0.0, 0.0]],
    "load_torque_noise": [-1.0, math.nan, 1e300, [1.0, -1.0], True],
    "initial_gains": [[1, 8, 2], [1, 8, -2, 8], [1, 8, 2, 100], "best", [1, 8, math.nan, 8]],
    "trajectory": ["circle", 5, [[0.0, 0.0]], [[math.nan, 0.0]] * 8],
    "plant": ["nope", {"alpha": -1.0}, 5],
    "model": ["nope", {"alpha": math.nan}],
}
ENV_CASES = [(k, v) for k, vs in {**_BAD_SCALARS, **_BAD_ARRAYS}.items() for v in vs]


@pytest.mark.parametrize(("key", "value"), ENV_CASES, ids=[f"{k}={v!r}"[:60] for k, v in ENV_CASES])
def test_a_bad_env_kwarg_raises_naming_it(key, value):
    with pytest.raises((ValueError, TypeError), match=key.split("_")[0] if key in
                       ("plant", "model") else key):  # fmt: skip
        TT3000ILCEnv(**FAST, **{key: value})


def _reset(options):
    env = TT3000ILCEnv(**FAST)
    env.reset(seed=0, options=options)


def _vec_reset(options):
    env = gym.make_vec(ENV_ID, num_envs=2, **FAST)
    env.reset(seed=0, options=options)


API_CASES = [
    ("options", lambda: _reset("gains")),
    ("options", lambda: _reset([1, 8, 2, 8])),
    ("options", lambda: _reset(5)),
    ("options", lambda: _reset({"gain": [1, 8, 2, 8]})),
    ("options", lambda: _reset({"seed": 0})),
    ("options", lambda: _vec_reset("gains")),
    ("options", lambda: _vec_reset({"gain": [1, 8, 2, 8]})),
    ("gains", lambda: _reset({"gains": [1, 8, 2]})),
    ("gains", lambda: _reset({"gains": [1, 8, -2, 8]})),
    ("gains", lambda: _reset({"gains": "x"})),
    ("mismatch_index", lambda: _reset({"mismatch_index": 0})),
    ("g_max", lambda: GainSpace(g_max=1e306)),
    ("g_max", lambda: GainSpace(g_max=True)),
    ("decades", lambda: GainSpace(decades=400)),
    ("decades", lambda: GainSpace(decades=np.float64(math.nan))),
    ("e_floor", lambda: RewardConfig(e_floor=1e-310)),
    ("w_mono", lambda: RewardConfig(w_mono=1e308)),
    ("rise_cap", lambda: RewardConfig(rise_cap=1e308)),
    ("divergence_bound", lambda: RewardConfig(divergence_bound=1e308)),
    ("divergence_bound", lambda: ILCSimulator(divergence_bound=1e308)),
    ("n_samples", lambda: ILCSimulator(n_samples=True)),
    ("friction_eps", lambda: ILCSimulator(friction_eps=0)),
    ("n_trials", lambda: run_ilc((1, 8, 2, 8), 0, **FAST)),
    ("n_trials", lambda: run_ilc((1, 8, 2, 8), True, **FAST)),
    ("n_trials", lambda: run_ilc((1, 8, 2, 8), 2.0, **FAST)),
    ("gains", lambda: run_ilc((1, 8, 2, math.inf), 2, **FAST)),
    ("gains", lambda: run_ilc("1 8 2 8", 2, **FAST)),
    ("backend", lambda: run_ilc((1, 8, 2, 8), 2, backend="cuda", **FAST)),
    (
        "u",
        lambda: ILCSimulator(**FAST).trial(
            np.full((101, 2), np.nan), np.zeros((101, 2)), (1, 8, 2, 8)
        ),
    ),
    ("x0", lambda: ILCSimulator(**FAST).trial(None, None, (1, 8, 2, 8), x0=[0, 0, 0])),
    ("num_envs", lambda: gym.make_vec(ENV_ID, num_envs=0, **FAST)),
    ("max_episode_steps", lambda: ilc_gym.TT3000ILCVectorEnv(2, max_episode_steps=True)),
    ("action", lambda: _step([0.0, 0.0, math.nan, 0.0])),
    ("action", lambda: _step([0.0, 0.0])),
    ("budget", lambda: check_int(True, "budget")),
    ("x", lambda: check_real(np.bool_(True), "x")),
    ("x", lambda: check_real(1e400, "x")),
]


def _step(action):
    env = TT3000ILCEnv(**FAST)
    env.reset(seed=0)
    env.step(np.asarray(action))


@pytest.mark.parametrize(("name", "call"), API_CASES, ids=[f"{n}-{i}" for i, (n, _) in
                                                            enumerate(API_CASES)])  # fmt: skip
def test_a_bad_api_input_raises_naming_the_parameter(name, call):
    with pytest.raises((ValueError, TypeError), match=name):
        call()


def test_the_tables_hold_at_least_100_bad_inputs():
    assert len(ENV_CASES) + len(API_CASES) >= 100


def test_a_type_error_is_also_a_value_error():
    with pytest.raises(ValueError):
        TT3000ILCEnv(budget="40")
    assert issubclass(ParameterTypeError, TypeError)


def test_numpy_scalars_are_numbers_and_bools_are_not():
    env = TT3000ILCEnv(budget=np.int64(3), e_floor=np.float32(1e-6), w_mono=np.float64(2),
                       **FAST)  # fmt: skip
    assert env.budget == 3
    with pytest.raises(TypeError, match="w_mono"):
        TT3000ILCEnv(w_mono=np.bool_(True), **FAST)


def _finite(x) -> bool:
    if isinstance(x, dict):
        return all(_finite(v) for v in x.values())
    if isinstance(x, (bool, np.bool_, str)) or x is None:
        return True
    return bool(np.all(np.isfinite(np.asarray(x, dtype=np.float64))))


_EXTREMES = [
    (k, v)
    for k, r in ENV_RANGES.items()
    if k not in ("n_samples", "budget", "mismatch_heldout_n")
    for v in (r.low if not r.low_open else (r.low + 1e-300 if r.low == 0 else r.low * 1.0001),
              r.high)
] + [("budget", 1), ("budget", 1_000_000), ("n_samples", 11), ("mismatch_spread", 0.999),
     ("load_torque", [1e6, -1e6]), ("torque_limits", [1e-300, 1e6]),
     ("measurement_noise", [10.0, 10.0]), ("initial_state_noise", [10.0, 10.0]),
     ("load_torque_noise", 1e3), ("joint_limits", [[-1e3, 1e3], [-1e3, 1e3]])]  # fmt: skip


@pytest.mark.parametrize(("key", "value"), _EXTREMES, ids=[f"{k}={v}" for k, v in _EXTREMES])
def test_an_accepted_extreme_setting_keeps_everything_finite(key, value):
    kw = {**FAST, "budget": 4, key: value}
    env = TT3000ILCEnv(**kw)
    for gains in ((0, 0, 0, 0), None, (1, 8, 2, 8)):
        obs, info = env.reset(seed=0)
        assert _finite(obs) and _finite(info)
        for _ in range(4):  # at most 4 trials (budget=1e6 is checked on its first ones)
            a = np.ones(4, np.float32) if gains is None else gains_to_action(
                np.minimum(gains, env.core.space.g_max), env.core.space)  # fmt: skip
            obs, reward, terminated, truncated, info = env.step(a)
            assert math.isfinite(reward) and _finite(obs) and _finite(info), (key, value, info)
            assert env.observation_space.contains(obs)
            if terminated or truncated:
                break


# -- consistency ----------------------------------------------------------------------------
def test_a_trial_after_a_divergence_has_fixed_outputs():
    sim = ILCSimulator(divergence_bound=0.01, **FAST)  # e_0 = 0.086 rad: every trial diverges
    u = np.full((101, 2), 0.1)
    w = np.zeros((101, 2))
    outs = [sim.trial(u, w, (1, 8, 2, 8)) for _ in range(3)]
    for res, q, u_nx, w_nx in outs:
        assert res.diverged and res.e_max == 0.01
        np.testing.assert_array_equal(u_nx, u)
        np.testing.assert_array_equal(w_nx, w)
        assert np.all(np.isfinite(q))
        np.testing.assert_array_equal(q, outs[0][1])


def test_make_and_make_vec_agree_on_a_diverged_last_trial():
    env = gym.make(ENV_ID, budget=2)
    env.reset(seed=0)
    a = gains_to_action((0, 0, 20, 20))
    env.step(a)
    _, _, term, trunc, info = env.step(a)
    assert info["diverged"] and (term, trunc) == (True, False)
    venv = gym.make_vec(ENV_ID, num_envs=2, budget=2)
    venv.reset(seed=0)
    venv.step(np.stack([a, a]))
    _, _, vterm, vtrunc, _ = venv.step(np.stack([a, a]))
    assert vterm.tolist() == [True, True] and vtrunc.tolist() == [False, False]
    # with an explicit time limit both follow Gymnasium's TimeLimit rule alike
    env = gym.make(ENV_ID, budget=2, max_episode_steps=2)
    env.reset(seed=0)
    env.step(a)
    _, _, term, trunc, _ = env.step(a)
    venv = gym.make_vec(ENV_ID, num_envs=2, budget=2, max_episode_steps=2)
    venv.reset(seed=0)
    venv.step(np.stack([a, a]))
    _, _, vterm, vtrunc, _ = venv.step(np.stack([a, a]))
    assert (term, trunc) == (True, True) and vterm.tolist() == [True] * 2
    assert vtrunc.tolist() == [True] * 2


def test_the_budget_is_the_episode_length_of_gym_make():
    env = gym.make(ENV_ID, budget=80, n_samples=101)
    obs, _ = env.reset(seed=0)
    n = 0
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(gains_to_action((1, 8, 2, 8)))
        n += 1
        done = term or trunc
    assert n == 80 and trunc and obs[8] == 1.0
