"""The one home of the four gains (Kp, Kv, Lp, Lv): validation and action mapping.

Every entry point (``run_ilc``, the environment, the tuners) validates gains here,
and the environment maps normalized actions to physical gains with
:class:`GainSpace` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ilc_gym.common.validate import ParameterTypeError, check_range, real_array

__all__ = ["GAIN_NAMES", "PAPER_GAINS", "GainSpace", "validate_gains", "validate_schedule"]

#: Order of the gain vector everywhere: feedback (Kp, Kv) of eq. (3), learning (Lp, Lv) of eq. (2).
GAIN_NAMES = ("Kp", "Kv", "Lp", "Lv")

#: The paper's final choice, section 4: Kp = 1, Kv = 8, Lp = 2, Lv = 8.
PAPER_GAINS = (1.0, 8.0, 2.0, 8.0)


def validate_gains(gains: object, *, parameter: str = "gains") -> np.ndarray:
    """Return ``gains`` as a float64 array of shape (4,), or raise ``ValueError``.

    Gains must be real (bools, complex numbers and strings are refused with a
    :class:`~ilc_gym.common.validate.ParameterTypeError`), finite and non-negative; the
    message names ``parameter`` and the offending gain.
    """
    try:  # bools, complex numbers and strings are no gains (numpy would cast them)
        g = real_array(gains, parameter)
    except (TypeError, ValueError):
        raise ParameterTypeError(
            f"{parameter} must be 4 real numbers (Kp, Kv, Lp, Lv; not "
            f"bools, complex numbers or strings), got {gains!r}"
        ) from None
    if g.shape != (4,):
        raise ValueError(f"{parameter} must have length 4 (Kp, Kv, Lp, Lv), got shape {g.shape}")
    for name, v in zip(GAIN_NAMES, g, strict=True):
        if not math.isfinite(v):
            raise ValueError(f"{parameter}: {name} must be finite, got {v}")
        if v < 0:
            raise ValueError(f"{parameter}: {name} must be >= 0, got {v}")
    return g


def validate_schedule(schedule: object, n_trials: int, *, parameter: str = "gains") -> np.ndarray:
    """Gains for every trial: (4,) is broadcast, (n_trials, 4) is a per-trial schedule."""
    try:
        g = real_array(schedule, parameter)
    except (TypeError, ValueError):
        raise ParameterTypeError(
            f"{parameter} must be 4 numbers (Kp, Kv, Lp, Lv) or an (n_trials, 4) schedule, "
            f"got {schedule!r}"
        ) from None
    if g.ndim == 2:
        if g.shape != (n_trials, 4):
            raise ValueError(
                f"{parameter}: a schedule must have shape (n_trials, 4) = ({n_trials}, 4), "
                f"got {g.shape}"
            )
        rows = [validate_gains(r, parameter=f"{parameter}[{i}]") for i, r in enumerate(g)]
        return np.ascontiguousarray(np.stack(rows))
    one = validate_gains(g, parameter=parameter)
    return np.ascontiguousarray(np.broadcast_to(one, (n_trials, 4)))


@dataclass(frozen=True)
class GainSpace:
    """Bijective map between normalized actions in [-1, 1]^4 and gains in [0, g_max].

    ``gain = g_max * (10**(decades * x) - 1) / (10**decades - 1)`` with
    ``x = (a + 1) / 2``: a = -1 gives exactly 0, a = 1 gives ``g_max``, and the
    spacing is logarithmic above ``g_max / 10**decades``. With the defaults
    (g_max = 20, 3 decades) the paper's values map to
    0.3 -> a = -0.20, 1 -> 0.14, 2 -> 0.34, 8 -> 0.74.
    """

    g_max: float = 20.0  # upper end of every gain's range [1/s^2 or 1/s]
    decades: float = 3.0  # decades of log spacing above the low end

    def __post_init__(self) -> None:
        # g_max in (0, 1e6], decades in [0.01, 12] (ilc_gym.common.validate.ENV_RANGES): the
        # map's 10**decades and every gain stay finite, and the map stays invertible
        object.__setattr__(self, "g_max", float(check_range(self.g_max, "g_max")))
        object.__setattr__(self, "decades", float(check_range(self.decades, "decades")))
        # constants of the map, computed once (to_gains is on every env step's path)
        rate = self.decades * math.log(10.0)
        object.__setattr__(self, "_rate", rate)
        object.__setattr__(self, "_span", math.expm1(rate))

    def to_gains(self, action: np.ndarray) -> np.ndarray:
        """Physical gains (float64, (4,)) for an action; the action is clipped to [-1, 1]."""
        a = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        x = 0.5 * (a + 1.0)
        return self.g_max * np.expm1(self._rate * x) / self._span

    def coords(self, gains: np.ndarray) -> np.ndarray:
        """The float64 coordinates of gains (..., 4) in [0, g_max], unchecked and
        elementwise (the env's residual action mode, on its hot path)."""
        x = np.log1p(gains / self.g_max * self._span)
        x /= self._rate
        return 2.0 * x - 1.0

    def to_action(self, gains: object) -> np.ndarray:
        """The action (float32, (4,)) that maps to ``gains``; gains above g_max raise."""
        g = validate_gains(gains)
        if np.any(g > self.g_max):
            raise ValueError(f"gains must be <= g_max = {self.g_max}, got {g.tolist()}")
        x = np.log1p(g / self.g_max * self._span)
        x /= self._rate
        return (2.0 * x - 1.0).astype(np.float32)
