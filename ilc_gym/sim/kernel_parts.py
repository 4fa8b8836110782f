"""Scalar building blocks shared by the two compiled trial kernels.

The plant and model terms of eqs. (6)-(8) in scalar form (:func:`_terms`), the Coulomb
law (:func:`_shape`), the unpacking of a parameter vector into scalars, the diverged
statistics and the batched kernels' work queue (:func:`_fetch_add`). They are plain
``@njit`` functions: LLVM inlines them into each kernel once linked, so the kernels
pay no call, and numba types each of them once instead of once per call site.
:mod:`ilc_gym.sim.kernel` (continuous) and :mod:`ilc_gym.sim.digital_kernel` (sampled-data)
both use them; neither kernel compiles the other's code.
"""

from __future__ import annotations

import math

from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

STATUS_OK = 0
STATUS_DIVERGED = 1


@njit(cache=True)
def _scalars(p):
    """A parameter vector (12,) as a tuple of floats.

    The trial loop works on scalars only: every array view created inside it (a row
    of ``traj``, of ``noise``, a vector passed to a helper) costs two atomic
    reference-count updates, about as much as the arithmetic of an RK4 stage.
    """
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])


@njit(cache=True)
def _shape(x: float, code: float, eps: float) -> float:
    """Coulomb shape: sign(x) with sign(0) = 0 (eq. 7), or its smoothing tanh(x / eps)."""
    if code == 0.0:
        if x > 0.0:
            return 1.0
        if x < 0.0:
            return -1.0
        return 0.0
    # Exact shortcut: tanh(r) rounds to +-1.0 for |r| >= 19.1 (1 - tanh(r) < 2^-54, half
    # an ulp below 1; glibc returns +-1 from |r| >= 22 without computing, below that it
    # takes expm1). |x| >= 20 eps implies |fl(x / eps)| >= 19.5 (>= 19.99 unless eps is
    # subnormal), so the division and the libm call are skipped with the same result
    # bit for bit (tests/test_digital_bits.py checks libm's tanh on [19.5, 22]).
    # ``0 < eps < inf`` keeps the shortcut off for widths where it would not hold.
    if 0.0 < eps < math.inf:
        thr = 20.0 * eps
        if x >= thr:
            return 1.0
        if x <= -thr:
            return -1.0
    return math.tanh(x / eps)


@njit(cache=True)
def _shapes(p, q1, q2, v1, v2):
    """Both joints' Coulomb shapes, of the velocity (eq. 7) or of the position (eq. 10)."""
    if p[11] == 0.0:
        return _shape(v1, p[9], p[10]), _shape(v2, p[9], p[10])
    return _shape(q1, p[9], p[10]), _shape(q2, p[9], p[10])  # f(q1, q2, fc1, fc2)


@njit(cache=True)
def _terms(p, q1, q2, v1, v2, c2, s2, sh1, sh2):
    """Eq. (8) inertia entries and the bias n = b + D dq + g + f of eq. (7).

    ``sh1``, ``sh2`` are the Coulomb shapes from :func:`_shapes` (f_ci = f_ci * shape).
    """
    beta = p[1]
    chi = p[2]
    a11 = p[0] + 2.0 * beta * c2
    a12 = chi + beta * c2
    n1 = -beta * s2 * (2.0 * v1 * v2 + v2 * v2) + p[3] * v1 + p[5] * sh1
    n2 = beta * v1 * v1 * s2 + p[4] * v2 + p[6] * sh2
    if p[7] != 0.0 or p[8] != 0.0:
        c12 = math.cos(q1 + q2)
        n1 += p[7] * math.cos(q1) + p[8] * c12
        n2 += p[8] * c12
    return a11, a12, chi, n1, n2


@njit(cache=True)
def _diverged(stats, bound):
    for i in range(4):
        stats[i] = bound
    for i in range(4, stats.shape[0]):
        stats[i] = 0.0


@intrinsic
def _fetch_add(typingctx, counter):
    """Atomically ``old = counter[0]; counter[0] += 1``; returns ``old`` (int64).

    The work queue of the batched kernels. numba splits a ``prange`` into one block of
    iterations per thread in advance, so with B equal runs the batch takes as long as
    the slower thread's half; on a shared VM one vCPU often runs 20-50 % slower than
    the other for seconds at a time. Instead, each iteration claims runs from the
    queue until it is empty: a thread's first iteration drains it, side by side with
    the other threads, and its remaining iterations find it empty at once. A slower
    thread then takes fewer runs instead of holding up the batch.
    ``monotonic`` ordering suffices: the counter only hands out indices, and the
    results are published by the parallel region's closing barrier.

    numba does not know that this call writes ``counter``, so it may move a plain read
    of the counter across the ``prange`` loop. The counter is therefore allocated by
    a (serial) caller and passed in, and nothing in the parallel function reads it
    other than through this call.
    """
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        zero = context.get_constant(types.intp, 0)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [zero])
        one = context.get_constant(types.int64, 1)
        return builder.atomic_rmw("add", ptr, one, "monotonic")

    return types.int64(counter), codegen


#: :func:`_shapes` and :func:`_terms` inlined by numba into the caller. The digital
#: kernel inlines both: left to LLVM, its sample loop ran 8 % slower
#: (experiments/bench_kernel_vs_rev.py). The continuous kernel inlines the shapes only:
#: with both left to LLVM it ran 20 % slower against the probe (ilc-gym bench), with
#: both inlined its nominal path took half again as long to compile for 5 % more
#: speed. :func:`_shape` (the Coulomb law with its tanh shortcut) is left to LLVM:
#: inlined by numba into every stage of every specialisation, its dozens of copies
#: were most of a cold compile that took minutes. Same functions, same bits.
_shapes_inline = njit(cache=True, inline="always")(_shapes.py_func)
_terms_inline = njit(cache=True, inline="always")(_terms.py_func)
