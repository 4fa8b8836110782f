"""The contract of TT3000ILC-v0 and Vertical2LinkILC-v0: API checks, determinism, errors,
reward, budget. The tests taking ``env_id`` run for every registered id."""

import math
import subprocess
import sys
import tracemalloc
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env, data_equivalence

import ilc_gym
from ilc_gym import DIGITAL_ENV_ID, ENV_ID, ENV_IDS, PAPER_GAINS, run_ilc
from ilc_gym.envs.ilc_env import OBS_HIGH, OBS_LOW, TT3000ILCEnv, gains_to_action
from ilc_gym.envs.reward import RewardConfig, episode_return, trial_reward

gym.register_envs(ilc_gym)
each_env = pytest.mark.parametrize("env_id", ENV_IDS)


def for_env(env_id: str, kwargs: dict) -> dict:
    """``kwargs`` as ``env_id`` takes them: the digital task measures positions only."""
    if env_id == DIGITAL_ENV_ID and "measurement_noise" in kwargs:
        kwargs = {**kwargs, "measurement_noise": [kwargs["measurement_noise"][0], 0.0]}
    return kwargs


def make_raw(env_id: str, **kwargs) -> TT3000ILCEnv:
    """The unwrapped env of ``env_id`` with the registered kwargs plus ``kwargs``."""
    return TT3000ILCEnv(**{**gym.spec(env_id).kwargs, **kwargs})


def constant_episode(env: gym.Env, gains, seed: int = 0):
    """Run one episode at constant gains; return (rewards, infos, observations)."""
    obs, _ = env.reset(seed=seed)
    action = gains_to_action(gains)
    rewards, infos, observations = [], [], [obs]
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(action)
        rewards.append(r)
        infos.append(info)
        observations.append(obs)
        done = term or trunc
    return rewards, infos, observations


# -- API checkers ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"action_mode": "increment", "initial_gains": "random"},
        {
            "mismatch_spread": 0.1,
            "torque_limits": [30, 30],
            "measurement_noise": [1e-5, 1e-4],
            "initial_state_noise": [1e-4, 1e-4],
            "load_torque_noise": 0.01,
        },
    ],
    ids=["absolute", "increment-random-start", "all-random-options"],
)
@each_env
def test_gymnasium_check_env_passes_without_warnings(env_id, kwargs):
    env = gym.make(env_id, **for_env(env_id, kwargs))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also renders every declared mode and closes twice
    env.close()


@each_env
def test_registration_works_in_a_fresh_interpreter_with_json_spec(env_id):
    code = (
        "import gymnasium as gym\n"
        f"env = gym.make('ilc_gym:{env_id}')\n"
        "assert env.spec.max_episode_steps is None, env.spec.max_episode_steps\n"
        "env.spec.to_json()\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(10,)"


# -- determinism and equality with run_ilc ------------------------------------------------
@each_env
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"action_mode": "increment", "initial_gains": "random"},
        {
            "mismatch_spread": 0.2,
            "measurement_noise": [1e-4, 1e-3],
            "load_torque_noise": 0.02,
            "initial_state_noise": [1e-3, 1e-3],
            "joint_limits": [[-2, 2], [-2, 2]],
        },
    ],
)
def test_seeded_episode_repeats_exactly(env_id, kwargs):
    def episode():
        env = gym.make(env_id, budget=8, max_episode_steps=8, **for_env(env_id, kwargs))
        env.action_space.seed(7)
        obs, _ = env.reset(seed=3)
        out = [obs]
        for _ in range(8):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            out += [obs, r, term, trunc, info]
            if term or trunc:
                break
        return out

    a, b = episode(), episode()
    assert data_equivalence(a, b, exact=True)


def test_constant_action_episode_e_max_equals_run_ilc_exactly():
    env = gym.make(ENV_ID)
    _, infos, _ = constant_episode(env, PAPER_GAINS)
    assert len(infos) == 40
    gains = infos[0]["gains"]
    np.testing.assert_allclose(gains, PAPER_GAINS, rtol=1e-7)  # float32 action round trip
    ref = run_ilc(gains, 40)
    np.testing.assert_array_equal([i["e_max"] for i in infos], ref.e_max)
    np.testing.assert_array_equal(np.stack([i["e_max_joint"] for i in infos]), ref.e_max_joint)
    assert infos[0]["e_max"] == pytest.approx(0.0859, abs=1e-4)  # known number, trial 0


# -- action errors and clipping -----------------------------------------------------------
@pytest.mark.parametrize(
    ("action", "match"),
    [
        ([np.nan, 0, 0, 0], "finite"),
        ([0, np.inf, 0, 0], "finite"),
        ([0, 0, -np.inf, 0], "finite"),
        ([0, 0, 0], "shape"),
        ([[0, 0, 0, 0]], "shape"),
        (0.5, "shape"),
    ],
)
@each_env
def test_bad_action_raises_value_error_with_clear_message(env_id, action, match):
    env = make_raw(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(np.array(action, dtype=np.float64))


def test_finite_out_of_range_action_is_clipped_and_documented():
    env = TT3000ILCEnv()
    env.reset(seed=0)
    _, r_big, _, _, info_big = env.step(np.array([5.0, 1e9, -3.0, 2.0]))
    env.reset(seed=0)
    _, r_clip, _, _, info_clip = env.step(np.array([1.0, 1.0, -1.0, 1.0]))
    np.testing.assert_array_equal(info_big["gains"], info_clip["gains"])
    np.testing.assert_array_equal(info_big["gains"], [20.0, 20.0, 0.0, 20.0])
    assert r_big == r_clip
    assert "clipped" in TT3000ILCEnv.__doc__


@each_env
def test_step_before_reset_and_after_episode_end_raises(env_id):
    env = make_raw(env_id, budget=2)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(4, np.float32))
    env.reset()
    env.step(np.zeros(4, np.float32))
    _, _, term, trunc, _ = env.step(np.zeros(4, np.float32))
    assert trunc and not term
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(4, np.float32))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"action_mode": "relative"}, "action_mode"),
        ({"budget": 0}, "budget"),
        ({"budget": 2.5}, "budget"),
        ({"friction": "viscous"}, "friction"),
        ({"w_mono": -1.0}, "w_mono"),
        ({"initial_gains": [1, 2, 3]}, "initial_gains"),
        ({"initial_gains": [1, 2, 3, 1e9]}, "initial_gains"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
@each_env
def test_bad_kwargs_raise_value_error_naming_the_parameter(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_raw(env_id, **kwargs)


# -- observation, info, returned data -------------------------------------------------------
def test_observation_holds_the_documented_features():
    env = TT3000ILCEnv(budget=40)
    obs0, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs0[:4], 0.0)
    assert obs0[8] == 0.0 and obs0[9] == 1.0
    action = gains_to_action(PAPER_GAINS)
    obs1, _, _, _, info1 = env.step(action)
    obs2, _, _, _, info2 = env.step(action)
    assert obs2.dtype == np.float32 and obs2.shape == (10,)
    assert obs2[0] == np.float32(np.log10(info2["e_max"]))
    np.testing.assert_array_equal(obs2[1:3], np.log10(info2["e_max_joint"]).astype(np.float32))
    assert obs2[3] == np.float32(np.log10(info2["e_max"]) - np.log10(info1["e_max"]))
    assert obs1[3] == 0.0  # no previous trial at l = 0
    np.testing.assert_array_equal(obs2[4:8], action)
    assert obs2[8] == np.float32(2 / 40)
    assert obs2[9] == (1.0 if info2["e_max"] <= info1["e_max"] else 0.0)
    assert set(info2) >= {"e_max", "e_max_joint", "gains", "trial", "monotone", "diverged"}
    assert type(info2["e_max"]) is float and info2["trial"] == 1
    assert info2["gains"].shape == (4,)


def test_returned_observations_and_infos_are_copies():
    env = TT3000ILCEnv()
    obs0, _ = env.reset(seed=0)
    obs1, _, _, _, info1 = env.step(np.zeros(4, np.float32))
    obs1_saved, gains_saved = obs1.copy(), info1["gains"].copy()
    obs1[:] = 123.0
    info1["gains"][:] = -1.0
    obs2, _, _, _, info2 = env.step(np.zeros(4, np.float32))
    assert obs2 is not obs1 and obs0 is not obs1
    np.testing.assert_array_equal(info2["gains"], gains_saved)
    assert obs2[8] == np.float32(2 / 40) and obs1_saved[8] == np.float32(1 / 40)


def test_budget_kwarg_sets_truncation_and_trial_fraction():
    env = gym.make(ENV_ID, budget=5, max_episode_steps=5)
    rewards, infos, observations = constant_episode(env, PAPER_GAINS)
    assert len(rewards) == 5
    assert observations[-1][8] == 1.0
    assert [i["trial"] for i in infos] == [0, 1, 2, 3, 4]


def test_render_rgb_array_draws_before_and_after_trials():
    env = TT3000ILCEnv(render_mode="rgb_array", budget=3)
    env.reset(seed=0)
    frame0 = env.render()
    env.step(gains_to_action(PAPER_GAINS))
    frame1 = env.render()
    assert frame0.dtype == np.uint8 and frame0.ndim == 3 and frame0.shape[2] == 3
    assert frame1.shape == frame0.shape
    assert not np.array_equal(frame0, frame1)  # the first trial's e and q appear


# -- increment mode ---------------------------------------------------------------------------
def test_increment_mode_starts_at_the_documented_centre_and_moves_by_scale():
    env = TT3000ILCEnv(action_mode="increment", increment_scale=0.25)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[4:8], 0.0)
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    np.testing.assert_allclose(info["gains"], 20 * math.expm1(1.5 * math.log(10)) / 999, rtol=1e-12)
    obs, _, _, _, _ = env.step(np.array([1.0, -1.0, 0.5, 4.0], np.float32))
    np.testing.assert_allclose(obs[4:8], [0.25, -0.25, 0.125, 0.25], rtol=0, atol=1e-7)
    for _ in range(6):
        obs, _, _, _, _ = env.step(np.array([1.0, -1.0, 0.0, 0.0], np.float32))
    np.testing.assert_array_equal(obs[4:6], [1.0, -1.0])  # clipped to the range


def test_increment_mode_reset_option_sets_the_initial_gains():
    env = TT3000ILCEnv(action_mode="increment")
    obs, _ = env.reset(options={"gains": PAPER_GAINS})
    np.testing.assert_array_equal(obs[4:8], gains_to_action(PAPER_GAINS))
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    np.testing.assert_allclose(info["gains"], PAPER_GAINS, rtol=1e-6)
    with pytest.raises(ValueError, match="gains"):
        env.reset(options={"gains": [1.0, -2.0, 0.0, 0.0]})


def test_random_initial_gains_come_from_the_seeded_np_random():
    env = TT3000ILCEnv(action_mode="increment", initial_gains="random")
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[4:8], c[4:8])
    expected = np.random.Generator(np.random.PCG64(11)).uniform(-1, 1, 4)
    np.testing.assert_array_equal(a[4:8], expected.astype(np.float32))


# -- reward ------------------------------------------------------------------------------------
CFG = RewardConfig()


def test_reward_strictly_decreases_as_e_max_grows():
    es = np.concatenate([[0.0], np.logspace(-9, 3, 200)])
    r = [trial_reward(float(e), None, False, CFG) for e in es]
    assert np.all(np.diff(r) < 0)
    r_prev = [trial_reward(float(e), 1e-3, False, CFG) for e in es]
    assert np.all(np.diff(r_prev) < 0)


@pytest.mark.parametrize("w_mono", [0.5, 1.0, 3.0])
def test_rise_penalty_is_proportional_to_relative_increase(w_mono):
    cfg = RewardConfig(w_mono=w_mono)
    for e_prev in (1e-4, 1e-2):
        for rel in (0.1, 0.5, 2.0):
            e = e_prev * (1 + rel)
            penalty = trial_reward(e, None, False, cfg) - trial_reward(e, e_prev, False, cfg)
            expected = w_mono * (e - e_prev) / (e_prev + cfg.e_floor)
            assert penalty == pytest.approx(expected, rel=1e-12)
    # scale-free above the floor, nearly free below it
    assert (
        trial_reward(2e-9, 1e-9, False, cfg) - trial_reward(2e-9, None, False, cfg) > -2e-3 * w_mono
    )


def test_reward_is_bounded_and_divergence_costs_the_rest_of_the_budget():
    es = np.concatenate([[0.0], np.logspace(-12, 3, 50), [1e3]])
    for e in es:
        for e_prev in (None, 0.0, 1e-9, 1e-3):
            r = trial_reward(float(e), e_prev, False, CFG)
            assert CFG.r_min <= r <= 0.0 and math.isfinite(r)
    assert trial_reward(math.nan, 1e-3, True, CFG, remaining=9) == pytest.approx(10 * CFG.r_min)


@each_env
def test_divergence_terminates_with_bounded_penalty_and_finite_observation(env_id):
    env = gym.make(env_id, divergence_bound=0.05)
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(gains_to_action((0, 0, 0, 0)))
    assert terminated is True and truncated is False
    assert info["diverged"] is True and info["monotone"] is False
    cfg = env.unwrapped.core.reward_cfg  # the env's floor (digital: one encoder count)
    assert cfg.divergence_bound == 0.05
    assert reward == pytest.approx(40 * cfg.r_min, rel=1e-12)
    assert math.isfinite(reward) and type(reward) is float
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert info["e_max"] == 0.05  # errors read as the bound, never NaN


def test_env_reward_is_trial_reward_of_the_info_and_weights_reach_it():
    env = TT3000ILCEnv(w_mono=2.5, e_floor=1e-5, rise_cap=3.0)
    cfg = RewardConfig(w_mono=2.5, e_floor=1e-5, rise_cap=3.0)
    rewards, infos, _ = constant_episode(env, (1, 8, 8, 0))
    e = np.array([i["e_max"] for i in infos])
    assert np.any(np.diff(e) > 0)  # this setting rises, so the rise term is exercised
    assert sum(rewards) == pytest.approx(episode_return(e, None, cfg), rel=1e-12)


def test_paper_gains_earn_a_higher_return_than_rejected_settings():
    env = gym.make(ENV_ID)
    returns = {
        g: sum(constant_episode(env, g)[0]) for g in [PAPER_GAINS, (2, 0, 0, 0), (1, 8, 8, 0)]
    }
    assert returns[PAPER_GAINS] > returns[(2, 0, 0, 0)] + 50  # -60 against -210
    assert returns[PAPER_GAINS] > returns[(1, 8, 8, 0)] + 50  # -60 against -170


@each_env
def test_random_steps_keep_observation_and_reward_finite_and_in_bounds(env_id):
    env = gym.make(env_id, action_mode="increment", initial_gains="random", increment_scale=1.0,
                   divergence_bound=5.0, budget=10, max_episode_steps=10)  # fmt: skip
    env.action_space.seed(0)
    env.reset(seed=0)
    kinds = set()
    for _ in range(120):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and math.isfinite(r) and type(r) is float
        assert env.observation_space.contains(obs)
        assert math.isfinite(info["e_max"]) and np.all(np.isfinite(info["e_max_joint"]))
        if term or trunc:
            kinds.add("diverged" if term else "truncated")
            env.reset()
    assert kinds == {"diverged", "truncated"}  # both episode ends were exercised


# -- soak ----------------------------------------------------------------------------------
@pytest.mark.slow
def test_soak_ten_thousand_random_steps_without_nan_crash_or_memory_growth():
    env = gym.make(ENV_ID, action_mode="increment", initial_gains="random", increment_scale=0.5)
    env.action_space.seed(0)
    env.reset(seed=0)

    def run(steps: int) -> int:
        episodes = 0
        for _ in range(steps):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            assert np.all(np.isfinite(obs)) and math.isfinite(r)
            assert np.all(obs >= OBS_LOW) and np.all(obs <= OBS_HIGH)
            if term or trunc:
                env.reset()
                episodes += 1
        return episodes

    run(1000)  # warm caches before measuring
    tracemalloc.start()
    base = tracemalloc.take_snapshot()
    episodes = run(9000)
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(base, "filename"))
    tracemalloc.stop()
    assert episodes >= 9000 // 40
    assert grown < 256 * 1024  # [bytes] well under one trial's buffers times a few dozen
