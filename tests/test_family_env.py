"""The ``robot_family`` env option of both tasks: fixed held-out draws, training draws
that never are held-out ones, seeded and independent sub-envs, bit-identical batches."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ilc_gym  # noqa: F401  (registers the env ids)
from agents.tuners.budget import BudgetedEnv
from ilc_gym.envs.vector_env import TT3000ILCVectorEnv
from ilc_gym.physics import family
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.simulator import ILCSimulator

DIGITAL = "TT3000DigitalILC-v0"
V0 = "TT3000ILC-v0"
#: the nominal digital task's best constant gains (README, sensitivity table)
BEST = (3700.0, 107.0, 4000.0, 43.0)


def _action(env, gains=BEST):
    return env.unwrapped.core.space.to_action(gains)


def test_no_family_adds_no_info_and_keeps_the_nominal_robot():
    env = gym.make(DIGITAL, budget=2)
    _, info = env.reset(seed=0)
    assert "robot" not in info
    _, _, _, _, info = env.step(_action(env))
    assert "robot" not in info and env.unwrapped.core.robot is None


@pytest.mark.parametrize("env_id", [DIGITAL, V0])
def test_heldout_env_is_the_fixed_heldout_draw(env_id):
    for i in (0, 5):
        a = gym.make(env_id, robot_family="heldout", heldout_index=i)
        _, info_a = a.reset(seed=0)
        _, info_b = gym.make(env_id, robot_family="heldout", heldout_index=i).reset(seed=123)
        assert info_a["robot"] == info_b["robot"] == family.heldout_draw(i)
        assert info_a["heldout_index"] == i and info_a["robot"].heldout
        sim = a.unwrapped.core.sim
        want = family.plant_params(family.heldout_draw(i))
        np.testing.assert_array_equal(sim.plant.params.as_array(), want.as_array())
        assert sim.trajectory.duration == pytest.approx(2 * np.pi / info_a["robot"].speed_scale)
        if env_id == DIGITAL:
            assert isinstance(sim, DigitalSimulator)
            assert sim.encoder_counts == info_a["robot"].encoder_counts
            assert sim.feedback_delay == info_a["robot"].delay_samples
        else:  # v0 ignores the digital draws
            assert type(sim) is ILCSimulator


def test_training_resets_never_produce_a_heldout_draw():
    held = {d.values() for d in family.heldout_draws()}
    held_keys = {d.key for d in family.heldout_draws()}
    env = gym.make(V0, robot_family="train", budget=1)
    seen = set()
    for seed in range(150):
        _, info = env.reset(seed=seed)
        for _ in range(2):  # a seeded reset and a continuing one
            d = info["robot"]
            assert not d.heldout and d.key not in held_keys and d.values() not in held
            seen.add(d.key)
            _, info = env.reset()
    assert len(seen) == 300  # every reset a new robot


def test_same_seed_gives_the_same_robot_and_other_seeds_other_robots():
    env = gym.make(DIGITAL, robot_family="train", budget=1)
    a = env.reset(seed=7)[1]["robot"]
    b = env.reset(seed=8)[1]["robot"]
    assert env.reset(seed=7)[1]["robot"] == a != b


def test_vector_subenvs_draw_independently_and_deterministically_from_the_seed():
    venv = TT3000ILCVectorEnv(4, controller="digital", robot_family="train", budget=1)
    _, info = venv.reset(seed=10)
    robots = list(info["robot"])
    assert info["_robot"].all() and len({r.key for r in robots}) == 4
    for i, r in enumerate(robots):  # sub-env i is the single env seeded 10 + i
        assert gym.make(DIGITAL, robot_family="train").reset(seed=10 + i)[1]["robot"] == r
    assert list(venv.reset(seed=10)[1]["robot"]) == robots
    assert [r.key for r in venv.reset(seed=11)[1]["robot"]][:3] == [r.key for r in robots[1:]]


@pytest.mark.parametrize("env_id", [DIGITAL, V0])
def test_vector_env_gives_the_serial_envs_numbers_bit_for_bit(env_id):
    n, budget, seed = 3, 3, 4
    kw = {"robot_family": "train", "budget": budget}
    venv = gym.make_vec(env_id, num_envs=n, autoreset_mode="SameStep", **kw)
    obs_v, _ = venv.reset(seed=seed)
    single = [gym.make(env_id, **kw) for _ in range(n)]
    obs_s = [e.reset(seed=seed + i)[0] for i, e in enumerate(single)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    gains = np.array([BEST, (1000.0, 80.0, 1000.0, 40.0), (300.0, 30.0, 300.0, 10.0)])
    if env_id == V0:
        gains = np.array([(1, 8, 2, 8), (5, 10, 5, 10), (0.5, 3, 1, 3)], dtype=float)
    space = single[0].unwrapped.core.space
    actions = np.stack([space.to_action(g) for g in gains])
    for _ in range(budget + 1):  # same-step: the last trial resets to new robots
        obs_v, r_v, te_v, tr_v, info_v = venv.step(actions)
        for i, e in enumerate(single):
            o, r, te, tr, info = e.step(actions[i])
            assert r_v[i] == r and te_v[i] == te and tr_v[i] == tr
            if te or tr:
                np.testing.assert_array_equal(info_v["final_obs"][i], o)
                o, reset_info = e.reset()
                assert info_v["robot"][i] == reset_info["robot"] != info["robot"]
            else:
                assert info_v["robot"][i] == info["robot"]
                assert info_v["e_max"][i] == info["e_max"]
            np.testing.assert_array_equal(obs_v[i], o)


def test_budgeted_env_runs_a_heldout_draw_as_the_single_env_does():
    kw = {"env_id": DIGITAL, "robot_family": "heldout", "heldout_index": 2, "budget": 2}
    with BudgetedEnv(kw, budget=4, seed=0) as benv:
        ep, entries = benv.evaluate(np.array([BEST, (500.0, 50.0, 500.0, 20.0)]))
    env = gym.make(DIGITAL, robot_family="heldout", heldout_index=2, budget=2)
    env.reset(seed=entries[0]["episode_seed"])
    ret = sum(env.step(_action(env))[1] for _ in range(2))
    assert ret == ep.returns[0]


def test_the_reward_floor_does_not_move_with_the_robots_encoder():
    nominal = gym.make(DIGITAL).unwrapped.core.reward_cfg.e_floor
    for i in range(6):
        env = gym.make(DIGITAL, robot_family="heldout", heldout_index=i)
        assert env.unwrapped.core.reward_cfg.e_floor == nominal  # one count of 2^18


def test_family_envs_pass_the_gymnasium_checker():
    check_env(gym.make(V0, robot_family="train", budget=2).unwrapped, skip_render_check=True)
    check_env(gym.make(DIGITAL, robot_family="heldout", heldout_index=0, budget=2).unwrapped,
              skip_render_check=True)  # fmt: skip


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_family": "test"}, "robot_family"),
        ({"robot_family": "heldout"}, "heldout_index"),
        ({"robot_family": "heldout", "heldout_index": family.DEFAULT_FAMILY.n_heldout},
         "heldout_index"),
        ({"robot_family": "heldout", "heldout_index": True}, "heldout_index"),
        ({"heldout_index": 0}, "heldout_index"),
        ({"robot_family": "train", "plant": {"alpha": 1.0}}, "plant"),
        ({"robot_family": "train", "trajectory": "point_to_point"}, "trajectory"),
        ({"robot_family": "train", "mismatch_spread": 0.1}, "mismatch_spread"),
        ({"robot_family": "train", "encoder_counts": 2**16}, "encoder_counts"),
        ({"robot_family": "train", "feedback_delay": 2}, "feedback_delay"),
        ({"robot_family": "train", "measurement_noise": [1e-6, 0.0]}, "measurement_noise"),
    ],
)  # fmt: skip
def test_bad_family_kwargs_are_refused_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(DIGITAL, **kwargs)


def test_v0_keeps_its_own_measurement_noise_option_with_the_family():
    env = gym.make(V0, robot_family="train", measurement_noise=[1e-6, 0.0], budget=1)
    env.reset(seed=0)
    env.step(_action(env, (1, 8, 2, 8)))
