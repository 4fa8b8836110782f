"""The PD-P NILC simulator: configuration, single and batched learning runs.

:class:`ILCSimulator` holds one configuration (plant, model, friction, trajectory,
grid) and runs trials on the compiled kernel or, for validation, on the scipy
reference (:func:`ilc_gym.sim.run.run_ilc` is the one-call entry point).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ilc_gym.common.gains import validate_gains, validate_schedule
from ilc_gym.common.monotone import is_monotone
from ilc_gym.common.validate import (
    JOINT_LIMIT_MAX,
    TORQUE_MAX,
    check_bool,
    check_choice,
    check_int,
    check_range,
    finite_array,
    real_array,
)
from ilc_gym.physics.model import (
    N_KERNEL_PARAMS,
    Planar2LinkModel,
    check_kernel_params,
    make_model,
)
from ilc_gym.physics.params import ArmParams
from ilc_gym.physics.trajectory import DesiredTrajectory, get_trajectory
from ilc_gym.sim import kernel, ledger

__all__ = [
    "DEFAULT_DIVERGENCE_BOUND",
    "DEFAULT_FRICTION",
    "DEFAULT_FRICTION_EPS",
    "DEFAULT_N_SAMPLES",
    "OPERATOR_POINTS",
    "BatchResult",
    "ILCResult",
    "ILCSimulator",
    "TrialResult",
]

#: Default Coulomb model: ``"tanh"`` with width 0.01 rad/s (see README, "Friction").
#: The paper's ``"sign"`` model is one keyword away; with it the learned error floor
#: depends on whether the velocity reversal at t = pi falls on a grid point.
DEFAULT_FRICTION = "tanh"
DEFAULT_FRICTION_EPS = 1e-2  # [rad/s]
#: Default grid: 1001 points on [0, 2 pi], h = 2 pi / 1000 = 6.28 ms.
DEFAULT_N_SAMPLES = 1001
#: A trial whose ||e(t)||_2 passes this many radians is stopped and reported diverged.
DEFAULT_DIVERGENCE_BOUND = 1.0e3
MIN_N_SAMPLES = 11
#: Longest learning run one call simulates (the env's ``budget`` has the same cap).
MAX_TRIALS = 1_000_000
_NO_NOISE = np.zeros((0, 4))  # the kernel's "no measurement noise"
#: Where the learning operator L = A_hat(q) is evaluated: on the previous trial's
#: trajectory q_l (eq. 10, the default) or on the current one q_{l+1} (eq. 2 as printed).
OPERATOR_POINTS = ("previous", "current")


@dataclass(frozen=True)
class TrialResult:
    """Outcome of one trial (copies, safe to keep)."""

    e_max: float  # [rad] max_t ||e(t)||_2
    e_max_joint: np.ndarray  # [rad] (2,) max_t |e_i(t)|
    e_rms: float  # [rad] RMS over the grid of ||e(t)||_2
    diverged: bool
    u_peak: float = 0.0  # [N m] peak requested |u_i(t)| (before saturation)
    n_torque_violations: int = 0  # grid samples with a requested |u_i| > U_i^max
    n_joint_violations: int = 0  # grid samples with q outside [Q^min, Q^max]


@dataclass(frozen=True)
class ILCResult:
    """Outcome of a learning run of ``n_trials`` trials, l = 0 .. n_trials - 1.

    After a divergence at trial ``diverged_at``, that and every later entry of the
    error arrays hold the simulator's ``divergence_bound`` (never NaN or inf).
    """

    e_max: np.ndarray  # [rad] (n_trials,) e_l^max of each trial
    e_max_joint: np.ndarray  # [rad] (n_trials, 2)
    e_rms: np.ndarray  # [rad] (n_trials,)
    diverged: bool
    diverged_at: int | None
    gains: np.ndarray  # (n_trials, 4) gains used in each trial
    t: np.ndarray  # [s] (n_samples,) the time grid
    q: np.ndarray | None = field(default=None, repr=False)  # (n_trials, n, 4) if recorded
    #: (n_trials,) peak requested torque and limit-violation counts per trial (kernel only)
    u_peak: np.ndarray | None = field(default=None, repr=False)
    n_torque_violations: np.ndarray | None = field(default=None, repr=False)
    n_joint_violations: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_trials(self) -> int:
        return int(self.e_max.shape[0])

    @classmethod
    def from_stats(
        cls, e_out: np.ndarray, div: int, schedule: np.ndarray, t: np.ndarray,
        q: np.ndarray | None = None,
    ) -> ILCResult:  # fmt: skip
        """The result of a run from the kernel's per-trial stats (n_trials, N_STATS) and
        its diverged trial ``div`` (-1: none)."""
        return cls(
            e_max=e_out[:, 0].copy(),
            e_max_joint=e_out[:, 1:3].copy(),
            e_rms=e_out[:, 3].copy(),
            diverged=div >= 0,
            diverged_at=int(div) if div >= 0 else None,
            gains=schedule.copy(),
            t=t.copy(),
            q=q,
            u_peak=e_out[:, 4].copy(),
            n_torque_violations=e_out[:, 5].astype(np.int64),
            n_joint_violations=e_out[:, 6].astype(np.int64),
        )

    @property
    def monotone(self) -> bool:
        """True if e_l^max never rises from one trial to the next (and no divergence)."""
        return not self.diverged and is_monotone(self.e_max)

    @property
    def peak(self) -> float:
        """e^max of the learning procedure: max over l of e_l^max."""
        return float(self.e_max.max())


@dataclass(frozen=True)
class BatchResult:
    """Outcome of B independent learning runs."""

    e_max: np.ndarray  # [rad] (B, n_trials)
    e_max_joint: np.ndarray  # [rad] (B, n_trials, 2)
    e_rms: np.ndarray  # [rad] (B, n_trials)
    diverged: np.ndarray  # (B,) bool
    diverged_at: np.ndarray  # (B,) int, -1 where none
    gains: np.ndarray  # (B, n_trials, 4)
    n_torque_violations: np.ndarray | None = None  # (B, n_trials)
    n_joint_violations: np.ndarray | None = None  # (B, n_trials)

    @classmethod
    def from_stats(cls, e_out: np.ndarray, div: np.ndarray, schedules: np.ndarray) -> BatchResult:
        """B runs' result from the stats (B, n_trials, N_STATS) and diverged trials (B,)."""
        return cls(
            e_max=e_out[..., 0].copy(),
            e_max_joint=e_out[..., 1:3].copy(),
            e_rms=e_out[..., 3].copy(),
            diverged=div >= 0,
            diverged_at=div,
            gains=schedules,
            n_torque_violations=e_out[..., 5].astype(np.int64),
            n_joint_violations=e_out[..., 6].astype(np.int64),
        )


def batch_schedules(gains: object, n_trials: int) -> np.ndarray:
    """Validated per-run schedules (B, n_trials, 4) from (B, 4) gains or (B, n_trials, 4)."""
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim not in (2, 3) or g.shape[0] < 1:
        raise ValueError(f"gains must have shape (B, 4) or (B, n_trials, 4), got {g.shape}")
    return np.ascontiguousarray(
        np.stack(
            [validate_schedule(gb, n_trials, parameter=f"gains[{b}]") for b, gb in enumerate(g)]
        )
    )


def _limits_vector(torque_limits: object, joint_limits: object, load_torque: object) -> np.ndarray:
    """The kernel's ``ext`` vector from the physical-limit options (eq. 1)."""
    ext = kernel.NOMINAL_EXT.copy()
    if torque_limits is not None:
        ext[0:2] = finite_array(
            torque_limits, (2,), "torque_limits", 0.0, TORQUE_MAX, low_open=True
        )
    if joint_limits is not None:
        q = finite_array(joint_limits, (2, 2), "joint_limits", -JOINT_LIMIT_MAX, JOINT_LIMIT_MAX)
        if np.any(q[:, 0] >= q[:, 1]):
            raise ValueError(f"joint_limits rows must be (Q_min, Q_max), Q_min < Q_max: {q}")
        ext[2:4] = q[:, 0]
        ext[4:6] = q[:, 1]
    ext[6:8] = finite_array(load_torque, (2,), "load_torque", -TORQUE_MAX, TORQUE_MAX)
    return ext


def _check_ext(ext: object) -> np.ndarray:
    """A limits/load vector (8,) as the kernel reads it: no NaN (inf means no limit)."""
    try:
        e = np.ascontiguousarray(ext, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"ext must be 8 numbers, got {ext!r}") from None
    if e.shape != kernel.NOMINAL_EXT.shape or np.any(np.isnan(e)):
        raise ValueError(f"ext must have shape (8,) and no NaN, got {e.shape}: {e.tolist()}")
    if np.any(e[0:2] <= 0) or not np.all(np.isfinite(e[6:8])):
        raise ValueError(f"ext: torque limits must be > 0 and the load finite, got {e.tolist()}")
    return e


class ILCSimulator:
    """A PD-P NILC configuration: plant, controller model, trajectory and grid.

    Args:
        friction: Coulomb model, ``"tanh"`` (the default) or ``"sign"`` (eq. 7 as printed).
        friction_eps: width [rad/s] of the tanh model.
        plant: parameters of the simulated arm (left side of eq. 6); a name,
            ``ArmParams`` or dict. Default: Table 1's standard set.
        model: parameters of the controller's model (A_hat, b_hat, ... in eqs. 2-3).
            Default: Table 1's estimated set.
        trajectory: desired trajectory, a name (``"paper_eq9"``), a
            ``DesiredTrajectory`` or sampled positions (m, 2).
        n_samples: points of the uniform time grid (RK4 steps + 1).
        operator: ``"previous"`` (L = A_hat(q_l), eq. 10) or ``"current"``
            (L = A_hat(q_{l+1}), eq. 2 as printed).
        divergence_bound: [rad] ||e(t)||_2 above which a trial counts as diverged.
        coulomb_argument: ``"velocity"`` (eq. 7, the default) or ``"position"``
            (eq. 10's Delta f = f(q1, q2, ...) read literally), for plant and model.
        torque_limits: (U1^max, U2^max) [N m] of eq. (1): the applied torque is
            saturated there and requests beyond it are counted. Default: none.
        joint_limits: ((Q1^min, Q1^max), (Q2^min, Q2^max)) [rad] of eq. (1): samples
            outside are counted (not enforced). Default: none.
        load_torque: (2,) [N m] constant external torque on the joints (a disturbance
            the model does not know). Default: zero.
    """

    #: which kernel runs this configuration: the continuous one here, the sampled-data one
    #: in :class:`ilc_gym.sim.digital.DigitalSimulator` (read by the learning run)
    digital: ClassVar[bool] = False

    def __init__(
        self,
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
    ) -> None:
        check_choice(operator, "operator", OPERATOR_POINTS)
        self.n_samples = check_range(n_samples, "n_samples")
        divergence_bound = check_range(divergence_bound, "divergence_bound")
        check_range(friction_eps, "friction_eps")
        self.plant: Planar2LinkModel = make_model(
            plant, friction, friction_eps, coulomb_argument, parameter="plant"
        )
        self.model: Planar2LinkModel = make_model(
            model, friction, friction_eps, coulomb_argument, parameter="model"
        )
        self.trajectory = get_trajectory(trajectory)
        self.operator = operator
        self.divergence_bound = float(divergence_bound)
        self.t = np.linspace(0.0, self.trajectory.duration, self.n_samples)
        self.h = float(self.trajectory.duration / (self.n_samples - 1))
        self.traj = self.trajectory.half_grid(self.n_samples)
        self.x0 = np.ascontiguousarray(self.traj[0, :2, :].reshape(4))  # q_l(0) = q_d(0)
        self.pt = self.plant.kernel_params()
        self.pe = self.model.kernel_params()
        self.ext = _limits_vector(torque_limits, joint_limits, load_torque)

    @property
    def q_grid(self) -> np.ndarray:
        """Desired positions on the time grid, (n_samples, 2) [rad]."""
        return self.traj[::2, 0, :]

    @property
    def current_operator(self) -> bool:
        return self.operator == "current"

    def zero_feedforward(self) -> np.ndarray:
        """u_0 = 0 on the grid, shape (n_samples, 2)."""
        return np.zeros((self.n_samples, 2))

    # -- learning runs ---------------------------------------------------------------
    def run(
        self,
        gains: object,
        n_trials: int = 40,
        *,
        u0: np.ndarray | None = None,
        record: bool = False,
    ) -> ILCResult:
        """A learning run of ``n_trials`` trials from ``u0`` (default 0).

        ``gains`` is (Kp, Kv, Lp, Lv) or a per-trial schedule (n_trials, 4).
        ``record=True`` keeps every trial's sampled state in ``ILCResult.q``.
        """
        n_trials = check_int(n_trials, "n_trials", 1, MAX_TRIALS)
        schedule = validate_schedule(gains, n_trials)
        record = check_bool(record, "record")
        u0 = self._check_u(u0, "u0")
        e_out = np.zeros((n_trials, kernel.N_STATS))
        q_hist = np.zeros((n_trials if record else 1, self.n_samples, 4))
        ledger.add(n_trials)
        div = kernel.run_single(
            self.pt, self.pe, self.traj, self.h, self.x0, u0, schedule,
            self.current_operator, self.divergence_bound, self.ext, e_out, q_hist,
        )  # fmt: skip
        return ILCResult.from_stats(e_out, div, schedule, self.t, q_hist if record else None)

    def run_batch(
        self,
        gains: object,
        n_trials: int = 40,
        *,
        plants: np.ndarray | None = None,
        models: np.ndarray | None = None,
    ) -> BatchResult:
        """B independent runs in parallel on all cores.

        ``gains`` is (B, 4) constant gains or (B, n_trials, 4) schedules.
        ``plants``/``models`` optionally give per-run kernel parameter vectors (B, 12).
        """
        n_trials = check_int(n_trials, "n_trials", 1, MAX_TRIALS)
        schedules = batch_schedules(gains, n_trials)
        nb = schedules.shape[0]
        pt = self._per_run(plants, self.pt, nb, "plants")
        pe = self._per_run(models, self.pe, nb, "models")
        e_out = np.zeros((nb, n_trials, kernel.N_STATS))
        div = np.full(nb, -1, dtype=np.int64)
        ledger.add(nb * n_trials)
        kernel.run_batch(
            pt, pe, self.traj, self.h, self.x0, self.zero_feedforward(), schedules,
            self.current_operator, self.divergence_bound, self.ext, e_out, div,
        )  # fmt: skip
        return BatchResult.from_stats(e_out, div, schedules)

    # -- single trials (used by the environment) -------------------------------------
    def trial(
        self,
        u: np.ndarray,
        w: np.ndarray,
        gains: object,
        *,
        x0: np.ndarray | None = None,
        noise: np.ndarray | None = None,
        model_params: np.ndarray | None = None,
        ext: np.ndarray | None = None,
    ) -> tuple[TrialResult, np.ndarray, np.ndarray, np.ndarray]:
        """One trial on feedforward ``(u, w)``; returns (result, q, u_next, w_next).

        ``q`` is the sampled state (n, 4) of the trial. After a divergence
        (``result.diverged``) the outputs are fixed: the error statistics read
        ``divergence_bound`` (counts and ``u_peak`` 0), ``u_next``/``w_next`` are copies
        of ``u``/``w`` (a diverged trial teaches nothing) and ``q`` holds the sampled
        state up to the grid point where the trial stopped and zeros from there on.
        ``w`` is zero unless ``operator="current"``. Per-trial overrides: the initial
        state ``x0`` (4,), measurement ``noise`` (n, 4) on (q, dq), the model's kernel
        parameter vector ``model_params`` (12,) and the limits/load vector ``ext`` (8,).
        """
        g = validate_gains(gains)
        n = self.n_samples
        q = np.zeros((n, 4))
        u_nx = np.zeros((n, 2))
        w_nx = np.zeros((n, 2))
        stats = np.zeros(kernel.N_STATS)
        x0 = self.x0 if x0 is None else finite_array(x0, (4,), "x0")
        noise = _NO_NOISE if noise is None else finite_array(noise, (n, 4), "noise")
        pe = (
            self.pe
            if model_params is None
            else finite_array(model_params, (N_KERNEL_PARAMS,), "model_params")
        )
        ext = self.ext if ext is None else _check_ext(ext)
        u, w = self._check_u(u, "u"), self._check_u(w, "w")
        ledger.add(1)
        status = kernel.trial(
            self.pt, pe, self.traj, self.h, x0, u, w, g, self.current_operator,
            self.divergence_bound, ext, noise, q, u_nx, w_nx, stats,
        )  # fmt: skip
        if status != 0:  # the kernel stops mid-trial: replace its partial outputs
            u_nx[:] = u
            w_nx[:] = w
        res = TrialResult(
            float(stats[0]), stats[1:3].copy(), float(stats[3]), status != 0,
            float(stats[4]), int(stats[5]), int(stats[6]),
        )  # fmt: skip
        return res, q, u_nx, w_nx

    def _check_u(self, u: np.ndarray | None, name: str) -> np.ndarray:
        if u is None:
            return self.zero_feedforward()
        u = np.ascontiguousarray(u, dtype=np.float64)
        if u.shape != (self.n_samples, 2):
            raise ValueError(f"{name} must have shape ({self.n_samples}, 2), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"{name} must be finite")
        return u

    @staticmethod
    def _per_run(vecs: np.ndarray | None, default: np.ndarray, nb: int, name: str) -> np.ndarray:
        if vecs is None:
            return np.ascontiguousarray(np.broadcast_to(default, (nb, default.size)))
        v = np.ascontiguousarray(real_array(vecs, name))
        if v.shape != (nb, default.size) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite with shape ({nb}, {default.size}), got "
                             f"shape {v.shape}")  # fmt: skip
        check_kernel_params(v, name)
        return v
