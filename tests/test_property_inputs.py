"""Property: every input gives a clean error or finite outputs (issue 27, part C).

Hypothesis draws env kwargs, actions and policy dicts from hostile values (bools,
complex numbers, strings, NaN, infinities, huge and tiny numbers, wrong shapes, wrong
kinds). Each one either raises a ``ValueError``/``TypeError`` with a message, or gives
only finite observations, rewards and gains: no NaN leaks out. Kept small (a few dozen
examples each, the 101-point idealized task) so the file runs in seconds.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ilc_gym  # noqa: F401 - registers the envs
from agents.tuners.policies import policy_from_dict

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])  # fmt: skip

#: one hostile scalar
SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=1e6),
    st.text(max_size=4),
    st.none(),
)
#: a hostile gain vector: right or wrong length, of any scalars (or a scalar)
VECTORS = st.one_of(st.lists(SCALARS, min_size=0, max_size=6), SCALARS)
#: env kwargs whose hostile values are cheap to try (not the grid or horizon sizes)
ENV_KEYS = {
    "friction_eps": SCALARS, "divergence_bound": SCALARS, "e_floor": SCALARS,
    "w_mono": SCALARS, "rise_cap": SCALARS, "g_max": SCALARS, "decades": SCALARS,
    "increment_scale": SCALARS, "residual_decades": SCALARS, "initial_gains": VECTORS,
    "base_gains": VECTORS, "action_mode": st.sampled_from(["absolute", "increment",
                                                           "residual", "bogus"]),
    "terminate_on_limit": SCALARS, "mismatch_spread": SCALARS,
    "load_torque_noise": st.one_of(SCALARS, VECTORS), "torque_limits": VECTORS,
}  # fmt: skip


def _clean(exc: BaseException) -> None:
    """A refusal is a ValueError/TypeError with a message."""
    assert isinstance(exc, (ValueError, TypeError)), repr(exc)
    assert str(exc).strip(), repr(exc)


def _finite(*values: object) -> None:
    for v in values:
        a = np.asarray(v, dtype=np.float64)
        assert np.all(np.isfinite(a)), v


def _finite_info(info: dict) -> None:
    for k, v in info.items():
        if isinstance(v, (float, np.floating)) or (isinstance(v, np.ndarray)
                                                   and v.dtype.kind == "f"):  # fmt: skip
            _finite(v)
        elif isinstance(v, float):
            assert math.isfinite(v), k


def _make(kw: dict) -> gym.Env:
    return gym.make("TT3000ILC-v0", disable_env_checker=True, n_samples=101, budget=3, **kw)


@SETTINGS
@given(kw=st.dictionaries(st.sampled_from(sorted(ENV_KEYS)), st.none(), max_size=4).flatmap(
    lambda d: st.fixed_dictionaries({k: ENV_KEYS[k] for k in d})))  # fmt: skip
def test_env_kwargs_give_a_clean_error_or_finite_episodes(kw):
    try:
        env = _make(kw)
    except Exception as exc:
        _clean(exc)
        return
    try:
        obs, _ = env.reset(seed=0)
        _finite(obs)
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            _finite(obs, reward)
            _finite_info(info)
            if terminated or truncated:
                break
    finally:
        env.close()


ACTIONS = st.one_of(
    st.lists(SCALARS, min_size=0, max_size=6),
    st.lists(st.floats(min_value=-2, max_value=2), min_size=4, max_size=4),
    SCALARS,
    st.lists(st.lists(st.floats(allow_nan=True), min_size=4, max_size=4), max_size=2),
)


@pytest.mark.parametrize("mode", ["absolute", "increment"])
@SETTINGS
@given(action=ACTIONS)
def test_actions_give_a_clean_error_or_finite_steps(mode, action):
    env = _make({"action_mode": mode})
    try:
        env.reset(seed=0)
        try:
            obs, reward, _, _, info = env.step(action)
        except Exception as exc:
            _clean(exc)
            return
        _finite(obs, reward)
        _finite_info(info)
    finally:
        env.close()


POLICY_DICTS = st.fixed_dictionaries(
    {"kind": st.sampled_from(["constant", "phase_schedule", "switch_rule", "bogus"])},
    optional={
        "gains": VECTORS, "phases": st.lists(VECTORS, max_size=3),
        "switch_at": st.one_of(st.lists(SCALARS, max_size=2), SCALARS),
        "high": VECTORS, "low": VECTORS, "threshold": SCALARS,
    },
)  # fmt: skip


@SETTINGS
@given(d=st.one_of(POLICY_DICTS, st.dictionaries(st.text(max_size=5), SCALARS, max_size=3)))
def test_policy_dicts_give_a_clean_error_or_finite_gains(d):
    try:
        policy = policy_from_dict(d)
    except Exception as exc:
        _clean(exc)
        return
    policy.reset(2)
    obs = np.zeros((2, 10), dtype=np.float32)
    for ell in range(4):
        g = policy.gains(ell, obs)
        assert g.shape == (2, 4)
        _finite(g)
        assert np.all(g >= 0)
