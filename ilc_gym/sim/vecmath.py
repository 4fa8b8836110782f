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
  minimax kernels of degree 13 (sin) and 14 (cos) on [-pi/4, pi/4] (evaluated by
  Estrin's scheme) and the quadrant by selects. Within 1 ulp of libm for
  ``|x| <= 1e3`` and 2 ulp for ``|x| <= 1e5`` (:data:`SINCOS_RANGE`; beyond it the
  reduction loses bits; the kernel's arguments are joint angles, bounded by the
  divergence bound of 1e3 rad while a run lives).
- :func:`tanh`: ``e^(2|x|) = 2**k e^r`` by reduction ``2|x| = k ln 2 + r`` (fdlibm's
  split of ln 2), ``e^r = (E + rO) / (E - rO)`` the Pade [6/6] approximant (E, O even
  polynomials of degree 6 and 4; its error is below 2e-19 on |r| <= ln 2 / 2),
  ``2**k`` built in the exponent bits, and tanh = (e^(2|x|) - 1) / (e^(2|x|) + 1)
  multiplied out into one division without cancellation; exactly +-1 for
  |x| >= 19.1, where tanh rounds to +-1 (1 - tanh(19.1) < 2**-54). Within 4 ulp of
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
TANH_ULP = 4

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
# the Pade [6/6] approximant of e^r: coefficients (12 - j)! 6! / (12! j! (6 - j)!)
_P2 = 5.0 / 44.0
_P3 = 1.0 / 66.0
_P4 = 1.0 / 792.0
_P5 = 1.0 / 15840.0
_P6 = 1.0 / 665280.0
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
    z2 = z * z  # Estrin's scheme: shorter dependency chains than Horner's
    s = r + z * r * (_S1 + z * ((_S2 + z * _S3) + z2 * ((_S4 + z * _S5) + z2 * _S6)))
    w = z * ((_C1 + z * _C2) + z2 * ((_C3 + z * _C4) + z2 * (_C5 + z * _C6)))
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
def tanh(x):
    """tanh x for every float64 x (NaN gives NaN); see the module docstring."""
    y = min(abs(x), 20.0)  # beyond 19.1 the result is +-1 anyway
    a = y + y  # e^(2y) = 2^k e^r, e^r = (E + rO) / (E - rO) (Pade [6/6])
    k = np.floor(a * _INV_LN2 + 0.5)
    r = (a - k * _LN2_HI) - k * _LN2_LO  # |r| <= ln 2 / 2 (+ rounding)
    z = r * r
    e = 1.0 + z * (_P2 + z * (_P4 + z * _P6))
    ro = r * (0.5 + z * (_P3 + z * _P5))
    s = _pow2(k)
    # tanh y = (e^(2y) - 1) / (e^(2y) + 1), multiplied out: no cancellation for k >= 0
    # (k = 0: rO / E exactly as written)
    th = ((s - 1.0) * e + (s + 1.0) * ro) / ((s + 1.0) * e + (s - 1.0) * ro)
    th = 1.0 if y >= TANH_SATURATION else th
    th = th if x == x else x  # NaN in, NaN out
    return -th if x < 0.0 else th
