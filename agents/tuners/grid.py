"""Grid search over (Kp, Kv, Lp, Lv) on a log-spaced grid, run on the batched vector env.

Grid: each gain takes the value 0 plus ``m`` log-spaced values, the geometric
centres of ``m`` equal log-bins of [``g_lo``, ``g_hi``]. By default the range is
taken from the env's gain space (:func:`grid_range`): ``g_hi`` = 0.8 g_max and
``g_lo`` = g_hi / 4^decades, i.e. [0.25, 16] on ``TT3000ILC-v0`` (g_max 20, 3
decades) and [7.8, 8000] on ``TT3000DigitalILC-v0`` (1e4, 5 decades): the same part
of the log gain axis below the top of the box. On v0, m = 1 gives {0, 2}, m = 3
gives {0, 0.5, 2, 8} (the paper's 2 and 8 on the grid), m = 4 gives
{0, 0.42, 1.19, 3.36, 9.51}.

Fitting the budget: a full grid with k = m + 1 levels per gain costs
k^4 * horizon trials. The levels are grown one gain at a time, round robin in the
order Kv, Kp, Lv, Lp (most to least influential in Fig. 6-7), while the product of
level counts times the horizon stays within the budget. Every grid point is one
constant-gain episode of ``horizon`` trials on the batched vector env, played
through the refereed task (:class:`agents.tuners.plugins.Task`, ``chunk`` episodes per
batch, episode k reset with :func:`agents.tuners.budget.episode_seed` (seed, k)); the
best point by the env's return wins (the referee's choice when the answer is none),
ties going to the earlier point. Deterministic for a given seed (and
for any seed when the env has no random draws).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

from agents.tuners.plugins import Answer, SearchTuner, Task
from agents.tuners.protocol import BudgetExceeded
from ilc_gym.common.gains import GainSpace

__all__ = [
    "GridConfig", "GridTuner", "grid_levels", "grid_points", "grid_range", "levels_for_budget",
]  # fmt: skip

GROW_ORDER = (1, 0, 3, 2)  # Kv, Kp, Lv, Lp


@dataclass(frozen=True)
class GridConfig:
    """Range and size limits of the grid."""

    g_lo: float | None = None  # lower end of the log range of non-zero levels (None: env's)
    g_hi: float | None = None  # upper end of the log range of non-zero levels (None: env's)
    max_levels: int = 8  # at most this many levels (0 included) per gain
    chunk: int = 64  # grid points per vector-env batch (one kernel call per step)

    def __post_init__(self) -> None:
        if (self.g_lo is None) != (self.g_hi is None):
            raise ValueError("give both g_lo and g_hi, or neither (the env's range)")
        if self.g_lo is not None and not (0 < self.g_lo < self.g_hi):
            raise ValueError(f"need 0 < g_lo < g_hi, got g_lo={self.g_lo}, g_hi={self.g_hi}")
        if self.max_levels < 1:
            raise ValueError(f"max_levels must be >= 1, got {self.max_levels}")
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {self.chunk}")


def grid_range(space: GainSpace) -> tuple[float, float]:
    """The default (g_lo, g_hi) of an env's gain space: 0.8 g_max and g_hi / 4^decades."""
    g_hi = 0.8 * space.g_max
    return g_hi / 4.0**space.decades, g_hi


def grid_levels(k: int, g_lo: float = 0.25, g_hi: float = 16.0) -> np.ndarray:
    """k levels of one gain: 0 and the log-bin centres of k - 1 bins of [g_lo, g_hi]."""
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    m = k - 1
    if m == 0:
        return np.zeros(1)
    lo, hi = np.log(g_lo), np.log(g_hi)
    centres = lo + (hi - lo) * (np.arange(m) + 0.5) / m
    return np.concatenate([[0.0], np.exp(centres)])


def levels_for_budget(budget: int, horizon: int, max_levels: int = 8) -> tuple[int, ...]:
    """Levels per gain (Kp, Kv, Lp, Lv) of the largest round-robin grid within budget."""
    runs = budget // horizon
    if runs < 1:
        raise BudgetExceeded(f"grid: budget {budget} < one run of {horizon} trials")
    k = [1, 1, 1, 1]
    grown = True
    while grown:
        grown = False
        for i in GROW_ORDER:
            if k[i] >= max_levels:
                continue
            trial = list(k)
            trial[i] += 1
            if int(np.prod(trial)) <= runs:
                k = trial
                grown = True
    return tuple(k)


def grid_points(
    levels: tuple[int, ...], cfg: GridConfig | None = None, space: GainSpace | None = None
) -> np.ndarray:
    """All grid points (prod(levels), 4) in lexicographic (Kp, Kv, Lp, Lv) order; the
    range is ``cfg``'s, else :func:`grid_range` of ``space`` (default: v0's space)."""
    cfg = cfg or GridConfig()
    lo, hi = (cfg.g_lo, cfg.g_hi) if cfg.g_lo is not None else grid_range(space or GainSpace())
    axes = [grid_levels(k, lo, hi) for k in levels]
    return np.array(list(itertools.product(*axes)), dtype=np.float64)


class GridTuner(SearchTuner):
    """Exhaustive search of the largest log-spaced grid that fits the budget."""

    name = "grid"

    def __init__(self, config: GridConfig | None = None, levels: tuple[int, ...] | None = None):
        self.config = config or GridConfig()
        self.levels = levels

    def search(self, task: Task) -> Answer:
        """Every grid point, ``chunk`` per batch; the answer is the best point played."""
        budget = task.budget
        levels = self.levels or levels_for_budget(budget, task.horizon, self.config.max_levels)
        pts = grid_points(levels, self.config, task.gain_space)
        if len(pts) > task.max_episodes:
            raise BudgetExceeded(
                f"grid of {len(pts)} points x {task.horizon} trials exceeds budget {budget}"
            )
        for start in range(0, len(pts), self.config.chunk):
            task.evaluate_gains(pts[start : start + self.config.chunk])
        return Answer(
            extra={"levels": list(levels), "n_points": len(pts), "config": asdict(self.config)}
        )
