"""The one home of argument checks: integers, reals in a range, flags, choices, arrays.

Every numeric setting of the simulator, the reward, the gain space and the env is
checked here, so that no accepted value can make a reward, an observation, a gain or
an info value non-finite. The rules, the same everywhere:

- a *number* is a Python ``int``/``float`` or a numpy integer/floating scalar;
  ``bool`` and ``numpy.bool_`` are not numbers (``True`` is no budget);
- a *real* must be finite and lie in its documented range;
- a wrong value raises ``ValueError``, a wrong type :class:`ParameterTypeError`, a
  ``TypeError`` that is also a ``ValueError`` (so ``except ValueError`` catches every
  bad setting); every message starts with the parameter's name.

The ranges of the env kwargs are one table, :data:`ENV_RANGES`, so that a new
kwarg is one row (the row's ``doc`` is what the error message says).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BUDGET_MAX",
    "COUNT_MAX",
    "ENV_RANGES",
    "EPISODES_MAX",
    "GENERATIONS_MAX",
    "POPSIZE_MAX",
    "RUN_TRIALS_MAX",
    "SEED_MAX",
    "STUDY_TRIALS_MAX",
    "TARGETS_MAX",
    "TRIALS_MAX",
    "ParameterTypeError",
    "Range",
    "check_bool",
    "check_choice",
    "check_int",
    "check_mapping_keys",
    "check_range",
    "check_real",
    "finite_array",
    "is_number",
    "real_array",
]


class ParameterTypeError(TypeError, ValueError):
    """A setting of the wrong type (``"foo"`` for a number, ``True`` for a budget)."""


def is_number(value: object) -> bool:
    """True for int/float and numpy integer/floating scalars, False for bools."""
    if isinstance(value, (bool, np.bool_)):
        return False
    return isinstance(value, (int, float, np.integer, np.floating))


def check_int(
    value: object, name: str, minimum: int | None = None, maximum: int | None = None
) -> int:
    """``value`` as an ``int`` in [minimum, maximum]; numpy integers are accepted."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParameterTypeError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {v}")
    return v


def check_real(
    value: object,
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite ``float`` in the interval from ``low`` to ``high``.

    The ends are closed unless ``low_open``/``high_open``; the message gives the
    interval in the usual bracket notation.
    """
    if not is_number(value):
        raise ParameterTypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite (in {interval}), got {v!r}")
    below = v <= low if low_open else v < low
    above = v >= high if high_open else v > high
    if below or above:
        raise ValueError(f"{name} must be in {interval}, got {v!r}")
    return v


def check_bool(value: object, name: str) -> bool:
    """``value`` as a ``bool`` (Python or numpy bool only; 0 and 1 are not flags)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterTypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_choice(value: object, name: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices`` (strings)."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def finite_array(
    value: object,
    shape: tuple[int, ...],
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
) -> np.ndarray:
    """``value`` as a contiguous float64 array of ``shape``, finite, in [low, high].

    Booleans (alone or inside the array) are refused like everywhere else.
    """
    if isinstance(value, (bool, np.bool_, str, bytes, dict)):
        raise ParameterTypeError(f"{name} must be numbers of shape {shape}, got {value!r}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = None
    if raw is None or raw.dtype == object or raw.dtype.kind not in "iuf":
        raise ParameterTypeError(f"{name} must be numbers of shape {shape}, got {value!r}")
    a = np.ascontiguousarray(raw, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    below = a <= low if low_open else a < low
    if np.any(below) or np.any(a > high):
        lo = "(" if low_open else "["
        raise ValueError(f"{name} must lie in {lo}{low:g}, {high:g}], got {a.tolist()}")
    return a


def real_array(value: object, name: str) -> np.ndarray:
    """``value`` as a float64 array of real numbers (any shape), else
    :class:`ParameterTypeError` naming ``name``.

    Bools, complex numbers, strings, bytes and objects are refused (numpy would cast a
    bool to 0/1, drop an imaginary part, or parse ``"1"`` as 1.0); finiteness and shape
    are the caller's.
    """
    if isinstance(value, (str, bytes, dict)):
        raise ParameterTypeError(f"{name} must be real numbers, got {value!r}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = None
    if raw is not None and not isinstance(value, np.ndarray) and raw.dtype.kind in "iu":
        # a list mixing bools and ints becomes an integer array: look at the entries
        if any(isinstance(x, (bool, np.bool_)) for x in np.asarray(value, dtype=object).flat):
            raw = None
    if raw is None or raw.dtype.kind not in "iuf":
        raise ParameterTypeError(f"{name} must be real numbers (not bools, complex numbers "
                                 f"or strings), got {value!r}")  # fmt: skip
    return np.asarray(raw, dtype=np.float64)


def check_mapping_keys(value: object, name: str, known: tuple[str, ...]) -> dict[str, Any]:
    """``value`` as a dict (None: empty) whose keys are all in ``known``."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ParameterTypeError(f"{name} must be a dict or None, got {type(value).__name__}")
    unknown = sorted(str(k) for k in value if k not in known)
    if unknown:
        raise ValueError(f"{name}: unknown key(s) {unknown}; known: {list(known)}")
    return value


@dataclass(frozen=True)
class Range:
    """The documented range of one real or integer setting."""

    low: float
    high: float
    low_open: bool = False
    integer: bool = False
    doc: str = ""  # unit and why the bounds, shown nowhere but here and in the docs

    def check(self, value: object, name: str) -> float | int:
        if self.integer:
            lo = int(self.low) + (1 if self.low_open else 0)
            return check_int(value, name, lo, int(self.high))
        return check_real(value, name, self.low, self.high, low_open=self.low_open)


#: Ranges of the scalar settings of the simulator, the reward, the gain space and the
#: env. The bounds keep every derived quantity finite: with e_floor >= 1e-12 rad,
#: divergence_bound <= 1e4 rad, w_mono and rise_cap <= 1e3 and budget <= 1e6, the worst
#: episode return is about -1e12; 10**decades with decades <= 12 and g_max <= 1e6 keep
#: the gain map finite and invertible.
ENV_RANGES: dict[str, Range] = {
    "budget": Range(1, 1_000_000, integer=True, doc="trials per episode"),
    "n_samples": Range(11, 1_000_001, integer=True, doc="grid points on [0, T]"),
    "friction_eps": Range(1e-6, 10.0, doc="[rad/s] width of the tanh Coulomb model"),
    "divergence_bound": Range(0.0, 1e4, low_open=True, doc="[rad] <= 10**LOG_E_HIGH"),
    "e_floor": Range(1e-12, 1.0, doc="[rad] numerical floor of e_l^max"),
    "w_mono": Range(0.0, 1e3, doc="weight of the rise penalty"),
    "rise_cap": Range(0.0, 1e3, low_open=True, doc="cap on the relative rise"),
    "g_max": Range(0.0, 1e6, low_open=True, doc="upper end of every gain [1/s^2, 1/s]"),
    "decades": Range(0.01, 12.0, doc="decades of log spacing of the gain map"),
    "increment_scale": Range(0.0, 2.0, low_open=True, doc="action-to-coordinate step"),
    "residual_decades": Range(0.0, 3.0, low_open=True, doc="residual action's reach [decades]"),
    "mismatch_heldout_n": Range(1, 10_000, integer=True, doc="size of the held-out set"),
}

#: [rad] bound on joint-limit values, [N m] on torque limits and loads, and the
#: standard deviations of the noise options (beyond them nothing is physical).
JOINT_LIMIT_MAX = 1e3
TORQUE_MAX = 1e6
NOISE_STD_MAX = 10.0
LOAD_STD_MAX = 1e3


#: -- upper bounds of every count a command or study takes (the one table of them) ------
#: The rates they are measured against (experiments/results/kernel_speed.md,
#: bench_digital_runs): the digital kernel runs at most 1,690 trials/s on both cores (64
#: runs batched), the continuous one 10,977; the machine has 2 cores and 24 GB.
#:
#: [ILC trials] a tuning budget, RL timesteps, a search's whole cost: 10**8 trials take
#: 16 hours on both cores at the fastest digital rate and more than a week on one core
#: of a loaded machine, and their per-episode log (2.5e6 episodes) stays well inside
#: 24 GB; ``10**18`` would run for 19 million years.
TRIALS_MAX = 10**8
BUDGET_MAX = TRIALS_MAX
#: [ILC trials] every job of one study command together (a ladder, a comparison, the
#: sequential or headroom study): 10**9 trials are 6.8 days on both cores at the
#: fastest digital rate; the committed studies are below 10**7.
STUDY_TRIALS_MAX = 10**9
#: [trials] one learning run (``ilc-gym run --trials``): the env's own bound on the
#: trials of an episode (``ENV_RANGES["budget"]``); its per-trial arrays (gains, errors,
#: torque counts) then take about 100 MB (10**9 asked for 30 GB and failed).
RUN_TRIALS_MAX = 1_000_000
#: CMA-ES generations: 10**5 generations of the smallest population (4) of one-episode
#: candidates are already 1.6e7 trials (the trial bound above is the binding one).
GENERATIONS_MAX = 100_000
#: CMA-ES population: the default for 4 to 9 coordinates is 8 to 10; 10**4 candidates of
#: one generation are one batched call of 10**4 episodes (the per-call episode bound).
POPSIZE_MAX = 10_000
#: [episodes] seeds, draws, training robots, evaluation episodes of one command: 10**5
#: episodes of 40 trials are 4e6 trials per evaluated answer (40 minutes at the fastest
#: rate), and one batched call of 10**5 episodes keeps its arrays in a few GB.
EPISODES_MAX = 100_000
#: the ECDF targets of ``ilc-gym leaderboard``: a score resolution of 10**-3 is finer
#: than any run's standard error; every target is a pass over every run's curve.
TARGETS_MAX = 1_000
#: anything else counted (Optuna trials of an RL search, ...): 10**4 RL trainings of the
#: default 20,000 timesteps each take weeks.
COUNT_MAX = 10_000
#: seeds are unsigned 32-bit integers (numpy's and Optuna's seeding)
SEED_MAX = 2**32 - 1


def check_range(value: object, name: str) -> float | int:
    """``value`` checked against its row of :data:`ENV_RANGES`."""
    return ENV_RANGES[name].check(value, name)
