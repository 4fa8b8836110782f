"""The PD-P NILC trial kernel and run_ilc: physics, determinism, bad input, divergence."""

import numpy as np
import pytest

from ilc_gym import ILCSimulator, run_ilc
from ilc_gym.sim.simulator import DEFAULT_DIVERGENCE_BOUND


def test_perfect_model_tracks_exactly_in_the_first_trial():
    # estimated = standard: eq. (10)'s mismatch terms vanish, so e_0 = 0 up to RK4 error
    for friction in ("sign", "tanh"):
        res = run_ilc((1, 8, 0, 0), 1, plant="standard", model="standard", friction=friction)
        assert res.e_max[0] < 1e-8  # [rad]


def test_perfect_model_learning_update_leaves_feedforward_unchanged():
    # e ~ 0 (to RK4 accuracy) makes the eq. (2) update c = e'' + Lv e' + Lp e ~ 0
    sim = ILCSimulator(plant="standard", model="standard")
    u = sim.zero_feedforward()
    res, _, u_next, w_next = sim.trial(u, u, (1, 8, 2, 8))
    assert res.e_max < 1e-8
    np.testing.assert_allclose(u_next, u, rtol=0, atol=1e-7)  # [N m]
    np.testing.assert_array_equal(w_next, 0.0)


def test_zero_learning_gains_update_with_inertia_weighted_acceleration_error():
    # eq. (2) with Lp = Lv = 0: u_{l+1} - u_l = A_hat(q_l) (ddq_d - ddq_l); since the first
    # trial with Kp = Kv = 0 has an acceleration error, the feedforward must move.
    sim = ILCSimulator()
    u0 = sim.zero_feedforward()
    _, q, u1, _ = sim.trial(u0, u0, (0, 0, 0, 0))
    assert np.abs(u1).max() > 1e-3
    # at t = 0 the state equals q_d(0), so ddq is known in closed form from eq. (10):
    # A ddq = A_hat ddq_d + (n_hat - n) with zero velocity -> ddq_d - ddq = A^-1 (A - A_hat) ddq_d
    a = sim.plant.mass_matrix(q[0, :2])
    a_hat = sim.model.mass_matrix(q[0, :2])
    ddq_d = sim.traj[0, 2]
    expected = a_hat @ np.linalg.solve(a, (a - a_hat) @ ddq_d)
    np.testing.assert_allclose(u1[0], expected, rtol=1e-12, atol=1e-14)


def test_paper_final_gains_converge_fast():
    res = run_ilc((1, 8, 2, 8), 40)
    assert not res.diverged
    assert res.e_max[0] == pytest.approx(0.085922, rel=1e-4)  # [rad]
    assert res.e_max[-1] < 1e-5  # [rad] paper: 3.6057e-6
    assert res.e_max[-1] < 1e-3 * res.e_max[0]


def test_runs_are_bitwise_repeatable_and_batch_equals_serial():
    gains = np.array([[1, 8, 2, 8], [2, 0, 0, 0], [0.3, 1, 1, 1]], dtype=float)
    sim = ILCSimulator()
    batch = sim.run_batch(gains, 6)
    for b, g in enumerate(gains):
        one = sim.run(g, 6)
        again = run_ilc(g, 6)
        np.testing.assert_array_equal(one.e_max, again.e_max)
        np.testing.assert_array_equal(one.e_max, batch.e_max[b])
        np.testing.assert_array_equal(one.e_max_joint, batch.e_max_joint[b])


def test_gain_schedule_equals_constant_gains_when_constant():
    sim = ILCSimulator()
    const = sim.run((1, 8, 2, 8), 5)
    sched = sim.run(np.tile([1.0, 8, 2, 8], (5, 1)), 5)
    np.testing.assert_array_equal(const.e_max, sched.e_max)


def test_error_measures_are_consistent():
    res = run_ilc((1, 8, 2, 8), 3, record=True)
    sim = ILCSimulator()
    e = sim.traj[::2, 0, :] - res.q[0, :, :2]
    en = np.linalg.norm(e, axis=1)
    assert res.e_max[0] == pytest.approx(en.max(), rel=1e-14)
    np.testing.assert_allclose(res.e_max_joint[0], np.abs(e).max(axis=0), rtol=1e-14)
    assert res.e_rms[0] == pytest.approx(np.sqrt(np.mean(en**2)), rel=1e-12)
    assert np.all(res.e_max_joint <= res.e_max[:, None] + 1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gains": (1, 8, -2, 8)}, "Lp must be >= 0"),
        ({"gains": (1, float("nan"), 2, 8)}, "Kv must be finite"),
        ({"gains": (1, 8, 2)}, "length 4"),
        ({"gains": "fast"}, "gains"),
        ({"gains": (1, 8, 2, 8), "friction": "coulomb"}, "friction"),
        ({"gains": (1, 8, 2, 8), "n_trials": 0}, "n_trials"),
        ({"gains": (1, 8, 2, 8), "n_trials": 2.5}, "n_trials"),
        ({"gains": (1, 8, 2, 8), "n_samples": 5}, "n_samples"),
        ({"gains": (1, 8, 2, 8), "operator": "next"}, "operator"),
        ({"gains": (1, 8, 2, 8), "plant": "unknown"}, "plant"),
        ({"gains": (1, 8, 2, 8), "divergence_bound": -1.0}, "divergence_bound"),
        ({"gains": (1, 8, 2, 8), "backend": "matlab"}, "backend"),
        ({"gains": np.ones((3, 4)), "n_trials": 4}, "schedule"),
    ],
)
def test_bad_input_raises_value_error_naming_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        run_ilc(**kwargs)


def test_divergence_past_the_bound_is_reported_without_nan():
    # (2, 0, 0, 0) has a transient of ~35 rad (Fig. 6a); a 1 rad bound stops it
    res = run_ilc((2, 0, 0, 0), 20, divergence_bound=1.0)
    assert res.diverged and res.diverged_at is not None
    assert np.all(np.isfinite(res.e_max)) and np.all(np.isfinite(res.e_max_joint))
    np.testing.assert_array_equal(res.e_max[res.diverged_at :], 1.0)
    assert np.all(res.e_max[: res.diverged_at] <= 1.0)
    assert not res.monotone


def test_numerical_blowup_is_reported_as_diverged():
    # Kv = 1e6 makes the closed loop far too stiff for RK4 at h = 6.3 ms: the state blows up
    res = run_ilc((0, 1e6, 0, 0), 3)
    assert res.diverged and res.diverged_at == 0
    np.testing.assert_array_equal(res.e_max, DEFAULT_DIVERGENCE_BOUND)


def test_current_operator_reading_differs_but_converges():
    prev = run_ilc((1, 8, 2, 8), 30)
    cur = run_ilc((1, 8, 2, 8), 30, operator="current")
    assert prev.e_max[0] == cur.e_max[0]  # trial 0 has no learning term yet
    assert prev.e_max[1] != cur.e_max[1]
    assert cur.e_max[-1] < 1e-4


def test_position_coulomb_reading_is_an_option_and_differs():
    # eq. (10) literally writes Delta f = f(q1, q2, fc1, fc2): sign of the joint *position*
    vel = run_ilc((0, 0, 0, 0), 3, friction="sign")
    pos = run_ilc((0, 0, 0, 0), 3, friction="sign", coulomb_argument="position")
    assert abs(pos.e_max[0] - vel.e_max[0]) > 1e-2
    with pytest.raises(ValueError, match="coulomb_argument"):
        run_ilc((0, 0, 0, 0), 1, coulomb_argument="acceleration")


def test_torque_saturation_changes_the_run_and_counts_violations():
    free = run_ilc((1, 8, 2, 8), 3)
    # the paper's run requests about 1.2 N m; a 0.5 N m limit must saturate
    assert free.u_peak[0] == pytest.approx(1.18, abs=0.05)
    np.testing.assert_array_equal(free.n_torque_violations, 0)
    sat = run_ilc((1, 8, 2, 8), 3, torque_limits=(0.5, 0.5))
    assert np.all(sat.n_torque_violations > 0)
    assert sat.e_max[0] > free.e_max[0]
    # a limit above the peak request changes nothing, bit for bit
    loose = run_ilc((1, 8, 2, 8), 3, torque_limits=(10.0, 10.0))
    np.testing.assert_array_equal(loose.e_max, free.e_max)


def test_joint_limits_are_counted_not_enforced():
    # q_d(t) spans [0, 0.5] (joint 1) and [0, 1] (joint 2); a limit of 0.9 rad on joint 2
    # is crossed every trial while the trajectory itself is unchanged
    free = run_ilc((1, 8, 2, 8), 2)
    lim = run_ilc((1, 8, 2, 8), 2, joint_limits=((-1.0, 1.0), (-1.0, 0.9)))
    np.testing.assert_array_equal(lim.e_max, free.e_max)
    assert np.all(lim.n_joint_violations > 100)
    np.testing.assert_array_equal(free.n_joint_violations, 0)


def test_load_torque_is_learned_away():
    # a constant unknown load is repetitive, so ILC removes it like any other mismatch
    res = run_ilc((1, 8, 2, 8), 40, load_torque=(0.05, -0.05))
    nominal = run_ilc((1, 8, 2, 8), 1)
    assert res.e_max[0] > nominal.e_max[0]
    assert res.e_max[-1] < 1e-4


def test_measurement_noise_enters_the_controller_and_zero_noise_is_exact():
    sim = ILCSimulator()
    u = sim.zero_feedforward()
    base, *_ = sim.trial(u, u, (1, 8, 2, 8))
    zero, *_ = sim.trial(u, u, (1, 8, 2, 8), noise=np.zeros((sim.n_samples, 4)))
    assert zero.e_max == base.e_max
    rng = np.random.default_rng(0)
    noisy, *_ = sim.trial(u, u, (1, 8, 2, 8), noise=1e-3 * rng.standard_normal((sim.n_samples, 4)))
    assert noisy.e_max != base.e_max
    assert abs(noisy.e_max - base.e_max) < 0.01  # [rad] small noise, small effect


def test_initial_state_offset_and_model_override():
    sim = ILCSimulator()
    u = sim.zero_feedforward()
    base, *_ = sim.trial(u, u, (1, 8, 2, 8))
    off, q, *_ = sim.trial(u, u, (1, 8, 2, 8), x0=[0.01, 0.0, 0.0, 0.0])
    assert q[0, 0] == 0.01 and off.e_max >= 0.01
    same, *_ = sim.trial(u, u, (1, 8, 2, 8), model_params=sim.pe)
    assert same.e_max == base.e_max
    perfect, *_ = sim.trial(u, u, (1, 8, 2, 8), model_params=sim.pt)
    assert perfect.e_max < 1e-8


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"torque_limits": (1.0, -1.0)}, "torque_limits"),
        ({"torque_limits": (1.0,)}, "torque_limits"),
        ({"joint_limits": ((1.0, -1.0), (0.0, 1.0))}, "joint_limits"),
        ({"load_torque": (float("nan"), 0.0)}, "load_torque"),
    ],
)
def test_bad_limit_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ILCSimulator(**kwargs)


def test_trial_overrides_are_validated():
    sim = ILCSimulator()
    u = sim.zero_feedforward()
    with pytest.raises(ValueError, match="ext"):
        sim.trial(u, u, (1, 8, 2, 8), ext=np.ones(3))
    with pytest.raises(ValueError, match="ext"):
        sim.trial(u, u, (1, 8, 2, 8), ext=np.full(8, np.nan))
    with pytest.raises(ValueError, match="model_params"):
        sim.trial(u, u, (1, 8, 2, 8), model_params=np.ones(11))
    with pytest.raises(ValueError, match="noise"):
        sim.trial(u, u, (1, 8, 2, 8), noise=np.ones((3, 4)))
