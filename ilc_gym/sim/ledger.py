"""The process's trial ledger: how many ILC trials the simulators ran in this process.

Every Python entry into the trial kernels adds the trials it asked for:
:meth:`ILCSimulator.run <ilc_gym.sim.simulator.ILCSimulator.run>` (``n_trials``),
:meth:`~ilc_gym.sim.simulator.ILCSimulator.run_batch` (B x ``n_trials``),
:meth:`~ilc_gym.sim.simulator.ILCSimulator.trial` and the digital simulator's
:meth:`~ilc_gym.sim.digital.DigitalSimulator.trial` (1 each), and
:meth:`LearningRun.trial <ilc_gym.sim.learning_run.LearningRun.trial>` (``n_runs``),
which the single and the vector envs and the digital simulator's runs go through (so
each trial is counted once). Only the benchmark helpers of :mod:`ilc_gym.bench` call
the kernels directly and are not counted.

The count only grows. The referee (:func:`agents.tuners.plugins.referee`,
:func:`agents.tuners.methods.run_tuner`) reads it before and after a tuner runs: trials
the tuner simulated outside its budgeted task (an env or a simulator of its own) show
as the difference, ``unrefereed_trials`` of the result. A plain integer in a module:
cheap, and exact under the GIL for one tuner at a time in a process.
"""

from __future__ import annotations

__all__ = ["trials_run"]

_trials = 0


def trials_run() -> int:
    """ILC trials the simulators ran in this process so far (monotone)."""
    return _trials


def add(n: int) -> None:
    """Count ``n`` trials (called by the simulators at every kernel entry)."""
    global _trials
    _trials += n
