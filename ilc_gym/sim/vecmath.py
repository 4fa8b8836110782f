"""Branch-free sin, cos and tanh in plain arithmetic, so that LLVM can vectorize them.

numba sends ``math.sin``, ``math.cos`` and ``math.tanh`` to libm, one scalar call per
value; without Intel's SVML (llvmlite is not built with it) LLVM cannot put them in
SIMD lanes, and a loop that calls them stays scalar. The functions here are straight
lines of +, -, *, /, floor and selects (no loops, no lane-dependent branches), each
operation correctly rounded by IEEE 754, so they vectorize and give the same bits in
a SIMD lane as in a scalar register (numba's default, no fast-math: no contraction
into FMA, no reassociation). The batch-inner digital kernel
(:mod:`ilc_gym.sim.digital_simd`) inlines them.

Accuracy, against glibc's ``math.*`` (tests/test_digital_simd.py measures it):

- :func:`sincos`: Cody-Waite reduction by pi/2 in three parts (fdlibm's 33-bit split:
  ``n (pi/2)_1`` and ``n (pi/2)_2`` are exact for ``|n| < 2**20``), then fdlibm's
  minimax kernels of degree 13 (sin) and 14 (cos) on [-pi/4, pi/4] and the quadrant
  by selects. Within 2 ulp of libm for ``|x| <= 1e5`` (:data:`SINCOS_RANGE`; beyond it
  the reduction loses bits; the kernel's arguments are joint angles, bounded by the
  divergence bound of 1e3 rad while a run lives).
- :func:`tanh`: ``expm1(2|x|)`` by reduction ``a = k ln 2 + r`` (fdlibm's split of
  ln 2), a degree-13 Taylor polynomial for expm1(r) on |r| <= ln 2 / 2 and
  ``2**k`` built in the exponent bits; then ``1 - 2 / (t + 2)`` for |x| >= 1 and
  ``-t / (t + 2)`` of ``t = expm1(-2|x|)`` below (no cancellation); exactly +-1 for
  |x| >= 19.1, where tanh rounds to +-1 (1 - tanh(19.1) < 2**-54). Within 3 ulp of
  libm over the reals.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["SINCOS_RANGE", "SINCOS_ULP", "TANH_ULP", "cos", "sincos", "tanh"]

#: |x| up to which :func:`sincos` keeps its stated accuracy
SINCOS_RANGE = 1.0e5
#: stated bounds in ulp of the result against libm (tests/test_digital_simd.py)
SINCOS_ULP = 2
TANH_ULP = 3

_TWO_OVER_PI = 6.36619772367581382433e-01
# pi/2 = _PIO2_1 + _PIO2_2 + _PIO2_2T (fdlibm e_rem_pio2.c): the first two have 33
# significant bits, so n * _PIO2_1 and n * _PIO2_2 are exact for |n| < 2**20
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
# fdlibm k_sin.c / k_cos.c minimax coefficients on [-pi/4, pi/4]
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
# ln 2 = _LN2_HI + _LN2_LO (fdlibm s_expm1.c): k * _LN2_HI is exact for |k| < 2**20
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
#: |x| from which tanh(x) rounds to +-1 in double precision
TANH_SATURATION = 19.1
# 1.5 * 2**52: k + _ROUND_MAGIC holds the integer k in its low mantissa bits
_ROUND_MAGIC = 6755399441055744.0
_MAGIC_BITS = 0x4338000000000000


@intrinsic
def _pow2(typingctx, k):
    """2.0**k for an integer-valued float64 k in [-1022, 1023], built in the exponent
    bits (integer add and shift: vectorizable, unlike ``math.ldexp``)."""
    if k != types.float64:
        return None

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        y = builder.fadd(args[0], ir.Constant(ir.DoubleType(), _ROUND_MAGIC))
        bits = builder.bitcast(y, i64)  # = _MAGIC_BITS + k
        e = builder.add(bits, ir.Constant(i64, 1023 - _MAGIC_BITS))
        return builder.bitcast(builder.shl(e, ir.Constant(i64, 52)), ir.DoubleType())

    return types.float64(types.float64), codegen


@njit(cache=True, forceinline=True, error_model="numpy")
def sincos(x):
    """(sin x, cos x) for |x| <= :data:`SINCOS_RANGE` (see the module docstring)."""
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_2T  # x - n pi/2 in [-pi/4, pi/4]
    z = r * r
    s = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    w = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    v = 1.0 - hz
    c = v + (((1.0 - v) - hz) + z * w)
    quad = n - 4.0 * np.floor(n * 0.25)  # n mod 4, exact
    odd = quad == 1.0 or quad == 3.0
    sa = c if odd else s
    ca = s if odd else c
    sin_x = -sa if quad >= 2.0 else sa
    cos_x = -ca if (quad == 1.0 or quad == 2.0) else ca
    return sin_x, cos_x


@njit(cache=True, forceinline=True, error_model="numpy")
def cos(x):
    """cos x for |x| <= :data:`SINCOS_RANGE` (the cos half of :func:`sincos`)."""
    return sincos(x)[1]


@njit(cache=True, forceinline=True, error_model="numpy")
def _expm1(a):
    """exp(a) - 1 for a in [-40, 40] (reduction by ln 2, degree-13 Taylor in r)."""
    k = np.floor(a * _INV_LN2 + 0.5)
    r = (a - k * _LN2_HI) - k * _LN2_LO  # |r| <= ln 2 / 2 (+ rounding)
    p = (
        1.0 / 6.0
        + r * (1.0 / 24.0
        + r * (1.0 / 120.0
        + r * (1.0 / 720.0
        + r * (1.0 / 5040.0
        + r * (1.0 / 40320.0
        + r * (1.0 / 362880.0
        + r * (1.0 / 3628800.0
        + r * (1.0 / 39916800.0
        + r * (1.0 / 479001600.0
        + r * (1.0 / 6227020800.0))))))))))
    )  # fmt: skip
    em = r + r * r * (0.5 + r * p)  # expm1(r)
    s = _pow2(k)
    return s * em + (s - 1.0)  # 2^k (expm1(r) + 1) - 1; k = 0 gives expm1(r) exactly


@njit(cache=True, forceinline=True, error_model="numpy")
def tanh(x):
    """tanh x for every float64 x (NaN gives NaN); see the module docstring."""
    ax = abs(x)
    small = ax < 1.0
    # expm1(-2|x|) below 1 (t in (-0.87, 0], no cancellation in -t / (t + 2)),
    # expm1(2|x|) above (clamped: beyond 19.1 the result is +-1 anyway)
    t = _expm1(-2.0 * ax if small else 2.0 * min(ax, 20.0))
    z = (0.0 - t) / (t + 2.0) if small else 1.0 - 2.0 / (t + 2.0)  # 0 - t: +0 at x = 0
    z = 1.0 if ax >= TANH_SATURATION else z
    z = z if ax == ax else x  # NaN in, NaN out
    return -z if x < 0.0 else z
