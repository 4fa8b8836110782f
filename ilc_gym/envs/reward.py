"""The per-trial reward and the episode score, shared by the environment and the tuners.

Physics-free and Gymnasium-free so that every tuning policy is scored by the same
numbers. The formula (also in the env docstring):

    r_l = -log10(1 + e_l / e_floor)
          - w_mono * min(rise_cap, max(0, e_l - e_{l-1}) / (e_{l-1} + e_floor))

with the monotonicity term only for l >= 1. ``e_floor`` makes the error term finite at
e = 0 and makes the rise term scale-free above the floor but nearly free for wiggles
below it. Its default, 1e-5 rad, sits above the RK4 integration floor of
``TT3000ILC-v0`` (4.1e-6 rad on the default grid), so that integration error earns
almost nothing (in 0.1.0 it was 1e-6 rad, the paper's stated Runge-Kutta accuracy, and
more than half of the best return was integration error); ``TT3000DigitalILC-v0`` sets
it to one encoder count.
Since a non-diverged trial has e_l <= divergence_bound, r_l lies in
[r_min, 0] with ``r_min = -log10(1 + bound / e_floor) - w_mono * rise_cap``.
A diverged trial ends the episode with ``r_min * (1 + remaining)``, the worst
reward for itself and for every trial left in the budget, so that diverging is
never cheaper than running on.

Monotone convergence has one definition, :func:`ilc_gym.common.monotone.is_monotone`
(a history) and :func:`~ilc_gym.common.monotone.monotone_step` (one trial), with two
tolerances: strict (``atol = 0``, no rise at all) and tolerant (``atol =
RewardConfig.monotone_atol``, default ``MONOTONE_TOL_FACTOR * e_floor`` = 2 e_floor),
which ignores the wiggles of e_l^max at the integration floor. Near the floor (4.1e-6
rad on the default grid) e_l^max wiggles by up to ~1.4e-6 rad from trial to trial at
the paper's gains, so the strict flag reads "not monotone" for a run that converges
monotonically to the floor; the tolerant one is what the env reports as
``info["monotone"]``, the referee as ``monotone_tol`` and the paper reproduction as its
"tol" verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ilc_gym.common.validate import check_range, check_real

__all__ = [
    "MONOTONE_TOL_FACTOR",
    "RewardConfig",
    "episode_return",
    "trial_reward",
]

#: Default tolerance of the tolerant monotone flag, in units of ``e_floor``: a rise
#: e_{l+1} - e_l <= 2 e_floor is floor wiggle, not a transient.
MONOTONE_TOL_FACTOR = 2.0


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward (all finite and positive) and the monotone tolerance.

    ``monotone_tol`` is not a reward weight: it is the tolerance of the tolerant
    monotone flag (:attr:`monotone_atol`), kept here because its default follows
    ``e_floor``. None (default): ``MONOTONE_TOL_FACTOR * e_floor``; else finite >= 0.
    """

    e_floor: float = 1e-5  # [rad] floor of e_l^max (above the RK4 floor of TT3000ILC-v0)
    w_mono: float = 1.0  # weight of the relative-rise penalty
    rise_cap: float = 10.0  # cap on the relative rise (keeps the reward bounded)
    divergence_bound: float = 1.0e3  # [rad] must equal the simulator's bound
    monotone_tol: float | None = None  # [rad] tolerance of the monotone flag (None: 2 e_floor)

    def __post_init__(self) -> None:
        # ranges (ilc_gym.common.validate.ENV_RANGES): e_floor in [1e-12, 1] rad, w_mono in
        # [0, 1e3], rise_cap in (0, 1e3], divergence_bound in (0, 1e4] rad, so r_min is
        # finite (>= -2e3 - 16) and so is r_min * (1 + remaining) for any budget
        for name in ("e_floor", "w_mono", "rise_cap", "divergence_bound"):
            object.__setattr__(self, name, float(check_range(getattr(self, name), name)))
        tol = self.monotone_tol
        if tol is not None:
            object.__setattr__(self, "monotone_tol", check_real(tol, "monotone_tol", 0.0, 1.0))

    @property
    def monotone_atol(self) -> float:
        """[rad] tolerance of the tolerant monotone flag (``info["monotone"]``)."""
        if self.monotone_tol is None:
            return MONOTONE_TOL_FACTOR * self.e_floor
        return float(self.monotone_tol)

    @property
    def r_min(self) -> float:
        """The worst reward of a non-diverged trial."""
        return -math.log10(1.0 + self.divergence_bound / self.e_floor) - self.w_mono * self.rise_cap


def trial_reward(
    e: float,
    e_prev: float | None,
    diverged: bool,
    cfg: RewardConfig,
    remaining: int = 0,
) -> float:
    """Reward of one trial with e_l^max = ``e`` after ``e_prev`` (None for l = 0).

    ``remaining`` is the number of trials left in the budget after this one; it only
    matters on divergence.
    """
    if diverged or not math.isfinite(e):
        return float(cfg.r_min * (1 + max(0, int(remaining))))
    e = min(max(e, 0.0), cfg.divergence_bound)
    r = -math.log10(1.0 + e / cfg.e_floor)
    if e_prev is not None and e > e_prev:
        rise = (e - e_prev) / (e_prev + cfg.e_floor)
        r -= cfg.w_mono * min(cfg.rise_cap, rise)
    return float(r)


def episode_return(
    e_max: np.ndarray,
    diverged_at: int | None,
    cfg: RewardConfig,
    budget: int | None = None,
) -> float:
    """Sum of :func:`trial_reward` over a run's e_l^max history.

    ``diverged_at`` is the trial index of a divergence (its e entries are ignored).
    ``budget`` (default ``len(e_max)``) sets the trials left at a divergence.
    """
    e_max = np.asarray(e_max, dtype=np.float64)
    budget = len(e_max) if budget is None else budget
    total = 0.0
    prev: float | None = None
    stop = len(e_max) if diverged_at is None else diverged_at
    for ell in range(stop):
        total += trial_reward(float(e_max[ell]), prev, False, cfg)
        prev = float(e_max[ell])
    if diverged_at is not None:
        total += trial_reward(math.inf, prev, True, cfg, remaining=budget - diverged_at - 1)
    return float(total)
