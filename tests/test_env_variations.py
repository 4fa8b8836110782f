"""Env options beyond the paper (issue 6): mismatch, eq. (1) limits, noise, load, trajectories."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from ilc_gym import ENV_ID, PAPER_GAINS, TT3000_ESTIMATED, VERTICAL_ENV_ID, ILCSimulator, run_ilc
from ilc_gym.envs.ilc_env import TT3000ILCEnv, gains_to_action
from ilc_gym.envs.reward import RewardConfig
from ilc_gym.physics.mismatch import draw_model, heldout_models

gym.register_envs(ilc_gym)
PAPER_ACTION = gains_to_action(PAPER_GAINS)
NOMINAL_KEYS = {"e_max", "e_max_joint", "e_rms", "gains", "trial", "monotone", "monotone_strict",
                "diverged"}  # fmt: skip


def episode(env: gym.Env, steps: int, seed: int | None = 0, options=None):
    """(reset info, [(reward, terminated, truncated, info), ...]) at the paper's gains."""
    _, info0 = env.reset(seed=seed, options=options)
    out = []
    for _ in range(steps):
        _, r, term, trunc, info = env.step(PAPER_ACTION)
        out.append((r, term, trunc, info))
        if term or trunc:
            break
    return info0, out


def e_of(steps) -> np.ndarray:
    return np.array([s[3]["e_max"] for s in steps])


# -- mismatch randomization -------------------------------------------------------------
def test_mismatch_draws_differ_across_resets_and_repeat_by_seed():
    env = TT3000ILCEnv(mismatch_spread=0.2, budget=3)
    scales = [env.reset(seed=1)[1]["model_scale"], env.reset()[1]["model_scale"]]
    again = env.reset(seed=1)[1]["model_scale"]
    assert not np.array_equal(scales[0], scales[1])  # a fresh model every episode
    np.testing.assert_array_equal(scales[0], again)  # same seed, same model
    for s in scales:
        assert np.all(np.abs(s - 1.0) <= 0.2 + 1e-12)
        np.testing.assert_array_equal(s[7:], 1.0)  # g1 = g2 = 0 for the SCARA: factor 1


def test_mismatch_model_is_draw_model_from_the_seeded_rng_and_reaches_the_kernel():
    env = TT3000ILCEnv(mismatch_spread=0.15, budget=4)
    _, steps = episode(env, 4, seed=5)
    drawn = draw_model(TT3000_ESTIMATED, 0.15, np.random.default_rng(5))
    ref = run_ilc(steps[0][3]["gains"], 4, model=drawn)
    np.testing.assert_array_equal(e_of(steps), ref.e_max)
    assert not np.array_equal(ref.e_max, run_ilc(steps[0][3]["gains"], 4).e_max)
    expected = np.r_[drawn.as_array()[:7] / TT3000_ESTIMATED.as_array()[:7], 1.0, 1.0]
    np.testing.assert_allclose(steps[-1][3]["model_scale"], expected, rtol=1e-15)


def test_heldout_split_uses_the_fixed_set_whatever_the_seed():
    base = TT3000_ESTIMATED.as_array()[:7]
    held = [np.r_[p.as_array()[:7] / base, 1, 1] for p in heldout_models(TT3000_ESTIMATED, 0.1, 5)]
    env = TT3000ILCEnv(mismatch_spread=0.1, mismatch_split="heldout", mismatch_heldout_n=5)
    seen = set()
    for seed in range(12):
        info = env.reset(seed=seed)[1]
        k = info["mismatch_index"]
        np.testing.assert_allclose(info["model_scale"], held[k], rtol=1e-15)
        seen.add(k)
    assert len(seen) >= 3  # the index is drawn by np_random
    info = env.reset(seed=0, options={"mismatch_index": 3})[1]
    assert info["mismatch_index"] == 3
    np.testing.assert_allclose(info["model_scale"], held[3], rtol=1e-15)
    train = TT3000ILCEnv(mismatch_spread=0.1)
    for seed in range(5):  # training draws never hit the held-out set
        s = train.reset(seed=seed)[1]["model_scale"]
        assert all(not np.allclose(s, h, rtol=1e-12) for h in held)


def test_nominal_env_has_no_option_infos_and_the_paper_numbers():
    env = TT3000ILCEnv(budget=2)
    info0, steps = episode(env, 2)
    assert info0 == {} and set(steps[0][3]) == NOMINAL_KEYS
    np.testing.assert_array_equal(e_of(steps), run_ilc(steps[0][3]["gains"], 2).e_max)


# -- physical limits, eq. (1) --------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        ({"joint_limits": [[-0.1, 0.45], [-0.1, 1.1]]}, "joint"),  # q_d reaches 0.5 and 1 rad
        ({"torque_limits": [0.5, 0.5]}, "torque"),  # paper gains request 1.18 N m
    ],
)
def test_limit_violation_terminates_with_reason_and_bounded_penalty(kwargs, reason):
    env = gym.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(PAPER_ACTION)
    assert terminated is True and truncated is False
    assert info["limit_violation"] == reason and info["diverged"] is False
    key = f"n_{reason}_violations"
    assert info[key] > 0 and info[f"{key}_total"] == info[key]
    assert reward == pytest.approx(40 * RewardConfig().r_min, rel=1e-12)  # divergence penalty
    assert math.isfinite(info["e_max"]) and np.all(np.isfinite(obs))
    assert env.observation_space.contains(obs)


def test_terminate_on_limit_false_only_counts_and_torque_still_saturates():
    limits = [0.8, 0.3]
    env = TT3000ILCEnv(torque_limits=limits, terminate_on_limit=False, budget=6)
    _, steps = episode(env, 6)
    assert len(steps) == 6 and not any(s[1] for s in steps)
    ref = run_ilc(steps[0][3]["gains"], 6, torque_limits=limits)
    np.testing.assert_array_equal(e_of(steps), ref.e_max)  # the saturated run
    assert not np.array_equal(ref.e_max, run_ilc(steps[0][3]["gains"], 6).e_max)
    counts = np.array([s[3]["n_torque_violations"] for s in steps])
    np.testing.assert_array_equal(counts, ref.n_torque_violations)
    assert counts[0] > 0 and steps[0][3]["limit_violation"] == "torque"
    np.testing.assert_array_equal(
        [s[3]["n_torque_violations_total"] for s in steps], np.cumsum(counts)
    )
    env.reset()
    assert env.step(PAPER_ACTION)[4]["n_torque_violations_total"] == counts[0]  # per episode


def test_limits_within_reach_change_nothing():
    env = TT3000ILCEnv(torque_limits=[50, 50], joint_limits=[[-3, 3], [-3, 3]], budget=3)
    _, steps = episode(env, 3)
    np.testing.assert_array_equal(e_of(steps), run_ilc(steps[0][3]["gains"], 3).e_max)
    assert all(s[3]["limit_violation"] is None for s in steps)
    assert 1.0 < steps[0][3]["u_peak"] < 1.3  # [N m] trial 0 at the paper's gains


# -- noise and disturbances --------------------------------------------------------------------
def test_measurement_noise_is_fresh_each_trial_seeded_and_as_documented():
    kw = {"measurement_noise": [1e-4, 1e-3], "budget": 3}
    a = e_of(episode(TT3000ILCEnv(**kw), 3, seed=2)[1])
    b = e_of(episode(TT3000ILCEnv(**kw), 3, seed=2)[1])
    c = e_of(episode(TT3000ILCEnv(**kw), 3, seed=3)[1])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    nominal = e_of(episode(TT3000ILCEnv(budget=3), 3)[1])
    assert not np.array_equal(a, nominal)
    np.testing.assert_allclose(a[0], nominal[0], rtol=0.05)  # small noise, small effect
    sim = ILCSimulator()
    noise = np.random.default_rng(2).standard_normal((sim.n_samples, 4)) * [1e-4, 1e-4, 1e-3, 1e-3]
    u0 = sim.zero_feedforward()
    res, *_ = sim.trial(u0, u0, TT3000ILCEnv().core.space.to_gains(PAPER_ACTION), noise=noise)
    assert a[0] == res.e_max  # Gaussian (q, dq) noise from the env's RNG, as the kernel takes it


def test_initial_state_noise_offsets_every_trial_differently():
    env = TT3000ILCEnv(initial_state_noise=[1e-2, 1e-2], budget=4)
    _, steps = episode(env, 4, seed=0)
    x0 = np.stack([s[3]["x0"] for s in steps])
    q_d0 = env.core.sim.x0
    assert np.all(np.abs(x0 - q_d0) > 0) and np.all(np.abs(x0 - q_d0) < 0.06)  # 6 sigma
    assert len({tuple(x) for x in x0}) == 4  # non-repeating
    _, again = episode(env, 4, seed=0)
    np.testing.assert_array_equal(e_of(steps), e_of(again))
    assert not np.array_equal(e_of(steps), e_of(episode(TT3000ILCEnv(budget=4), 4)[1]))


def test_constant_load_equals_the_simulator_and_load_noise_varies_per_trial():
    env = TT3000ILCEnv(load_torque=[0.1, -0.05], budget=3)
    _, steps = episode(env, 3)
    ref = run_ilc(steps[0][3]["gains"], 3, load_torque=[0.1, -0.05])
    np.testing.assert_array_equal(e_of(steps), ref.e_max)
    assert steps[0][3]["e_max"] > 0.2  # an unmodelled load is a large first-trial error
    noisy = TT3000ILCEnv(load_torque=[0.1, -0.05], load_torque_noise=0.02, budget=3)
    _, steps = episode(noisy, 3, seed=4)
    loads = np.stack([s[3]["load_torque"] for s in steps])
    assert len({tuple(x) for x in loads}) == 3
    assert np.all(np.abs(loads - [0.1, -0.05]) < 0.12)  # 6 sigma
    assert np.array_equal(e_of(steps), e_of(episode(noisy, 3, seed=4)[1]))


# -- second manipulator and trajectories ------------------------------------------------------
def test_vertical_arm_env_runs_the_gravity_plant_at_the_paper_gains():
    env = gym.make(VERTICAL_ENV_ID, budget=3, max_episode_steps=3)
    _, steps = episode(env, 3)
    ref = run_ilc(
        steps[0][3]["gains"], 3, plant="vertical2link_standard", model="vertical2link_estimated"
    )
    np.testing.assert_array_equal(e_of(steps), ref.e_max)
    assert steps[0][3]["e_max"] == pytest.approx(0.3388, abs=1e-4)  # documented number
    assert steps[2][3]["e_max"] > steps[1][3]["e_max"]  # the documented rise at l = 2
    assert env.spec.kwargs["plant"] == "vertical2link_standard"


def test_trajectory_by_name_and_by_sampled_positions():
    named = TT3000ILCEnv(trajectory="point_to_point", budget=2)
    _, steps = episode(named, 2)
    g = steps[0][3]["gains"]
    np.testing.assert_array_equal(e_of(steps), run_ilc(g, 2, trajectory="point_to_point").e_max)
    t = np.linspace(0, 2 * np.pi, 25)
    samples = np.stack([0.3 * np.sin(t) ** 2, 0.6 * (1 - np.cos(t))], axis=1).tolist()
    env = gym.make(ENV_ID, trajectory=samples, budget=2, max_episode_steps=2)
    json.loads(env.spec.to_json())  # a plain list is JSON-serialisable
    _, steps = episode(env, 2)
    np.testing.assert_array_equal(e_of(steps), run_ilc(g, 2, trajectory=np.array(samples)).e_max)
    assert not np.array_equal(e_of(steps), e_of(episode(TT3000ILCEnv(budget=2), 2)[1]))


# -- bad values -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mismatch_spread": -0.1}, "mismatch_spread"),
        ({"mismatch_spread": 1.0}, "mismatch_spread"),
        ({"mismatch_spread": "0.1"}, "mismatch_spread"),
        ({"mismatch_split": "test"}, "mismatch_split"),
        ({"mismatch_heldout_n": 0}, "mismatch_heldout_n"),
        ({"torque_limits": [1.0, -1.0]}, "torque_limits"),
        ({"torque_limits": [1.0]}, "torque_limits"),
        ({"joint_limits": [[1.0, 0.0], [0.0, 1.0]]}, "joint_limits"),
        ({"joint_limits": [0.0, 1.0]}, "joint_limits"),
        ({"terminate_on_limit": "yes"}, "terminate_on_limit"),
        ({"measurement_noise": [-1e-3, 0.0]}, "measurement_noise"),
        ({"measurement_noise": 1e-3}, "measurement_noise"),
        ({"initial_state_noise": [0.0, math.nan]}, "initial_state_noise"),
        ({"load_torque": [0.1, math.inf]}, "load_torque"),
        ({"load_torque_noise": -0.1}, "load_torque_noise"),
        ({"trajectory": "circle"}, "trajectory"),
        ({"trajectory": [[0.0, 0.0], [1.0, 1.0]]}, "trajectory"),
        ({"trajectory": 3}, "trajectory"),
    ],
)
def test_bad_option_values_raise_value_error_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TT3000ILCEnv(**kwargs)


def test_mismatch_index_option_is_checked():
    env = TT3000ILCEnv(mismatch_split="heldout", mismatch_spread=0.1, mismatch_heldout_n=4)
    with pytest.raises(ValueError, match="mismatch_index"):
        env.reset(options={"mismatch_index": 4})
    with pytest.raises(ValueError, match="mismatch_index"):
        TT3000ILCEnv().reset(options={"mismatch_index": 0})
