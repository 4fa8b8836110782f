"""The tuning methods by id: ``make_tuner`` builds one, ``run_tuner`` runs it.

The ids are those of ``ilc-gym tune --method`` and ``compare --methods``: heuristic,
grid, optuna-tpe/-cmaes/-gp, the RL agents ppo/sac/td3 with their default
hyperparameters and ppo-tuned/sac-tuned/td3-tuned with those ``ilc-gym rl-search``
found; cmaes-constant/-schedule/-switch, CMA-ES fits of constant gains, a two-phase
schedule and a closed-loop switch rule on training seeds (:mod:`agents.tuners.sequential`).
Optuna and the RL agents are imported when asked for (they need the ``tune``
and ``rl`` extras). Any other method is a tuner from outside the package
(:mod:`agents.tuners.plugins`): ``module.path:Name``, an installed entry point of the
group ``ilc_gym.tuners``, or (in Python) a tuner class or object.

Every tuner, built-in or not, has ``search(task)`` and is run by the same referee
(:func:`agents.tuners.plugins.referee`), whose count of trials is the result's; the RL
agents train on the vector env the task hands out and charges
(:meth:`agents.tuners.plugins.Task.vector_env`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.tuners.protocol import Tuner, TuningResult

__all__ = [
    "METHODS", "RL_METHODS", "SEQUENTIAL_METHODS", "check_method", "file_key", "make_tuner",
    "method_type", "run_tuner",
]  # fmt: skip

METHODS = (
    "heuristic", "grid", "optuna-tpe", "optuna-cmaes", "optuna-gp", "ppo", "sac", "td3",
    "ppo-tuned", "sac-tuned", "td3-tuned", "cmaes-constant", "cmaes-schedule", "cmaes-switch",
)  # fmt: skip
#: the sequential baselines (:mod:`agents.tuners.sequential`), and the constant gains
#: fitted the same way
SEQUENTIAL_METHODS = ("cmaes-constant", "cmaes-schedule", "cmaes-switch")
#: RL method ids: the default hyperparameters, and those ``ilc-gym rl-search`` tuned
RL_METHODS = ("ppo", "sac", "td3", "ppo-tuned", "sac-tuned", "td3-tuned")


def check_method(method: str, builtin: tuple[str, ...] = METHODS) -> str:
    """``method`` if it is one of ``builtin`` or names a loadable outside tuner, else the
    ``ValueError`` saying what is wrong (loads the plugin once: nothing runs)."""
    if method in builtin:
        return method
    from agents.tuners.plugins import load_tuner

    try:
        load_tuner(method)
    except ValueError as exc:
        raise ValueError(f"{exc}; built-in methods: {', '.join(builtin)}") from None
    return method


def method_type(builtin: tuple[str, ...] = METHODS) -> Callable[[str], str]:
    """An argparse ``type`` for ``--method``: :func:`check_method` against ``builtin``, its
    error reported as ``argument --method: ...`` (one line, exit status 2)."""

    def method(text: str) -> str:
        try:
            return check_method(text, builtin)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return method


def file_key(method: str) -> str:
    """``method`` as it appears in file names: ``module.path:Name`` -> ``module.path+Name``."""
    return method.replace(":", "+")


def make_tuner(
    method: str | object,
    *,
    action_mode: str = "absolute",
    out_dir: str | Path | None = None,
    storage: str | None = None,
    rl_overrides: dict[str, Any] | None = None,
    tensorboard: str | Path | None = None,
) -> Tuner:
    """The tuner for ``method`` (RL methods in ``action_mode`` and logging to TensorBoard
    in ``tensorboard``; others ignore both). ``<algo>-tuned`` is the RL agent with the
    hyperparameters of ``agents/hyperparams/tuned/<algo>.yml`` (``ilc-gym rl-search``).

    Any other ``method`` is an outside tuner (:func:`agents.tuners.plugins.load_tuner`):
    a ``module.path:Name`` or entry-point spec, a class or an object, with
    ``search(task)`` (a subclass of a built-in tuner has it); anything else, e.g. an
    object with only ``tune(budget, seed, env_kwargs)``, is refused with a
    ``ValueError``."""
    if not isinstance(method, str) or method not in METHODS:
        from agents.tuners.plugins import load_tuner

        return load_tuner(method)  # type: ignore[return-value]
    if method == "heuristic":
        from agents.tuners.heuristic import HeuristicTuner

        return HeuristicTuner()
    if method == "grid":
        from agents.tuners.grid import GridTuner

        return GridTuner()
    if method in ("optuna-tpe", "optuna-cmaes", "optuna-gp"):
        from agents.tuners.optuna_tuner import OptunaTuner

        return OptunaTuner(method.split("-")[1], storage=storage, out_dir=out_dir)
    if method in SEQUENTIAL_METHODS:
        from agents.tuners.sequential import SequentialTuner

        return SequentialTuner(method.removeprefix("cmaes-"))  # type: ignore[return-value]
    if method in RL_METHODS:
        from agents.tuners.rl import RLTuner

        return RLTuner(
            method.removesuffix("-tuned"), action_mode, hyperparams=rl_overrides,
            out_dir=out_dir, tensorboard=tensorboard, tuned=method.endswith("-tuned"),
            # the tuned methods run as their search did (rl_search: 1 thread for all)
            **({"torch_threads": 1} if method.endswith("-tuned") else {}),
        )  # fmt: skip
    raise AssertionError(method)  # unreachable: every id of METHODS is handled above


def run_tuner(
    method: str | object,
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
    """Build the tuner, run it through the referee and return the referee's result.

    Every tuner with ``search(task)`` (the built-in heuristic, grid, Optuna and
    sequential tuners, and any outside one: a spec, class or object) is run by
    :func:`agents.tuners.plugins.referee`, which builds the task, enforces the budget and
    counts the trials: the result's ``trials_spent`` is the referee's count, never the
    tuner's. Its method is the built-in id's name, the spec, or the object's ``name``.
    An object without ``search`` (e.g. one that reports its own result from
    ``tune(budget, seed, env_kwargs)``) is refused with a ``ValueError``. The RL agents
    are run the same way; ``action_mode``, ``base_gains`` and ``residual_decades`` among
    ``env_kwargs`` are their way of acting (``take_interface``), the rest is the task.

    Every result's ``extra["unrefereed_trials"]`` is the number of trials the process's
    simulators ran (:func:`ilc_gym.sim.ledger.trials_run`) from building the tuner to its
    answer beyond those of its budgeted episodes (at most the budget): 0 for a tuner that
    simulates only through its budget, the trials of any env or simulator of its own
    otherwise."""
    from agents.tuners.plugins import referee
    from ilc_gym.sim import ledger

    start = ledger.trials_run()
    tuner = make_tuner(
        method, action_mode=action_mode, out_dir=out_dir, storage=storage,
        rl_overrides=rl_overrides, tensorboard=tensorboard,
    )  # fmt: skip
    built = ledger.trials_run() - start  # simulated while the tuner was built
    if isinstance(method, str):
        label = tuner.name if method in METHODS else method
    else:
        label = getattr(tuner, "name", type(tuner).__name__)
    task_kwargs = dict(env_kwargs)
    if callable(getattr(tuner, "take_interface", None)):  # an RL agent: how it acts is its own
        task_kwargs = tuner.take_interface(task_kwargs)
    res = referee(tuner, budget, seed, task_kwargs, label)
    res.extra["unrefereed_trials"] += built
    if res.trials_spent > budget:
        raise RuntimeError(f"{method} spent {res.trials_spent} > budget {budget}")
    res.extra["env_kwargs"] = dict(env_kwargs)
    return res
