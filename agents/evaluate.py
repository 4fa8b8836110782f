"""One evaluation function that scores every tuning result the same way.

:func:`evaluate` accepts a :class:`~agents.base.TuningResult`, plain gains (4,), a
gain schedule (n_trials, 4), or anything with SB3's
``predict(obs, deterministic=True)`` (a trained model), and returns the same
metrics for all of them. Gains and schedules are re-simulated from u_0 = 0; a
predictor is rolled out for one episode on a fresh env (``env_id``, default
``TT3000ILC-v0``, ``reset(seed=eval_seed)``). Evaluation is deterministic and is not
charged to any tuner's budget.

A limit violation that the env would terminate on ends a re-simulated run the same
way (:meth:`agents.base.EnvConfig.outcome`; ``diverged`` is then True, i.e. "ended
early"). When an env-only stochastic option is active (mismatch randomization,
noise, random load; :data:`agents.base.STOCHASTIC_ENV_KEYS`), gains
and schedules are not re-simulated on the nominal simulator but replayed on the env
too (absolute action mode, one episode with ``reset(seed=eval_seed)``), so every
method meets the same draws. The replayed gains pass through the env's float32
action, i.e. they are exact to ~1e-7 relative.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from agents.base import EnvConfig, TuningResult, monotone_tolerant
from ilc_gym.gains import GainSpace
from ilc_gym.reward import is_monotone

__all__ = ["GainsPolicy", "PolicyPredictor", "evaluate", "rollout_policy"]


@runtime_checkable
class PolicyPredictor(Protocol):
    """SB3's predictor protocol: ``predict(obs, deterministic=True) -> (action, state)``."""

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple: ...


class GainsPolicy:
    """Constant gains (4,) or a schedule (n, 4) as an absolute-mode predictor.

    Call :meth:`reset` before each episode; each ``predict`` returns the action of the
    next trial's gains (the last row is held after the schedule ends).
    """

    def __init__(self, gains: object, space: GainSpace) -> None:
        g = np.asarray(gains, dtype=np.float64)
        self.schedule = g[None, :] if g.ndim == 1 else g
        self.space = space
        self.ell = 0

    def reset(self) -> None:
        self.ell = 0

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple:
        g = self.schedule[min(self.ell, len(self.schedule) - 1)]
        self.ell += 1
        return self.space.to_action(g), None


def rollout_policy(
    policy: PolicyPredictor,
    env_kwargs: dict[str, Any] | None = None,
    eval_seed: int = 0,
    options: dict[str, Any] | None = None,
) -> tuple[np.ndarray, np.ndarray, int | None]:
    """One deterministic episode of ``policy`` on a fresh env (``reset(seed, options)``).

    Returns (e_max history (horizon,), applied gain schedule (horizon, 4), diverged_at).
    After a divergence the history is padded with the divergence bound and the
    schedule with the last applied gains, as :class:`~ilc_gym.simulator.ILCResult` does.
    """
    import gymnasium as gym

    import ilc_gym  # noqa: F401  (registers TT3000ILC-v0)

    cfg = EnvConfig.from_env_kwargs(env_kwargs)
    # the registered TimeLimit is 40 trials; the episode must run the whole horizon
    env = gym.make(cfg.env_id, max_episode_steps=cfg.horizon, **cfg.env_kwargs)
    try:
        obs, _ = env.reset(seed=eval_seed, options=options)
        if isinstance(policy, GainsPolicy):  # start its schedule over
            policy.reset()
        e_hist: list[float] = []
        g_hist: list[np.ndarray] = []
        diverged_at = None
        for ell in range(cfg.horizon):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
            e_hist.append(float(info["e_max"]))
            g_hist.append(np.asarray(info["gains"], dtype=np.float64))
            if terminated:
                diverged_at = ell
                break
            if truncated:
                break
    finally:
        env.close()
    bound = cfg.reward.divergence_bound
    n = cfg.horizon
    e = np.full(n, bound)
    e[: len(e_hist)] = e_hist
    if diverged_at is not None:
        e[diverged_at:] = bound
    g = np.repeat(g_hist[-1][None, :], n, axis=0)
    g[: len(g_hist)] = np.stack(g_hist)
    return e, g, diverged_at


def _metrics(e: np.ndarray, diverged_at: int | None, gains: np.ndarray, cfg: EnvConfig) -> dict:
    diverged = diverged_at is not None
    return {
        "e0": float(e[0]),
        "final_e_max": float(e[-1]),
        "peak_e_max": float(e.max()),  # e^max = max_l e_l^max (section 4)
        "monotone": (not diverged) and is_monotone(e),
        "monotone_tol": bool(not diverged and monotone_tolerant(e, cfg.floor_tol)),
        "diverged": diverged,
        "diverged_at": diverged_at,
        "episode_return": cfg.score(e, diverged_at),
        "n_trials": len(e),
        "gains": np.asarray(gains, dtype=float).tolist(),
        "e_max": e.tolist(),
    }


def evaluate(
    result_or_policy: TuningResult | PolicyPredictor | np.ndarray | list | tuple,
    env_kwargs: dict[str, Any] | None = None,
    n_trials: int | None = None,
    *,
    eval_seed: int = 0,
) -> dict[str, Any]:
    """Score a tuning result, gains, a schedule or an SB3 model on the same metrics.

    Args:
        result_or_policy: what to score.
        env_kwargs: env kwargs (plant, friction, reward weights, budget, ``env_id``, ...).
        n_trials: trials of the evaluation run (default: the env's ``budget``);
            a schedule must have exactly this many rows.
        eval_seed: reset seed of the rollout env (predictors only).

    Returns:
        A dict with ``e0``, ``final_e_max``, ``peak_e_max`` (max over l), ``monotone``
        (strict), ``monotone_tol`` (rises up to the floor tolerance allowed),
        ``diverged``, ``diverged_at``, ``episode_return`` (``ilc_gym.reward``),
        ``n_trials``, ``gains`` and the ``e_max`` history.
    """
    kw = dict(env_kwargs or {})
    if n_trials is not None:
        kw["budget"] = int(n_trials)
    cfg = EnvConfig.from_env_kwargs(kw)
    obj = result_or_policy
    if isinstance(obj, TuningResult):
        obj = obj.gains
    if not isinstance(obj, (np.ndarray, list, tuple)) and isinstance(obj, PolicyPredictor):
        e, g, div = rollout_policy(obj, cfg.env_kwargs, eval_seed)
        return _metrics(e, div, g, cfg)
    g = np.asarray(obj, dtype=np.float64)
    if g.ndim == 2 and n_trials is None:
        kw["budget"] = g.shape[0]
        cfg = EnvConfig.from_env_kwargs(kw)
    if cfg.stochastic:  # the env's draws, same as an RL policy meets them
        space = GainSpace(
            g_max=float(cfg.env_kwargs.get("g_max", 20.0)),
            decades=float(cfg.env_kwargs.get("decades", 3.0)),
        )
        policy = GainsPolicy(g, space)
        e, g_applied, div = rollout_policy(policy, {**kw, "action_mode": "absolute"}, eval_seed)
        return _metrics(e, div, g_applied, cfg)
    res = cfg.make_simulator().run(g, cfg.horizon)
    e, end = cfg.outcome(res.e_max, res.diverged_at, res.n_torque_violations,
                         res.n_joint_violations)  # fmt: skip
    return _metrics(e, end, g, cfg)
