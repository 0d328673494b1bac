"""Inline sine and cosine of one argument with one shared range reduction, written to vectorise.

numba >= 0.62 no longer links Intel's SVML, so ``math.sin`` in a loop over SIMD lanes stays a scalar libm call
per lane and keeps LLVM from vectorising the loop.  :func:`sincos` is straight-line arithmetic (no call, no
branch, no table), so a loop over lanes that calls it vectorises, and the one reduction serves both values.

Method (fdlibm's ``__ieee754_rem_pio2``, ``__kernel_sin`` and ``__kernel_cos``, Sun Microsystems 1993, whose
constants these are; the same in musl and FreeBSD's libm):

1. Reduction.  n = rint(x 2/pi); r = x - n pi/2 in three Cody-Waite rounds against pi/2 split into three
   33-bit parts and a tail (151 bits of pi/2).  Each n * part is exact for |n| < 2^20, and each round
   carries its rounding error forward, which gives r as a double-double (y0, y1).  All three rounds are
   always taken (fdlibm takes the later ones only when the first cancels), which keeps the code branch-free.
2. Kernels on [-pi/4, pi/4]: sin(y) = y + y^3 P(y^2) (degree 13), cos(y) = 1 - y^2/2 + y^4 Q(y^2)
   (degree 14), with the tail y1 folded in to first order, and cos's 1 - y^2/2 summed in the order that
   keeps its rounding below half an ulp.
3. Quadrant n mod 4 selects (+-sin, +-cos) by comparisons on the float n (no conversion to an integer, so
   an infinite or NaN argument gives NaN, as libm does, and no poison value reaches the selects).

Accuracy: within 1 ulp of the correctly rounded value for |x| <= :data:`SINCOS_MAX_ARG` (2^20 pi/2, about
1.6e6 rad; tests/test_vecmath.py measures it against numpy and glibc over 10^7 arguments and against mpmath
on hard cases).  Beyond that bound n pi/2 is no longer exact in three parts; :func:`sincos` then returns
libm's values (a branch taken only for such arguments, so the common path stays straight-line).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = ["SINCOS_MAX_ARG", "SINCOS_NEAR_ARG", "sincos", "sincos_array", "sincos_near", "sincos_reduced",
           "sincos_rows", "sincos_small"]

_INV_PIO2 = 6.36619772367581382433e-01  # 2/pi
_PIO2_1 = 1.57079632673412561417e+00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # second 33 bits
_PIO2_2T = 2.02226624879595063154e-21  # pi/2 - (_PIO2_1 + _PIO2_2)
_PIO2_3 = 2.02226624871116645580e-21  # third 33 bits
_PIO2_3T = 8.47842766036889956997e-32  # pi/2 - (_PIO2_1 + _PIO2_2 + _PIO2_3)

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

#: |x| [rad] up to which the three-part reduction is exact (|n| < 2^20)
SINCOS_MAX_ARG = 2.0**20 * (math.pi / 2)

#: |x| [rad] below which :func:`sincos_near` skips the reduction: x 2/pi + 1/2 < 1 there, so n = 0 and r = x
#: exactly (pi/4 = 0.785...)
SINCOS_NEAR_ARG = 0.78


@njit(inline="always", fastmath={"contract"})
def sincos_reduced(x):
    """(sin x, cos x) by the reduction and kernels of the module docstring, straight-line (a loop over lanes
    that calls it vectorises); within 1 ulp for |x| <= SINCOS_MAX_ARG, NaN for a non-finite x, inaccurate
    beyond SINCOS_MAX_ARG (the caller checks the bound, as :func:`sincos_array` does)."""
    fn = np.floor(x * _INV_PIO2 + 0.5)  # a float (math.floor gives an int: no vector form on AVX2)
    r = x - fn * _PIO2_1  # exact (Sterbenz): n * _PIO2_1 has at most 53 bits
    t = r
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    t = r
    w2 = fn * _PIO2_3
    r = t - w2
    w = fn * _PIO2_3T - ((t - r) - w2)
    y0 = r - w
    y1 = (r - y0) - w
    z = y0 * y0
    v = z * y0
    ps = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    s = y0 - ((z * (0.5 * y1 - v * ps) - y1) - v * _S1)
    pc = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    w1 = 1.0 - hz
    c = w1 + (((1.0 - w1) - hz) + (z * pc - y0 * y1))
    q = fn - 4.0 * np.floor(fn * 0.25)  # n mod 4 in {0, 1, 2, 3}
    sn = s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))
    cs = c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
    return sn, cs


@njit(inline="always", fastmath={"contract"})
def sincos_small(x):
    """(sin x, cos x) for |x| < SINCOS_NEAR_ARG only (no reduction, no check): the kernels of the module
    docstring on x itself (n = 0, no tail: fdlibm's ``__kernel_sin(x, 0, 0)`` and ``__kernel_cos(x, 0)``),
    their polynomials in Estrin's scheme (half Horner's dependency depth; the terms it reorders are below 2^-20
    of the result, so the rounding stays that of the kernels: within 1 ulp, tests/test_vecmath.py).
    Straight-line: sin(-0) = -0 by a select."""
    z = x * x
    z2 = z * z
    v = z * x
    ps = (_S2 + z * _S3) + z2 * ((_S4 + z * _S5) + z2 * _S6)
    s = x + v * (_S1 + z * ps)
    pc = z * ((_C1 + z * _C2) + z2 * ((_C3 + z * _C4) + z2 * (_C5 + z * _C6)))
    hz = 0.5 * z
    w1 = 1.0 - hz
    c = w1 + (((1.0 - w1) - hz) + z * pc)
    return (x if x == 0.0 else s), c  # sin(-0) = -0 (x + a correction of +0 would round to +0)


@njit(inline="always", fastmath={"contract"})
def sincos_near(x):
    """(sin x, cos x) [x in rad] for one argument that is mostly small (a pitch angle), with the latency of a
    scalar loop in mind: for |x| < SINCOS_NEAR_ARG the kernels of :func:`sincos_small`, :func:`sincos` beyond.
    A branch a scalar loop predicts; lanes use :func:`sincos_rows`.  Written out rather than calling
    sincos_small: the zero case as a branch, which the register kernels were measured and validated with (the
    select form contracts otherwise: 1 ulp on 2 % of the sines, enough to move a chaotic run)."""
    if abs(x) < SINCOS_NEAR_ARG:
        if x == 0.0:
            return x, 1.0  # sin(-0) = -0 (x + a correction of +0 would round to +0)
        z = x * x
        z2 = z * z
        v = z * x
        ps = (_S2 + z * _S3) + z2 * ((_S4 + z * _S5) + z2 * _S6)
        s = x + v * (_S1 + z * ps)
        pc = z * ((_C1 + z * _C2) + z2 * ((_C3 + z * _C4) + z2 * (_C5 + z * _C6)))
        hz = 0.5 * z
        w1 = 1.0 - hz
        c = w1 + (((1.0 - w1) - hz) + z * pc)
        return s, c
    return sincos(x)


@njit(inline="always", fastmath={"contract"})
def _all_near(L, a, row):
    """True if |a[row, l]| < SINCOS_NEAR_ARG in every lane l < L (NaN counts as near: it gives NaN either way):
    one max reduction, which vectorises."""
    big = 0.0
    for l in range(L):
        big = max(big, abs(a[row, l]))
    return big < SINCOS_NEAR_ARG


@njit(_nrt=False, fastmath={"contract"})
def sincos_rows(L, a, row, out, rs, rc):
    """out[rs, l], out[rc, l] = sin, cos of a[row, l] for the lanes l < L of a block (SIMD lanes,
    :mod:`ridechaos.integrate.lanes`): :func:`sincos_small` when every lane's argument is below
    SINCOS_NEAR_ARG (a block's pitch angles, nearly always), else, lane by lane by a select, the small form
    below SINCOS_NEAR_ARG and :func:`sincos_reduced` above: one test per block and one straight-line vector
    loop per case.  The two forms round differently (Estrin's against Horner's order), so a lane takes the
    form of its own argument in either case: its values never depend on the other lanes of its block (a
    member beyond 0.78 rad, a body rolling over, no longer changes the rounding of its block-mates).  It leaves
    ``forceinline`` unset, so numba inlines it into the always-inlined lane passes that call it (no call to it
    in the passive lane kernel's code, checked 2026-12-25); compiled apart its loops would see run-time row
    strides and might not vectorise (docs/performance.md, the sliding laws in lanes)."""
    if _all_near(L, a, row):
        for l in range(L):
            out[rs, l], out[rc, l] = sincos_small(a[row, l])
    else:  # each lane the form its own argument takes, so that its values do not depend on its block's others
        for l in range(L):
            x = a[row, l]
            s1, c1 = sincos_small(x)
            s2, c2 = sincos_reduced(x)
            near = abs(x) < SINCOS_NEAR_ARG
            out[rs, l] = s1 if near else s2
            out[rc, l] = c1 if near else c2


@njit(inline="always", fastmath={"contract"})
def sincos(x):
    """(sin x, cos x) [x in rad], within 1 ulp (module docstring); libm's values beyond SINCOS_MAX_ARG."""
    if abs(x) > SINCOS_MAX_ARG:
        return math.sin(x), math.cos(x)
    return sincos_reduced(x)


@njit
def sincos_array(x, s, c):
    """s[i], c[i] = sin x[i], cos x[i] for 1-D float64 arrays: one vectorised pass of :func:`sincos_reduced`,
    then libm for the arguments beyond SINCOS_MAX_ARG."""
    for i in range(x.shape[0]):
        s[i], c[i] = sincos_reduced(x[i])
    for i in range(x.shape[0]):
        if abs(x[i]) > SINCOS_MAX_ARG:
            s[i], c[i] = math.sin(x[i]), math.cos(x[i])
