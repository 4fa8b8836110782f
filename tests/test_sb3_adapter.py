"""stable-baselines3 on TT3000ILC-v0: SB3 check_env, the batched VecEnv adapter, tiny PPO."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import VecMonitor

import ilc_gym
from agents.sb3_vec import SB3BatchedVecEnv, make_sb3_vec_env
from ilc_gym import ENV_ID, PAPER_GAINS
from ilc_gym.envs.ilc_env import TT3000ILCEnv, gains_to_action
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv

gym.register_envs(ilc_gym)


@pytest.mark.parametrize("kwargs", [{}, {"action_mode": "increment"}])
def test_sb3_check_env_passes_without_warnings(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(TT3000ILCEnv(**kwargs), warn=True)
        check_env(gym.make(ENV_ID, **kwargs), warn=True)


def test_adapter_speaks_the_sb3_vecenv_api_with_terminal_observations():
    vec = make_sb3_vec_env(2, seed=0, budget=3)
    obs = vec.reset()
    assert obs.shape == (2, 10) and obs.dtype == np.float32
    a = np.stack([gains_to_action(PAPER_GAINS)] * 2)
    for step in range(3):
        obs, rewards, dones, infos = vec.step(a)
        assert rewards.shape == (2,) and dones.dtype == np.bool_ and len(infos) == 2
        assert infos[0]["trial"] == step
    assert dones.tolist() == [True, True]
    assert infos[0]["terminal_observation"][8] == 1.0  # the final observation, budget spent
    assert infos[0]["TimeLimit.truncated"] is True
    np.testing.assert_array_equal(obs[:, 8], 0.0)  # auto-reset
    vec.close()


def test_adapter_returns_the_vector_env_numbers():
    vec = make_sb3_vec_env(3, seed=4, action_mode="increment", initial_gains="random", budget=4)
    venv = TT3000ILCVectorEnv(
        num_envs=3, action_mode="increment", initial_gains="random", budget=4,
        autoreset_mode="same_step",
    )  # fmt: skip
    np.testing.assert_array_equal(vec.reset(), venv.reset(seed=4)[0])
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        obs, rewards, dones, _ = vec.step(a)
        obs_v, rew_v, term_v, trunc_v, _ = venv.step(a)
        np.testing.assert_array_equal(obs, obs_v)
        np.testing.assert_array_equal(rewards, rew_v.astype(np.float32))
        np.testing.assert_array_equal(dones, term_v | trunc_v)


def test_adapter_set_options_passes_per_env_initial_gains():
    vec = make_sb3_vec_env(2, action_mode="increment")
    vec.set_options({"gains": PAPER_GAINS})
    obs = vec.reset()
    np.testing.assert_array_equal(obs[:, 4:8], np.stack([gains_to_action(PAPER_GAINS)] * 2))


def test_ppo_trains_on_the_batched_env_without_error():
    vec = VecMonitor(make_sb3_vec_env(2, seed=0, budget=8))
    model = PPO(
        "MlpPolicy", vec, n_steps=8, batch_size=8, n_epochs=1,
        policy_kwargs={"net_arch": [16]}, seed=0, device="cpu",
    )  # fmt: skip
    model.learn(total_timesteps=64)
    assert model.num_timesteps == 64
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (2, 4) and np.all(np.abs(action) <= 1)
    assert isinstance(vec.venv, SB3BatchedVecEnv)


def test_option_info_keys_reach_sb3_infos():
    venv = make_sb3_vec_env(2, seed=0, torque_limits=[1.5, 0.6], terminate_on_limit=False)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((2, 4), np.float32))
    for info in infos:
        assert info["limit_violation"] is None
        assert info["n_torque_violations"] == 0 and info["u_peak"] > 0.5
    venv.close()


@pytest.mark.parametrize("mode", ["NextStep", "Disabled"])
def test_adapter_gives_the_same_numbers_over_any_autoreset_mode(mode):
    kw = {"action_mode": "increment", "initial_gains": "random", "budget": 3,
          "divergence_bound": 1.0, "increment_scale": 0.5}  # fmt: skip
    ref = make_sb3_vec_env(3, seed=2, **kw)  # same-step inside
    other = SB3BatchedVecEnv(TT3000ILCVectorEnv(num_envs=3, autoreset_mode=mode, **kw))
    other.seed(2)
    np.testing.assert_array_equal(ref.reset(), other.reset())
    rng = np.random.default_rng(3)
    n_done = 0
    for _ in range(8):
        a = rng.uniform(-1, 1, (3, 4)).astype(np.float32)
        out_ref, out = ref.step(a), other.step(a)
        for x_ref, x in zip(out_ref[:3], out[:3], strict=True):
            np.testing.assert_array_equal(x_ref, x)
        for d_ref, d in zip(out_ref[3], out[3], strict=True):
            assert d_ref.keys() == d.keys()
            for key in d_ref:
                np.testing.assert_array_equal(d_ref[key], d[key])
        n_done += int(out[2].sum())
    assert n_done >= 3  # episodes ended (budget and divergence) and were reset
    ref.close()
    other.close()
