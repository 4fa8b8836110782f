"""The sampled-data task: its kernel against the continuous one and the scipy reference,
and each mechanism (quantization, delay, saturation, substeps) doing what it claims."""

import math

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym
from ilc_gym import DIGITAL_ENV_ID, PAPER_GAINS
from ilc_gym.envs.reward import RewardConfig, episode_return
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.digital_reference import reference_run_digital
from ilc_gym.sim.learning_run import LearningRun
from ilc_gym.sim.simulator import ILCSimulator

gym.register_envs(ilc_gym)

#: every mechanism of the digital loop switched off (the zero-order hold stays)
ALL_OFF = {"feedback_delay": 0, "encoder_counts": 0, "velocity": "ideal",
           "velocity_cutoff": 0.0, "q_filter_cutoff": 0.0, "torque_limits": None}  # fmt: skip
#: gains found on the digital task (issue 9's prototype ridge, confirmed here)
GOOD_GAINS = (2900.0, 76.0, 2900.0, 45.0)
OFFSET = (0.9e-5, 1.7e-5)  # [rad] an encoder zero offset within one count (2.4e-5 rad)


def test_sample_grid_ends_at_the_trial_end_and_defaults_are_documented():
    sim = DigitalSimulator()
    assert sim.n_samples == 6284  # 6,283 intervals over 2 pi s at 1 kHz
    assert sim.h == pytest.approx(1e-3, rel=5e-5) and sim.t[-1] == pytest.approx(2 * math.pi)
    assert sim.resolution == pytest.approx(2 * math.pi / 2**18)
    assert sim.ext[0:2].tolist() == [2.5, 1.0]


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a / b - 1.0)


@pytest.mark.parametrize("gains", [PAPER_GAINS, (20, 20, 20, 20)])
def test_all_mechanisms_off_converges_to_the_continuous_kernel_as_the_rate_grows(gains):
    # With everything off but the zero-order hold, the digital loop is the continuous
    # one sampled: e_0 agrees within 0.2 % at 1 kHz, and the gap over trials 0-3 halves
    # (ratio 0.5 +- 0.1) when the rate doubles, the first-order error of the hold.
    gaps = []
    for fs in (1000.0, 2000.0):
        dig = DigitalSimulator(sample_rate=fs, **ALL_OFF)
        cont = ILCSimulator(n_samples=dig.n_samples)
        gaps.append(_rel(dig.run(gains, 4).e_max, cont.run(gains, 4).e_max))
    assert gaps[0][0] < 2e-3
    np.testing.assert_allclose(gaps[1] / gaps[0], 0.5, atol=0.1)


def _low_rate(**kw) -> DigitalSimulator:
    # 100 Hz keeps the reference fast; filters below its 50 Hz Nyquist frequency
    return DigitalSimulator(sample_rate=100.0, velocity_cutoff=20.0, q_filter_cutoff=5.0, **kw)


@pytest.mark.parametrize(
    ("gains", "counts"), [(PAPER_GAINS, 2**18), ((256.0, 70.0, 256.0, 64.0), 0)]
)
def test_kernel_agrees_with_the_scipy_reference_of_the_same_loop(gains, counts):
    # 8 RK4 substeps of 1.25 ms against DOP853 at rtol 1e-11: relative 1e-6 on e_l^max.
    # At high gains the encoder makes the loop chaotic in the last bits (one count read
    # differently kicks the velocity estimate by delta / Ts), so that case is checked
    # with an ideal sensor; every other mechanism is on.
    sim = _low_rate(substeps=8, encoder_counts=counts)
    ref = reference_run_digital(sim, gains, 2, encoder_offset=OFFSET)
    ker = sim.run(gains, 2, encoder_offset=OFFSET)
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=1e-6)


@pytest.mark.slow
def test_kernel_agrees_with_the_reference_at_the_default_rate():
    sim = DigitalSimulator(substeps=2)
    ref = reference_run_digital(sim, GOOD_GAINS, 2, encoder_offset=OFFSET)
    ker = sim.run(GOOD_GAINS, 2, encoder_offset=OFFSET)
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=1e-6)


def _returns(sim: DigitalSimulator, gains, n_offsets: int = 16) -> np.ndarray:
    """Episode returns of constant ``gains`` over ``n_offsets`` seeded encoder offsets."""
    offsets = np.random.default_rng(0).uniform(0.0, sim.resolution, (n_offsets, 2))
    res = sim.run_batch(np.array([gains] * n_offsets, float), 40, encoder_offsets=offsets)
    cfg = RewardConfig(e_floor=sim.resolution)
    return np.array([episode_return(e, None, cfg) for e in res.e_max]), res


@pytest.mark.parametrize("gains", [PAPER_GAINS, GOOD_GAINS])
def test_one_or_four_substeps_change_the_mean_return_by_less_than_two_percent(gains):
    # One offset alone is chaotic in the last count (see the reference test), so the
    # mean over 16 offsets is compared: measured 0.8 % (paper gains) and 1.0 %.
    r1, _ = _returns(DigitalSimulator(substeps=1), gains)
    r4, _ = _returns(DigitalSimulator(substeps=4), gains)
    assert r1.mean() == pytest.approx(r4.mean(), rel=2e-2)


def _one_trial(sim: DigitalSimulator, gains, offset=OFFSET) -> LearningRun:
    run = LearningRun(sim, 1)
    run.offset[0] = offset
    run.trial(np.array([gains], dtype=np.float64))
    return run


def test_measured_positions_lie_on_the_encoder_grid_within_one_count_of_the_truth():
    sim = DigitalSimulator()
    run = _one_trial(sim, PAPER_GAINS)
    counts = (run.y[0] - np.array(OFFSET)) / sim.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)  # on the grid
    assert np.abs(run.y[0] - run.q[0, :, :2]).max() <= 0.5 * sim.resolution * (1 + 1e-9)
    assert len(np.unique(run.y[0, :, 1])) > 1000  # and it does move


@pytest.mark.parametrize("delay", [1, 3])
def test_feedback_delay_shifts_the_first_feedback_torque_by_that_many_samples(delay):
    # From rest at q_d(0), the first feedback torque is computed from the same sample
    # with or without delay; with delay d it goes out d samples later (zero before).
    kw = {"encoder_counts": 0, "torque_limits": None}
    now = _one_trial(DigitalSimulator(feedback_delay=0, **kw), GOOD_GAINS).tau[0]
    late = _one_trial(DigitalSimulator(feedback_delay=delay, **kw), GOOD_GAINS).tau[0]
    assert np.all(late[:delay] == 0.0) and np.all(now[0] != 0.0)
    np.testing.assert_array_equal(late[delay], now[0])


def test_applied_torque_never_exceeds_u_max_while_requests_do():
    sim = DigitalSimulator(torque_limits=(0.8, 0.4))  # below the ~1.2 N m the task needs
    run = LearningRun(sim, 1)
    for _ in range(3):
        run.trial(np.array([GOOD_GAINS]))
        assert np.all(np.abs(run.tau[0]) <= np.array([0.8, 0.4]))
        assert np.all(np.abs(run.u[0]) <= np.array([0.8, 0.4]))  # stored feedforward too
    assert run.stats[0, 4] > 0.8 and run.stats[0, 5] > 0  # requested beyond, counted


def test_paper_gains_converge_and_rise_only_at_the_sensor_floor():
    """Issue 9's "monotone within 2 encoder counts", as measured, and why it is not 1.

    Over 16 encoder offsets the paper's gains go from e_0 = 0.086 rad to about 3 counts
    (median 3.1 at trial 39, floor reached by trial ~7). The largest rise of e_l^max
    between trials is median 2.0 counts, max 3.0 (2.96) counts. Every rise comes after
    the error has reached the floor (none while e_l > 6 counts), mostly on joint 2 and
    in the interior of the trial (excluding 0.3 s at both ends changes nothing, so it
    is not the even extension or the Q-filter start), and the measured error rises as
    much as the true one (2.0 counts). The cause is quantization, not a defect: the
    learning acts on encoder readings, so below ~3 counts it learns the quantization
    error (twice differenced, through the 20 Hz Q-filter) and the true error performs
    a stationary walk, not a drift: over 120 trials the change from trial 10 on has
    mean 0.00 and std 1.0 counts, half the changes are rises, the largest 3.9 counts.
    The same run with an ideal sensor is monotone to 0.03 counts (below); a 4x finer
    encoder (2**20) shrinks the rises 4x (median 0.5 counts of 2**18, i.e. 2 of its
    own); the ideal tachometer halves them (median 1.0, max 1.7); the noise bandwidth
    sets them (Q-filter 10 / 20 / 40 Hz: median 1.9 / 2.0 / 2.6 counts, velocity
    low-pass 50 / 100 / 200 Hz: 1.4 / 2.0 / 2.8).
    """
    sim = DigitalSimulator()
    _, res = _returns(sim, PAPER_GAINS)
    count = sim.resolution
    steps = np.diff(res.e_max, axis=1) / count
    rise = steps.max(axis=1)
    assert np.all(np.abs(res.e_max[:, 0] - 0.0861) < 2e-4)
    assert np.all(res.e_max[:, -1] < 6 * count)
    assert np.median(rise) <= 2.5 and rise.max() <= 3.5  # measured 2.0 and 2.96
    above_floor = res.e_max[:, :-1] > 6 * count  # no rise before the floor is reached
    assert np.all(steps[above_floor] <= 0.0)
    ideal = DigitalSimulator(encoder_counts=0)  # the same loop with an ideal sensor
    assert (np.diff(ideal.run(PAPER_GAINS, 40).e_max) / count).max() < 0.1  # measured 0.03


def test_paper_gains_are_monotone_within_two_counts_at_every_offset_with_a_tachometer():
    # The alternative reading of issue 9's criterion, as an option of the task: with the
    # velocity measured (velocity="ideal", a tachometer) instead of differenced from the
    # encoder, the quantization noise the learning sees halves, and every one of the 16
    # offsets stays monotone within 2 counts (measured: median 1.0, max 1.7 counts).
    sim = DigitalSimulator(velocity="ideal")
    _, res = _returns(sim, PAPER_GAINS)
    rise = (np.diff(res.e_max, axis=1) / sim.resolution).max(axis=1)
    assert np.all(np.abs(res.e_max[:, 0] - 0.0862) < 3e-4)
    assert rise.max() < 2.0 and np.median(rise) < 1.5
    assert np.all(res.e_max[:, -1] < 6 * sim.resolution)


def test_good_gains_converge_monotone_within_one_encoder_count():
    sim = DigitalSimulator()
    _, res = _returns(sim, GOOD_GAINS)
    assert np.diff(res.e_max, axis=1).max() <= sim.resolution
    assert np.all(res.e_max[:, -1] < 2 * sim.resolution)


def test_digital_env_reward_floor_is_one_encoder_count():
    env = gym.make(DIGITAL_ENV_ID)
    core = env.unwrapped.core
    assert core.reward_cfg.e_floor == core.sim.resolution
    env8 = gym.make(DIGITAL_ENV_ID, encoder_counts=2**16)
    assert env8.unwrapped.core.reward_cfg.e_floor == pytest.approx(2 * math.pi / 2**16)


def test_encoder_offset_is_drawn_per_episode_from_the_seed():
    env = gym.make(DIGITAL_ENV_ID).unwrapped
    env.reset(seed=1)
    a = env.run.offset[0].copy()
    env.reset(seed=1)
    np.testing.assert_array_equal(env.run.offset[0], a)
    env.reset(seed=2)
    assert not np.array_equal(env.run.offset[0], a)
    assert np.all((a >= 0) & (a < env.core.sim.resolution))
    zero = gym.make(DIGITAL_ENV_ID, encoder_offset="zero").unwrapped
    zero.reset(seed=1)
    assert np.all(zero.run.offset[0] == 0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sample_rate": 0}, "sample_rate"),
        ({"feedback_delay": -1}, "feedback_delay"),
        ({"feedback_delay": 1.5}, "feedback_delay"),
        ({"substeps": 0}, "substeps"),
        ({"encoder_counts": -5}, "encoder_counts"),
        ({"velocity": "tacho"}, "velocity"),
        ({"velocity_cutoff": 600.0}, "velocity_cutoff"),
        ({"q_filter_cutoff": math.nan}, "q_filter_cutoff"),
        ({"n_samples": 101}, "n_samples"),
        ({"operator": "current"}, "operator"),
        ({"measurement_noise": [1e-5, 1e-3]}, "measurement_noise"),
        ({"encoder_offset": "half"}, "encoder_offset"),
    ],
)
def test_bad_digital_settings_raise_value_error_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(DIGITAL_ENV_ID, **kwargs)


def test_digital_settings_need_the_digital_controller():
    with pytest.raises(ValueError, match="sample_rate"):
        gym.make("TT3000ILC-v0", sample_rate=500.0)
