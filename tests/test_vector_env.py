"""The batched TT3000ILC-v0: registered vector entry point, same-step autoreset, serial equality."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import ilc_gym
from ilc_gym import ENV_ID, PAPER_GAINS
from ilc_gym.env import TT3000ILCEnv, gains_to_action
from ilc_gym.vector_env import TT3000ILCVectorEnv

gym.register_envs(ilc_gym)

# A mix that exercises truncation (budget 5) and divergence (bound 1 rad; random
# gains near the low end of the range leave e_0 above 1 rad) within a few steps.
MIXED = {"budget": 5, "divergence_bound": 1.0, "action_mode": "increment",
         "initial_gains": "random", "increment_scale": 0.5}  # fmt: skip


def test_make_vec_uses_the_registered_batched_env_with_same_step_autoreset():
    venv = gym.make_vec(ENV_ID, num_envs=3)
    assert isinstance(venv.unwrapped, TT3000ILCVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert venv.unwrapped.limit == 40  # registered max_episode_steps reaches it
    assert venv.observation_space.shape == (3, 10)
    assert venv.action_space.shape == (3, 4)
    venv.close()


def test_vector_env_equals_sync_vector_of_serial_envs_bit_for_bit():
    n = 4
    batched = gym.make_vec(ENV_ID, num_envs=n, **MIXED)
    serial = gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **MIXED,
    )  # fmt: skip
    rng = np.random.default_rng(5)
    ob, ib = batched.reset(seed=9)
    os_, is_ = serial.reset(seed=9)
    np.testing.assert_array_equal(ob, os_)
    assert data_equivalence(ib, is_, exact=True)
    ends = terminations = 0
    for _ in range(14):
        actions = rng.uniform(-1.2, 1.2, size=(n, 4)).astype(np.float32)
        rb = batched.step(actions)
        rs = serial.step(actions)
        for xb, xs in zip(rb[:4], rs[:4], strict=True):
            np.testing.assert_array_equal(xb, xs)
            assert xb.dtype == xs.dtype
        assert data_equivalence(rb[4], rs[4], exact=True), (rb[4], rs[4])
        ends += int(np.sum(rb[2] | rb[3]))
        terminations += int(np.sum(rb[2]))
    assert terminations >= 1 and ends > terminations  # both kinds of episode end happened
    batched.close()
    serial.close()


def test_vector_env_equals_n_single_envs_stepped_by_hand():
    n, budget = 3, 6
    venv = TT3000ILCVectorEnv(num_envs=n, budget=budget)
    envs = [TT3000ILCEnv(budget=budget) for _ in range(n)]
    gains = [PAPER_GAINS, (2, 0, 0, 0), (1, 8, 8, 0)]
    actions = np.stack([gains_to_action(g) for g in gains])
    obs_v, _ = venv.reset(seed=0)
    for i, env in enumerate(envs):
        np.testing.assert_array_equal(env.reset(seed=i)[0], obs_v[i])
    for _ in range(budget - 1):
        obs_v, r_v, _, _, info_v = venv.step(actions)
        for i, env in enumerate(envs):
            obs, r, _, _, info = env.step(actions[i])
            np.testing.assert_array_equal(obs, obs_v[i])
            assert r == r_v[i] and info["e_max"] == info_v["e_max"][i]
            np.testing.assert_array_equal(info["gains"], info_v["gains"][i])


def test_episode_end_reports_final_obs_and_info_and_resets_in_the_same_step():
    venv = TT3000ILCVectorEnv(num_envs=2, budget=2)
    venv.reset(seed=0)
    a = np.stack([gains_to_action(PAPER_GAINS)] * 2)
    venv.step(a)
    obs2, rewards, term, trunc, info = venv.step(a)
    assert trunc.tolist() == [True, True] and term.tolist() == [False, False]
    assert info["_final_obs"].tolist() == [True, True]
    assert info["final_obs"][0][8] == 1.0  # budget spent
    assert info["final_info"]["trial"].tolist() == [1, 1]
    assert "e_max" not in info  # every sub-env ended, so the live keys are absent
    np.testing.assert_array_equal(obs2[:, 8], 0.0)  # reset observations
    assert np.all(rewards < 0)


def test_reset_gains_option_accepts_one_or_per_env_gains():
    venv = TT3000ILCVectorEnv(num_envs=2, action_mode="increment")
    obs, _ = venv.reset(options={"gains": PAPER_GAINS})
    np.testing.assert_array_equal(obs[:, 4:8], np.stack([gains_to_action(PAPER_GAINS)] * 2))
    obs, _ = venv.reset(options={"gains": [PAPER_GAINS, (0, 0, 0, 0)]})
    np.testing.assert_array_equal(obs[1, 4:8], -1.0)
    with pytest.raises(ValueError, match="gains"):
        venv.reset(options={"gains": [PAPER_GAINS] * 3})


def test_vector_env_rejects_bad_actions_and_step_before_reset():
    venv = TT3000ILCVectorEnv(num_envs=2)
    with pytest.raises(ResetNeeded):
        venv.step(np.zeros((2, 4)))
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 4)))
    bad = np.zeros((2, 4))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        TT3000ILCVectorEnv(num_envs=0)


def test_vector_render_gives_one_frame_per_sub_env():
    venv = TT3000ILCVectorEnv(num_envs=2, render_mode="rgb_array", budget=3)
    venv.reset(seed=0)
    venv.step(np.zeros((2, 4)))
    frames = venv.render()
    assert len(frames) == 2 and frames[0].dtype == np.uint8 and frames[0].shape[2] == 3


def test_batched_gain_mapping_gives_the_rows_bits():
    # The vector env maps all N actions at once; the single env one row at a time.
    # np.expm1 may run SIMD code, so check that a batch and its rows agree exactly.
    core = TT3000ILCVectorEnv(num_envs=1, action_mode="increment").core
    rng = np.random.default_rng(1)
    coords = rng.uniform(-1, 1, (257, 4))
    actions = rng.uniform(-3, 3, (257, 4))
    nxt = core.next_coords(coords, actions)
    gains = core.space.to_gains(nxt)
    for i in range(257):
        np.testing.assert_array_equal(core.next_coords(coords[i], actions[i]), nxt[i])
        np.testing.assert_array_equal(core.space.to_gains(nxt[i]), gains[i])
