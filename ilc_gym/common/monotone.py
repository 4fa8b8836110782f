"""Monotone convergence, one definition: no trial-to-trial rise of e_l^max above ``atol``.

The paper's goal is a monotonically decreasing e_l^max. The simulators' results
(``ILCResult.monotone``), the env's flags, the tuners, the referee and the paper
reproduction all read it from here. ``atol = 0`` is the strict test (no rise at all);
the tolerant one (``atol`` > 0, the env's ``monotone_tol``, default 2 ``e_floor``,
:class:`ilc_gym.envs.reward.RewardConfig`) ignores the wiggles of e_l^max at the
numerical floor.
"""

from __future__ import annotations

import numpy as np

__all__ = ["is_monotone", "monotone_step"]


def is_monotone(e_max: np.ndarray, atol: float = 0.0) -> bool:
    """True if e_{l+1}^max - e_l^max <= atol for every l (atol = 0: non-increasing).

    The one definition of monotone convergence used by the env's flags, the
    simulator's results, the tuners, the referee and the paper reproduction
    (``atol`` > 0 ignores rises at the numerical floor).
    """
    return bool(np.all(np.diff(np.asarray(e_max, dtype=np.float64)) <= atol))


def monotone_step(e: float, e_prev: float | None, atol: float = 0.0) -> bool:
    """:func:`is_monotone` for one trial: True if e - e_prev <= atol (or l = 0).

    Same arithmetic as :func:`is_monotone`, so a flag and'ed over the trials equals
    :func:`is_monotone` of the history bit for bit.
    """
    return e_prev is None or e - e_prev <= atol
