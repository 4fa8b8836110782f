"""Compile the trial kernels ahead of their first use.

numba compiles each kernel path on its first call and caches it on disk (``__pycache__``
next to the kernels, or ``NUMBA_CACHE_DIR``); every later process loads it. This module
makes those first calls on tiny problems (a few grid points, one trial), so that a
fresh install, a container image or a test run can pay the compilation once, up front:

    python -m ilc_gym.sim.warmup             # everything, one part after the other
    python -m ilc_gym.sim.warmup continuous  # the paper's task (both paths)
    python -m ilc_gym.sim.warmup digital     # the benchmark only
    python -m ilc_gym.sim.warmup digital-simd  # its opt-in SIMD kernel (kernel="simd")

The parts are independent (``continuous-nominal``: no noise and no limits, as in the
paper; ``continuous-general``: noise or limits on; ``digital``; ``digital-simd``, the
SIMD kernel for arms without gravity), so processes can
compile them side by side, one part each (the test suite does so). The calls go
through the public simulators with the array types of real use, so the compiled
signatures are the ones real runs load; results of the tiny problems are discarded.
"""

from __future__ import annotations

import sys

import numpy as np

from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.digital_simd import LANES
from ilc_gym.sim.learning_run import LearningRun
from ilc_gym.sim.simulator import ILCSimulator

__all__ = ["GROUPS", "PARTS", "compile_kernels"]

PARTS = ("continuous-nominal", "continuous-general", "digital", "digital-simd")
GROUPS = {"continuous": PARTS[:2], "all": PARTS}
_GAINS = np.array([1.0, 8.0, 2.0, 8.0])


def _paths(sim: ILCSimulator, noise: bool, batch: int = 2) -> None:
    """Every entry point of one simulator's kernel: a run, a batch, single and batched
    trials (as the envs and vector envs call them)."""
    sim.run(_GAINS, 1)
    sim.run_batch(np.tile(_GAINS, (2, 1)), 1)
    for n_runs in (1, batch):
        run = LearningRun(sim, n_runs, noise=noise, record=False)
        run.trial(np.ascontiguousarray(np.tile(_GAINS, (n_runs, 1))))


def compile_kernels(which: str = "all") -> None:
    """Compile the kernel paths of ``which``: a part of :data:`PARTS` or a group of
    :data:`GROUPS` ("continuous", "all")."""
    if which not in (*PARTS, *GROUPS):
        raise ValueError(f"which must be one of {(*PARTS, *GROUPS)}, got {which!r}")
    parts = GROUPS.get(which, (which,))
    if "continuous-nominal" in parts:
        _paths(ILCSimulator(n_samples=11), noise=False)
    if "continuous-general" in parts:
        _paths(ILCSimulator(n_samples=11, torque_limits=(1.0, 1.0)), noise=True)
    if "digital" in parts:
        _paths(
            DigitalSimulator(sample_rate=50.0, velocity_cutoff=10.0, q_filter_cutoff=5.0),
            noise=False,
        )
        _paths(
            DigitalSimulator(sample_rate=50.0, velocity_cutoff=10.0, q_filter_cutoff=5.0),
            noise=True,
        )
    if "digital-simd" in parts:  # one block on the caller's thread, and blocks in parallel
        sim = DigitalSimulator(
            sample_rate=50.0, velocity_cutoff=10.0, q_filter_cutoff=5.0, kernel="simd"
        )
        for noise in (False, True):
            _paths(sim, noise=noise, batch=2 * LANES + 1)


def main(argv: list[str] | None = None) -> int:
    """``python -m ilc_gym.sim.warmup [PART]``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1 or (args and args[0] not in (*PARTS, *GROUPS)):
        choices = "|".join((*PARTS, *GROUPS))
        print(f"usage: python -m ilc_gym.sim.warmup [{choices}]", file=sys.stderr)
        return 2
    compile_kernels(args[0] if args else "all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
