"""Desired trajectories q_d(t) with analytic derivatives, sampled for the kernel.

The kernel integrates with fixed-step RK4 on a uniform grid of ``n_samples`` points
over [0, T]; RK4 also needs the half-steps, so a trajectory is sampled on the
``2 n_samples - 1`` points of the half-grid, as an array of shape
``(2 n_samples - 1, 3, 2)``: [point, (q, dq, ddq), joint].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TRAJECTORIES",
    "DesiredTrajectory",
    "get_trajectory",
    "paper_trajectory",
    "point_to_point_trajectory",
]

#: Signature of an analytic trajectory: ``t`` (shape (m,)) -> ``(q, dq, ddq)``, each (m, 2).
TrajectoryFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class DesiredTrajectory:
    """A desired joint trajectory on [0, duration].

    Either ``fn`` (analytic, vectorised over t) is given, or ``samples``: joint
    positions of shape (m, 2) on a uniform grid over [0, duration], which are
    interpolated with a clamped cubic spline (zero end velocities) to get the
    derivatives.
    """

    name: str
    duration: float  # [s]
    fn: TrajectoryFn | None = None
    samples: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be finite and > 0, got {self.duration!r}")
        if (self.fn is None) == (self.samples is None):
            raise ValueError("DesiredTrajectory needs exactly one of fn or samples")
        if self.samples is not None:
            s = np.asarray(self.samples, dtype=np.float64)
            if s.ndim != 2 or s.shape[1] != 2 or s.shape[0] < 4:
                raise ValueError(f"samples must have shape (m >= 4, 2), got {s.shape}")
            if not np.all(np.isfinite(s)):
                raise ValueError("samples must be finite")

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_d, dq_d, ddq_d)`` at times ``t``, each of shape (len(t), 2)."""
        t = np.asarray(t, dtype=np.float64)
        if self.fn is not None:
            q, dq, ddq = self.fn(t)
            return (np.asarray(q, float), np.asarray(dq, float), np.asarray(ddq, float))
        # imported here: scipy.interpolate takes about a second to import, and only
        # sampled trajectories need it (the paper's eq. (9) is analytic)
        from scipy.interpolate import CubicSpline

        s = np.asarray(self.samples, dtype=np.float64)
        ts = np.linspace(0.0, self.duration, s.shape[0])
        spline = CubicSpline(ts, s, axis=0, bc_type="clamped")
        return spline(t), spline(t, 1), spline(t, 2)

    def half_grid(self, n_samples: int) -> np.ndarray:
        """Samples on the RK4 half-grid: array (2 n_samples - 1, 3, 2), C-contiguous."""
        t = np.linspace(0.0, self.duration, 2 * n_samples - 1)
        q, dq, ddq = self.evaluate(t)
        out = np.ascontiguousarray(np.stack([q, dq, ddq], axis=1), dtype=np.float64)
        if out.shape != (2 * n_samples - 1, 3, 2) or not np.all(np.isfinite(out)):
            raise ValueError(f"trajectory {self.name!r} must give finite (m, 2) arrays")
        return out


def _paper_fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # eq. (9): q1d = -0.25 cos 2t + 0.25, q2d = -0.5 cos t + 0.5, analytic derivatives.
    q = np.stack([-0.25 * np.cos(2 * t) + 0.25, -0.5 * np.cos(t) + 0.5], axis=-1)
    dq = np.stack([0.5 * np.sin(2 * t), 0.5 * np.sin(t)], axis=-1)
    ddq = np.stack([np.cos(2 * t), 0.5 * np.cos(t)], axis=-1)
    return q, dq, ddq


def paper_trajectory() -> DesiredTrajectory:
    """Eq. (9) on t in [0, 2 pi]; q_d(0) = dq_d(0) = 0 as the paper's initial state."""
    return DesiredTrajectory("paper_eq9", 2.0 * math.pi, fn=_paper_fn)


def point_to_point_trajectory(
    q_goal: tuple[float, float] = (0.5, 1.0), duration: float = 2.0 * math.pi
) -> DesiredTrajectory:
    """A rest-to-rest quintic move from q = 0 to ``q_goal`` [rad] over ``duration`` [s].

    A hard case for the TT3000's identified model: the move starts at rest with zero
    desired acceleration, and Table 1's Coulomb estimates exceed the plant's, so near
    zero velocity the loop sees net *negative* friction (f_hat_c - f_c > 0 pushes along
    the motion). The direction in which a joint breaks away is then decided by tiny
    errors and the learning law cannot settle it: at the paper's gains e_l^max stays
    near 0.09 rad with ``friction="sign"`` or ``"tanh"`` (eps = 0.01 rad/s), while a
    wider ``friction_eps=0.1`` learns down to ~1e-7 rad in 40 trials.
    """
    goal = np.asarray(q_goal, dtype=np.float64)

    def fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.clip(t / duration, 0.0, 1.0)[:, None]
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        acc = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        return goal * pos, goal * vel, goal * acc

    return DesiredTrajectory("point_to_point", float(duration), fn=fn)


#: Named trajectories selectable by a JSON-serialisable string.
TRAJECTORIES: dict[str, Callable[[], DesiredTrajectory]] = {
    "paper_eq9": paper_trajectory,
    "point_to_point": point_to_point_trajectory,
}


def get_trajectory(spec: str | DesiredTrajectory | np.ndarray | list) -> DesiredTrajectory:
    """Resolve a trajectory from a name, a :class:`DesiredTrajectory` or sampled positions.

    Sampled positions (shape (m, 2)) are taken on [0, 2 pi], the paper's interval.
    """
    if isinstance(spec, DesiredTrajectory):
        return spec
    if isinstance(spec, str):
        try:
            return TRAJECTORIES[spec]()
        except KeyError:
            raise ValueError(
                f"trajectory: unknown name {spec!r}; known: {sorted(TRAJECTORIES)}"
            ) from None
    if isinstance(spec, (np.ndarray, list, tuple)):
        return DesiredTrajectory("samples", 2.0 * math.pi, samples=np.asarray(spec, float))
    raise ValueError(f"trajectory must be a name, a DesiredTrajectory or an array, got {spec!r}")
