"""``run_ilc``: one PD-P NILC learning run in one call, on either backend.

It sits above both backends: the compiled kernel (:class:`ILCSimulator`) and the
scipy reference (:mod:`ilc_gym.sim.reference`), which itself builds on the simulator.
"""

from __future__ import annotations

import numpy as np

from ilc_gym.physics.params import ArmParams
from ilc_gym.physics.trajectory import DesiredTrajectory
from ilc_gym.sim.reference import reference_run
from ilc_gym.sim.simulator import (
    DEFAULT_DIVERGENCE_BOUND,
    DEFAULT_FRICTION,
    DEFAULT_FRICTION_EPS,
    DEFAULT_N_SAMPLES,
    ILCResult,
    ILCSimulator,
)

__all__ = ["run_ilc"]


def run_ilc(
    gains: object,
    n_trials: int = 40,
    *,
    friction: str = DEFAULT_FRICTION,
    friction_eps: float = DEFAULT_FRICTION_EPS,
    plant: str | ArmParams | dict = "standard",
    model: str | ArmParams | dict = "estimated",
    trajectory: str | DesiredTrajectory | np.ndarray = "paper_eq9",
    n_samples: int = DEFAULT_N_SAMPLES,
    operator: str = "previous",
    divergence_bound: float = DEFAULT_DIVERGENCE_BOUND,
    coulomb_argument: str = "velocity",
    torque_limits: object = None,
    joint_limits: object = None,
    load_torque: object = (0.0, 0.0),
    record: bool = False,
    backend: str = "numba",
) -> ILCResult:
    """Simulate a PD-P NILC learning run on the TT3000 (paper eqs. 2, 3, 10).

    Args:
        gains: (Kp, Kv, Lp, Lv), non-negative, or a schedule of shape (n_trials, 4).
        n_trials: number of trials l = 0 .. n_trials - 1; trial 0 runs on u_0 = 0.
        backend: ``"numba"`` (compiled RK4 kernel) or ``"scipy"`` (``solve_ivp``
            reference, slow, for validation).
        Other keywords: see :class:`ILCSimulator`.

    Returns:
        An :class:`ILCResult`; ``res.e_max[l]`` is e_l^max [rad].

    Example:
        >>> res = run_ilc((1, 8, 2, 8), n_trials=40)
        >>> res.e_max.shape, res.diverged
        ((40,), False)
    """
    sim = ILCSimulator(
        friction=friction, friction_eps=friction_eps, plant=plant, model=model,
        trajectory=trajectory, n_samples=n_samples, operator=operator,
        divergence_bound=divergence_bound, coulomb_argument=coulomb_argument,
        torque_limits=torque_limits, joint_limits=joint_limits, load_torque=load_torque,
    )  # fmt: skip
    if backend == "numba":
        return sim.run(gains, n_trials, record=record)
    if backend == "scipy":
        return reference_run(sim, gains, n_trials, record=record)
    raise ValueError(f"backend must be 'numba' or 'scipy', got {backend!r}")
