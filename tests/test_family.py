"""ilc_gym.physics.family: ranges, the fixed held-out split, and the draw -> physics mapping."""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from ilc_gym.physics import family
from ilc_gym.physics.family import DEFAULT_FAMILY as CFG
from ilc_gym.physics.params import TT3000_ESTIMATED, TT3000_STANDARD
from ilc_gym.physics.trajectory import paper_trajectory


def test_training_draws_respect_every_range():
    rng = np.random.default_rng(0)
    draws = [family.train_draw(rng) for _ in range(500)]
    assert all(0.0 <= d.payload <= CFG.payload_max for d in draws)
    for name in ("coulomb_scale", "viscous_scale", "amplitude_scale", "speed_scale",
                 "noise_counts"):  # fmt: skip
        v = np.array([getattr(d, name) for d in draws])
        lo, hi = getattr(CFG, name)
        assert lo <= v.min() and v.max() <= hi, name
        assert v.max() - v.min() > 0.8 * (hi - lo), name  # the range is actually used
    assert {d.delay_samples for d in draws} == {1, 2, 3}
    assert {d.encoder_counts for d in draws} == {2**b for b in range(16, 21)}
    f = np.array([d.model_factors for d in draws])
    assert f.shape == (500, 9)
    assert np.all(np.abs(f - 1.0) <= CFG.mismatch_spread)


def test_every_draw_has_torque_margin_and_the_margin_rejects_some():
    rng = np.random.default_rng(1)
    for _ in range(100):
        assert np.all(family.peak_torque(family.train_draw(rng)) <= np.array(CFG.torque_limits))
    for d in family.heldout_draws():
        assert np.all(family.peak_torque(d) <= np.array(CFG.torque_limits))
    free = dataclasses.replace(CFG, torque_limits=None)
    rng = np.random.default_rng(1)
    peaks = np.array([family.peak_torque(family.train_draw(rng, free), free) for _ in range(200)])
    assert np.mean(np.any(peaks > np.array(CFG.torque_limits), axis=1)) > 0.1


def test_nominal_draw_needs_the_paper_trajectorys_torque():
    # no payload, unit scales: the TT3000's own peak torque on eq. (9), ~ (1.18, 0.40) N m
    d = dataclasses.replace(family.heldout_draw(0), payload=0.0, coulomb_scale=1.0,
                            viscous_scale=1.0, amplitude_scale=1.0, speed_scale=1.0)  # fmt: skip
    np.testing.assert_allclose(family.peak_torque(d), [1.177, 0.4045], rtol=2e-3)


def test_heldout_draws_are_fixed_across_calls_and_processes():
    here = [d.to_dict() for d in family.heldout_draws()]
    family.heldout_draws.cache_clear()
    assert [d.to_dict() for d in family.heldout_draws()] == here
    code = ("from ilc_gym.physics import family; import json; "
            "print(json.dumps([d.to_dict() for d in family.heldout_draws()]))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    import json

    assert json.loads(out.stdout) == here
    assert len(here) == CFG.n_heldout
    assert all(family.is_heldout_key(d["key"]) for d in here)
    assert family.robot_draw(3) == family.heldout_draw(3)


def test_heldout_draw_zero_has_its_committed_values():
    # pins the held-out set: a change of these numbers changes every held-out table
    d = family.heldout_draw(0)
    assert d.key == 2 * CFG.heldout_seed + 1
    assert (d.delay_samples, d.encoder_counts) == (HELDOUT0_DELAY, HELDOUT0_COUNTS)
    np.testing.assert_allclose(d.payload, HELDOUT0_PAYLOAD, rtol=1e-12)


def test_training_stream_never_produces_a_heldout_draw():
    held = {d.values() for d in family.heldout_draws()}
    held_keys = {d.key for d in family.heldout_draws()}
    for seed in range(200):
        rng = np.random.default_rng(seed)
        for _ in range(10):
            d = family.robot_draw(rng)
            assert not d.heldout
            assert d.key not in held_keys
            assert d.values() not in held


def test_train_draw_rejects_a_draw_equal_to_a_heldout_one(monkeypatch):
    first = family.train_draw(np.random.default_rng(5))
    fake_heldout = (dataclasses.replace(first, key=1),)
    monkeypatch.setattr(family, "heldout_draws", lambda config=CFG: fake_heldout)
    again = family.train_draw(np.random.default_rng(5))
    assert again.values() != first.values()


def test_same_rng_seed_gives_same_training_draws():
    a = [family.train_draw(np.random.default_rng(42)) for _ in range(3)]
    b = [family.train_draw(np.random.default_rng(42)) for _ in range(3)]
    assert a == b


def test_payload_adds_a_point_mass_at_the_tip_of_link_2():
    d = dataclasses.replace(family.heldout_draw(0), payload=2.0, coulomb_scale=1.0,
                            viscous_scale=1.0)  # fmt: skip
    p = family.plant_params(d)
    l1, l2 = CFG.l1, CFG.l2
    np.testing.assert_allclose(p.alpha, TT3000_STANDARD.alpha + 2.0 * (l1**2 + l2**2))
    np.testing.assert_allclose(p.beta, TT3000_STANDARD.beta + 2.0 * l1 * l2)
    np.testing.assert_allclose(p.chi, TT3000_STANDARD.chi + 2.0 * l2**2)
    assert (p.d1, p.fc2) == (TT3000_STANDARD.d1, TT3000_STANDARD.fc2)


def test_friction_scales_and_model_factors_reach_the_params():
    d = dataclasses.replace(family.heldout_draw(1), payload=0.0, coulomb_scale=0.5,
                            viscous_scale=1.5)  # fmt: skip
    p = family.plant_params(d)
    np.testing.assert_allclose(
        [p.fc1, p.fc2], [0.5 * TT3000_STANDARD.fc1, 0.5 * TT3000_STANDARD.fc2]
    )
    np.testing.assert_allclose([p.d1, p.d2], [1.5 * TT3000_STANDARD.d1, 1.5 * TT3000_STANDARD.d2])
    assert p.alpha == TT3000_STANDARD.alpha
    m = family.model_params(d)
    np.testing.assert_allclose(m.as_array(), TT3000_ESTIMATED.as_array() * d.model_factors)


def test_unit_scales_give_the_paper_trajectory():
    d = dataclasses.replace(family.heldout_draw(0), amplitude_scale=1.0, speed_scale=1.0)
    t = np.linspace(0, 2 * math.pi, 17)
    for got, want in zip(family.trajectory(d).evaluate(t), paper_trajectory().evaluate(t),
                         strict=True):  # fmt: skip
        np.testing.assert_allclose(got, want, atol=1e-15)


def test_scaled_trajectory_is_the_same_path_faster_and_larger():
    d = dataclasses.replace(family.heldout_draw(0), amplitude_scale=1.2, speed_scale=1.5)
    traj = family.trajectory(d)
    assert traj.duration == pytest.approx(2 * math.pi / 1.5)
    t = np.linspace(0, traj.duration, 33)
    q, dq, ddq = traj.evaluate(t)
    q9, dq9, ddq9 = paper_trajectory().evaluate(1.5 * t)
    np.testing.assert_allclose(q, 1.2 * q9, atol=1e-15)
    np.testing.assert_allclose(dq, 1.2 * 1.5 * dq9, atol=1e-15)
    np.testing.assert_allclose(ddq, 1.2 * 1.5**2 * ddq9, atol=1e-15)
    # the derivatives are consistent (central differences)
    h = 1e-6
    qp, _, _ = traj.evaluate(t + h)
    qm, _, _ = traj.evaluate(t - h)
    np.testing.assert_allclose((qp - qm) / (2 * h), dq, atol=1e-8)


def test_a_draw_builds_and_runs_on_the_sampled_data_simulator():
    from ilc_gym.sim.digital import DigitalSimulator

    d = family.heldout_draw(2)
    kw = family.digital_kwargs(d)
    assert kw["measurement_noise"][0] == pytest.approx(
        d.noise_counts * 2 * math.pi / d.encoder_counts
    )
    sim = DigitalSimulator(plant=family.plant_params(d), model=family.model_params(d),
                           trajectory=family.trajectory(d), feedback_delay=kw["feedback_delay"],
                           encoder_counts=kw["encoder_counts"])  # fmt: skip
    assert sim.n_samples == round(2 * math.pi / d.speed_scale * sim.sample_rate) + 1
    res = sim.run((256.0, 70.0, 256.0, 64.0), 3)  # the first interior optimum
    assert not res.diverged and res.e_max[2] < res.e_max[0]


def test_bad_config_and_index_are_refused():
    with pytest.raises(ValueError, match="coulomb_scale"):
        family.FamilyConfig(coulomb_scale=(1.5, 0.5))
    with pytest.raises(ValueError, match="held-out index"):
        family.heldout_draw(CFG.n_heldout)
    with pytest.raises(ValueError, match="horizontal"):
        family.plant_params(
            family.heldout_draw(0), base=dataclasses.replace(TT3000_STANDARD, g1=1.0)
        )


#: held-out draw 0 as committed (key 2 * 20_261_214 + 1)
HELDOUT0_PAYLOAD = 0.40134158005808995  # [kg]
HELDOUT0_DELAY = 1  # [samples]
HELDOUT0_COUNTS = 2**18  # [counts/rev]
