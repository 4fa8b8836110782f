"""The benchmark's reset-seed splits: training, validation and test episodes of a task.

A benchmark is an env plus its instance sets, declared once and read by every command
(as DACBench keeps training and test instances, and COCO fixes its instances). Here an
instance is a reset seed, which fixes every random draw of an episode (encoder offsets,
noise, the robot of a family draw):

- **training**: every seed below ``2**32``. Every episode a tuner plays through the
  refereed task (its fresh episodes and its :meth:`training seeds
  <agents.tuners.plugins.Task.training_seeds>`) resets with a 32-bit seed drawn from
  its run seed, so tuners fit on training seeds only.
- **validation**: :func:`validation_seeds`, for any selection a study makes (the best
  constants of a task, a switch threshold, an RL checkpoint). Never shown to a tuner.
- **test**: :func:`test_seeds`, on which the referee judges every final answer. Never
  shown to a tuner, never used for a selection.

Validation and test seeds start at ``2**32``, so they are disjoint from each other and
from every seed a tuner can meet, by construction; the refereed task refuses them in
``play(seeds=...)``. A deterministic task (``TT3000ILC-v0`` and ``Vertical2LinkILC-v0``
with their registered kwargs draw nothing at random) has one episode, so its sets
hold one seed each. Whether a task is deterministic is the env's to say
(``env.unwrapped.core.stochastic``: no noise, no encoder offset, no model or robot draw).

The robot family (``robot_family``) keeps its instances apart by robot: tuners fit on
the ``"train"`` split's robots, and the test set is the fixed held-out draws
``0 .. FAMILY_TEST_DRAWS - 1`` (``robot_family="heldout"``, ``heldout_index``), each played
at the reset seeds :data:`FAMILY_TEST_SEEDS` (``ilc-gym headroom`` and ``ilc-gym
sequential`` judge on them). Its validation set is the other held-out draws,
:data:`FAMILY_VALIDATION_DRAWS`, each at the first validation seed.
"""

from __future__ import annotations

__all__ = [
    "FAMILY_TEST_DRAWS",
    "FAMILY_TEST_SEEDS",
    "FAMILY_VALIDATION_DRAWS",
    "HELD_OUT_START",
    "N_TEST",
    "N_VALIDATION",
    "is_held_out",
    "test_seeds",
    "validation_seeds",
]

#: the robot family's test set: held-out draws 0 .. FAMILY_TEST_DRAWS - 1 ...
FAMILY_TEST_DRAWS = 16
#: ... each played at these reset seeds (the robots, not the seeds, are held out)
FAMILY_TEST_SEEDS = (9000, 9001, 9002)
#: the robot family's validation set: the held-out draws after the test draws (the
#: family holds 32), for model selection (RL checkpoints); each at one validation seed
FAMILY_VALIDATION_DRAWS = tuple(range(16, 32))
#: the first held-out seed: every training seed (each a uint32) is below it
HELD_OUT_START = 2**32
#: offset of the validation block from ``HELD_OUT_START`` (test seeds come first)
_VALIDATION_OFFSET = 2**20
#: test episodes of a noisy task: the standard error of a mean return at the best
#: constants is about 0.4 return units, of a paired difference about 0.05
N_TEST = 128
#: validation episodes of a noisy task
N_VALIDATION = 64


def test_seeds(deterministic: bool = False, n: int | None = None) -> list[int]:
    """The test set's reset seeds: ``N_TEST`` (128) of them, one for a ``deterministic``
    task (``n`` overrides the size: the first ``n`` of the same sequence)."""
    size = (1 if deterministic else N_TEST) if n is None else _size(n)
    return [HELD_OUT_START + i for i in range(size)]


def validation_seeds(deterministic: bool = False, n: int | None = None) -> list[int]:
    """The validation set's reset seeds: ``N_VALIDATION`` (64) of them, one for a
    ``deterministic`` task (``n`` overrides the size)."""
    size = (1 if deterministic else N_VALIDATION) if n is None else _size(n)
    return [HELD_OUT_START + _VALIDATION_OFFSET + i for i in range(size)]


def _size(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= _VALIDATION_OFFSET:
        raise ValueError(f"n must be an integer in [1, {_VALIDATION_OFFSET}], got {n!r}")
    return n


def is_held_out(seed: int) -> bool:
    """True for a validation or test seed (any seed from ``HELD_OUT_START`` on)."""
    return int(seed) >= HELD_OUT_START
