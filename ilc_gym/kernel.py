"""Compiled (numba) trial kernel of the PD-P NILC for the planar 2-link family.

One *trial* integrates the closed loop of eq. (10) over the time grid with
fixed-step RK4 and forms the next feedforward with the learning update of eq. (2).
Everything here works on flat float64 arrays so that it can be compiled, cached and
run in parallel over independent runs; :mod:`ilc_gym.simulator` is the friendly
layer on top.

Parameter vectors (length 12) are laid out as ``ArmParams.as_array()`` followed by
the friction code (0 = sign, 1 = tanh), the tanh width and the Coulomb argument
(0 = velocity as in eq. 7, 1 = position as eq. 10 literally reads), see
:meth:`ilc_gym.model.Planar2LinkModel.kernel_params`.

Trajectory arrays have shape (2 n - 1, 3, 2): the desired (q, dq, ddq) on the RK4
half-grid. Feedforward arrays have shape (n, 2) on the grid and are interpolated
linearly between samples (so the half-step value is the mean of its neighbours).

Statistics written per trial (``stats``, length 4): e_max = max_t ||e(t)||_2, the
per-joint maxima max_t |e_i(t)|, and the RMS of ||e(t)||_2 over the grid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["N_STATS", "run_batch", "run_single", "trial", "trial_batch"]

N_STATS = 4
STATUS_OK = 0
STATUS_DIVERGED = 1


@njit(cache=True, inline="always")
def _coulomb(fc: float, v: float, code: float, eps: float) -> float:
    if code == 0.0:
        # eq. (7): f_c sign(dq) with sign(0) = 0
        if v > 0.0:
            return fc
        if v < 0.0:
            return -fc
        return 0.0
    return fc * math.tanh(v / eps)


@njit(cache=True, inline="always")
def _terms(p, q1, q2, v1, v2, c2, s2):
    """Eq. (8) inertia entries and the bias n = b + D dq + g + f of eq. (7)."""
    beta = p[1]
    chi = p[2]
    a11 = p[0] + 2.0 * beta * c2
    a12 = chi + beta * c2
    if p[11] == 0.0:
        f1 = _coulomb(p[5], v1, p[9], p[10])
        f2 = _coulomb(p[6], v2, p[9], p[10])
    else:  # eq. (10) read literally: f(q1, q2, fc1, fc2)
        f1 = _coulomb(p[5], q1, p[9], p[10])
        f2 = _coulomb(p[6], q2, p[9], p[10])
    n1 = -beta * s2 * (2.0 * v1 * v2 + v2 * v2) + p[3] * v1 + f1
    n2 = beta * v1 * v1 * s2 + p[4] * v2 + f2
    if p[7] != 0.0 or p[8] != 0.0:
        c12 = math.cos(q1 + q2)
        n1 += p[7] * math.cos(q1) + p[8] * c12
        n2 += p[8] * c12
    return a11, a12, chi, n1, n2


@njit(cache=True, inline="always")
def _accel(pt, pe, q1, q2, v1, v2, d, u1, u2, w1, w2, kp, kv):
    """Closed-loop joint acceleration of eq. (10) and A_hat(q).

    ``d`` is the desired (q, dq, ddq) at this time (shape (3, 2)); ``u`` the stored
    feedforward and ``w`` an acceleration-level correction applied through A_hat(q)
    of the current trial (zero unless the eq. (2) reading of L is chosen).
    """
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    a11, a12, a22, n1, n2 = _terms(pt, q1, q2, v1, v2, c2, s2)  # true plant, eq. (6)
    h11, h12, h22, m1, m2 = _terms(pe, q1, q2, v1, v2, c2, s2)  # estimated model
    # eq. (3): u_c = A_hat [ddq_d + Kv de + Kp e] + b_hat + D_hat dq + g_hat + f_hat
    r1 = d[2, 0] + kv * (d[1, 0] - v1) + kp * (d[0, 0] - q1) + w1
    r2 = d[2, 1] + kv * (d[1, 1] - v2) + kp * (d[0, 1] - q2) + w2
    f1 = u1 + h11 * r1 + h12 * r2 + m1 - n1
    f2 = u2 + h12 * r1 + h22 * r2 + m2 - n2
    # eq. (6) solved for ddq: A ddq = u - n
    det = a11 * a22 - a12 * a12
    return (a22 * f1 - a12 * f2) / det, (a11 * f2 - a12 * f1) / det, h11, h12, h22


@njit(cache=True)
def trial(pt, pe, traj, h, x0, u, w, gains, current_operator, bound, q_out, u_next, w_next, stats):
    """One ILC trial: integrate eq. (10), then form the next feedforward, eq. (2).

    Args:
        pt, pe: plant and model parameter vectors (12,).
        traj: desired (q, dq, ddq) on the half-grid, (2n - 1, 3, 2).
        h: grid step [s].
        x0: initial state (q1, q2, dq1, dq2).
        u, w: feedforward (n, 2) [N m] and current-trial correction (n, 2) [rad/s^2].
        gains: (Kp, Kv, Lp, Lv).
        current_operator: if true, L = A_hat(q_{l+1}(t)) (eq. 2 as printed): the
            correction is stored in ``w_next`` and applied in the next trial through
            that trial's own A_hat(q). Otherwise L = A_hat(q_l(t)) (eq. 10), folded
            into ``u_next`` and ``w_next`` = 0.
        bound: a trial whose ||e(t)||_2 exceeds this [rad], or whose state is not
            finite, stops and is reported diverged.
        q_out: (n, 4) output, the sampled state (q, dq).
        u_next, w_next: (n, 2) outputs, the next trial's feedforward.
        stats: (4,) output: e_max, e_max joint 1, e_max joint 2, e_rms.

    Returns:
        0 if the trial completed, 1 if it diverged.
    """
    n = u.shape[0]
    kp, kv, lp, lv = gains[0], gains[1], gains[2], gains[3]
    q1, q2, v1, v2 = x0[0], x0[1], x0[2], x0[3]
    e_max = 0.0
    e1_max = 0.0
    e2_max = 0.0
    sq_sum = 0.0
    hh = 0.5 * h
    for k in range(n):
        dk = traj[2 * k]
        a1, a2, h11, h12, h22 = _accel(
            pt, pe, q1, q2, v1, v2, dk, u[k, 0], u[k, 1], w[k, 0], w[k, 1], kp, kv
        )
        e1 = dk[0, 0] - q1
        e2 = dk[0, 1] - q2
        en = math.sqrt(e1 * e1 + e2 * e2)
        if not (en <= bound) or not (math.isfinite(a1) and math.isfinite(a2)):
            stats[0] = bound
            stats[1] = bound
            stats[2] = bound
            stats[3] = bound
            return STATUS_DIVERGED
        e_max = max(e_max, en)
        e1_max = max(e1_max, abs(e1))
        e2_max = max(e2_max, abs(e2))
        sq_sum += en * en
        q_out[k, 0] = q1
        q_out[k, 1] = q2
        q_out[k, 2] = v1
        q_out[k, 3] = v2
        # eq. (2)/(10): c = e'' + Lv e' + Lp e, with e'' from the dynamics (not differenced)
        c1 = (dk[2, 0] - a1) + lv * (dk[1, 0] - v1) + lp * e1
        c2 = (dk[2, 1] - a2) + lv * (dk[1, 1] - v2) + lp * e2
        ua1 = u[k, 0] + h11 * w[k, 0] + h12 * w[k, 1]  # feedforward actually applied
        ua2 = u[k, 1] + h12 * w[k, 0] + h22 * w[k, 1]
        if current_operator:
            u_next[k, 0] = ua1
            u_next[k, 1] = ua2
            w_next[k, 0] = c1
            w_next[k, 1] = c2
        else:
            u_next[k, 0] = ua1 + h11 * c1 + h12 * c2  # L = A_hat(q_l(t))
            u_next[k, 1] = ua2 + h12 * c1 + h22 * c2
            w_next[k, 0] = 0.0
            w_next[k, 1] = 0.0
        if not (math.isfinite(u_next[k, 0]) and math.isfinite(u_next[k, 1])):
            stats[0] = bound
            stats[1] = bound
            stats[2] = bound
            stats[3] = bound
            return STATUS_DIVERGED
        if k == n - 1:
            break
        # classical RK4 from t_k to t_{k+1}; stage 1 is (a1, a2) above
        dm = traj[2 * k + 1]
        de = traj[2 * k + 2]
        um1 = 0.5 * (u[k, 0] + u[k + 1, 0])
        um2 = 0.5 * (u[k, 1] + u[k + 1, 1])
        wm1 = 0.5 * (w[k, 0] + w[k + 1, 0])
        wm2 = 0.5 * (w[k, 1] + w[k + 1, 1])
        b1, b2, _, _, _ = _accel(
            pt, pe, q1 + hh * v1, q2 + hh * v2, v1 + hh * a1, v2 + hh * a2,
            dm, um1, um2, wm1, wm2, kp, kv,
        )  # fmt: skip
        p1 = v1 + hh * a1
        p2 = v2 + hh * a2
        c1_, c2_, _, _, _ = _accel(
            pt, pe, q1 + hh * p1, q2 + hh * p2, v1 + hh * b1, v2 + hh * b2,
            dm, um1, um2, wm1, wm2, kp, kv,
        )  # fmt: skip
        r1 = v1 + hh * b1
        r2 = v2 + hh * b2
        s1 = v1 + h * c1_
        s2 = v2 + h * c2_
        d1_, d2_, _, _, _ = _accel(
            pt, pe, q1 + h * r1, q2 + h * r2, s1, s2,
            de, u[k + 1, 0], u[k + 1, 1], w[k + 1, 0], w[k + 1, 1], kp, kv,
        )  # fmt: skip
        q1 += h / 6.0 * (v1 + 2.0 * p1 + 2.0 * r1 + s1)
        q2 += h / 6.0 * (v2 + 2.0 * p2 + 2.0 * r2 + s2)
        v1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1_ + d1_)
        v2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2_ + d2_)
    stats[0] = e_max
    stats[1] = e1_max
    stats[2] = e2_max
    stats[3] = math.sqrt(sq_sum / n)
    return STATUS_OK


@njit(cache=True)
def run_single(pt, pe, traj, h, x0, u0, schedule, current_operator, bound, e_out, q_hist):
    """A whole learning run: ``schedule.shape[0]`` trials from feedforward ``u0``.

    ``schedule`` (n_trials, 4) gives the gains of each trial. ``e_out``
    (n_trials, 4) receives each trial's stats; after a divergence the remaining
    rows are set to ``bound``. ``q_hist`` (m, n, 4) receives the sampled state of
    trial l in row ``min(l, m - 1)`` (so m = 1 keeps the last trial only).

    Returns the index of the diverged trial, or -1.
    """
    n = u0.shape[0]
    n_trials = schedule.shape[0]
    m = q_hist.shape[0]
    u = u0.copy()
    w = np.zeros((n, 2))
    u_nx = np.empty((n, 2))
    w_nx = np.empty((n, 2))
    for ell in range(n_trials):
        row = min(ell, m - 1)
        status = trial(
            pt, pe, traj, h, x0, u, w, schedule[ell], current_operator, bound,
            q_hist[row], u_nx, w_nx, e_out[ell],
        )  # fmt: skip
        if status != STATUS_OK:
            e_out[ell:, :] = bound
            return ell
        u, u_nx = u_nx, u
        w, w_nx = w_nx, w
    return -1


@njit(cache=True, parallel=True)
def run_batch(pt, pe, traj, h, x0, u0, schedules, current_operator, bound, e_out, diverged_at):
    """``B`` independent learning runs in parallel (``schedules``: (B, n_trials, 4)).

    ``pt``/``pe`` are (B, 12) so that every run may have its own plant and model;
    ``e_out`` is (B, n_trials, 4) and ``diverged_at`` (B,) int64.
    """
    nb = schedules.shape[0]
    n = u0.shape[0]
    for b in prange(nb):
        q_hist = np.empty((1, n, 4))
        diverged_at[b] = run_single(
            pt[b], pe[b], traj, h, x0, u0, schedules[b], current_operator, bound,
            e_out[b], q_hist,
        )  # fmt: skip


@njit(cache=True, parallel=True)
def trial_batch(
    pt, pe, traj, h, x0, u, w, gains, current_operator, bound, q_out, u_next, w_next, stats, status
):
    """One trial for each of ``B`` runs in parallel; every array gains a leading B axis.

    ``x0`` is (B, 4) so that runs may start from different initial states.
    """
    for b in prange(gains.shape[0]):
        status[b] = trial(
            pt[b], pe[b], traj, h, x0[b], u[b], w[b], gains[b], current_operator, bound,
            q_out[b], u_next[b], w_next[b], stats[b],
        )  # fmt: skip
