"""Sequential baselines: gain policies fitted by CMA-ES on training seeds.

Three tuners of one shape, in the refereed protocol (:mod:`agents.tuners.plugins`: they
see the task only through :class:`~agents.tuners.plugins.Task`, within its budget):

- ``cmaes-constant``: constant gains (4 parameters), the baseline the other two are
  paired against, fitted the same way with the same budget;
- ``cmaes-schedule``: a two-phase schedule (:class:`~agents.tuners.policies.PhaseSchedule`):
  gains ``first`` for trials 0 .. k-1, ``second`` from trial k on (9 parameters: two
  gain vectors and the switch trial k in 1 .. horizon-1);
- ``cmaes-switch``: the closed-loop switch rule (:class:`~agents.tuners.policies.SwitchRule`):
  ``high`` gains until the error the last trial left falls below a threshold, then
  ``low`` (9 parameters: two gain vectors and the threshold, 1 to 100 ``e_floor``,
  log-spaced; one encoder count on the digital task).

Each candidate is played on the same ``n_train`` training episodes
(:meth:`Task.training_seeds`: common random numbers; on the robot family's training
split each seed is also a training robot), and scored by its mean return over them.
CMA-ES (the ``cmaes`` package, Optuna's CMA-ES backend, ask/tell, seeded with the run's
seed) runs generations of ``popsize`` candidates as one batched env call, as long as a
whole generation fits in the budget (a budget below :data:`MIN_GENERATIONS` generations
uses fewer training episodes per candidate, down to one, then fewer candidates; below
two episodes it plays the start once). The answer is the candidate with the best
training mean (ties: the earlier), so the referee judges the policy on episodes it was
not fitted on. The first generation also plays the start (for the schedule and the
switch rule: both phases at ``start``, i.e. constant gains), so the answer's training
mean is never below the start's.

Gains are searched in the env's action coordinates ([-1, 1] per gain, log-spaced gains,
:class:`ilc_gym.common.gains.GainSpace`), from ``start`` (default the centre of the box;
``start=gains`` warm-starts both phases there), step ``sigma0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.tuners.plugins import SearchTuner
from agents.tuners.policies import ConstantGains, GainPolicy, PhaseSchedule, SwitchRule

__all__ = ["KINDS", "SequentialConfig", "SequentialTuner", "decode"]

#: tuner kind -> number of parameters
KINDS = {"constant": 4, "schedule": 9, "switch": 9}
#: a switch rule's threshold spans 10**0 .. 10**THRESHOLD_DECADES e_floor
THRESHOLD_DECADES = 2.0
#: a budget below this many generations of ``popsize x n_train`` episodes fits on fewer
#: training episodes (down to one) and, below one episode per candidate, fewer candidates
MIN_GENERATIONS = 3


@dataclass(frozen=True)
class SequentialConfig:
    """``n_train`` training episodes per candidate, ``popsize`` candidates per generation
    (None: CMA-ES's default, 4 + 3 ln n), ``sigma0`` initial step in action coordinates,
    ``start`` initial gains of every phase (None: the box centre), ``max_generations``
    (None: as many as the budget affords)."""

    n_train: int = 8
    popsize: int | None = None
    sigma0: float = 0.3
    start: tuple[float, float, float, float] | None = None
    max_generations: int | None = None


def decode(kind: str, x: np.ndarray, space: Any, horizon: int, e_floor: float) -> GainPolicy:
    """The policy of parameter vector ``x`` (action coordinates, and for the schedule
    and switch rule a last coordinate in [0, 1] for the switch trial or threshold)."""
    x = np.asarray(x, dtype=np.float64)
    starts = (0,) if kind == "constant" else (0, 4)
    g = [np.minimum(space.to_gains(x[i : i + 4]), space.g_max) for i in starts]
    if kind == "constant":
        return ConstantGains(g[0])
    u = float(np.clip(x[8], 0.0, 1.0))
    if kind == "schedule":
        k = 1 + round(u * (horizon - 2)) if horizon > 2 else 1
        return PhaseSchedule([g[0], g[1]], [k])
    return SwitchRule(g[0], g[1], e_floor * 10.0 ** (THRESHOLD_DECADES * u))


class SequentialTuner(SearchTuner):
    """CMA-ES on the mean training return of a constant, two-phase or switch-rule policy
    (module docstring). A refereed tuner: ``search(task)`` returns its answer."""

    def __init__(self, kind: str = "schedule", config: SequentialConfig | None = None) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
        self.kind = kind
        self.config = config or SequentialConfig()
        self.name = f"cmaes-{kind}"

    def search(self, task: Any) -> GainPolicy | None:
        from cmaes import CMA

        cfg = self.config
        dim = KINDS[self.kind]
        space = task.gain_space
        start = np.zeros(4) if cfg.start is None else space.to_action(cfg.start).astype(float)
        mean = np.concatenate([start] * (1 if dim == 4 else 2) + ([[0.5]] if dim == 9 else []))
        bounds = np.array([[-1.0, 1.0]] * (dim - (dim == 9)) + ([[0.0, 1.0]] if dim == 9 else []))
        popsize = cfg.popsize or 4 + int(3 * math.log(dim))
        n_train = cfg.n_train
        if task.max_episodes < (MIN_GENERATIONS * popsize + 1) * n_train:  # a small budget
            n_train = max(1, task.max_episodes // (MIN_GENERATIONS * popsize + 1))
            popsize = max(2, min(popsize, task.max_episodes // n_train - 1))
        if task.max_episodes < (popsize + 1) * n_train:  # not one generation: play the start
            if task.max_episodes < 1:
                return None  # nothing played: the referee reports the budget
            first = decode(self.kind, mean, space, task.horizon, task.e_floor)
            task.play([first])
            return first
        opt = CMA(mean=mean, sigma=cfg.sigma0, bounds=bounds, seed=task.seed,
                  population_size=popsize)  # fmt: skip
        seeds = task.training_seeds(n_train)
        start_policy = decode(self.kind, mean, space, task.horizon, task.e_floor)
        best: tuple[float, GainPolicy] | None = None
        gen = 0
        while task.max_episodes >= (popsize + (gen == 0)) * n_train:
            if cfg.max_generations is not None and gen >= cfg.max_generations:
                break
            xs = [opt.ask() for _ in range(popsize)]
            pols = [decode(self.kind, x, space, task.horizon, task.e_floor) for x in xs]
            # the first generation also plays the start (not told to CMA-ES), so the
            # answer's training mean is never below the start's
            batch = [start_policy, *pols] if gen == 0 else pols
            means = task.play(batch, seeds).mean(axis=1)
            for p, m in zip(batch, means, strict=True):
                if best is None or m > best[0]:
                    best = (float(m), p)
            told = means[1:] if gen == 0 else means
            opt.tell([(x, -float(m)) for x, m in zip(xs, told, strict=True)])
            gen += 1
        return None if best is None else best[1]
