"""The batched TT3000ILC-v0: registered vector entry point, the three autoreset modes,
equality with Gymnasium's sync vector env, Gymnasium's vector wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import ilc_gym
from ilc_gym import DIGITAL_ENV_ID, ENV_ID, PAPER_GAINS, VERTICAL_ENV_ID
from ilc_gym.envs.ilc_env import TT3000ILCEnv, gains_to_action
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv

gym.register_envs(ilc_gym)

# A mix that exercises truncation (budget 5) and divergence (bound 1 rad; random
# gains near the low end of the range leave e_0 above 1 rad) within a few steps.
MIXED = {"budget": 5, "divergence_bound": 1.0, "action_mode": "increment",
         "initial_gains": "random", "increment_scale": 0.5}  # fmt: skip


def test_make_vec_uses_the_registered_batched_env_with_next_step_autoreset_by_default():
    venv = gym.make_vec(ENV_ID, num_envs=3)
    assert isinstance(venv.unwrapped, TT3000ILCVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # Gymnasium's default
    assert venv.unwrapped.limit == 40  # registered max_episode_steps reaches it
    assert venv.observation_space.shape == (3, 10)
    assert venv.action_space.shape == (3, 4)
    venv.close()


@pytest.mark.parametrize(
    ("given", "mode"),
    [(AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP), ("SameStep", AutoresetMode.SAME_STEP),
     ("same_step", AutoresetMode.SAME_STEP), ("NEXT_STEP", AutoresetMode.NEXT_STEP),
     ("Disabled", AutoresetMode.DISABLED)],
)  # fmt: skip
def test_make_vec_passes_autoreset_mode_and_the_instance_metadata_reports_it(given, mode):
    venv = gym.make_vec(ENV_ID, num_envs=2, autoreset_mode=given)
    assert venv.metadata["autoreset_mode"] is mode
    assert TT3000ILCVectorEnv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # untouched
    venv.close()
    with pytest.raises(ValueError, match="autoreset_mode"):
        TT3000ILCVectorEnv(num_envs=2, autoreset_mode="sometimes")


# Every option beyond the paper on at once: random models, eq. (1) limits that some
# random gains break, noise and load; with these seeds all four episode ends happen
# (divergence, joint limit, torque limit, budget; checked below).
OPTIONS = {"divergence_bound": 2.0, "mismatch_spread": 0.2, "torque_limits": [3.0, 3.0],
           "joint_limits": [[-0.8, 1.3], [-0.8, 1.8]], "measurement_noise": [1e-4, 1e-3],
           "initial_state_noise": [1e-3, 1e-3], "load_torque": [0.02, -0.01],
           "load_torque_noise": 0.01}  # fmt: skip
VERTICAL_OPTIONS = {**OPTIONS, "torque_limits": [25.0, 25.0]}  # gravity needs ~20 N m
# the digital task measures positions only; its own torque limits (2.5, 1.0) saturate
# (its saturated loop keeps the joints inside OPTIONS' joint limits, so none are set)
DIGITAL_OPTIONS = {**{k: v for k, v in OPTIONS.items() if k != "joint_limits"},
                   "measurement_noise": [1e-5, 0.0], "torque_limits": [2.5, 1.0],
                   "terminate_on_limit": False}  # fmt: skip
HELDOUT = {"mismatch_spread": 0.2, "mismatch_split": "heldout", "mismatch_heldout_n": 3,
           "joint_limits": [[-0.6, 1.1], [-0.6, 1.6]], "terminate_on_limit": False}  # fmt: skip


@pytest.mark.parametrize("mode", list(AutoresetMode), ids=lambda m: m.value)
@pytest.mark.parametrize(
    ("env_id", "options"),
    [
        (ENV_ID, {}),
        (ENV_ID, OPTIONS),
        (ENV_ID, HELDOUT),
        (VERTICAL_ENV_ID, VERTICAL_OPTIONS),
        (DIGITAL_ENV_ID, {}),
        (DIGITAL_ENV_ID, DIGITAL_OPTIONS),
    ],
    ids=[
        "nominal",
        "all-options",
        "heldout-count-only",
        "vertical-all-options",
        "digital",
        "digital-all-options",
    ],
)
def test_vector_env_equals_sync_vector_of_serial_envs_bit_for_bit(env_id, options, mode):
    # obs, rewards, terminated, truncated and infos (final infos too) equal, with the
    # same seeds and actions, in each autoreset mode; disabled: reset_mask after ends
    n = 4
    kw = {**MIXED, **options}
    batched = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, **kw)
    serial = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode}, **kw,
    )  # fmt: skip
    assert batched.metadata["autoreset_mode"] is serial.metadata["autoreset_mode"] is mode
    rng = np.random.default_rng(5)
    ob, ib = batched.reset(seed=9)
    os_, is_ = serial.reset(seed=9)
    np.testing.assert_array_equal(ob, os_)
    assert data_equivalence(ib, is_, exact=True)
    ends = terminations = 0
    reasons = set()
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
        if mode is AutoresetMode.DISABLED and np.any(rb[2] | rb[3]):
            mask = rb[2] | rb[3]
            with pytest.raises(ResetNeeded):
                batched.step(actions)
            ob, ib = batched.reset(options={"reset_mask": mask.copy()})
            os_, is_ = serial.reset(options={"reset_mask": mask.copy()})
            np.testing.assert_array_equal(ob, os_)
            assert data_equivalence(ib, is_, exact=True)
        for inf in (rb[4], rb[4].get("final_info", {})):
            reasons.update(r for r in inf.get("limit_violation", ()) if r is not None)
    assert terminations >= 1 and ends > terminations  # both kinds of episode end happened
    if "joint_limits" in options:  # limits were broken (terminating or only counted)
        assert reasons == ({"joint", "torque"} if "torque_limits" in options else {"joint"})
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
    venv = TT3000ILCVectorEnv(num_envs=2, budget=2, autoreset_mode=AutoresetMode.SAME_STEP)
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


def test_next_step_mode_returns_the_final_obs_then_resets_in_the_next_step():
    venv = TT3000ILCVectorEnv(num_envs=2, budget=2)
    venv.reset(seed=0)
    a = np.stack([gains_to_action(PAPER_GAINS)] * 2)
    venv.step(a)
    obs, rewards, term, trunc, info = venv.step(a)
    assert trunc.tolist() == [True, True] and "final_info" not in info
    np.testing.assert_array_equal(obs[:, 8], 1.0)  # the final observations: budget spent
    assert info["trial"].tolist() == [1, 1] and np.all(rewards < 0)
    obs, rewards, term, trunc, info = venv.step(a)  # the reset step: action ignored
    np.testing.assert_array_equal(obs[:, 8], 0.0)
    assert rewards.tolist() == [0.0, 0.0] and not (term.any() or trunc.any())
    assert info == {}  # nominal env: empty reset infos, step infos masked out
    _, _, _, _, info = venv.step(a)
    assert info["trial"].tolist() == [0, 0]  # trial 0 of the new episodes


def test_reset_mask_resets_only_the_masked_sub_envs():
    venv = TT3000ILCVectorEnv(num_envs=2, budget=3)
    venv.reset(seed=0)
    a = np.stack([gains_to_action(PAPER_GAINS)] * 2)
    obs, *_ = venv.step(a)
    obs2, _ = venv.reset(options={"reset_mask": np.array([False, True])})
    np.testing.assert_array_equal(obs2[0], obs[0])
    assert obs2[1, 8] == 0.0
    _, _, _, _, info = venv.step(a)
    assert info["trial"].tolist() == [1, 0]
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(TypeError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, True]})


def test_gymnasium_vector_observation_wrappers_run_on_the_batched_env():
    from gymnasium.wrappers.vector import (
        FlattenObservation,
        NormalizeObservation,
        RecordEpisodeStatistics,
        TransformObservation,
    )

    venv = gym.make_vec(ENV_ID, num_envs=3, budget=2, max_episode_steps=2)
    venv = NormalizeObservation(venv)
    venv = FlattenObservation(venv)
    venv = TransformObservation(venv, lambda o: np.clip(o, -5.0, 5.0))
    venv = RecordEpisodeStatistics(venv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 10) and np.isfinite(obs).all()
    a = np.stack([gains_to_action(PAPER_GAINS)] * 3)
    returns = []
    for _ in range(6):  # 2 episodes of 2 trials, each followed by its reset step
        obs, _, _, _, info = venv.step(a)
        assert obs.shape == (3, 10) and np.isfinite(obs).all()
        if "episode" in info:
            returns.append(info["episode"]["r"][info["_episode"]])
    assert len(returns) == 2 and np.all(np.concatenate(returns) < 0)
    venv.close()
    same_step = gym.make_vec(ENV_ID, num_envs=2, autoreset_mode="SameStep")
    with pytest.raises(ValueError, match="autoreset_mode"):  # Gymnasium refuses it
        NormalizeObservation(same_step)
    same_step.close()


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


def test_vector_reset_picks_held_out_models_per_sub_env_and_noise_buffers_only_when_on():
    kw = {"mismatch_spread": 0.1, "mismatch_split": "heldout", "mismatch_heldout_n": 4}
    venv = TT3000ILCVectorEnv(num_envs=2, **kw)
    _, info = venv.reset(seed=0, options={"mismatch_index": [3, 1]})
    assert info["mismatch_index"].tolist() == [3, 1] and info["_model_scale"].all()
    single = TT3000ILCEnv(**kw)
    _, info1 = single.reset(options={"mismatch_index": 1})
    np.testing.assert_array_equal(info["model_scale"][1], info1["model_scale"])
    with pytest.raises(ValueError, match="mismatch_index"):
        venv.reset(options={"mismatch_index": [0, 1, 2]})
    assert venv.run.noise.shape == (2, 0, 4)  # no noise: the kernel's empty array
    noisy = TT3000ILCVectorEnv(num_envs=2, measurement_noise=[1e-4, 0.0], n_samples=101)
    assert noisy.run.noise.shape == (2, 101, 4)


def test_envs_record_trajectories_only_to_render_them():
    # without render_mode the kernels skip the trajectories (the scores are the same bits,
    # tests/test_digital_bits.py); with it, render() draws the last trial's q
    plain = TT3000ILCVectorEnv(num_envs=2, budget=3)
    drawn = TT3000ILCVectorEnv(num_envs=2, render_mode="rgb_array", budget=3)
    for venv in (plain, drawn):
        venv.reset(seed=0)
        out = venv.step(np.zeros((2, 4)))
    assert plain.run.q.shape[1] == 0 and drawn.run.q.shape[1] == drawn.core.sim.n_samples
    np.testing.assert_array_equal(plain.run.u, drawn.run.u)
    assert np.any(drawn.run.q[0] != 0.0) and out[1].shape == (2,)
    env = gym.make("TT3000DigitalILC-v0").unwrapped
    assert env.run.q.shape[1] == 0 and env.run.y.shape[1] == 0
