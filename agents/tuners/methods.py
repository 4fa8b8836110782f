"""The tuning methods by id: ``make_tuner`` builds one, ``run_tuner`` runs it.

The ids are those of ``ilc-gym tune --method`` and ``compare --methods``: heuristic,
grid, optuna-tpe/-cmaes/-gp, the RL agents ppo/sac/td3 with their default
hyperparameters and ppo-tuned/sac-tuned/td3-tuned with those ``ilc-gym rl-search``
found. Optuna and the RL agents are imported when asked for (they need the ``tune``
and ``rl`` extras).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.tuners.protocol import Tuner, TuningResult

__all__ = ["METHODS", "RL_METHODS", "make_tuner", "run_tuner"]

METHODS = (
    "heuristic", "grid", "optuna-tpe", "optuna-cmaes", "optuna-gp", "ppo", "sac", "td3",
    "ppo-tuned", "sac-tuned", "td3-tuned",
)  # fmt: skip
#: RL method ids: the default hyperparameters, and those ``ilc-gym rl-search`` tuned
RL_METHODS = ("ppo", "sac", "td3", "ppo-tuned", "sac-tuned", "td3-tuned")


def make_tuner(
    method: str,
    *,
    action_mode: str = "absolute",
    out_dir: str | Path | None = None,
    storage: str | None = None,
    rl_overrides: dict[str, Any] | None = None,
    tensorboard: str | Path | None = None,
) -> Tuner:
    """The tuner for ``method`` (RL methods in ``action_mode`` and logging to TensorBoard
    in ``tensorboard``; others ignore both). ``<algo>-tuned`` is the RL agent with the
    hyperparameters of ``agents/hyperparams/tuned/<algo>.yml`` (``ilc-gym rl-search``)."""
    if method == "heuristic":
        from agents.tuners.heuristic import HeuristicTuner

        return HeuristicTuner()
    if method == "grid":
        from agents.tuners.grid import GridTuner

        return GridTuner()
    if method in ("optuna-tpe", "optuna-cmaes", "optuna-gp"):
        from agents.tuners.optuna_tuner import OptunaTuner

        return OptunaTuner(method.split("-")[1], storage=storage, out_dir=out_dir)
    if method in RL_METHODS:
        from agents.tuners.rl import RLTuner

        return RLTuner(
            method.removesuffix("-tuned"), action_mode, hyperparams=rl_overrides,
            out_dir=out_dir, tensorboard=tensorboard, tuned=method.endswith("-tuned"),
            # the tuned methods run as their search did (rl_search: 1 thread for all)
            **({"torch_threads": 1} if method.endswith("-tuned") else {}),
        )  # fmt: skip
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def run_tuner(
    method: str,
    budget: int,
    seed: int,
    env_kwargs: dict[str, Any],
    *,
    action_mode: str = "absolute",
    out_dir: str | Path | None = None,
    storage: str | None = None,
    rl_overrides: dict[str, Any] | None = None,
    tensorboard: str | Path | None = None,
) -> TuningResult:
    """Build the tuner, run it and check it kept to its budget."""
    tuner = make_tuner(
        method, action_mode=action_mode, out_dir=out_dir, storage=storage,
        rl_overrides=rl_overrides, tensorboard=tensorboard,
    )  # fmt: skip
    res = tuner.tune(budget, seed, env_kwargs)
    if res.trials_spent > budget:
        raise RuntimeError(f"{method} spent {res.trials_spent} > budget {budget}")
    res.extra["env_kwargs"] = dict(env_kwargs)
    return res
