"""The TT3000 model terms (eqs. 6-8, Table 1) and the convergence condition (eq. 11)."""

import math

import numpy as np
import pytest

from ilc_gym import TT3000_ESTIMATED, TT3000_STANDARD, convergence_condition
from ilc_gym.physics.model import Planar2LinkModel
from ilc_gym.physics.params import VERTICAL_2LINK_STANDARD, ArmParams, get_params


@pytest.mark.parametrize("params", [TT3000_STANDARD, TT3000_ESTIMATED])
def test_inertia_matrix_is_symmetric_positive_definite_for_all_q2(params):
    model = Planar2LinkModel(params)
    for q2 in np.linspace(-math.pi, math.pi, 721):
        a = model.mass_matrix(np.array([0.3, q2]))
        np.testing.assert_array_equal(a, a.T)
        assert np.linalg.eigvalsh(a).min() > 1e-3  # [kg m^2], well clear of singular


def test_table1_values_are_scaled_by_1e_minus_2():
    # Table 1 prints alpha = 65.962 "x 10^-2"
    assert TT3000_STANDARD.alpha == pytest.approx(0.65962, rel=0, abs=1e-12)
    assert TT3000_ESTIMATED.chi == pytest.approx(0.18478, rel=0, abs=1e-12)
    assert TT3000_ESTIMATED.fc2 == pytest.approx(0.0551, rel=0, abs=1e-12)


def test_model_terms_match_hand_computed_values():
    # q2 = pi/3: cos = 1/2, sin = sqrt(3)/2; dq = (1, 2); standard set.
    m = Planar2LinkModel(TT3000_STANDARD, friction="sign")
    q = np.array([0.1, math.pi / 3])
    dq = np.array([1.0, 2.0])
    a = m.mass_matrix(q)
    # a11 = alpha + 2 beta cos q2 = 0.65962 + 0.15056 = 0.81018
    # a12 = chi + beta cos q2 = 0.14534 + 0.07528 = 0.22062, a22 = chi = 0.14534
    np.testing.assert_allclose(a, [[0.81018, 0.22062], [0.22062, 0.14534]], rtol=0, atol=1e-12)
    # b1 = -beta sin q2 (2 dq1 dq2 + dq2^2) = -0.15056 * 0.8660254038 * 8 = -1.04311028..
    # b2 = beta dq1^2 sin q2 = 0.15056 * 0.8660254038 = 0.1303888..
    np.testing.assert_allclose(
        m.coriolis(q, dq), [-1.04311027835, 0.13038878479], rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(m.viscous(dq), [0.1729, 0.2498], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.coulomb(dq), [0.0646, 0.0344], rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.gravity(q), [0.0, 0.0], atol=0)


def test_sign_friction_is_zero_at_zero_velocity_and_tanh_is_smooth():
    sign = Planar2LinkModel(TT3000_STANDARD, friction="sign")
    smooth = Planar2LinkModel(TT3000_STANDARD, friction="tanh", friction_eps=0.01)
    np.testing.assert_array_equal(sign.coulomb(np.array([0.0, -0.0])), [0.0, 0.0])
    np.testing.assert_array_equal(sign.coulomb(np.array([-1e-9, 2.0])), [-0.0646, 0.0344])
    # tanh(v / eps) at v = eps: fc * tanh(1) = 0.0646 * 0.76159416 = 0.04919898
    np.testing.assert_allclose(smooth.coulomb(np.array([0.01, 0.0]))[0], 0.04919898, atol=1e-8)


def test_vertical_arm_gravity_matches_hand_computed_value():
    # uniform rods m = 1 kg, l = 1 m: g1 = (m1 s1 + m2 l1) g0 = 1.5 * 9.81, g2 = 0.5 * 9.81
    m = Planar2LinkModel(VERTICAL_2LINK_STANDARD)
    g = m.gravity(np.array([0.0, 0.0]))
    np.testing.assert_allclose(g, [2.0 * 9.81, 0.5 * 9.81], rtol=1e-12)


def test_kernel_param_vector_layout():
    p = Planar2LinkModel(TT3000_ESTIMATED, friction="tanh", friction_eps=0.05).kernel_params()
    assert p.shape == (12,)
    np.testing.assert_array_equal(p[:3], [0.65553, 0.14718, 0.18478])
    assert p[9] == 1.0 and p[10] == 0.05 and p[11] == 0.0


def test_convergence_condition_stays_below_one_over_z():
    # eq. (11), Fig. 4: ||I - A_hat(z) A^-1(z)||_2 < 1 for z = cos q2 in [-1, 1]
    z, norm = convergence_condition(TT3000_STANDARD, TT3000_ESTIMATED)
    assert z[0] == -1.0 and z[-1] == 1.0
    assert norm.max() < 1.0
    # its maximum is at z = 1 (q2 = 0), 0.93322 to 5 digits
    assert norm.argmax() == len(z) - 1
    assert norm.max() == pytest.approx(0.93322, abs=5e-6)


def test_convergence_condition_is_zero_for_a_perfect_model():
    _, norm = convergence_condition(TT3000_STANDARD, TT3000_STANDARD)
    np.testing.assert_allclose(norm, 0.0, atol=1e-14)


def test_bad_parameters_raise_value_errors_naming_the_field():
    with pytest.raises(ValueError, match="alpha"):
        ArmParams(alpha=-1.0, beta=0.1, chi=0.1, d1=0, d2=0, fc1=0, fc2=0)
    with pytest.raises(ValueError, match="d1"):
        ArmParams(alpha=1.0, beta=0.1, chi=0.1, d1=float("nan"), d2=0, fc1=0, fc2=0)
    with pytest.raises(ValueError, match="positive definite"):
        ArmParams(alpha=0.2, beta=0.5, chi=0.1, d1=0, d2=0, fc1=0, fc2=0)
    with pytest.raises(ValueError, match="plant"):
        get_params("no_such_robot", parameter="plant")
    with pytest.raises(ValueError, match="friction"):
        Planar2LinkModel(TT3000_STANDARD, friction="viscous")
    with pytest.raises(ValueError, match="friction_eps"):
        Planar2LinkModel(TT3000_STANDARD, friction="tanh", friction_eps=0.0)
