"""Tuning policies for the ilc-gym tasks and their comparison.

One protocol (:mod:`agents.tuners.protocol`): every tuner has ``search(task)`` and is
run by the referee (:func:`run_tuner`), which returns a :class:`TuningResult`, scored by
one referee: :func:`judge` on the task's held-out test set (:mod:`ilc_gym.envs.splits`),
:func:`evaluate` for one display episode. The tuners and the referee are importable from here
(``agents.GridTuner``), wherever their modules live; the optional ones (Optuna, the RL
agents, which need the ``tune`` and ``rl`` extras) are imported on first use. So are
the protocol of an outside tuner (:class:`Task`, :class:`TaskTuner`, :class:`BudgetSpent`,
:func:`load_tuner`), :func:`run_tuner` (one tuner run by method id) and the normalized
score of the studies (:func:`normalized_score`, :func:`references`) and the loader of
their committed runs (:func:`load_runs`).

Layout: :mod:`agents.tuners` (the protocol, the trial budget, the tuners, the referee,
the env presets), :mod:`agents.study` (the commands that run studies over them, their
statistics and job store) and :mod:`agents.sb3_vec` (the SB3 adapter of the vector env).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "Answer",
    "BudgetExceeded",
    "BudgetSpent",
    "ConstantGains",
    "EnvConfig",
    "Episodes",
    "GainPolicy",
    "GridConfig",
    "GridTuner",
    "HeuristicConfig",
    "HeuristicTuner",
    "OptunaTuner",
    "PhaseSchedule",
    "PolicyPredictor",
    "RLTuner",
    "SequentialConfig",
    "SequentialTuner",
    "SwitchRule",
    "Task",
    "TaskTuner",
    "Tuner",
    "TuningResult",
    "evaluate",
    "judge",
    "load_runs",
    "load_tuner",
    "make_tuner",
    "normalized_score",
    "policy_from_dict",
    "references",
    "run_tuner",
]

#: public name -> the module that defines it
_HOMES = {
    "BudgetExceeded": "agents.tuners.protocol",
    "EnvConfig": "agents.tuners.protocol",
    "Tuner": "agents.tuners.protocol",
    "TuningResult": "agents.tuners.protocol",
    "HeuristicConfig": "agents.tuners.heuristic",
    "HeuristicTuner": "agents.tuners.heuristic",
    "GridConfig": "agents.tuners.grid",
    "GridTuner": "agents.tuners.grid",
    "OptunaTuner": "agents.tuners.optuna_tuner",
    "RLTuner": "agents.tuners.rl",
    "PolicyPredictor": "agents.tuners.evaluate",
    "evaluate": "agents.tuners.evaluate",
    "judge": "agents.tuners.evaluate",
    "make_tuner": "agents.tuners.methods",
    "run_tuner": "agents.tuners.methods",
    "Answer": "agents.tuners.plugins",
    "Episodes": "agents.tuners.budget",
    "BudgetSpent": "agents.tuners.plugins",
    "Task": "agents.tuners.plugins",
    "TaskTuner": "agents.tuners.plugins",
    "load_tuner": "agents.tuners.plugins",
    "load_runs": "agents.study.archive",
    "normalized_score": "agents.study.scores",
    "references": "agents.study.scores",
    "GainPolicy": "agents.tuners.policies",
    "ConstantGains": "agents.tuners.policies",
    "PhaseSchedule": "agents.tuners.policies",
    "SwitchRule": "agents.tuners.policies",
    "policy_from_dict": "agents.tuners.policies",
    "SequentialConfig": "agents.tuners.sequential",
    "SequentialTuner": "agents.tuners.sequential",
}


def __getattr__(name: str) -> Any:
    # imported on first use: `import agents` stays cheap and works without the extras
    if name not in _HOMES:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOMES[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
