"""Compiled (numba) trial kernel of the PD-P NILC for the planar 2-link family.

One *trial* integrates the closed loop of eq. (10) over the time grid with
fixed-step RK4 and forms the next feedforward with the learning update of eq. (2).
Everything here works on flat float64 arrays so that it can be compiled, cached and
run in parallel over independent runs; :mod:`ilc_gym.sim.simulator` is the friendly
layer on top.

Parameter vectors (length 12) are laid out as ``ArmParams.as_array()`` followed by
the friction code (0 = sign, 1 = tanh), the tanh width and the Coulomb argument
(0 = velocity as in eq. 7, 1 = position as eq. 10 literally reads), see
:meth:`ilc_gym.physics.model.Planar2LinkModel.kernel_params`.

Trajectory arrays have shape (2 n - 1, 3, 2): the desired (q, dq, ddq) on the RK4
half-grid. Feedforward arrays have shape (n, 2) on the grid and are interpolated
linearly between samples (so the half-step value is the mean of its neighbours).

Statistics written per trial (``stats``, length 7): e_max = max_t ||e(t)||_2, the
per-joint maxima max_t |e_i(t)|, the RMS of ||e(t)||_2 over the grid, the peak
requested torque and the counts of torque- and joint-limit violations.

Speed. The trial loop touches only scalars: parameters are unpacked into tuples and
the trajectory, feedforward and noise are read element by element. (Every array view
made inside the loop, such as ``traj[k]``, costs two atomic reference-count updates;
at 24 per grid step they took more than half of the trial time.) ``trial`` dispatches to a
compilation of the same body with noise and limits switched off as constants
(``_trial_nominal``), so those options cost nothing when unused; its results are
those of the general compilation bit for bit (tests/test_kernel_paths.py).
``ilc-gym bench`` compares the kernel with a minimal scalar RK4 probe of the trial.

Compile time. numba inlines (``inline="always"``) only the trial body into its two
compilations and the closed-loop acceleration :func:`_accel` into the body's four RK4
stages, where LLVM would not inline it and the calls cost a third of the speed. The
small helpers (:mod:`ilc_gym.sim.kernel_parts`) are ordinary ``@njit`` functions that LLVM
inlines once linked: numba-level inlining of every helper into every stage made
numba re-type the whole expanded body in each specialisation, and a cold first call
took over ten minutes. The choice between the nominal and the general compilation is
made in Python (:func:`nominal`) and every entry point (``trial``, ``run_single``,
``run_batch``, ``trial_batch``) has one compilation per path, so a user of the nominal
setting compiles only that path (``experiments/bench_cold_start.py`` times it).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ilc_gym.sim import compile_notice
from ilc_gym.sim.kernel_parts import (
    STATUS_DIVERGED,
    STATUS_OK,
    _diverged,
    _fetch_add,
    _scalars,
    _shapes_inline,
    _terms,
)

__all__ = ["NOMINAL_EXT", "N_STATS", "run_batch", "run_single", "trial", "trial_batch"]

compile_notice.install()  # one line on stderr when a kernel compiles (a cache miss)

N_STATS = 7
#: ``ext`` vector of the nominal paper setting: no torque or joint limits, no load.
NOMINAL_EXT = np.array([np.inf, np.inf, -np.inf, -np.inf, np.inf, np.inf, 0.0, 0.0])


@njit(cache=True)
def _desired(traj, j):
    """Desired (q1, q2, dq1, dq2, ddq1, ddq2) at half-grid index ``j`` (j = 2 k: t_k)."""
    return traj[j, 0, 0], traj[j, 0, 1], traj[j, 1, 0], traj[j, 1, 1], traj[j, 2, 0], traj[j, 2, 1]


@njit(cache=True)
def _noise_at(noise, k):
    """Measurement noise on (q1, q2, dq1, dq2) at grid point k."""
    return noise[k, 0], noise[k, 1], noise[k, 2], noise[k, 3]


@njit(cache=True)
def _noise_mid(noise, k):
    """Noise at t_k + h/2, interpolated linearly between grid points k and k + 1."""
    return (
        0.5 * (noise[k, 0] + noise[k + 1, 0]),
        0.5 * (noise[k, 1] + noise[k + 1, 1]),
        0.5 * (noise[k, 2] + noise[k + 1, 2]),
        0.5 * (noise[k, 3] + noise[k + 1, 3]),
    )


@njit(cache=True, inline="always")
def _accel(pt, pe, ext, q1, q2, v1, v2, nz, noisy, d, u1, u2, w1, w2, kp, kv, share, limited):
    """Closed-loop joint acceleration of eq. (10), A_hat(q) and the requested torque.

    ``pt``, ``pe``, ``ext`` are the plant, model and limits/load tuples (see
    :func:`trial`); ``d`` the desired (q1, q2, dq1, dq2, ddq1, ddq2) at this time;
    ``u`` the stored feedforward and ``w`` an acceleration-level correction applied
    through A_hat(q) of the current trial (zero unless the eq. (2) reading of L is
    chosen). ``nz`` is the measurement noise on (q, dq) seen by the controller, read
    only if ``noisy``. ``share``: plant and model use the same Coulomb law, so
    (without noise) the model reuses the plant's shapes instead of recomputing them.
    ``limited``: apply the torque saturation of eq. (1); when the limits are infinite
    it is the identity (min/max propagate NaN too), so the nominal path skips it.

    Returns (ddq1, ddq2, h11, h12, h22, ur1, ur2); the RK4 stages after the first
    use only ddq, and the compiler drops the rest.
    """
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    sh1, sh2 = _shapes_inline(pt, q1, q2, v1, v2)
    a11, a12, a22, n1, n2 = _terms(pt, q1, q2, v1, v2, c2, s2, sh1, sh2)  # plant, eq. (6)
    if not noisy:
        y1, y2, z1, z2 = q1, q2, v1, v2
        if not share:
            sh1, sh2 = _shapes_inline(pe, q1, q2, v1, v2)
        h11, h12, h22, m1, m2 = _terms(pe, q1, q2, v1, v2, c2, s2, sh1, sh2)  # model
    else:  # the controller sees measured (q, dq) = true + noise
        y1, y2, z1, z2 = q1 + nz[0], q2 + nz[1], v1 + nz[2], v2 + nz[3]
        sh1, sh2 = _shapes_inline(pe, y1, y2, z1, z2)
        h11, h12, h22, m1, m2 = _terms(pe, y1, y2, z1, z2, math.cos(y2), math.sin(y2), sh1, sh2)
    # eq. (3): u_c = A_hat [ddq_d + Kv de + Kp e] + b_hat + D_hat dq + g_hat + f_hat
    r1 = d[4] + kv * (d[2] - z1) + kp * (d[0] - y1) + w1
    r2 = d[5] + kv * (d[3] - z2) + kp * (d[1] - y2) + w2
    ur1 = u1 + h11 * r1 + h12 * r2 + m1  # requested torque u = u_l + u_c
    ur2 = u2 + h12 * r1 + h22 * r2 + m2
    if limited:  # eq. (1): u_i in [-U_i^max, U_i^max] (saturation)
        f1 = min(max(ur1, -ext[0]), ext[0]) - n1 + ext[6]
        f2 = min(max(ur2, -ext[1]), ext[1]) - n2 + ext[7]
    else:
        f1 = ur1 - n1 + ext[6]
        f2 = ur2 - n2 + ext[7]
    # eq. (6) solved for ddq: A ddq = u - n (+ load torque)
    det = a11 * a22 - a12 * a12
    return (a22 * f1 - a12 * f2) / det, (a11 * f2 - a12 * f1) / det, h11, h12, h22, ur1, ur2


@njit(cache=True, inline="always")
def _trial_body(
    pt_arr, pe_arr, traj, h, x0, u, w, gains, current_operator, bound, ext_arr, noise,
    q_out, u_next, w_next, stats, noisy, limited,
):  # fmt: skip
    """The trial of :func:`trial`, compiled once per value of the flags ``noisy`` and
    ``limited`` (constants in :func:`_trial_nominal`, so the options they guard cost
    nothing there). ``limited``: saturate the torque and count limit violations."""
    n = u.shape[0]
    record = q_out.shape[0] != 0  # q_out of shape (0, 4): the states are not recorded
    pt = _scalars(pt_arr)
    pe = _scalars(pe_arr)
    ext = (
        ext_arr[0], ext_arr[1], ext_arr[2], ext_arr[3],
        ext_arr[4], ext_arr[5], ext_arr[6], ext_arr[7],
    )  # fmt: skip
    kp, kv, lp, lv = gains[0], gains[1], gains[2], gains[3]
    q1, q2, v1, v2 = x0[0], x0[1], x0[2], x0[3]
    share = pt[9] == pe[9] and pt[10] == pe[10] and pt[11] == pe[11]
    nz0 = (0.0, 0.0, 0.0, 0.0)  # read only when noisy
    e_max = 0.0
    e1_max = 0.0
    e2_max = 0.0
    sq_sum = 0.0
    u_peak = 0.0
    n_torque = 0
    n_joint = 0
    hh = 0.5 * h
    # values at t_k carried over from the last RK4 stage of the previous step
    dk = _desired(traj, 0)
    uk1, uk2, wk1, wk2 = u[0, 0], u[0, 1], w[0, 0], w[0, 1]
    nzk = _noise_at(noise, 0) if noisy else nz0
    for k in range(n):
        a1, a2, h11, h12, h22, ur1, ur2 = _accel(
            pt, pe, ext, q1, q2, v1, v2, nzk, noisy, dk, uk1, uk2, wk1, wk2, kp, kv, share,
            limited,
        )  # fmt: skip
        e1 = dk[0] - q1
        e2 = dk[1] - q2
        en = math.sqrt(e1 * e1 + e2 * e2)
        if not (en <= bound) or not (math.isfinite(a1) and math.isfinite(a2)):
            _diverged(stats, bound)
            return STATUS_DIVERGED
        e_max = max(e_max, en)
        e1_max = max(e1_max, abs(e1))
        e2_max = max(e2_max, abs(e2))
        sq_sum += en * en
        u_peak = max(u_peak, abs(ur1), abs(ur2))
        if limited:
            if abs(ur1) > ext[0] or abs(ur2) > ext[1]:
                n_torque += 1
            if q1 < ext[2] or q2 < ext[3] or q1 > ext[4] or q2 > ext[5]:
                n_joint += 1
        if record:
            q_out[k, 0] = q1
            q_out[k, 1] = q2
            q_out[k, 2] = v1
            q_out[k, 3] = v2
        # eq. (2)/(10): c = e'' + Lv e' + Lp e, with e'' from the dynamics (not differenced)
        # and e, e' as the controller measures them
        if noisy:
            c1 = (dk[4] - a1) + lv * (dk[2] - v1 - nzk[2]) + lp * (e1 - nzk[0])
            c2 = (dk[5] - a2) + lv * (dk[3] - v2 - nzk[3]) + lp * (e2 - nzk[1])
        else:
            c1 = (dk[4] - a1) + lv * (dk[2] - v1) + lp * e1
            c2 = (dk[5] - a2) + lv * (dk[3] - v2) + lp * e2
        ua1 = uk1 + h11 * wk1 + h12 * wk2  # feedforward actually applied
        ua2 = uk2 + h12 * wk1 + h22 * wk2
        if current_operator:
            un1 = ua1
            un2 = ua2
            w_next[k, 0] = c1
            w_next[k, 1] = c2
        else:
            un1 = ua1 + h11 * c1 + h12 * c2  # L = A_hat(q_l(t))
            un2 = ua2 + h12 * c1 + h22 * c2
            w_next[k, 0] = 0.0
            w_next[k, 1] = 0.0
        u_next[k, 0] = un1
        u_next[k, 1] = un2
        if not (math.isfinite(un1) and math.isfinite(un2)):
            _diverged(stats, bound)
            return STATUS_DIVERGED
        if k == n - 1:
            break
        # classical RK4 from t_k to t_{k+1}; stage 1 is (a1, a2) above
        dm = _desired(traj, 2 * k + 1)
        de = _desired(traj, 2 * k + 2)
        ue1, ue2, we1, we2 = u[k + 1, 0], u[k + 1, 1], w[k + 1, 0], w[k + 1, 1]
        um1 = 0.5 * (uk1 + ue1)  # feedforward interpolated linearly between samples
        um2 = 0.5 * (uk2 + ue2)
        wm1 = 0.5 * (wk1 + we1)
        wm2 = 0.5 * (wk2 + we2)
        nzh = _noise_mid(noise, k) if noisy else nz0
        nze = _noise_at(noise, k + 1) if noisy else nz0
        b1, b2, _, _, _, _, _ = _accel(
            pt, pe, ext, q1 + hh * v1, q2 + hh * v2, v1 + hh * a1, v2 + hh * a2, nzh, noisy,
            dm, um1, um2, wm1, wm2, kp, kv, share, limited,
        )  # fmt: skip
        p1 = v1 + hh * a1
        p2 = v2 + hh * a2
        c1_, c2_, _, _, _, _, _ = _accel(
            pt, pe, ext, q1 + hh * p1, q2 + hh * p2, v1 + hh * b1, v2 + hh * b2, nzh, noisy,
            dm, um1, um2, wm1, wm2, kp, kv, share, limited,
        )  # fmt: skip
        r1 = v1 + hh * b1
        r2 = v2 + hh * b2
        s1 = v1 + h * c1_
        s2 = v2 + h * c2_
        d1_, d2_, _, _, _, _, _ = _accel(
            pt, pe, ext, q1 + h * r1, q2 + h * r2, s1, s2, nze, noisy,
            de, ue1, ue2, we1, we2, kp, kv, share, limited,
        )  # fmt: skip
        q1 += h / 6.0 * (v1 + 2.0 * p1 + 2.0 * r1 + s1)
        q2 += h / 6.0 * (v2 + 2.0 * p2 + 2.0 * r2 + s2)
        v1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1_ + d1_)
        v2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2_ + d2_)
        dk = de
        uk1, uk2, wk1, wk2 = ue1, ue2, we1, we2
        nzk = nze
    stats[0] = e_max
    stats[1] = e1_max
    stats[2] = e2_max
    stats[3] = math.sqrt(sq_sum / n)
    stats[4] = u_peak
    stats[5] = n_torque
    stats[6] = n_joint
    return STATUS_OK


@njit(cache=True)
def _trial_nominal(
    pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
    q_out, u_next, w_next, stats,
):  # fmt: skip
    """:func:`trial` without noise, torque limits or joint limits (a load may be set)."""
    return _trial_body(
        pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
        q_out, u_next, w_next, stats, False, False,
    )  # fmt: skip


@njit(cache=True)
def _trial_general(
    pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
    q_out, u_next, w_next, stats,
):  # fmt: skip
    """:func:`trial` with every option read at run time."""
    return _trial_body(
        pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
        q_out, u_next, w_next, stats, noise.shape[0] != 0, True,
    )  # fmt: skip


def nominal(ext: np.ndarray, noise: np.ndarray) -> bool:
    """True if ``ext`` (8,) or (B, 8) sets no torque and no joint limit and ``noise`` is
    empty (its second-to-last axis has length 0): the nominal compilation then applies.

    The choice is made here, in Python, so that a user of the nominal setting (the
    paper's task, ``run_ilc``) compiles only the nominal kernel, and the reverse.
    """
    if noise.shape[-2] != 0:
        return False
    if ext.ndim == 1:  # one run (an env step): plain floats are the fastest test
        e = ext.tolist()
        inf = math.inf
        return (
            e[0] == inf
            and e[1] == inf
            and e[2] == -inf
            and e[3] == -inf
            and (e[4] == inf and e[5] == inf)
        )
    return bool(np.isposinf(ext[:, _UPPER]).all() and np.isneginf(ext[:, _LOWER]).all())


_UPPER = [0, 1, 4, 5]  # U^max (2), Q^max (2): +inf when off
_LOWER = [2, 3]  # Q^min (2): -inf when off


def trial(
    pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
    q_out, u_next, w_next, stats,
):  # fmt: skip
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
        ext: (8,) torque limits U^max (2) [N m] (inf: none), joint limits Q^min (2)
            and Q^max (2) [rad] (checked, not enforced) and a load torque (2) [N m]
            acting on the joints, see :data:`NOMINAL_EXT`.
        noise: (n, 4) measurement noise on (q, dq) at the grid points, interpolated
            linearly between them, or shape (0, 4) for none. It enters the feedback
            and the learning update; e_max is measured on the true state.
        q_out: (n, 4) output, the sampled (true) state (q, dq), or shape (0, 4) not
            to record it (the other outputs are the same bit for bit).
        u_next, w_next: (n, 2) outputs, the next trial's feedforward.
        stats: (7,) output: e_max, e_max joint 1, e_max joint 2, e_rms, the peak
            requested |u_i| [N m], the number of grid samples with a requested torque
            beyond U^max, and the number of grid samples outside the joint limits.

    Returns:
        0 if the trial completed, 1 if it diverged.

    Without noise and limits this runs a specialised compilation in which those
    options cost nothing; its results are bit for bit those of the general one.
    """
    fn = _trial_nominal if nominal(ext, noise) else _trial_general
    return fn(
        pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
        q_out, u_next, w_next, stats,
    )  # fmt: skip


def _make_run_single(nominal_path: bool):
    """:func:`run_single` compiled on one path: ``nominal_path`` is a compile-time
    constant, so the other trial compilation is never typed or compiled."""

    @njit(cache=True)
    def run_single_path(
        pt, pe, traj, h, x0, u0, schedule, current_operator, bound, ext, e_out, q_hist
    ):  # fmt: skip
        n = u0.shape[0]
        n_trials = schedule.shape[0]
        m = q_hist.shape[0]
        u = u0.copy()
        w = np.zeros((n, 2))
        u_nx = np.empty((n, 2))
        w_nx = np.empty((n, 2))
        no_noise = np.zeros((0, 4))
        for ell in range(n_trials):
            row = min(ell, m - 1)
            if nominal_path:
                status = _trial_nominal(
                    pt, pe, traj, h, x0, u, w, schedule[ell], current_operator, bound, ext,
                    no_noise, q_hist[row], u_nx, w_nx, e_out[ell],
                )  # fmt: skip
            else:
                status = _trial_general(
                    pt, pe, traj, h, x0, u, w, schedule[ell], current_operator, bound, ext,
                    no_noise, q_hist[row], u_nx, w_nx, e_out[ell],
                )  # fmt: skip
            if status != STATUS_OK:
                for j in range(ell, n_trials):
                    _diverged(e_out[j], bound)
                return ell
            u, u_nx = u_nx, u
            w, w_nx = w_nx, w
        return -1

    return run_single_path


_run_single_nominal = _make_run_single(True)
_run_single_general = _make_run_single(False)


def run_single(
    pt, pe, traj, h, x0, u0, schedule, current_operator, bound, ext, e_out, q_hist
):  # fmt: skip
    """A whole learning run: ``schedule.shape[0]`` trials from feedforward ``u0``.

    ``schedule`` (n_trials, 4) gives the gains of each trial; ``ext`` as in
    :func:`trial` (no measurement noise here). ``e_out`` (n_trials, N_STATS)
    receives each trial's stats; after a divergence the remaining
    rows are set to ``bound``. ``q_hist`` (m, n, 4) receives the sampled state of
    trial l in row ``min(l, m - 1)`` (so m = 1 keeps the last trial only).

    Returns the index of the diverged trial, or -1.
    """
    fn = _run_single_nominal if nominal(ext, _NO_NOISE) else _run_single_general
    return fn(pt, pe, traj, h, x0, u0, schedule, current_operator, bound, ext, e_out, q_hist)


_NO_NOISE = np.zeros((0, 4))


def _make_run_batch(nominal_path: bool):
    """The parallel body of :func:`run_batch` on one path (see :func:`_make_run_single`)."""

    @njit(cache=True, parallel=True)
    def run_batch_path(
        pt, pe, traj, h, x0, u0, schedules, current_operator, bound, ext, e_out,
        diverged_at, claimed,
    ):  # fmt: skip
        nb = schedules.shape[0]
        n = u0.shape[0]
        for _ in prange(nb):  # each thread's first iteration drains the queue (_fetch_add)
            b = _fetch_add(claimed)
            while b < nb:
                q_hist = np.empty((1, n, 4))
                if nominal_path:
                    diverged_at[b] = _run_single_nominal(
                        pt[b], pe[b], traj, h, x0, u0, schedules[b], current_operator,
                        bound, ext, e_out[b], q_hist,
                    )  # fmt: skip
                else:
                    diverged_at[b] = _run_single_general(
                        pt[b], pe[b], traj, h, x0, u0, schedules[b], current_operator,
                        bound, ext, e_out[b], q_hist,
                    )  # fmt: skip
                b = _fetch_add(claimed)

    return run_batch_path


_run_batch_nominal = _make_run_batch(True)
_run_batch_general = _make_run_batch(False)


def run_batch(
    pt, pe, traj, h, x0, u0, schedules, current_operator, bound, ext, e_out, diverged_at
):  # fmt: skip
    """``B`` independent learning runs in parallel (``schedules``: (B, n_trials, 4)).

    ``pt``/``pe`` are (B, 12) so that every run may have its own plant and model;
    ``e_out`` is (B, n_trials, N_STATS) and ``diverged_at`` (B,) int64. The runs are
    handed out one at a time to the worker threads (:func:`_fetch_add`).
    """
    fn = _run_batch_nominal if nominal(ext, _NO_NOISE) else _run_batch_general
    fn(
        pt, pe, traj, h, x0, u0, schedules, current_operator, bound, ext, e_out,
        diverged_at, np.zeros(1, np.int64),
    )  # fmt: skip


def _make_trial_batch(nominal_path: bool):
    """The parallel body of :func:`trial_batch` on one path (see :func:`_make_run_single`)."""

    @njit(cache=True, parallel=True)
    def trial_batch_path(
        pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
        q_out, u_next, w_next, stats, status, claimed,
    ):  # fmt: skip
        nb = gains.shape[0]
        for _ in prange(nb):  # each thread's first iteration drains the queue (_fetch_add)
            b = _fetch_add(claimed)
            while b < nb:
                if nominal_path:
                    status[b] = _trial_nominal(
                        pt[b], pe[b], traj, h, x0[b], u[b], w[b], gains[b], current_operator,
                        bound, ext[b], noise[b], q_out[b], u_next[b], w_next[b], stats[b],
                    )  # fmt: skip
                else:
                    status[b] = _trial_general(
                        pt[b], pe[b], traj, h, x0[b], u[b], w[b], gains[b], current_operator,
                        bound, ext[b], noise[b], q_out[b], u_next[b], w_next[b], stats[b],
                    )  # fmt: skip
                b = _fetch_add(claimed)

    return trial_batch_path


_trial_batch_nominal = _make_trial_batch(True)
_trial_batch_general = _make_trial_batch(False)


def trial_batch(
    pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
    q_out, u_next, w_next, stats, status,
):  # fmt: skip
    """One trial for each of ``B`` runs in parallel; every array gains a leading B axis.

    ``x0`` is (B, 4) and ``ext`` (B, 8) so that runs may start from different initial
    states and carry different loads; ``noise`` is (B, n, 4) or (B, 0, 4) for none.
    The runs are handed out one at a time to the worker threads (:func:`_fetch_add`);
    which thread runs which run changes no result. The batch runs the nominal
    compilation if no run has noise or limits, else the general one (the same bits).
    """
    fn = _trial_batch_nominal if nominal(ext, noise) else _trial_batch_general
    fn(
        pt, pe, traj, h, x0, u, w, gains, current_operator, bound, ext, noise,
        q_out, u_next, w_next, stats, status, np.zeros(1, np.int64),
    )  # fmt: skip
