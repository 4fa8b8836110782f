"""Compiled (numba) trial kernel of the PD-P NILC run by a *sampled-data* controller.

The continuous kernel (:mod:`ilc_gym.sim.kernel`) evaluates the paper's closed loop,
eq. (10), with exact state, exact acceleration and feedback applied at every RK4
stage. A real controller is digital; this kernel runs the same PD-P law (eq. (3)
feedback, eq. (2) update with L = A_hat) the way a servo drive does:

- the controller runs at the sample instants t_k = k Ts, k = 0 .. N - 1, and its
  torque is held constant until the next sample (zero-order hold);
- it sees only measured positions: a quantizing encoder with resolution
  ``delta = 2 pi / counts`` [rad] reads ``y = o + delta * round((q + noise - o) / delta)``
  with a zero offset ``o`` (per joint, drawn per episode by the env within one count);
  ``delta = 0`` is an ideal sensor;
- velocity is the backward difference of y through a first-order low-pass
  (``alpha_v = 1`` is the raw difference), or the true velocity (``velocity`` code 1,
  an ideal tachometer);
- the feedback torque computed from sample k is applied ``delay`` samples later
  (computation and communication delay; the feedforward is precomputed and is not
  delayed); before t_0 the feedback torque is zero (the arm rests at q_d(0));
- the applied torque is saturated at +-U^max (eq. 1), which the env sets by default;
- the plant, eq. (6), is integrated between samples by ``substeps`` RK4 steps with
  the held torque (the plant is continuous, the controller is not);
- the learning update, eq. (2), is computed after the trial from the *measured*
  error e_k = q_d(t_k) - y_k: e' and e'' by central differences, with an even
  extension at the two ends (e_{-1} = e_1, e_N = e_{N-2}: the arm is at rest at both
  ends of a trial, as on eq. (9) and the point-to-point move; second-order one-sided
  formulas were tried and rejected, their larger noise gain at the end samples drives
  a limit cycle through saturation), c_k = e''_k + Lv e'_k + Lp e_k, then
  u_{l+1} = Q[u_l + A_hat(y_k) c_k] with Q a zero-phase low-pass (a first-order
  2nd-order Butterworth filter run forward then backward; ``kq = 0`` switches it
  off). The forward pass starts in the steady state of u_l(t_0) and the backward pass
  in that of the forward pass's last output, so a constant signal passes unchanged.

The update is computed inside the sample loop, one sample behind it: once y(t_k) is
known, u_l(t_{k-1}) + A_hat c_{k-1} is formed from the measured errors at k - 2, k - 1
and k (kept in scalars, so the update reads nothing back from memory) and passes the
Q-filter's forward pass at once; the backward pass and the clip to U^max follow the
loop. The arithmetic, operation for operation, is that of the update as a separate
pass after the trial (tests/test_digital_bits.py).

The tracking error that counts (e_l^max, the stats) is that of the *true* joint
positions at the sample instants, as in the continuous kernel.

``ctl`` (length :data:`N_CTL`) packs the controller settings: sample period Ts [s],
RK4 substeps, feedback delay [samples], encoder resolution delta [rad] (0: ideal),
velocity code (0: filtered difference, 1: true velocity), velocity low-pass
coefficient alpha_v in (0, 1] and Q-filter coefficient kq = tan(pi f_c Ts) (0: off).
The plant/model vectors, ``ext`` and the stats layout are those of :mod:`ilc_gym.sim.kernel`.

Speed. As in :mod:`ilc_gym.sim.kernel`, the sample loop and the RK4 substeps touch only
scalars: the plant and model vectors are unpacked into tuples, ``ext`` and the
offsets into locals, and the trajectory, feedforward, noise and difference stencils
are read element by element. (Every array view made inside a loop, such as
``traj[k]`` or a parameter vector handed to an inlined helper, costs two atomic
reference-count updates.) The arithmetic, and so every result bit, is that of the
array version (tests/test_digital_kernel_paths.py). About 60 % of a trial is libm:
five sincos per sample (four RK4 stages and the feedback, whose sin and cos are taken
side by side so that they fuse) and the tanh of the Coulomb shapes, which
:func:`ilc_gym.sim.kernel_parts._shape` skips where it is exactly +-1 (|v| >= 20 eps, about 70 %
of the samples; the calls left are the slow ones, near rest). The learning update
runs inside the sample loop (above), and the Q-filter's backward pass filters both
joints in one loop (two independent recursions side by side). The recorded outputs
(y, q_out, tau) can be switched off; the learning needs none of them. None of this
changes a bit of any output (tests/test_digital_bits.py pins whole learning runs from
before these changes).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ilc_gym.sim.kernel_parts import (
    STATUS_DIVERGED,
    STATUS_OK,
    _diverged,
    _fetch_add,
    _scalars,
    _shapes_inline,
    _terms_inline,
)

__all__ = ["N_CTL", "trial", "trial_batch"]

N_CTL = 7


@njit(cache=True, inline="always")
def _plant(pt, q1, q2, v1, v2, t1, t2):
    """Eq. (6) solved for ddq under the applied torque (t1, t2) (load included).

    ``pt`` is the plant's parameter tuple (:func:`ilc_gym.sim.kernel_parts._scalars`).
    """
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    sh1, sh2 = _shapes_inline(pt, q1, q2, v1, v2)
    a11, a12, a22, n1, n2 = _terms_inline(pt, q1, q2, v1, v2, c2, s2, sh1, sh2)
    f1 = t1 - n1
    f2 = t2 - n2
    inv = 1.0 / (a11 * a22 - a12 * a12)
    return (a22 * f1 - a12 * f2) * inv, (a11 * f2 - a12 * f1) * inv


@njit(cache=True, inline="always")
def _hold(pt, q1, q2, v1, v2, t1, t2, m, hs):
    """The plant over one sample period: ``m`` classical RK4 steps of eq. (6) with the
    torque (t1, t2) held (zero-order hold); returns the state at the next sample."""
    hh = 0.5 * hs
    for _ in range(m):
        a1, a2 = _plant(pt, q1, q2, v1, v2, t1, t2)
        p1 = v1 + hh * a1
        p2 = v2 + hh * a2
        b1, b2 = _plant(pt, q1 + hh * v1, q2 + hh * v2, p1, p2, t1, t2)
        r1 = v1 + hh * b1
        r2 = v2 + hh * b2
        c1_, c2_ = _plant(pt, q1 + hh * p1, q2 + hh * p2, r1, r2, t1, t2)
        s1 = v1 + hs * c1_
        s2 = v2 + hs * c2_
        d1_, d2_ = _plant(pt, q1 + hs * r1, q2 + hs * r2, s1, s2, t1, t2)
        q1 += hs / 6.0 * (v1 + 2.0 * p1 + 2.0 * r1 + s1)
        q2 += hs / 6.0 * (v2 + 2.0 * p2 + 2.0 * r2 + s2)
        v1 += hs / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1_ + d1_)
        v2 += hs / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2_ + d2_)
    return q1, q2, v1, v2


@njit(cache=True, inline="always")
def _quantize(x, delta, offset):
    """Encoder reading of angle x: the nearest count of the grid offset + k delta."""
    if delta == 0.0:
        return x
    return offset + delta * math.floor((x - offset) / delta + 0.5)


@njit(cache=True, inline="always")
def _feedback(pe, traj, k, y1, y2, z1, z2, kp, kv):
    """Eq. (3) at sample k on the measured (y, z); returns u_c and cos(y_2).

    u_c = A_hat(y) [ddq_d + Kv (dq_d - z) + Kp (q_d - y)] + b_hat + D_hat z + f_hat + g_hat
    """
    c2 = math.cos(y2)
    s2 = math.sin(y2)  # next to the cos, so that both come from one sincos call
    sh1, sh2 = _shapes_inline(pe, y1, y2, z1, z2)
    h11, h12, h22, m1, m2 = _terms_inline(pe, y1, y2, z1, z2, c2, s2, sh1, sh2)
    w1 = traj[k, 2, 0] + kv * (traj[k, 1, 0] - z1) + kp * (traj[k, 0, 0] - y1)
    w2 = traj[k, 2, 1] + kv * (traj[k, 1, 1] - z2) + kp * (traj[k, 0, 1] - y2)
    return h11 * w1 + h12 * w2 + m1, h12 * w1 + h22 * w2 + m2, c2


@njit(cache=True, inline="always")
def _learn(pe, ts, lp, lv, c2, u1, u2, m0, m1, z0, z1, p0, p1):
    """Eq. (2) at one sample j: u_l(t_j) + A_hat(y_j) c_j, c_j = e''_j + Lv e'_j + Lp e_j.

    e = q_d - y is the measured error; e' and e'' are central differences of its
    values at the neighbours (m: j - 1, p: j + 1, the even extension at the ends) and
    at j (z). ``c2`` is cos(y_2(t_j)), A_hat's argument; (u1, u2) is u_l(t_j).
    """
    cc1 = (p0 - 2.0 * z0 + m0) / (ts * ts) + lv * ((p0 - m0) / (2.0 * ts)) + lp * z0
    cc2 = (p1 - 2.0 * z1 + m1) / (ts * ts) + lv * ((p1 - m1) / (2.0 * ts)) + lp * z1
    h11 = pe[0] + 2.0 * pe[1] * c2  # eq. (8) of the model at the measured q
    h12 = pe[2] + pe[1] * c2
    return u1 + h11 * cc1 + h12 * cc2, u2 + h12 * cc1 + pe[2] * cc2


@njit(cache=True, inline="always")
def _q_coefficients(kq):
    """(b0, b1, a1, a2) of the Q-filter's 2nd-order Butterworth low-pass section.

    ``kq = tan(pi f_c Ts)`` (bilinear transform, prewarped at the per-pass cutoff f_c).
    """
    k2 = kq * kq
    norm = 1.0 / (1.0 + math.sqrt(2.0) * kq + k2)
    b0 = k2 * norm
    return b0, 2.0 * b0, 2.0 * (k2 - 1.0) * norm, (1.0 - math.sqrt(2.0) * kq + k2) * norm


@njit(cache=True, inline="always")
def _q_start(b0, a2, x0):
    """The steady state (s1, s2) of the transposed direct form II for a constant x0."""
    return (1.0 - b0) * x0, (b0 - a2) * x0


@njit(cache=True, inline="always")
def _q_step(b0, b1, a1, a2, xi, s1, s2):
    """One sample of the Q-filter's section: (output, s1, s2)."""
    yi = b0 * xi + s1
    return yi, b1 * xi - a1 * yi + s2, b0 * xi - a2 * yi


@njit(cache=True)
def _backward(x, kq, ext_arr, bound, stats):
    """The Q-filter's backward pass over ``x`` (the forward pass's output) in place,
    then u_{l+1} clipped to U^max. Returns False (stats set to the bound) if u_{l+1} is
    not finite.

    The backward pass starts in the steady state of the forward pass's last output, so
    a constant signal passes the zero-phase filter unchanged. ``kq = 0``: no filter.
    """
    n = x.shape[0]
    umax1, umax2 = ext_arr[0], ext_arr[1]
    filtered = kq > 0.0
    b0, b1, a1, a2 = _q_coefficients(kq)
    s1, s2 = _q_start(b0, a2, x[n - 1, 0])
    t1, t2 = _q_start(b0, a2, x[n - 1, 1])
    # The two joints run in one loop: each pass is a chain of dependent multiply-adds,
    # so two independent chains side by side take about the time of one (the
    # arithmetic of each joint is unchanged).
    for k in range(n - 1, -1, -1):
        yi = x[k, 0]
        zi = x[k, 1]
        if filtered:
            yi, s1, s2 = _q_step(b0, b1, a1, a2, yi, s1, s2)
            zi, t1, t2 = _q_step(b0, b1, a1, a2, zi, t1, t2)
        if not (math.isfinite(yi) and math.isfinite(zi)):
            _diverged(stats, bound)
            return False
        # anti-windup: a feedforward beyond U^max cannot be applied, so it is not stored
        x[k, 0] = min(max(yi, -umax1), umax1)
        x[k, 1] = min(max(zi, -umax2), umax2)
    return True


@njit(cache=True)
def trial(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
):  # fmt: skip
    """One sampled-data ILC trial, then the eq. (2) update from measured data.

    Args:
        pt, pe: plant and model parameter vectors (12,), see :mod:`ilc_gym.sim.kernel`.
        traj: desired (q, dq, ddq) at the N sample instants, (N, 3, 2).
        ctl: controller settings (:data:`N_CTL`,), see the module docstring.
        x0: initial true state (q1, q2, dq1, dq2).
        offset: (2,) encoder zero offsets [rad] (used when delta > 0).
        u: feedforward u_l at the samples (N, 2) [N m], held between samples.
        gains: (Kp, Kv, Lp, Lv).
        bound: divergence bound [rad] on ||e(t_k)||_2 of the true state.
        ext: (8,) torque limits, joint limits and load torque, as in :mod:`ilc_gym.sim.kernel`.
        noise: (N, 4) measurement noise in the continuous kernel's layout; columns 0
            and 1 (position noise [rad], added before quantization) are used, the
            velocity columns are not (velocity is estimated from y). Shape (0, 4): none.
        y: (N, 2) output, the measured positions.
        q_out: (N, 4) output, the true sampled state (q, dq).
        tau: (N, 2) output, the torque applied (held) from t_k on [N m], saturated and
            load included; the last row is the torque the controller would send next.
            ``y``, ``q_out`` and ``tau`` of shapes (0, 2), (0, 4), (0, 2): not recorded
            (the update does not read them back; u_next and stats are the same bit for
            bit).
        u_next: (N, 2) output, u_{l+1} (undefined if the trial diverged).
        stats: (N_STATS,) output, the layout of :func:`ilc_gym.sim.kernel.trial`; the peak
            torque and the violation counts refer to the requested torque u_l + u_c.

    Returns:
        0 if the trial completed, 1 if it diverged (stats then hold the bound).
    """
    n = u.shape[0]
    ts = ctl[0]
    m = int(ctl[1])
    delay = int(ctl[2])
    delta = ctl[3]
    ideal_velocity = ctl[4] == 1.0
    alpha_v = ctl[5]
    kq = ctl[6]
    kp, kv, lp, lv = gains[0], gains[1], gains[2], gains[3]
    noisy = noise.shape[0] != 0
    record = q_out.shape[0] != 0  # y, q_out and tau of shape (0, .): not recorded
    ptt = _scalars(pt)  # tuples: no array views (reference counts) inside the loop
    pet = _scalars(pe)
    umax1, umax2, qmin1, qmin2, qmax1, qmax2, load1, load2 = (
        ext[0], ext[1], ext[2], ext[3], ext[4], ext[5], ext[6], ext[7],
    )  # fmt: skip
    off1, off2 = offset[0], offset[1]
    ring = np.zeros((max(delay, 1), 2))  # feedback torques waiting to be applied
    slot = 0  # = k % delay, the ring slot of sample k
    # the learning update runs one sample behind the loop (see the module docstring)
    filtered = kq > 0.0
    b0, b1, a1, a2 = _q_coefficients(kq)
    s1, s2 = _q_start(b0, a2, u[0, 0])  # Q's forward pass starts in u_l(t_0)'s steady state
    w1, w2 = _q_start(b0, a2, u[0, 1])
    em1 = em2 = ez1 = ez2 = 0.0  # measured error at k - 2 and k - 1
    cz = 0.0  # cos(y_2) at k - 1
    inv_ts = 1.0 / ts
    q1, q2, v1, v2 = x0[0], x0[1], x0[2], x0[3]
    z1 = 0.0  # filtered velocity estimate
    z2 = 0.0
    yp1 = 0.0  # y at the previous sample
    yp2 = 0.0
    hs = ts / m
    e_max = 0.0
    e1_max = 0.0
    e2_max = 0.0
    sq_sum = 0.0
    u_peak = 0.0
    n_torque = 0
    n_joint = 0
    for k in range(n):
        e1 = traj[k, 0, 0] - q1
        e2 = traj[k, 0, 1] - q2
        en = math.sqrt(e1 * e1 + e2 * e2)
        if not (en <= bound) or not (math.isfinite(v1) and math.isfinite(v2)):
            _diverged(stats, bound)
            return STATUS_DIVERGED
        e_max = max(e_max, en)
        e1_max = max(e1_max, abs(e1))
        e2_max = max(e2_max, abs(e2))
        sq_sum += en * en
        if q1 < qmin1 or q2 < qmin2 or q1 > qmax1 or q2 > qmax2:
            n_joint += 1
        if record:
            q_out[k, 0] = q1
            q_out[k, 1] = q2
            q_out[k, 2] = v1
            q_out[k, 3] = v2
        # the encoder reading (and its noise) is all the controller knows of q
        r1 = q1 + noise[k, 0] if noisy else q1
        r2 = q2 + noise[k, 1] if noisy else q2
        y1 = _quantize(r1, delta, off1)
        y2 = _quantize(r2, delta, off2)
        if ideal_velocity:
            z1 = v1
            z2 = v2
        elif k > 0:  # backward difference through the first-order low-pass
            z1 += alpha_v * ((y1 - yp1) * inv_ts - z1)
            z2 += alpha_v * ((y2 - yp2) * inv_ts - z2)
        if record:
            y[k, 0] = y1
            y[k, 1] = y2
        yp1 = y1
        yp2 = y2
        uc1, uc2, c2 = _feedback(pet, traj, k, y1, y2, z1, z2, kp, kv)
        ep1 = traj[k, 0, 0] - y1  # measured error at k
        ep2 = traj[k, 0, 1] - y2
        if k > 0:  # eq. (2) at j = k - 1, now that y(t_k) is known
            if k == 1:  # the even extension: e_{-1} = e_1
                em1 = ep1
                em2 = ep2
            j = k - 1
            f1, f2 = _learn(pet, ts, lp, lv, cz, u[j, 0], u[j, 1], em1, em2, ez1, ez2, ep1, ep2)
            if filtered:  # Q's forward pass, one sample at a time
                f1, s1, s2 = _q_step(b0, b1, a1, a2, f1, s1, s2)
                f2, w1, w2 = _q_step(b0, b1, a1, a2, f2, w1, w2)
            u_next[j, 0] = f1
            u_next[j, 1] = f2
        em1, em2, ez1, ez2, cz = ez1, ez2, ep1, ep2, c2
        if delay > 0:  # the torque of sample k - delay goes out now
            ap1 = ring[slot, 0]
            ap2 = ring[slot, 1]
            ring[slot, 0] = uc1
            ring[slot, 1] = uc2
            slot = slot + 1 if slot + 1 < delay else 0
        else:
            ap1 = uc1
            ap2 = uc2
        ur1 = u[k, 0] + ap1  # requested torque u = u_l + u_c
        ur2 = u[k, 1] + ap2
        u_peak = max(u_peak, abs(ur1), abs(ur2))
        if abs(ur1) > umax1 or abs(ur2) > umax2:
            n_torque += 1
        # eq. (1) saturation, then the zero-order hold over [t_k, t_{k+1}), load added
        t1 = min(max(ur1, -umax1), umax1) + load1
        t2 = min(max(ur2, -umax2), umax2) + load2
        if record:
            tau[k, 0] = t1
            tau[k, 1] = t2
        if k == n - 1:
            break
        q1, q2, v1, v2 = _hold(ptt, q1, q2, v1, v2, t1, t2, m, hs)
    # eq. (2) at the last sample (e_N = e_{N-2}), then Q's backward pass and the clip
    f1, f2 = _learn(pet, ts, lp, lv, cz, u[n - 1, 0], u[n - 1, 1], em1, em2, ez1, ez2, em1, em2)
    if filtered:
        f1, s1, s2 = _q_step(b0, b1, a1, a2, f1, s1, s2)
        f2, w1, w2 = _q_step(b0, b1, a1, a2, f2, w1, w2)
    u_next[n - 1, 0] = f1
    u_next[n - 1, 1] = f2
    if not _backward(u_next, kq, ext, bound, stats):
        return STATUS_DIVERGED
    stats[0] = e_max
    stats[1] = e1_max
    stats[2] = e2_max
    stats[3] = math.sqrt(sq_sum / n)
    stats[4] = u_peak
    stats[5] = n_torque
    stats[6] = n_joint
    return STATUS_OK


@njit(cache=True)
def trial_batch(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status,
):  # fmt: skip
    """One trial for each of ``B`` runs in parallel; per-run arrays gain a leading B axis.

    ``pt``, ``pe`` (B, 12), ``x0`` (B, 4), ``offset`` (B, 2), ``u`` (B, N, 2),
    ``gains`` (B, 4), ``ext`` (B, 8), ``noise`` (B, N, 4) or (B, 0, 4); ``traj`` and
    ``ctl`` are shared. Outputs ``y``, ``q_out``, ``tau``, ``u_next``, ``stats`` (B, N_STATS)
    and ``status`` (B,). The runs are handed out one at a time to the worker threads
    (:func:`ilc_gym.sim.kernel_parts._fetch_add`); which thread runs which run changes no result.
    """
    _trial_batch(
        pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next,
        stats, status, np.zeros(1, np.int64),
    )  # fmt: skip


@njit(cache=True, parallel=True)
def _trial_batch(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status, claimed,
):  # fmt: skip
    nb = gains.shape[0]
    for _ in prange(nb):  # each thread's first iteration drains the queue (_fetch_add)
        b = _fetch_add(claimed)
        while b < nb:
            status[b] = trial(
                pt[b], pe[b], traj, ctl, x0[b], offset[b], u[b], gains[b], bound, ext[b],
                noise[b], y[b], q_out[b], tau[b], u_next[b], stats[b],
            )  # fmt: skip
            b = _fetch_add(claimed)
