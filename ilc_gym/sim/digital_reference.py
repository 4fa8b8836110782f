"""Reference path of the sampled-data task: the same digital loop on scipy's ``solve_ivp``.

Independent of :mod:`ilc_gym.sim.digital_kernel`: the controller is written in numpy
with the readable model terms of :class:`ilc_gym.physics.model.Planar2LinkModel`, the plant is
integrated from sample to sample by DOP853 at tight tolerances under the held torque,
and the Q-filter is scipy's own Butterworth design (``scipy.signal.butter``, bilinear
transform with prewarping) run with ``lfilter`` forward and backward from the same
initial states. The two therefore differ by the kernel's fixed-step RK4 error and by
rounding. It is slow (seconds per trial at 1 kHz) and meant for validation at low rates.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.signal import butter, lfilter, lfilter_zi

from ilc_gym.common.gains import validate_schedule
from ilc_gym.sim.digital import DigitalSimulator
from ilc_gym.sim.simulator import ILCResult

__all__ = ["reference_run_digital"]

RTOL = 1e-11
ATOL = 1e-13


def _plant_rhs(sim: DigitalSimulator, tau: np.ndarray):
    plant = sim.plant

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, dq = x[:2], x[2:]
        # eq. (6): A(q) ddq + b + D dq + f_c + g = u
        ddq = np.linalg.solve(plant.mass_matrix(q), tau - plant.bias(q, dq))
        return np.concatenate([dq, ddq])

    return rhs


def _q_filter(x: np.ndarray, sim: DigitalSimulator, start: np.ndarray) -> np.ndarray:
    """Zero-phase Butterworth Q-filter (forward from ``start``'s steady state, then back)."""
    if sim.q_filter_cutoff == 0.0:
        return x
    fc = sim.q_filter_cutoff / (math.sqrt(2.0) - 1.0) ** 0.25  # per-pass cutoff
    b, a = butter(2, fc, fs=1.0 / sim.h)
    zi = lfilter_zi(b, a)
    out = np.empty_like(x)
    for j in range(2):
        fwd, _ = lfilter(b, a, x[:, j], zi=zi * start[j])
        bwd, _ = lfilter(b, a, fwd[::-1], zi=zi * fwd[-1])
        out[:, j] = bwd[::-1]
    return out


def _trial(sim: DigitalSimulator, u: np.ndarray, gains: np.ndarray, offset: np.ndarray):
    n, ts = sim.n_samples, sim.h
    kp, kv, lp, lv = gains
    delta = sim.resolution
    u_max, load = sim.ext[0:2], sim.ext[6:8]
    alpha = (
        1.0
        if sim.velocity_cutoff == 0.0
        else 1.0 - math.exp(-2 * math.pi * sim.velocity_cutoff * ts)
    )
    d = sim.traj  # (n, 3, 2): q_d, dq_d, ddq_d at the samples
    x = sim.x0.copy()
    y = np.empty((n, 2))
    q = np.empty((n, 4))
    z = np.zeros(2)
    pending = [np.zeros(2)] * sim.feedback_delay
    for k in range(n):
        q[k] = x
        yk = x[:2] if delta == 0.0 else offset + delta * np.floor((x[:2] - offset) / delta + 0.5)
        if sim.velocity == "ideal":
            z = x[2:].copy()
        elif k > 0:
            z = z + alpha * ((yk - y[k - 1]) / ts - z)
        y[k] = yk
        # eq. (3) on the measured (y, z)
        uc = sim.model.mass_matrix(yk) @ (
            d[k, 2] + kv * (d[k, 1] - z) + kp * (d[k, 0] - yk)
        ) + sim.model.bias(yk, z)
        pending.append(uc)
        applied = pending.pop(0)
        if k == n - 1:
            break
        tau = np.clip(u[k] + applied, -u_max, u_max) + load  # eq. (1), zero-order hold
        sol = solve_ivp(_plant_rhs(sim, tau), (k * ts, (k + 1) * ts), x, method="DOP853",
                        rtol=RTOL, atol=ATOL)  # fmt: skip
        x = sol.y[:, -1]
    e = d[:, 0] - y
    ext = np.concatenate([e[1:2], e, e[-2:-1]])  # even extension: at rest at both ends
    de = (ext[2:] - ext[:-2]) / (2 * ts)
    dde = (ext[2:] - 2 * ext[1:-1] + ext[:-2]) / ts**2
    c = dde + lv * de + lp * e  # eq. (2) on measured data
    u_next = u + np.einsum("kij,kj->ki", np.stack([sim.model.mass_matrix(yk) for yk in y]), c)
    u_next = _q_filter(u_next, sim, u[0])
    u_next = np.clip(u_next, -u_max, u_max)
    return q, u_next


def reference_run_digital(
    sim: DigitalSimulator, gains: object, n_trials: int, *, encoder_offset: object = (0.0, 0.0)
) -> ILCResult:
    """``n_trials`` sampled-data trials on ``solve_ivp`` (no noise, no divergence check)."""
    schedule = validate_schedule(gains, n_trials)
    offset = np.asarray(encoder_offset, dtype=np.float64)
    u = np.zeros((sim.n_samples, 2))
    e_max = np.empty(n_trials)
    e_joint = np.empty((n_trials, 2))
    e_rms = np.empty(n_trials)
    for ell in range(n_trials):
        q, u = _trial(sim, u, schedule[ell], offset)
        err = np.linalg.norm(sim.q_grid - q[:, :2], axis=1)
        e_max[ell] = err.max()
        e_joint[ell] = np.abs(sim.q_grid - q[:, :2]).max(axis=0)
        e_rms[ell] = math.sqrt(np.mean(err**2))
    return ILCResult(
        e_max=e_max, e_max_joint=e_joint, e_rms=e_rms, diverged=False, diverged_at=None,
        gains=schedule, t=sim.t.copy(),
    )  # fmt: skip
