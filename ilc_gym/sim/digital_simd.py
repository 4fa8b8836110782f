"""Batch-inner (SIMD) trial kernel of the sampled-data PD-P NILC (``kernel="simd"``).

The same trial as :mod:`ilc_gym.sim.digital_kernel` (eq. (3) feedback at the samples,
zero-order hold, delay, encoder, velocity filter, eq. (1) saturation, eq. (6) by RK4
between samples, eq. (2) update through the zero-phase Q-filter; the module docstring
there gives the equations), with the loops turned inside out: the sample loop is the
outer loop and each step runs across a block of up to :data:`LANES` runs, one run per
SIMD lane; the blocks of a batch are spread over the threads (:func:`trial_batch`).
The per-run state, parameters, filters and statistics of a block live in one flat
array ``S`` (slot ``j`` of lane ``i`` at ``S[j * LANES + i]``), so that the lane loops
touch a single array at constant offsets: LLVM proves them free of aliasing and
vectorizes them (4 doubles per AVX2 register; check with ``inspect_asm``, packed
``vmulpd``/``vdivpd`` on ``ymm``). The sines, cosines and tanh are the branch-free
approximations of :mod:`ilc_gym.sim.vecmath` (libm calls would keep the loops scalar),
within a few ulp of libm; everything else is the default kernel's arithmetic,
operation for operation.

No branch depends on a lane: the friction law (sign or tanh, entry 9 of the parameter
vectors), the Coulomb argument (velocity or position, entry 11) and gravity
(entries 7, 8) are selected per lane, so they may differ across the batch. Gravity is
computed only in the kernel variant that needs it (a batch where some run has gravity);
a lane without gravity selects the sum without it, the same bits as in the other
variant. A lane that diverges (||e(t_k)|| beyond the bound, or a non-finite velocity)
is masked: its state is frozen at the desired trajectory (finite numbers, so the other
lanes' registers never hold NaN) and its stats become those of ``_diverged`` after the
trial; a block whose runs have all diverged stops.

Determinism. Every lane runs the same sequence of correctly rounded IEEE operations
whatever its position, its neighbours or the block width (no fast-math: no FMA
contraction, no reassociation), so a run gives the same bits at any batch size and
any split of the batch (a partial block is padded with copies of its first run, whose
results are dropped). The results differ from the default kernel's by the
approximations' last bits, which the closed loop and the encoder's rounding amplify:
the agreement is measured in tests/test_digital_simd.py and on the performance page.

Most of the time the Coulomb shapes are exactly +-1 (the default kernel's shortcut,
|dq| >= 20 eps, skips the tanh of about 70 % of the samples). A lane loop cannot skip
per lane, so each RK4 step is first taken with the signs if the block's previous step
needed no tanh, and taken again with the tanh if one of its live lanes does now (a few
times per trial, where a joint starts or stops): the same bits either way.

The learning update's backward pass (a short linear recursion per run) is the default
kernel's ``_backward``, operation for operation, with the block's runs side by side.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from numba import njit

from ilc_gym.sim import vecmath as vm
from ilc_gym.sim.digital_kernel import _learn, _q_coefficients, _q_start, _q_step
from ilc_gym.sim.kernel_parts import STATUS_DIVERGED, STATUS_OK, _diverged

__all__ = ["LANES", "block_size", "has_gravity", "trial_batch"]

#: runs per block: the slot stride of ``S``, two AVX2 registers of doubles
LANES = 8
W = LANES
#: doubles per AVX2 register: a partial block computes its runs rounded up to this
_VF = 4
# slots of S: per-lane parameters (constant over a trial) ...
(
    _ALPHA, _BETA, _CHI, _D1, _D2, _FC1, _FC2, _G1, _G2, _CODE, _IEPS, _POS,  # plant
    _MALPHA, _MBETA, _MCHI, _MD1, _MD2, _MFC1, _MFC2, _MG1, _MG2, _MCODE, _MIEPS, _MPOS,
    _KP, _KV, _LP, _LV,
    _UMAX1, _UMAX2, _QMIN1, _QMIN2, _QMAX1, _QMAX2, _LOAD1, _LOAD2, _OFF1, _OFF2,
    # ... the state of the loop ...
    _Q1, _Q2, _V1, _V2, _Z1, _Z2, _YP1, _YP2, _S1, _S2, _W1, _W2,
    _EM1, _EM2, _EZ1, _EZ2, _CZ,
    _EMAX, _E1MAX, _E2MAX, _SQ, _UPEAK, _NTORQ, _NJOINT, _DEAD,
    # ... and the per-sample inputs and outputs
    _U1, _U2, _UJ1, _UJ2, _NZ1, _NZ2, _AP1, _AP2, _UC1, _UC2, _T1, _T2, _Y1, _Y2, _F1, _F2,
    _NQ1, _NQ2, _NV1, _NV2, _EXACT,
    _N_SLOTS,
) = range(85)  # fmt: skip


def _lanes(nl):
    """Lanes computed for a block of ``nl`` runs: rounded up to whole registers."""
    return min(W, -(-nl // _VF) * _VF)


def block_size(nb: int, threads: int) -> int:
    """Runs per block for a batch of ``nb`` on ``threads`` threads: up to :data:`LANES`,
    whole registers, and at least one block per thread where the batch allows (8 runs
    on 2 threads: two blocks of 4)."""
    per_thread = -(-nb // max(threads, 1))
    return min(W, max(_VF, -(-per_thread // _VF) * _VF))


def has_gravity(pt: np.ndarray, pe: np.ndarray) -> bool:
    """Whether any run's plant or model has gravity (entries 7, 8): the kernel variant."""
    return bool(np.any(pt[:, 7:9] != 0.0) or np.any(pe[:, 7:9] != 0.0))


@njit(cache=True, forceinline=True, error_model="numpy")
def _shape(x, code, inv_eps, sat):
    """Coulomb shape per lane: sign(x) (sign(0) = 0) for code 0, else tanh(x / eps);
    and whether it is +-1 exactly, the sign (the tanh saturates: |x / eps| >= 19.1).

    ``sat`` (a constant of the caller): return the sign without computing the tanh; the
    flag says whether that was right.
    """
    r = x * inv_eps
    sgn = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
    exact = code == 0.0 or abs(r) >= vm.TANH_SATURATION
    if sat:
        return sgn, exact
    th = vm.tanh(r)
    return (sgn if code == 0.0 else th), exact


@njit(cache=True, forceinline=True, error_model="numpy")
def _terms(p, q1, q2, v1, v2, gravity, sat):
    """Eq. (8) inertia entries and the bias n = b + D dq + g + f of eq. (7), per lane;
    the Coulomb shapes' flag of :func:`_shape` last.

    ``p`` = (alpha, beta, chi, d1, d2, fc1, fc2, g1, g2, code, 1/eps, position flag).
    """
    s2, c2 = vm.sincos(q2)
    pos = p[11] != 0.0
    sh1, x1 = _shape(q1 if pos else v1, p[9], p[10], sat)  # f(q, fc) or of dq (eq. 7)
    sh2, x2 = _shape(q2 if pos else v2, p[9], p[10], sat)
    beta = p[1]
    chi = p[2]
    a11 = p[0] + 2.0 * beta * c2
    a12 = chi + beta * c2
    n1 = -beta * s2 * (2.0 * v1 * v2 + v2 * v2) + p[3] * v1 + p[5] * sh1
    n2 = beta * v1 * v1 * s2 + p[4] * v2 + p[6] * sh2
    if gravity:  # a constant of the kernel variant, not of the lane
        c12 = vm.cos(q1 + q2)
        on = p[7] != 0.0 or p[8] != 0.0
        n1 = n1 + (p[7] * vm.cos(q1) + p[8] * c12) if on else n1
        n2 = n2 + p[8] * c12 if on else n2
    return a11, a12, chi, n1, n2, c2, x1 and x2


@njit(cache=True, forceinline=True, error_model="numpy")
def _plant(p, q1, q2, v1, v2, t1, t2, gravity, sat):
    """Eq. (6) solved for ddq under the applied torque (t1, t2) (load included), and
    the shapes' flag of :func:`_shape`."""
    a11, a12, a22, n1, n2, _, exact = _terms(p, q1, q2, v1, v2, gravity, sat)
    f1 = t1 - n1
    f2 = t2 - n2
    inv = 1.0 / (a11 * a22 - a12 * a12)
    return (a22 * f1 - a12 * f2) * inv, (a11 * f2 - a12 * f1) * inv, exact


@njit(cache=True, inline="always", error_model="numpy")
def _params(S, base, i):
    """The 12 parameter slots from ``base`` of lane i as a tuple (inlined by numba: a
    call with the array would cost reference counting inside the lane loop, and a
    call there keeps LLVM from vectorizing it)."""
    return (
        S[(base + 0) * W + i], S[(base + 1) * W + i], S[(base + 2) * W + i],
        S[(base + 3) * W + i], S[(base + 4) * W + i], S[(base + 5) * W + i],
        S[(base + 6) * W + i], S[(base + 7) * W + i], S[(base + 8) * W + i],
        S[(base + 9) * W + i], S[(base + 10) * W + i], S[(base + 11) * W + i],
    )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _hold_lanes(S, nw, hs, gravity, sat):
    """One classical RK4 step of eq. (6) over ``hs`` in every lane, torque held; the
    next state goes to the ``_N*`` slots, and to ``_EXACT`` whether all eight Coulomb
    shapes were exactly +-1. ``sat``: take them so without computing the tanh (the
    same bits where the flag holds)."""
    hh = 0.5 * hs
    for i in range(nw):
        p = _params(S, _ALPHA, i)
        q1, q2, v1, v2 = S[_Q1 * W + i], S[_Q2 * W + i], S[_V1 * W + i], S[_V2 * W + i]
        t1, t2 = S[_T1 * W + i], S[_T2 * W + i]
        a1, a2, xa = _plant(p, q1, q2, v1, v2, t1, t2, gravity, sat)
        p1 = v1 + hh * a1
        p2 = v2 + hh * a2
        b1, b2, xb = _plant(p, q1 + hh * v1, q2 + hh * v2, p1, p2, t1, t2, gravity, sat)
        r1 = v1 + hh * b1
        r2 = v2 + hh * b2
        c1_, c2_, xc = _plant(p, q1 + hh * p1, q2 + hh * p2, r1, r2, t1, t2, gravity, sat)
        s1 = v1 + hs * c1_
        s2 = v2 + hs * c2_
        d1_, d2_, xd = _plant(p, q1 + hs * r1, q2 + hs * r2, s1, s2, t1, t2, gravity, sat)
        S[_NQ1 * W + i] = q1 + hs / 6.0 * (v1 + 2.0 * p1 + 2.0 * r1 + s1)
        S[_NQ2 * W + i] = q2 + hs / 6.0 * (v2 + 2.0 * p2 + 2.0 * r2 + s2)
        S[_NV1 * W + i] = v1 + hs / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1_ + d1_)
        S[_NV2 * W + i] = v2 + hs / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2_ + d2_)
        S[_EXACT * W + i] = 1.0 if (xa and xb and xc and xd) else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _hold(S, nw, hs, gravity, guess):
    """The RK4 step of every lane (:func:`_hold_lanes`), state updated in place.

    Near rest the Coulomb shapes need the tanh; in motion (|dq| >= 19.1 eps, most
    samples) they are the sign. With ``guess`` the step is first taken with the signs;
    if a shape of a live lane was not exact, it is taken again with the tanh. Either way
    every lane gets the bits of the step with the tanh: which path a block takes
    changes no result. Returns whether every live lane's shapes were exact (the guess
    for the next step).
    """
    exact = False
    if guess:
        _hold_lanes(S, nw, hs, gravity, True)
        exact = _all_exact(S, nw)
    if not exact:
        _hold_lanes(S, nw, hs, gravity, False)
        exact = _all_exact(S, nw)
    for i in range(nw):
        S[_Q1 * W + i], S[_Q2 * W + i] = S[_NQ1 * W + i], S[_NQ2 * W + i]
        S[_V1 * W + i], S[_V2 * W + i] = S[_NV1 * W + i], S[_NV2 * W + i]
    return exact


@njit(cache=True, inline="always", error_model="numpy")
def _all_exact(S, nw):
    """Whether every live lane's shapes were exact (a diverged lane's never matter)."""
    exact = True
    for i in range(nw):
        exact = exact and (S[_EXACT * W + i] != 0.0 or S[_DEAD * W + i] != 0.0)
    return exact


@njit(cache=True, forceinline=True, error_model="numpy")
def _quantize(x, delta, offset):
    """Encoder reading of angle x: the nearest count of the grid offset + k delta."""
    qx = offset + delta * np.floor((x - offset) / delta + 0.5)
    return x if delta == 0.0 else qx


@njit(cache=True, inline="always", error_model="numpy")
def _sample_lanes(S, nw, tr, ctl, k, noisy, bound, gravity):
    """Sample k in every lane: divergence check and stats, encoder, velocity estimate,
    eq. (3) feedback, eq. (2) update at k - 1 with Q's forward step, the delayed and
    saturated torque. ``tr`` = (q_d, dq_d, ddq_d) at t_k for both joints."""
    qd1, qd2, dqd1, dqd2, ddqd1, ddqd2 = tr
    ts, delta, ideal_velocity, alpha_v, kq, delay0 = ctl
    inv_ts = 1.0 / ts
    av = alpha_v if k > 0 else 0.0  # no difference at k = 0 (z stays 0)
    learn = k > 0
    first = k == 1
    filtered = kq > 0.0
    b0, b1, a1, a2 = _q_coefficients(kq)
    for i in range(nw):
        q1, q2, v1, v2 = S[_Q1 * W + i], S[_Q2 * W + i], S[_V1 * W + i], S[_V2 * W + i]
        e1 = qd1 - q1
        e2 = qd2 - q2
        en = math.sqrt(e1 * e1 + e2 * e2)
        bad = not (en <= bound) or not (abs(v1) < math.inf and abs(v2) < math.inf)
        dead = bad or S[_DEAD * W + i] != 0.0
        S[_DEAD * W + i] = 1.0 if dead else 0.0
        S[_EMAX * W + i] = max(S[_EMAX * W + i], en)
        S[_E1MAX * W + i] = max(S[_E1MAX * W + i], abs(e1))
        S[_E2MAX * W + i] = max(S[_E2MAX * W + i], abs(e2))
        S[_SQ * W + i] += en * en
        out = (
            q1 < S[_QMIN1 * W + i] or q2 < S[_QMIN2 * W + i]
            or q1 > S[_QMAX1 * W + i] or q2 > S[_QMAX2 * W + i]
        )  # fmt: skip
        S[_NJOINT * W + i] += 1.0 if out else 0.0
        # a diverged lane is frozen at the desired motion (finite, never read back)
        q1 = qd1 if dead else q1
        q2 = qd2 if dead else q2
        v1 = 0.0 if dead else v1
        v2 = 0.0 if dead else v2
        S[_Q1 * W + i], S[_Q2 * W + i], S[_V1 * W + i], S[_V2 * W + i] = q1, q2, v1, v2
        # the encoder reading (and its noise) is all the controller knows of q
        r1 = q1 + S[_NZ1 * W + i] if noisy else q1
        r2 = q2 + S[_NZ2 * W + i] if noisy else q2
        y1 = _quantize(r1, delta, S[_OFF1 * W + i])
        y2 = _quantize(r2, delta, S[_OFF2 * W + i])
        z1 = 0.0 if dead else S[_Z1 * W + i]
        z2 = 0.0 if dead else S[_Z2 * W + i]
        # backward difference through the first-order low-pass, or the true velocity
        z1 = v1 if ideal_velocity else z1 + av * ((y1 - S[_YP1 * W + i]) * inv_ts - z1)
        z2 = v2 if ideal_velocity else z2 + av * ((y2 - S[_YP2 * W + i]) * inv_ts - z2)
        S[_Z1 * W + i], S[_Z2 * W + i] = z1, z2
        S[_YP1 * W + i], S[_YP2 * W + i] = y1, y2
        S[_Y1 * W + i], S[_Y2 * W + i] = y1, y2
        # eq. (3): u_c = A_hat(y) [ddq_d + Kv (dq_d - z) + Kp (q_d - y)] + n_hat(y, z)
        pe = _params(S, _MALPHA, i)
        kp, kv = S[_KP * W + i], S[_KV * W + i]
        h11, h12, h22, m1, m2, c2, _ = _terms(pe, y1, y2, z1, z2, gravity, False)
        w1 = ddqd1 + kv * (dqd1 - z1) + kp * (qd1 - y1)
        w2 = ddqd2 + kv * (dqd2 - z2) + kp * (qd2 - y2)
        uc1 = h11 * w1 + h12 * w2 + m1
        uc2 = h12 * w1 + h22 * w2 + m2
        # eq. (2) at j = k - 1 from the measured errors at k - 2, k - 1, k
        ep1 = qd1 - y1
        ep2 = qd2 - y2
        em1 = ep1 if first else S[_EM1 * W + i]  # the even extension: e_{-1} = e_1
        em2 = ep2 if first else S[_EM2 * W + i]
        ez1, ez2 = S[_EZ1 * W + i], S[_EZ2 * W + i]
        f1, f2 = _learn(
            pe, ts, S[_LP * W + i], S[_LV * W + i], S[_CZ * W + i], S[_UJ1 * W + i],
            S[_UJ2 * W + i], em1, em2, ez1, ez2, ep1, ep2,
        )  # fmt: skip
        g1, s1, s2 = _q_step(b0, b1, a1, a2, f1, S[_S1 * W + i], S[_S2 * W + i])
        g2, w1_, w2_ = _q_step(b0, b1, a1, a2, f2, S[_W1 * W + i], S[_W2 * W + i])
        step = learn and filtered  # Q's forward pass, one sample at a time
        S[_F1 * W + i] = g1 if filtered else f1
        S[_F2 * W + i] = g2 if filtered else f2
        S[_S1 * W + i] = s1 if step else S[_S1 * W + i]
        S[_S2 * W + i] = s2 if step else S[_S2 * W + i]
        S[_W1 * W + i] = w1_ if step else S[_W1 * W + i]
        S[_W2 * W + i] = w2_ if step else S[_W2 * W + i]
        S[_EM1 * W + i], S[_EM2 * W + i] = ez1, ez2
        S[_EZ1 * W + i], S[_EZ2 * W + i], S[_CZ * W + i] = ep1, ep2, c2
        # the torque of sample k - delay goes out now
        S[_UC1 * W + i], S[_UC2 * W + i] = uc1, uc2
        ap1 = uc1 if delay0 else S[_AP1 * W + i]
        ap2 = uc2 if delay0 else S[_AP2 * W + i]
        ur1 = S[_U1 * W + i] + ap1  # requested torque u = u_l + u_c
        ur2 = S[_U2 * W + i] + ap2
        umax1, umax2 = S[_UMAX1 * W + i], S[_UMAX2 * W + i]
        S[_UPEAK * W + i] = max(S[_UPEAK * W + i], abs(ur1), abs(ur2))
        S[_NTORQ * W + i] += 1.0 if (abs(ur1) > umax1 or abs(ur2) > umax2) else 0.0
        # eq. (1) saturation, then the zero-order hold over [t_k, t_{k+1}), load added
        S[_T1 * W + i] = min(max(ur1, -umax1), umax1) + S[_LOAD1 * W + i]
        S[_T2 * W + i] = min(max(ur2, -umax2), umax2) + S[_LOAD2 * W + i]


@njit(cache=True, inline="always", error_model="numpy")
def _last_lanes(S, nw, ts, kq):
    """Eq. (2) at the last sample (e_N = e_{N-2}) and Q's forward step, every lane."""
    b0, b1, a1, a2 = _q_coefficients(kq)
    for i in range(nw):
        pe = _params(S, _MALPHA, i)
        em1, em2 = S[_EM1 * W + i], S[_EM2 * W + i]
        f1, f2 = _learn(
            pe, ts, S[_LP * W + i], S[_LV * W + i], S[_CZ * W + i], S[_U1 * W + i],
            S[_U2 * W + i], em1, em2, S[_EZ1 * W + i], S[_EZ2 * W + i], em1, em2,
        )  # fmt: skip
        if kq > 0.0:
            f1, _, _ = _q_step(b0, b1, a1, a2, f1, S[_S1 * W + i], S[_S2 * W + i])
            f2, _, _ = _q_step(b0, b1, a1, a2, f2, S[_W1 * W + i], S[_W2 * W + i])
        S[_F1 * W + i], S[_F2 * W + i] = f1, f2


@njit(cache=True, error_model="numpy")
def _backward_lanes(u_next, b0, nl, kq, S):
    """The Q-filter's backward pass and the clip to U^max of the block's live runs, in
    place: the arithmetic of the default kernel's ``_backward``, run by run, with the
    runs side by side in the sample loop (each pass is a chain of dependent multiply-
    adds; the runs' chains overlap). A run whose u_{l+1} is not finite is marked dead.
    """
    n = u_next.shape[1]
    filtered = kq > 0.0
    bq0, bq1, a1, a2 = _q_coefficients(kq)
    for i in range(nl):  # each pass starts in the steady state of its last input
        S[_S1 * W + i], S[_S2 * W + i] = _q_start(bq0, a2, u_next[b0 + i, n - 1, 0])
        S[_W1 * W + i], S[_W2 * W + i] = _q_start(bq0, a2, u_next[b0 + i, n - 1, 1])
    for k in range(n - 1, -1, -1):
        for i in range(nl):
            if S[_DEAD * W + i] != 0.0:
                continue
            b = b0 + i
            yi = u_next[b, k, 0]
            zi = u_next[b, k, 1]
            if filtered:
                yi, S[_S1 * W + i], S[_S2 * W + i] = _q_step(
                    bq0, bq1, a1, a2, yi, S[_S1 * W + i], S[_S2 * W + i]
                )
                zi, S[_W1 * W + i], S[_W2 * W + i] = _q_step(
                    bq0, bq1, a1, a2, zi, S[_W1 * W + i], S[_W2 * W + i]
                )
            if not (abs(yi) < math.inf and abs(zi) < math.inf):
                S[_DEAD * W + i] = 1.0
                continue
            # anti-windup: a feedforward beyond U^max cannot be applied, so it is not stored
            umax1, umax2 = S[_UMAX1 * W + i], S[_UMAX2 * W + i]
            u_next[b, k, 0] = min(max(yi, -umax1), umax1)
            u_next[b, k, 1] = min(max(zi, -umax2), umax2)


@njit(cache=True, forceinline=True, error_model="numpy")
def _block(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status, b0, nl, nw, gravity,
):  # fmt: skip
    """One trial of runs b0 .. b0 + nl - 1 (nl <= LANES) side by side in the lanes."""
    n = u.shape[1]
    ts = ctl[0]
    m = int(ctl[1])
    delay = int(ctl[2])
    kq = ctl[6]
    lane_ctl = (ts, ctl[3], ctl[4] == 1.0, ctl[5], kq, delay == 0)
    noisy = noise.shape[1] != 0
    record = q_out.shape[1] != 0
    hs = ts / m
    S = np.zeros(_N_SLOTS * W)
    ring = np.zeros((max(delay, 1), 2, W))  # feedback torques waiting to be applied
    slot = 0
    guess = False  # take the next RK4 step with the Coulomb shapes' signs (see _hold)
    bq0, _, _, bq2 = _q_coefficients(kq)
    for i in range(nw):
        b = b0 + min(i, nl - 1)  # padding lanes copy the block's first run (dropped)
        for j in range(12):
            S[(_ALPHA + j) * W + i] = pt[b, j]
            S[(_MALPHA + j) * W + i] = pe[b, j]
        S[_IEPS * W + i] = 1.0 / pt[b, 10]
        S[_MIEPS * W + i] = 1.0 / pe[b, 10]
        for j in range(4):
            S[(_KP + j) * W + i] = gains[b, j]
        for j in range(8):
            S[(_UMAX1 + j) * W + i] = ext[b, j]
        S[_OFF1 * W + i], S[_OFF2 * W + i] = offset[b, 0], offset[b, 1]
        S[_Q1 * W + i], S[_Q2 * W + i] = x0[b, 0], x0[b, 1]
        S[_V1 * W + i], S[_V2 * W + i] = x0[b, 2], x0[b, 3]
        # Q's forward pass starts in u_l(t_0)'s steady state
        S[_S1 * W + i], S[_S2 * W + i] = _q_start(bq0, bq2, u[b, 0, 0])
        S[_W1 * W + i], S[_W2 * W + i] = _q_start(bq0, bq2, u[b, 0, 1])
    for k in range(n):
        for i in range(nw):  # the lane loops' inputs of sample k
            b = b0 + min(i, nl - 1)
            S[_UJ1 * W + i], S[_UJ2 * W + i] = S[_U1 * W + i], S[_U2 * W + i]
            S[_U1 * W + i], S[_U2 * W + i] = u[b, k, 0], u[b, k, 1]
            if noisy:
                S[_NZ1 * W + i], S[_NZ2 * W + i] = noise[b, k, 0], noise[b, k, 1]
            S[_AP1 * W + i], S[_AP2 * W + i] = ring[slot, 0, i], ring[slot, 1, i]
        tr = (traj[k, 0, 0], traj[k, 0, 1], traj[k, 1, 0], traj[k, 1, 1], traj[k, 2, 0],
              traj[k, 2, 1])  # fmt: skip
        _sample_lanes(S, nw, tr, lane_ctl, k, noisy, bound, gravity)
        live = False
        for i in range(nl):  # outputs of sample k (none once a run has diverged, as in
            b = b0 + i  # the default kernel: what a run writes is its own, not its block's)
            if S[_DEAD * W + i] != 0.0:
                continue
            live = True
            if k > 0:
                u_next[b, k - 1, 0], u_next[b, k - 1, 1] = S[_F1 * W + i], S[_F2 * W + i]
            if record:
                q_out[b, k, 0], q_out[b, k, 1] = S[_Q1 * W + i], S[_Q2 * W + i]
                q_out[b, k, 2], q_out[b, k, 3] = S[_V1 * W + i], S[_V2 * W + i]
                y[b, k, 0], y[b, k, 1] = S[_Y1 * W + i], S[_Y2 * W + i]
                tau[b, k, 0], tau[b, k, 1] = S[_T1 * W + i], S[_T2 * W + i]
        if delay > 0:
            for i in range(nw):
                ring[slot, 0, i], ring[slot, 1, i] = S[_UC1 * W + i], S[_UC2 * W + i]
            slot = slot + 1 if slot + 1 < delay else 0
        if not live:  # every run of the block has diverged
            break
        if k == n - 1:
            break
        for _ in range(m):
            guess = _hold(S, nw, hs, gravity, guess)
    _last_lanes(S, nw, ts, kq)
    for i in range(nl):
        if S[_DEAD * W + i] == 0.0:
            u_next[b0 + i, n - 1, 0], u_next[b0 + i, n - 1, 1] = S[_F1 * W + i], S[_F2 * W + i]
    _backward_lanes(u_next, b0, nl, kq, S)
    for i in range(nl):
        b = b0 + i
        if S[_DEAD * W + i] != 0.0:  # diverged in the trial or in the update
            _diverged(stats[b], bound)
            status[b] = STATUS_DIVERGED
            continue
        stats[b, 0] = S[_EMAX * W + i]
        stats[b, 1] = S[_E1MAX * W + i]
        stats[b, 2] = S[_E2MAX * W + i]
        stats[b, 3] = math.sqrt(S[_SQ * W + i] / n)
        stats[b, 4] = S[_UPEAK * W + i]
        stats[b, 5] = S[_NTORQ * W + i]
        stats[b, 6] = S[_NJOINT * W + i]
        status[b] = STATUS_OK


@njit(cache=True, nogil=True, error_model="numpy")
def _block_flat(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status, b0, nl, nw,
):  # fmt: skip
    """:func:`_block` without gravity terms (the TT3000 SCARA: a horizontal arm)."""
    _block(
        pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next,
        stats, status, b0, nl, nw, False,
    )  # fmt: skip


@njit(cache=True, nogil=True, error_model="numpy")
def _block_gravity(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status, b0, nl, nw,
):  # fmt: skip
    """:func:`_block` with gravity terms, selected per lane."""
    _block(
        pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next,
        stats, status, b0, nl, nw, True,
    )  # fmt: skip


def trial_batch(
    pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next, stats,
    status,
):  # fmt: skip
    """One trial of each of B runs, the arguments and outputs of
    :func:`ilc_gym.sim.digital_kernel.trial_batch` (B >= 1; every per-run array has
    the leading B axis, ``y``, ``q_out``, ``tau`` of length 0 on axis 1: not recorded).

    The runs are cut into blocks of :func:`block_size` runs, which the calling thread
    and ``numba.get_num_threads() - 1`` helper threads claim one at a time from a
    shared counter (a slower vCPU takes fewer; which thread runs which block changes no
    bit). The blocks are plain compiled functions that release the GIL, not a numba
    parallel loop, so the first use compiles one function and no parallel region.
    Compiled on first use, for gravity only if a run has it.
    """
    args = (
        pt, pe, traj, ctl, x0, offset, u, gains, bound, ext, noise, y, q_out, tau, u_next,
        stats, status,
    )  # fmt: skip
    gravity = has_gravity(pt, pe)
    block = _block_gravity if gravity else _block_flat
    nb = gains.shape[0]
    threads = numba.get_num_threads()
    bs = block_size(nb, threads)
    nblk = -(-nb // bs)
    claimed = itertools.count()  # the work queue: each thread claims the next block

    def work() -> None:
        while (blk := next(claimed)) < nblk:
            b0 = blk * bs
            nl = min(bs, nb - b0)
            block(*args, b0, nl, _lanes(nl))

    helpers = [_pool(threads - 1).submit(work) for _ in range(min(threads, nblk) - 1)]
    work()  # the calling thread takes blocks too
    for h in helpers:
        h.result()


_POOL: ThreadPoolExecutor | None = None
_POOL_KEY: tuple[int, int] = (0, 0)


def _pool(n: int) -> ThreadPoolExecutor:
    """The helper threads of :func:`trial_batch` (the blocks release the GIL): ``n`` of
    them, made again after a fork (a child has none of its parent's threads)."""
    global _POOL, _POOL_KEY
    key = (os.getpid(), n)
    if _POOL is None or _POOL_KEY != key:
        _POOL = ThreadPoolExecutor(max_workers=max(n, 1), thread_name_prefix="ilc-gym-simd")
        _POOL_KEY = key
    return _POOL
