"""Two tuners from outside ilc-gym, in its protocol (docs/own_tuner.md).

A tuner has a ``name`` and a ``search(task)`` method. It plays episodes of constant
gains through ``task.evaluate(actions)`` (actions in [-1, 1]^4, the env's absolute
action mode; one episode costs ``task.horizon`` trials) and returns nothing: the
referee keeps the best episode it played and stops it when the budget is spent.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["NGOptTuner", "RandomSearch"]


class RandomSearch:
    """Uniform random actions in [-1, 1]^4 (log-uniform gains), a batch at a time."""

    name = "random-search"

    def __init__(self, batch: int = 16) -> None:
        self.batch = batch

    def search(self, task) -> None:
        rng = np.random.default_rng(task.seed)
        while task.max_episodes > 0:
            n = min(self.batch, task.max_episodes)
            task.evaluate(rng.uniform(-1.0, 1.0, size=(n, 4)))


class NGOptTuner:
    """Nevergrad's NGOpt (its algorithm selector) on the action box, one episode per ask.

    NGOpt may pick SciPy's COBYLA, which warns at every start that the tolerance
    Nevergrad gives it is invalid (and replaces it): that warning is silenced here.
    """

    name = "ngopt"

    def search(self, task) -> None:
        import nevergrad as ng

        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore", message="COBYLA: Invalid RHOEND", category=UserWarning
            )
            param = ng.p.Array(shape=(4,), lower=-1.0, upper=1.0)
            param.random_state = np.random.RandomState(task.seed)
            opt = ng.optimizers.NGOpt(parametrization=param, budget=task.max_episodes)
            while task.max_episodes > 0:
                cand = opt.ask()
                ret = task.evaluate(cand.value)[0]
                opt.tell(cand, -float(ret))  # Nevergrad minimizes; the return is maximized
