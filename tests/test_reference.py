"""The compiled RK4 kernel against the independent scipy solve_ivp reference.

Both solve the same ODE (feedforward interpolated linearly between grid samples) on
the default grid (1001 points, h = 6.28 ms) and apply the same update law, so they
differ by integration error only. Stated agreement on e_l^max, trials 0-1:
- tanh friction (smooth): relative 5e-5 (measured <= 2.3e-5);
- sign friction (discontinuous; RK4 loses its order at the velocity reversals):
  relative 5e-3 (measured <= 3e-3).
"""

import numpy as np
import pytest

from ilc_gym import run_ilc
from ilc_gym.sim import reference


@pytest.fixture
def fast_reference(monkeypatch):
    """The scipy reference at rtol 1e-8 (atol 1e-10) instead of 1e-11, for the default
    run: its own error stays below 1e-7 relative, far inside the tolerances below, and
    the measured agreement is unchanged (6.6e-6 tanh, 4.8e-4 sign at the paper's
    gains), at half the cost. The slow set keeps the 1e-11 reference."""
    monkeypatch.setattr(reference, "RTOL", 1e-8)
    monkeypatch.setattr(reference, "ATOL", 1e-10)


TOLERANCE = {"tanh": 5e-5, "sign": 5e-3}


@pytest.mark.usefixtures("fast_reference")
@pytest.mark.parametrize("friction", ["tanh", "sign"])
@pytest.mark.parametrize("gains", [(1, 8, 2, 8)])
def test_kernel_agrees_with_scipy_reference(friction, gains):
    # the paper's gains exercise every term of eqs. (2), (3) and (10); the slow set
    # below adds feedback-only and learning-only settings and a third trial
    ref = run_ilc(gains, 2, friction=friction, backend="scipy")
    ker = run_ilc(gains, 2, friction=friction)
    assert not ref.diverged and not ker.diverged
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=TOLERANCE[friction])
    np.testing.assert_allclose(ker.e_max_joint, ref.e_max_joint, rtol=TOLERANCE[friction])


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["tanh", "sign"])
@pytest.mark.parametrize(
    "gains", [(2, 0, 0, 0), (0, 0, 0, 0), (1, 8, 0, 0), (1, 8, 8, 0), (0.3, 4, 1, 2)]
)
def test_kernel_agrees_with_scipy_reference_more_gains_and_trials(friction, gains):
    ref = run_ilc(gains, 3, friction=friction, backend="scipy")
    ker = run_ilc(gains, 3, friction=friction)
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=2 * TOLERANCE[friction])


@pytest.mark.usefixtures("fast_reference")
def test_reference_current_operator_reading_matches_kernel():
    ref = run_ilc((1, 8, 2, 8), 2, operator="current", backend="scipy")
    ker = run_ilc((1, 8, 2, 8), 2, operator="current")
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=TOLERANCE["tanh"])


@pytest.mark.usefixtures("fast_reference")
def test_reference_applies_torque_saturation_and_load_like_the_kernel():
    kw = {"torque_limits": (0.8, 0.4), "load_torque": (0.05, -0.03)}
    ref = run_ilc((1, 8, 2, 8), 2, backend="scipy", **kw)
    ker = run_ilc((1, 8, 2, 8), 2, **kw)
    nominal = run_ilc((1, 8, 2, 8), 1)
    assert ker.e_max[0] > 2 * nominal.e_max[0]  # saturation and load both bite
    # saturation makes the input non-smooth, hence the sign-friction tolerance
    np.testing.assert_allclose(ker.e_max, ref.e_max, rtol=TOLERANCE["sign"])
