"""Named env variants for ``ilc-gym tune`` / ``ilc-gym compare`` (``--preset NAME``).

A preset is a dict of env kwargs (plus the reserved ``env_id``), defined here and
nowhere else. ``--env-kwargs JSON`` is applied on top of the preset, key by key.

- ``nominal``: the paper's set-up as simulated by default (tanh Coulomb friction).
- ``sign``: the paper's discontinuous sign(q') friction (eq. 7 as printed).
- ``mismatch10``: the controller model redrawn at every env reset, each parameter
  scaled by 1 + 0.1 U(-1, 1) (:mod:`ilc_gym.physics.mismatch`).
- ``limits``: eq. (1)'s torque and joint limits. At the paper gains (1, 8, 2, 8) the
  peak requested torques over 40 trials are 1.217 N m (joint 1) and 0.470 N m
  (joint 2), and q stays in [-0.026, 0.511] x [-0.028, 1.076] rad around the desired
  q_d in [0, 0.5] x [0, 1.0] rad (``n_samples=1001``). U^max = (1.5, 0.6) N m leaves
  ~25 % headroom over those peaks, so the paper gains never saturate while a badly
  tuned run does (zero gains request 2.6 N m and swing q2 to 14.8 rad); the joint
  limits are q_d's range widened by 0.2 rad on each side.
- ``noisy``: measurement noise of standard deviation 1e-4 rad on q and 1e-3 rad/s on
  q' (encoder-class resolution; ~25x and ~250x the learned error floor 4e-6 rad).
- ``vertical``: the vertical 2-link arm with gravity (``Vertical2LinkILC-v0``).
- ``digital``: the sampled-data task ``TT3000DigitalILC-v0`` (:mod:`ilc_gym.sim.digital`),
  the benchmark whose best gains are interior; its registered defaults apply.

Every tuner and the referee see a preset through the env itself (see
:mod:`agents.tuners.budget`): mismatch randomization, noise and termination on a limit
reach the heuristic's, the grid's and Optuna's search as they reach RL training.
"""

from __future__ import annotations

import copy
import json
from typing import Any

from agents.tuners.protocol import ENV_ID, EnvConfig
from ilc_gym.envs.registration import ilc_env_ids

__all__ = ["PRESETS", "check_env_kwargs", "resolve_env_kwargs"]

#: U^max [N m] of the ``limits`` preset, ~1.25x the paper-gain peaks (1.217, 0.470)
LIMITS_TORQUE = [1.5, 0.6]
#: [[Q1min, Q1max], [Q2min, Q2max]] [rad]: q_d's range [0, 0.5] x [0, 1] +- 0.2 rad
LIMITS_JOINT = [[-0.2, 0.7], [-0.2, 1.2]]

PRESETS: dict[str, dict[str, Any]] = {
    "nominal": {},
    "digital": {"env_id": "TT3000DigitalILC-v0"},
    "sign": {"friction": "sign"},
    "mismatch10": {"mismatch_spread": 0.1},
    "limits": {"torque_limits": LIMITS_TORQUE, "joint_limits": LIMITS_JOINT},
    "noisy": {"measurement_noise": [1e-4, 1e-3]},
    "vertical": {
        "env_id": "Vertical2LinkILC-v0",
        "plant": "vertical2link_standard",
        "model": "vertical2link_estimated",
    },
}


def resolve_env_kwargs(
    preset: str | None = None, env_kwargs: str | dict[str, Any] | None = None
) -> dict[str, Any]:
    """The env kwargs of ``preset`` updated by ``env_kwargs`` (a dict or a JSON object).

    Raises ``ValueError`` naming an unknown preset, a malformed JSON text, or an
    unknown env kwarg or a bad value (the env is built once to check).
    """
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"preset: unknown preset {preset!r}; known: {sorted(PRESETS)}")
    if isinstance(env_kwargs, str):
        try:
            extra = json.loads(env_kwargs)
        except json.JSONDecodeError as exc:
            raise ValueError(f"env_kwargs: not valid JSON ({exc})") from None
    else:
        extra = dict(env_kwargs or {})
    if not isinstance(extra, dict):
        raise ValueError(f"env_kwargs must be a JSON object, got {type(extra).__name__}")
    kw = {**copy.deepcopy(PRESETS[preset] if preset else {}), **extra}
    env_id = kw.get("env_id", ENV_ID)
    if not isinstance(env_id, str) or env_id not in ilc_env_ids():
        raise ValueError(
            f"env_kwargs['env_id']: {env_id!r} is not an ilc_gym env; known: {ilc_env_ids()}"
        )
    EnvConfig.from_env_kwargs(kw)  # unknown keys raise here, before any run
    return kw


def check_env_kwargs(env_kwargs: dict[str, Any]) -> None:
    """Build the env once from ``env_kwargs``: a bad value raises here, not after a run.

    Raises the env's own ``ValueError``/``TypeError``, which names the kwarg.
    """
    import gymnasium as gym

    cfg = EnvConfig.from_env_kwargs(env_kwargs)
    env = gym.make(cfg.env_id, disable_env_checker=True, **cfg.env_kwargs)
    env.close()
