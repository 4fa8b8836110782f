"""Limit cycles of e_l^max at the sensor floor of ``TT3000DigitalILC-v0``.

At well-tuned gains most episodes settle at the encoder's resolution, e_l^max wiggling
by a fraction of a count from trial to trial. Some lock instead into a periodic
pattern of one to five counts that repeats until the episode ends. The rule here says
which episodes do, from the e_l^max history alone:

    over the last ``window`` trials (default 16), e_l^max is periodic with some period
    p in ``periods`` (default 2 to 8): |e_l - e_{l-p}| <= ``tol`` e_floor (default half
    a count) for every pair inside the window; and its amplitude, max - min over the
    window, is at least ``min_amplitude`` e_floor (default one count).

The period reported is the smallest p that passes. Settled noise at the floor is not
periodic at an amplitude of a count, and a single spike does not repeat, so neither
counts. Periods up to 8 need two full periods in 16 trials.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["MIN_AMPLITUDE", "PERIODS", "TOL", "WINDOW", "cycle_period", "wilson_interval"]

WINDOW = 16  # trials at the end of the episode that the rule looks at
PERIODS = tuple(range(2, 9))  # candidate periods, in trials
TOL = 0.5  # [e_floor] repeat tolerance
MIN_AMPLITUDE = 1.0  # [e_floor] smallest max - min over the window that counts


def cycle_period(
    e_max: object,
    e_floor: float,
    *,
    window: int = WINDOW,
    periods: Iterable[int] = PERIODS,
    tol: float = TOL,
    min_amplitude: float = MIN_AMPLITUDE,
) -> int | None:
    """The period of a floor limit cycle in the last ``window`` trials, or None.

    ``e_max`` is one episode's e_l^max history [rad], ``e_floor`` the env's reward floor
    (one encoder count on the digital task), ``tol`` and ``min_amplitude`` in units of
    ``e_floor``.
    """
    e = np.asarray(e_max, dtype=np.float64)
    if e.ndim != 1 or len(e) < window:
        raise ValueError(f"e_max must be a history of at least {window} trials, got {e.shape}")
    w = e[-window:] / float(e_floor)
    if not np.all(np.isfinite(w)) or w.max() - w.min() < min_amplitude:
        return None
    for p in periods:
        if 1 <= p <= window // 2 and np.max(np.abs(w[p:] - w[:-p])) <= tol:
            return int(p)
    return None


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a rate of ``k`` in ``n``."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)
