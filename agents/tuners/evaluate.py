"""One evaluation function that scores every tuning result the same way, on the env.

:func:`evaluate` accepts a :class:`~agents.tuners.protocol.TuningResult`, plain gains (4,), a
gain schedule (n_trials, 4), a gain policy (:mod:`agents.tuners.policies`, played closed
loop, as a result's ``policy`` is), or anything with SB3's
``predict(obs, deterministic=True)`` (a trained model), and returns the same
metrics for all of them. Everything runs on the env (``env_id``, default
``TT3000ILC-v0``) through the tuners' own path, :func:`agents.tuners.budget.play`: gains and
schedules as absolute-mode actions in the env's gain space
(:func:`agents.tuners.budget.replay`, the function :class:`agents.tuners.budget.BudgetedEnv`
runs), a predictor closed loop in the env's configured action mode; one episode
reset with ``seed=eval_seed``. So the referee's ``episode_return`` for gains g at
seed s *is* the return a tuner reports for g in an episode with reset seed s: a
grid or Optuna result on a deterministic env reproduces exactly, and on a noisy
env with ``eval_seed=result.extra["episode_seed"]``.

Every method meets the same draws at the same ``eval_seed``. An episode that ends
early (divergence, or a limit the env terminates on) has ``diverged`` True and its
e_l^max read as the divergence bound from the end trial on. Evaluation is not
charged to any tuner's budget.
"""

from __future__ import annotations

import copy
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agents.tuners.budget import Episodes, make_vec, play, play_policies, replay, summary
from agents.tuners.policies import GainPolicy, as_policy
from agents.tuners.protocol import INTERFACE_KEYS, EnvConfig, TuningResult, task_constants
from ilc_gym.envs import splits

__all__ = [
    "SPLITS", "PolicyPredictor", "deterministic", "evaluate", "judge", "policy_episodes",
    "rollout_episodes", "rollout_policy", "split_seeds", "verdict",
]  # fmt: skip

#: the held-out splits the referee judges on (:mod:`ilc_gym.envs.splits`)
SPLITS = ("test", "validation")


@runtime_checkable
class PolicyPredictor(Protocol):
    """SB3's predictor protocol: ``predict(obs, deterministic=True) -> (action, state)``."""

    def predict(self, observation: np.ndarray, *args: Any, **kwargs: Any) -> tuple: ...


def rollout_policy(
    policy: PolicyPredictor,
    env_kwargs: dict[str, Any] | None = None,
    eval_seed: int = 0,
    options: dict[str, Any] | None = None,
) -> tuple[np.ndarray, np.ndarray, int | None]:
    """One deterministic episode of ``policy`` on the env (``reset(seed, options)``).

    Returns (e_max history (horizon,), applied gain schedule (horizon, 4), the trial
    the episode ended early on or None). After an early end the history holds the
    divergence bound and the schedule the last applied gains.
    """
    ep = rollout_episodes(policy, EnvConfig.from_env_kwargs(env_kwargs), eval_seed, options)
    return ep.e_max[0], ep.gains[0], ep.ended_at(0)


def rollout_episodes(
    policy: PolicyPredictor,
    cfg: EnvConfig,
    seed: int | list[int],
    options: dict[str, Any] | None = None,
) -> Episodes:
    """:func:`rollout_policy` as :class:`~agents.tuners.budget.Episodes`: one episode, or
    one per seed of a list, in one batch (the predictor sees the (B, 10) observations)."""
    seeds = [seed] if isinstance(seed, (int, np.integer)) else list(seed)
    _, _, bound = task_constants(cfg)
    venv = make_vec(cfg, len(seeds))
    try:

        def act(_ell: int, obs: np.ndarray) -> np.ndarray:
            action, _ = policy.predict(obs, deterministic=True)
            return np.asarray(action, dtype=np.float32).reshape(len(seeds), 4)

        return play(venv, seeds, cfg.horizon, act, bound, options)
    finally:
        venv.close()


def policy_episodes(policy: GainPolicy | dict, cfg: EnvConfig, seeds: list[int]) -> Episodes:
    """Episodes of a gain policy (or its dict) closed loop, one per reset seed, in one
    batch on the env's absolute action mode (not charged: the referee's path)."""
    pol = as_policy(policy)
    if cfg.env_kwargs.get("action_mode", "absolute") != "absolute":
        cfg = EnvConfig.from_env_kwargs({**cfg.env_kwargs, "env_id": cfg.env_id,
                                         "action_mode": "absolute"}, check=False)  # fmt: skip
    space, _, bound = task_constants(cfg)
    venv = make_vec(cfg, len(seeds))
    try:
        return play_policies(venv, space, [pol], [list(seeds)], cfg.horizon, bound)
    finally:
        venv.close()


def _metrics(ep: Episodes, gains: np.ndarray, floor_tol: float) -> dict[str, Any]:
    e = ep.e_max[0]
    s = summary(e, ep.ended_at(0), floor_tol)
    return {
        "e0": s["e0"],
        "final_e_max": s["final"],
        "peak_e_max": s["peak"],  # e^max = max_l e_l^max (section 4)
        "monotone": s["monotone"],
        "monotone_tol": s["monotone_tol"],
        "diverged": s["diverged_at"] is not None,
        "diverged_at": s["diverged_at"],
        "episode_return": float(ep.returns[0]),
        "n_trials": len(e),
        "gains": np.asarray(gains, dtype=float).tolist(),
        "e_max": e.tolist(),
    }


def evaluate(
    result_or_policy: TuningResult | GainPolicy | dict | PolicyPredictor | np.ndarray | list,
    env_kwargs: dict[str, Any] | None = None,
    n_trials: int | None = None,
    *,
    eval_seed: int = 0,
) -> dict[str, Any]:
    """Score a tuning result, gains, a schedule or an SB3 model on the same metrics.

    Args:
        result_or_policy: what to score.
        env_kwargs: env kwargs (plant, friction, reward weights, budget, ``env_id``, ...).
        n_trials: trials of the evaluation episode (default: the env's ``budget``);
            a schedule must have exactly this many rows.
        eval_seed: reset seed of the evaluation episode.

    Returns:
        A dict with ``e0``, ``final_e_max``, ``peak_e_max`` (max over l), ``monotone``
        (strict), ``monotone_tol`` (rises up to the env's monotone tolerance allowed:
        its ``info["monotone"]`` at the end), ``diverged`` (ended early), ``diverged_at``,
        ``episode_return`` (the sum of the env's rewards), ``n_trials``, ``gains``
        (those given, or the schedule a predictor applied) and the ``e_max`` history.
    """
    kw = dict(env_kwargs or {})
    if n_trials is not None:
        kw["budget"] = int(n_trials)
    obj = result_or_policy
    if isinstance(obj, TuningResult):
        obj = obj.gains if obj.policy is None else obj.policy
    if isinstance(obj, (GainPolicy, dict)):
        cfg = EnvConfig.from_env_kwargs({**kw, "action_mode": "absolute"})
        _, tol, _ = task_constants(cfg)
        ep = policy_episodes(obj, cfg, [eval_seed])
        return _metrics(ep, ep.gains[0], tol)
    if not isinstance(obj, (np.ndarray, list, tuple)) and isinstance(obj, PolicyPredictor):
        cfg = EnvConfig.from_env_kwargs(kw)
        _, tol, _ = task_constants(cfg)
        ep = rollout_episodes(obj, cfg, eval_seed, None)
        return _metrics(ep, ep.gains[0], tol)
    g = np.asarray(obj, dtype=np.float64)
    if g.ndim == 2 and n_trials is None:
        kw["budget"] = g.shape[0]
    cfg = EnvConfig.from_env_kwargs({**kw, "action_mode": "absolute"})
    space, tol, bound = task_constants(cfg)
    venv = make_vec(cfg, 1)
    try:
        ep = replay(venv, space, g[None], [eval_seed], cfg.horizon, bound)
    finally:
        venv.close()
    return _metrics(ep, g, tol)


def deterministic(env_kwargs: dict[str, Any] | None) -> bool:
    """True if every reset seed of the task ``env_kwargs`` gives the same episode (the
    env's ``core.stochastic`` is False): then its splits hold one seed each."""
    kw = {k: v for k, v in dict(env_kwargs or {}).items() if k not in INTERFACE_KEYS}
    env = EnvConfig.from_env_kwargs(kw, check=False).make()
    try:
        return not env.unwrapped.core.stochastic
    finally:
        env.close()


def split_seeds(
    env_kwargs: dict[str, Any] | None, split: str = "test", n: int | None = None
) -> list[int]:
    """The reset seeds of ``split`` (``"test"`` or ``"validation"``) of the task
    ``env_kwargs`` (:mod:`ilc_gym.envs.splits`; ``n`` overrides the set's size)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    make = splits.test_seeds if split == "test" else splits.validation_seeds
    return make(deterministic(env_kwargs), n)


def validation_sets(cfg: EnvConfig, n: int | None = None) -> list[tuple[EnvConfig, list[int]]]:
    """The validation episodes of the task of ``cfg``, as [(EnvConfig, reset seeds)]: the
    task's validation seeds (:func:`split_seeds`, ``n`` of them; a deterministic task has
    one); on the robot family (``robot_family="train"``), the held-out draws of its
    validation set, one validation seed each
    (:data:`ilc_gym.envs.splits.FAMILY_VALIDATION_DRAWS`). Model selection uses these,
    never the test set."""
    kw = {**cfg.env_kwargs, "env_id": cfg.env_id}
    if kw.get("robot_family") == "train":
        seeds = splits.validation_seeds(False, 1)
        return [(EnvConfig.from_env_kwargs({**kw, "robot_family": "heldout", "heldout_index": i}),
                 seeds) for i in splits.FAMILY_VALIDATION_DRAWS]  # fmt: skip
    task = {k: v for k, v in kw.items() if k not in INTERFACE_KEYS}
    # a deterministic task (TT3000ILC-v0) has one validation episode
    return [
        (
            EnvConfig.from_env_kwargs(kw),
            split_seeds(task, "validation", None if deterministic(task) else n),
        )
    ]


def verdict(returns: object, split: str, diverged: object = None) -> dict[str, Any]:
    """The referee's record of returns over a split's episodes: ``split``, ``n``,
    ``mean``, ``se`` (standard error of the mean, ``std(ddof=1) / sqrt(n)``; 0 for one
    episode), ``iqm`` (mean of the middle 50 %, as ``scipy.stats.trim_mean(r, 0.25)``),
    ``diverged`` (episodes that ended early) and the per-seed ``returns`` in seed order."""
    r = np.asarray(returns, dtype=np.float64).ravel()
    if r.size < 1 or not np.isfinite(r).all():
        raise ValueError("returns must be a non-empty array of finite values")
    srt = np.sort(r)
    cut = int(0.25 * r.size)
    se = float(r.std(ddof=1) / np.sqrt(r.size)) if r.size > 1 else 0.0
    n_div = 0 if diverged is None else int(np.count_nonzero(diverged))
    return {
        "split": split, "n": int(r.size), "mean": float(r.mean()), "se": se,
        "iqm": float(srt[cut : r.size - cut].mean()), "diverged": n_div,
        "returns": r.tolist(),
    }  # fmt: skip


def judge(
    answer: TuningResult | GainPolicy | dict | PolicyPredictor | np.ndarray | list,
    env_kwargs: dict[str, Any] | None = None,
    *,
    split: str = "test",
    n: int | None = None,
) -> dict[str, Any]:
    """The referee's verdict on a final answer: its returns on every episode of the
    task's ``split`` (:mod:`ilc_gym.envs.splits`: 128 test seeds on a noisy task, the one
    episode of a deterministic one), in one batched call, not charged to anyone.

    ``answer`` is what :func:`evaluate` takes: a result (its ``policy`` if it has one,
    else its gains or schedule), gains (4,), a schedule (horizon, 4), a gain policy or
    its dict (closed loop), or an SB3 predictor (closed loop, deterministic). Every
    answer meets the same seeds (common random numbers), so two verdicts on the same
    task pair seed by seed. Returns the verdict of the episode returns: ``split``, ``n``,
    ``mean``, ``se``, ``iqm``, ``diverged`` and the per-seed ``returns``.
    """
    kw = {k: v for k, v in dict(env_kwargs or {}).items() if k != "action_mode"}
    obj = answer
    if isinstance(obj, TuningResult):
        obj = obj.gains if obj.policy is None else obj.policy
    key = _memo_key(kw, obj, split, n)
    if key is not None and key in _VERDICTS:  # the same answer on the same seeds: same bits
        return copy.deepcopy(_VERDICTS[key])
    v = _judge(obj, kw, env_kwargs, split, n)
    if key is not None:
        if len(_VERDICTS) >= _MEMO_SIZE:
            _VERDICTS.pop(next(iter(_VERDICTS)))
        _VERDICTS[key] = copy.deepcopy(v)
    return v


#: verdicts of answers already judged in this process (the oldest dropped first): a
#: heuristic's or a grid's runs answer the same gains at every seed
_VERDICTS: dict[str, dict[str, Any]] = {}
_MEMO_SIZE = 256


def _memo_key(kw: dict[str, Any], obj: Any, split: str, n: int | None) -> str | None:
    """A key for answers that are data (gains, schedules, built-in policies), else None."""
    import json

    if isinstance(obj, GainPolicy):
        try:
            obj = obj.to_dict()
        except Exception:  # a policy of the user's own that does not serialize
            return None
    elif isinstance(obj, (np.ndarray, list, tuple)):
        obj = np.asarray(obj, dtype=np.float64).tolist()
    elif not isinstance(obj, dict):
        return None  # a predictor: its state is not data
    try:
        return json.dumps([kw, obj, split, n], sort_keys=True, allow_nan=False)
    except (TypeError, ValueError):
        return None


def _judge(
    obj: Any, kw: dict[str, Any], env_kwargs: dict[str, Any] | None, split: str, n: int | None
) -> dict[str, Any]:
    """:func:`judge` without the memo."""
    seeds = split_seeds(kw, split, n)
    if isinstance(obj, (GainPolicy, dict)):
        cfg = EnvConfig.from_env_kwargs({**kw, "action_mode": "absolute"})
        ep = policy_episodes(obj, cfg, seeds)
    elif not isinstance(obj, (np.ndarray, list, tuple)) and isinstance(obj, PolicyPredictor):
        cfg = EnvConfig.from_env_kwargs(dict(env_kwargs or {}))
        ep = rollout_episodes(obj, cfg, seeds, None)
    else:
        g = np.asarray(obj, dtype=np.float64)
        if g.ndim == 2:
            kw["budget"] = g.shape[0]
        cfg = EnvConfig.from_env_kwargs({**kw, "action_mode": "absolute"})
        space, _, bound = task_constants(cfg)
        venv = make_vec(cfg, len(seeds))
        try:
            batch = np.broadcast_to(g, (len(seeds), *g.shape))
            ep = replay(venv, space, batch, seeds, cfg.horizon, bound)
        finally:
            venv.close()
    return verdict(ep.returns, split, ep.terminated)
