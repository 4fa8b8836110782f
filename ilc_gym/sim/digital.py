"""The sampled-data PD-P NILC: a digital controller on the continuous TT3000 plant.

:class:`DigitalSimulator` is the configuration of the sampled-data task behind
``TT3000DigitalILC-v0``: the paper's PD-P law (eq. (3) feedback, eq. (2) update with
L = A_hat) run at a controller rate with zero-order hold, a feedback delay, a
quantizing encoder, a filtered velocity estimate, a zero-phase Q-filter on the
learning update and torque saturation (eq. 1). The kernel is
:mod:`ilc_gym.sim.digital_kernel`; the module docstring there gives the equations.

Why these mechanisms: the paper's closed loop is continuous-time with exact state and
exact acceleration, so nothing bounds the gains (e_0 shrinks as the gains grow, and
with L = A_hat, Lp = Kp and Lv = Kv would learn in one trial with an exact model; on
``TT3000ILC-v0`` the best gains sit at the edge of the gain box, Lv a little below Kv
for the model's error, see ``experiments/results/v0_optimum.md``). On a real
servo drive the gains are bounded by the sample rate and delay (phase lag), by the
sensor (quantization noise amplified by Kv and, twice differenced, by the learning
update), and by the actuator (saturation). Every setting below is engineering
judgement for a small SCARA servo drive, not a TT3000 datasheet value, and each can
be switched off:

=====================  ============  ===========================================
setting                default       physical reason / how to switch it off
=====================  ============  ===========================================
``sample_rate``        1000 Hz       a typical servo-loop rate of a robot controller
``feedback_delay``     1 sample      one sample of computation/communication; 0: none
``substeps``           1             RK4 steps of the plant per sample (1 and 4 give
                                     returns within 1 %, tests/test_digital.py)
``encoder_counts``     2**18         an 18-bit absolute encoder (2.4e-5 rad); 0: ideal
``velocity``           "difference"  backward difference of y; "ideal": true dq
``velocity_cutoff``    100 Hz        1st-order low-pass on the difference; 0: raw
``q_filter_cutoff``    20 Hz         zero-phase Q-filter (-3 dB at this frequency)
                                     on u_{l+1} = Q[u_l + L c_l]; 0: no filter
``torque_limits``      (2.5, 1.0)    U^max [N m], about 2x the peaks at the paper's
                                     gains; None: no saturation
=====================  ============  ===========================================

``kernel`` picks the compiled kernel, not the physics: "default"
(:mod:`ilc_gym.sim.digital_kernel`, libm, one run per thread) or "simd"
(:mod:`ilc_gym.sim.digital_simd`, the runs of a batch side by side in SIMD lanes with
vectorized sin/cos/tanh, several times the throughput; the same seed gives the same
bits at any batch size, within a few ulp of libm per call, not bit for bit the
default's). Unset, the environment variable ``ILC_GYM_KERNEL`` decides
(:func:`kernel_choice`), else "default".

The sample period is ``Ts = duration / round(duration * sample_rate)`` so that the
samples end exactly at the end of the trial (at 1 kHz over 2 pi s: 6,283 intervals,
6,284 samples, Ts = 1.00003 ms).
"""

from __future__ import annotations

import math
import os
from typing import ClassVar

import numpy as np

from ilc_gym.common.gains import validate_gains, validate_schedule
from ilc_gym.common.validate import check_bool, check_choice, check_int, check_real, finite_array
from ilc_gym.physics.trajectory import get_trajectory
from ilc_gym.sim import digital_kernel, digital_simd, kernel, ledger
from ilc_gym.sim.learning_run import LearningRun
from ilc_gym.sim.simulator import (
    BatchResult,
    ILCResult,
    ILCSimulator,
    TrialResult,
    _check_ext,
    batch_schedules,
)

__all__ = [
    "DEFAULT_ENCODER_COUNTS",
    "DEFAULT_TORQUE_LIMITS",
    "KERNELS",
    "VELOCITY_MODES",
    "DigitalSimulator",
    "kernel_choice",
]

DEFAULT_SAMPLE_RATE = 1000.0  # [Hz]
DEFAULT_ENCODER_COUNTS = 2**18  # [counts/rev]
DEFAULT_TORQUE_LIMITS = (2.5, 1.0)  # [N m] U^max of eq. (1)
VELOCITY_MODES = ("difference", "ideal")
_NO_NOISE = np.zeros((0, 4))
#: ``kernel``: the compiled kernel of the digital task (see the module docstring)
KERNELS = ("default", "simd")
#: the environment variable that picks the kernel when ``kernel`` is not given
KERNEL_ENV_VAR = "ILC_GYM_KERNEL"


def kernel_choice(kernel: str | None = None) -> str:
    """The digital kernel to use: ``kernel`` if given, else ``$ILC_GYM_KERNEL``, else
    "default"; validated against :data:`KERNELS` (the one place that reads the variable)."""
    if kernel is None:
        env = os.environ.get(KERNEL_ENV_VAR, "")
        if env == "":
            return "default"
        if env not in KERNELS:
            raise ValueError(f"{KERNEL_ENV_VAR} must be one of {KERNELS}, got {env!r}")
        return env
    return check_choice(kernel, "kernel", KERNELS)


class DigitalSimulator(ILCSimulator):
    """A sampled-data PD-P NILC configuration (see the module docstring).

    Args:
        sample_rate: controller rate f_s [Hz], in [10, 1e5].
        feedback_delay: samples between a measurement and the torque computed from it
            (integer in [0, 100]).
        substeps: RK4 steps of the plant per sample (integer in [1, 64]).
        encoder_counts: counts per revolution of the joint encoders (0: ideal sensor).
        velocity: "difference" (filtered backward difference of the encoder) or
            "ideal" (the true joint velocity).
        velocity_cutoff: [Hz] cutoff of the velocity low-pass (0: raw difference);
            below the Nyquist frequency.
        q_filter_cutoff: [Hz] -3 dB frequency of the zero-phase Q-filter of the
            learning update (0: none); below the Nyquist frequency.
        torque_limits: (U1^max, U2^max) [N m] (default (2.5, 1.0)); None: no limit.
        kernel: "default" or "simd" (see the module docstring); None:
            ``$ILC_GYM_KERNEL`` or "default".
        Other keywords: those of :class:`ilc_gym.ILCSimulator` (plant, model, friction,
            trajectory, divergence bound, joint limits, load torque), except
            ``n_samples`` (set by the rate) and ``operator`` (L = A_hat(q_l), eq. 10).
    """

    digital: ClassVar[bool] = True

    def __init__(
        self,
        *,
        sample_rate: float = DEFAULT_SAMPLE_RATE,
        feedback_delay: int = 1,
        substeps: int = 1,
        encoder_counts: int = DEFAULT_ENCODER_COUNTS,
        velocity: str = "difference",
        velocity_cutoff: float = 100.0,
        q_filter_cutoff: float = 20.0,
        torque_limits: object = DEFAULT_TORQUE_LIMITS,
        kernel: str | None = None,
        **kwargs: object,
    ) -> None:
        #: "default" or "simd": which compiled kernel runs the trials
        self.kernel = kernel_choice(kernel)
        for key in ("n_samples", "operator"):
            if key in kwargs:
                raise ValueError(f"{key} is not an option of the digital task (see sample_rate)")
        fs = check_real(sample_rate, "sample_rate", 10.0, 1e5)
        duration = get_trajectory(kwargs.get("trajectory", "paper_eq9")).duration
        n = round(duration * fs) + 1
        super().__init__(n_samples=n, torque_limits=torque_limits, **kwargs)
        self.sample_rate = fs
        self.feedback_delay = check_int(feedback_delay, "feedback_delay", 0)
        if self.feedback_delay > 100:
            raise ValueError(f"feedback_delay must be <= 100 samples, got {feedback_delay}")
        self.substeps = check_int(substeps, "substeps", 1)
        if self.substeps > 64:
            raise ValueError(f"substeps must be <= 64, got {substeps}")
        self.encoder_counts = check_int(encoder_counts, "encoder_counts", 0)
        if self.encoder_counts > 2**40:
            raise ValueError(f"encoder_counts must be <= 2**40, got {encoder_counts}")
        if velocity not in VELOCITY_MODES:
            raise ValueError(f"velocity must be one of {VELOCITY_MODES}, got {velocity!r}")
        self.velocity = velocity
        ts = self.h
        nyquist = 0.5 / ts
        self.velocity_cutoff = check_real(velocity_cutoff, "velocity_cutoff", 0.0, nyquist)
        self.q_filter_cutoff = check_real(q_filter_cutoff, "q_filter_cutoff", 0.0, nyquist)
        # the kernel's desired trajectory lives on the samples only: (N, 3, 2)
        self.traj = np.ascontiguousarray(self.traj[::2])
        self.ctl = np.array(
            [
                ts,
                self.substeps,
                self.feedback_delay,
                self.resolution,
                1.0 if velocity == "ideal" else 0.0,
                self._lowpass_coefficient(self.velocity_cutoff, ts),
                self._q_filter_coefficient(self.q_filter_cutoff, ts),
            ]
        )

    @property
    def resolution(self) -> float:
        """[rad] one encoder count, 2 pi / counts (0 for the ideal sensor)."""
        return 0.0 if self.encoder_counts == 0 else 2.0 * math.pi / self.encoder_counts

    @property
    def q_grid(self) -> np.ndarray:
        """Desired positions at the samples, (N, 2) [rad]."""
        return self.traj[:, 0, :]

    @staticmethod
    def _lowpass_coefficient(cutoff: float, ts: float) -> float:
        """alpha of the first-order filter z += alpha (x - z) (exact pole, exp(-2 pi f Ts))."""
        return 1.0 if cutoff == 0.0 else -math.expm1(-2.0 * math.pi * cutoff * ts)

    @staticmethod
    def _q_filter_coefficient(cutoff: float, ts: float) -> float:
        """tan(pi f_c Ts) of one Butterworth pass, 0 for no filter.

        A pass has |H|^2 = 1 / (1 + (f / f_c)^4); forward and backward square it, so the
        zero-phase filter is at -3 dB where (f / f_c)^4 = sqrt(2) - 1, i.e. the pass
        cutoff is f_c = cutoff / (sqrt(2) - 1)^(1/4).
        """
        if cutoff == 0.0:
            return 0.0
        fc = cutoff / (math.sqrt(2.0) - 1.0) ** 0.25
        return math.tan(math.pi * min(fc * ts, 0.49))

    # -- learning runs ---------------------------------------------------------------
    def run(
        self,
        gains: object,
        n_trials: int = 40,
        *,
        u0: np.ndarray | None = None,
        record: bool = False,
        encoder_offset: object = (0.0, 0.0),
    ) -> ILCResult:
        """A learning run of ``n_trials`` sampled-data trials from ``u0`` (default 0).

        ``encoder_offset`` (2,) [rad] is the zero offset of the encoders (the env
        draws it per episode within one count). See :meth:`ILCSimulator.run`.
        """
        n_trials = check_int(n_trials, "n_trials", 1)
        schedule = validate_schedule(gains, n_trials)
        record = check_bool(record, "record")
        lr = LearningRun(self, 1)
        lr.offset[0] = finite_array(encoder_offset, (2,), "encoder_offset")
        if u0 is not None:
            lr.u[0] = self._check_u(u0, "u0")
        e_out = np.zeros((n_trials, kernel.N_STATS))
        q_hist = np.zeros((n_trials if record else 1, self.n_samples, 4))
        div = -1
        for ell in range(n_trials):
            lr.trial(schedule[ell : ell + 1])
            e_out[ell] = lr.stats[0]
            q_hist[min(ell, q_hist.shape[0] - 1)] = lr.q[0]
            if lr.status[0] != 0:
                div = ell
                e_out[ell:, :4] = self.divergence_bound
                e_out[ell:, 4:] = 0.0
                break
        return ILCResult.from_stats(e_out, div, schedule, self.t, q_hist if record else None)

    def run_batch(
        self,
        gains: object,
        n_trials: int = 40,
        *,
        plants: np.ndarray | None = None,
        models: np.ndarray | None = None,
        encoder_offsets: np.ndarray | None = None,
    ) -> BatchResult:
        """B independent sampled-data runs, each trial of all B in one parallel call."""
        n_trials = check_int(n_trials, "n_trials", 1)
        schedules = batch_schedules(gains, n_trials)
        nb = schedules.shape[0]
        lr = LearningRun(self, nb)
        lr.pt[:] = self._per_run(plants, self.pt, nb, "plants")
        lr.pe[:] = self._per_run(models, self.pe, nb, "models")
        if encoder_offsets is not None:
            lr.offset[:] = finite_array(encoder_offsets, (nb, 2), "encoder_offsets")
        e_out = np.zeros((nb, n_trials, kernel.N_STATS))
        div = np.full(nb, -1, dtype=np.int64)
        for ell in range(n_trials):
            lr.trial(np.ascontiguousarray(schedules[:, ell]))
            live = div < 0
            e_out[live, ell] = lr.stats[live]
            newly = live & (lr.status != 0)
            div[newly] = ell
        for b in np.flatnonzero(div >= 0):
            e_out[b, div[b] :, :4] = self.divergence_bound
            e_out[b, div[b] :, 4:] = 0.0
        return BatchResult.from_stats(e_out, div, schedules)

    def trial(
        self,
        u: np.ndarray,
        w: np.ndarray | None,
        gains: object,
        *,
        x0: np.ndarray | None = None,
        noise: np.ndarray | None = None,
        model_params: np.ndarray | None = None,
        ext: np.ndarray | None = None,
        encoder_offset: object = (0.0, 0.0),
    ) -> tuple[TrialResult, np.ndarray, np.ndarray, np.ndarray]:
        """One sampled-data trial on feedforward ``u``: (result, q, u_next, y).

        Same contract as :meth:`ILCSimulator.trial`, except that the fourth output is
        the measured positions y (N, 2) (there is no current-trial correction w: ``w``
        must be None or zero) and ``noise`` uses only its position columns.
        """
        if w is not None and np.any(np.asarray(w) != 0.0):
            raise ValueError("w must be None or zero: the digital task uses L = A_hat(q_l)")
        g = validate_gains(gains)
        n = self.n_samples
        q = np.empty((n, 4))
        y = np.empty((n, 2))
        tau = np.empty((n, 2))
        u_nx = np.empty((n, 2))
        stats = np.zeros(kernel.N_STATS)
        pe = self.pe if model_params is None else finite_array(model_params, (12,), "model_params")
        args = (
            self.x0 if x0 is None else finite_array(x0, (4,), "x0"),
            finite_array(encoder_offset, (2,), "encoder_offset"), self._check_u(u, "u"), g,
            self.divergence_bound, self.ext if ext is None else _check_ext(ext),
            _NO_NOISE if noise is None else finite_array(noise, (n, 4), "noise"),
        )  # fmt: skip
        ledger.add(1)  # its runs count in LearningRun.trial
        if self.kernel == "simd":  # a batch of one, the lane code of every batch size
            st = np.zeros(1, dtype=np.int64)
            x0_, off_, u_, g_, bound, ext_, noise_ = args
            digital_simd.trial_batch(
                self.pt[None], pe[None], self.traj, self.ctl, x0_[None], off_[None], u_[None],
                g_[None], bound, ext_[None], noise_[None], y[None], q[None], tau[None],
                u_nx[None], stats[None], st,
            )  # fmt: skip
            status = int(st[0])
        else:
            status = digital_kernel.trial(
                self.pt, pe, self.traj, self.ctl, *args, y, q, tau, u_nx, stats,
            )  # fmt: skip
        res = TrialResult(
            float(stats[0]), stats[1:3].copy(), float(stats[3]), status != 0,
            float(stats[4]), int(stats[5]), int(stats[6]),
        )  # fmt: skip
        return res, q, u_nx, y
