"""The inline sincos (ridechaos.integrate.vecmath) against numpy, glibc and mpmath.

Reference values: numpy's np.sin/np.cos and glibc's sin/cos (through numba's math.sin, which calls libm) over
10^7 arguments; mpmath at 60 digits, rounded to double, on arguments that are hard for a reduction (next to
multiples of pi/2).  Tolerances: the module's contract, 1 ulp against the correctly rounded value (mpmath);
against numpy and glibc, which are themselves within 1 ulp of it, 2 ulp.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from ridechaos.integrate.vecmath import (SINCOS_MAX_ARG, SINCOS_NEAR_ARG, sincos, sincos_array, sincos_near,
                                        sincos_reduced, sincos_rows)


@numba.njit(cache=False)
def _libm(x, s, c):
    for i in range(x.shape[0]):
        s[i] = math.sin(x[i])
        c[i] = math.cos(x[i])


def _ours(x):
    s, c = np.empty_like(x), np.empty_like(x)
    sincos_array(x, s, c)
    return s, c


def _ulps(got, ref):
    """|got - ref| in units in the last place of ref (the spacing of ref's binade; at least the subnormal ulp)."""
    return np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


def _arguments(n: int, seed: int = 20261222) -> np.ndarray:
    """n arguments: half uniform on [-SINCOS_MAX_ARG, SINCOS_MAX_ARG], half log-uniform in magnitude from 1e-300
    (random signs), so that small, moderate and large arguments are all well represented."""
    rng = np.random.default_rng(seed)
    half = n // 2
    uni = rng.uniform(-SINCOS_MAX_ARG, SINCOS_MAX_ARG, half)
    mag = 10.0 ** rng.uniform(-300, math.log10(SINCOS_MAX_ARG), n - half)
    return np.concatenate([uni, mag * rng.choice([-1.0, 1.0], n - half)])


def _worst_against_numpy_and_glibc(x, s, c):
    """The largest distance [ulp] of (s, c) from numpy's and from glibc's sin and cos of x, and glibc's values."""
    ls, lc = np.empty_like(x), np.empty_like(x)
    _libm(x, ls, lc)
    worst = {"numpy sin": _ulps(s, np.sin(x)).max(), "numpy cos": _ulps(c, np.cos(x)).max(),
             "glibc sin": _ulps(s, ls).max(), "glibc cos": _ulps(c, lc).max()}
    return worst, ls, lc


def test_within_2_ulp_of_numpy_and_glibc_over_ten_million_arguments():
    x = _arguments(10_000_000)
    s, c = _ours(x)
    worst, ls, lc = _worst_against_numpy_and_glibc(x, s, c)
    assert all(v <= 2.0 for v in worst.values()), worst
    # and it is not a copy of libm: the two differ somewhere by one rounding
    assert np.count_nonzero(s != ls) + np.count_nonzero(c != lc) > 0


def test_within_1_ulp_of_the_correctly_rounded_value_next_to_multiples_of_pi_over_2():
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 60
    rng = np.random.default_rng(7)
    ks = np.concatenate([np.arange(1, 200), rng.integers(1, 2**20, 800)])
    # the doubles nearest k pi/2 and a few ulp either side: where |r| is smallest and the reduction cancels most
    base = np.array([float(mpmath.mpf(int(k)) * mpmath.pi / 2) for k in ks])
    x = np.concatenate([np.nextafter(base, np.inf * s) if s else base for s in (-1, 0, 1)])
    x = np.concatenate([x, -x, rng.uniform(-SINCOS_MAX_ARG, SINCOS_MAX_ARG, 3000)])
    s, c = _ours(x)
    ref_s = np.array([float(mpmath.sin(mpmath.mpf(v))) for v in x])
    ref_c = np.array([float(mpmath.cos(mpmath.mpf(v))) for v in x])
    assert _ulps(s, ref_s).max() <= 1.0 and _ulps(c, ref_c).max() <= 1.0


def test_special_values_and_arguments_beyond_the_reduction():
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, SINCOS_MAX_ARG * 1.5, -1e300, 1e22])
    s, c = _ours(x)
    assert s[0] == 0.0 and math.copysign(1.0, s[1]) == -1.0 and c[0] == c[1] == 1.0
    assert np.isnan(s[2:5]).all() and np.isnan(c[2:5]).all()  # a non-finite argument is not hidden
    assert s[5] == 5e-324
    ls, lc = np.empty_like(x), np.empty_like(x)
    _libm(x, ls, lc)
    np.testing.assert_array_equal(s[6:], ls[6:])  # beyond SINCOS_MAX_ARG: libm's values
    np.testing.assert_array_equal(c[6:], lc[6:])
    for v in (0.5, 1e7, -3e300):  # the scalar form: the same values
        assert sincos(v) == tuple(a[0] for a in _ours(np.array([v])))


def test_the_lane_loop_vectorises():
    """The loop over an array that calls sincos is compiled to SIMD instructions (LLVM vector types in its
    optimised IR): the point of writing it without calls or branches on the common path."""
    fresh = numba.njit(cache=False)(sincos_array.py_func)
    x = np.linspace(-10, 10, 64)
    fresh(x, np.empty_like(x), np.empty_like(x))
    ir = next(iter(fresh.inspect_llvm().values()))
    assert " x double>" in ir


def _near(x):
    s, c = np.empty_like(x), np.empty_like(x)
    _near_loop(x, s, c)
    return s, c


@numba.njit(cache=False)
def _near_loop(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = sincos_near(x[i])


def _near_arguments(n: int, seed: int = 20261224) -> np.ndarray:
    """n arguments, most where sincos_near skips the reduction: uniform on (-SINCOS_NEAR_ARG, SINCOS_NEAR_ARG),
    log-uniform in magnitude from 1e-300, the last 1000 ulp below the bound, and a tenth beyond it (up to 1e3)."""
    rng = np.random.default_rng(seed)
    k = n // 10
    uni = rng.uniform(-SINCOS_NEAR_ARG, SINCOS_NEAR_ARG, n - 3 * k)
    mag = 10.0 ** rng.uniform(-300, math.log10(SINCOS_NEAR_ARG), k) * rng.choice([-1.0, 1.0], k)
    edge = SINCOS_NEAR_ARG - np.spacing(SINCOS_NEAR_ARG) * rng.integers(1, 1000, k)
    far = rng.uniform(-1e3, 1e3, k)
    return np.concatenate([uni, mag, edge * rng.choice([-1.0, 1.0], k), far])


def test_the_near_zero_form_within_2_ulp_of_numpy_and_glibc_over_ten_million_arguments():
    """sincos_near (the register kernels' pitch): the fdlibm kernels on x itself, in Estrin's order."""
    x = _near_arguments(10_000_000)
    s, c = _near(x)
    worst, _, _ = _worst_against_numpy_and_glibc(x, s, c)
    assert all(v <= 2.0 for v in worst.values()), worst
    inner = np.abs(x) < SINCOS_NEAR_ARG
    ref_s, ref_c = _ours(x[inner])  # the reduced form differs from it only by the polynomials' order
    assert np.count_nonzero(s[inner] != ref_s) + np.count_nonzero(c[inner] != ref_c) > 0
    assert _ulps(s[inner], ref_s).max() <= 1.0 and _ulps(c[inner], ref_c).max() <= 1.0


def test_the_near_zero_form_within_1_ulp_of_the_correctly_rounded_value():
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 60
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(-SINCOS_NEAR_ARG, SINCOS_NEAR_ARG, 4000),
                        SINCOS_NEAR_ARG - np.spacing(SINCOS_NEAR_ARG) * np.arange(1, 200),
                        10.0 ** rng.uniform(-20, -1, 500)])
    x = np.concatenate([x, -x])
    s, c = _near(x)
    ref_s = np.array([float(mpmath.sin(mpmath.mpf(v))) for v in x])
    ref_c = np.array([float(mpmath.cos(mpmath.mpf(v))) for v in x])
    assert _ulps(s, ref_s).max() <= 1.0 and _ulps(c, ref_c).max() <= 1.0


def test_the_near_zero_form_keeps_special_values():
    x = np.array([0.0, -0.0, 5e-324, -5e-324, np.inf, -np.inf, np.nan, SINCOS_MAX_ARG * 1.5])
    s, c = _near(x)
    assert s[0] == 0.0 and math.copysign(1.0, s[0]) == 1.0 and math.copysign(1.0, s[1]) == -1.0
    assert c[0] == c[1] == c[2] == c[3] == 1.0 and s[2] == 5e-324 and s[3] == -5e-324
    assert np.isnan(s[4:7]).all() and np.isnan(c[4:7]).all()  # a non-finite argument is not hidden
    ls, lc = np.empty_like(x), np.empty_like(x)
    _libm(x, ls, lc)
    assert s[7] == ls[7] and c[7] == lc[7]  # beyond the reduction: libm's values, as sincos


@numba.njit(cache=False)
def _rows_in_blocks(x, L, s, c):
    """sincos_rows on x in blocks of L lanes (row 1 of a (2, L) block into rows 0 and 2 of another)."""
    a = np.zeros((2, L))
    o = np.empty((3, L))
    for b in range(x.shape[0] // L):
        for l in range(L):
            a[1, l] = x[b * L + l]
        sincos_rows(L, a, 1, o, 0, 2)
        for l in range(L):
            s[b * L + l] = o[0, l]
            c[b * L + l] = o[2, l]


@numba.njit(cache=False)
def _reduced_loop(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = sincos_reduced(x[i])


def test_the_lanes_block_form_skips_the_reduction_only_where_every_lane_is_near_zero():
    """sincos_rows (the lanes' pitch): a block of 16 lanes whose arguments are all below SINCOS_NEAR_ARG gets
    the near-zero kernels; in any other block a lane beyond the bound gets sincos_reduced's values and a lane
    below it the near-zero kernels' values it gets in a near block, bit for bit (a lane's values never depend
    on its block-mates).
    The near blocks are within 1 ulp of sincos_near (the vector loop contracts its FMAs otherwise: measured
    1 ulp on 2 % of the sines), 2 ulp of numpy and glibc and 1 ulp of the correctly rounded value (mpmath);
    NaN in a near block stays NaN there without touching its neighbours; an infinite argument sends its block
    through the reduction (NaN)."""
    L = 16
    rng = np.random.default_rng(5)
    near = _near_arguments(160_000)
    near = rng.permutation(near[np.abs(near) < SINCOS_NEAR_ARG])[: 4000 * L]
    mixed = rng.permutation(_near_arguments(64_000))  # a tenth beyond the bound: most blocks hold one
    x = np.concatenate([near, mixed, [0.1] * 15 + [np.nan], [0.1] * 15 + [np.inf]])
    s, c = np.empty_like(x), np.empty_like(x)
    _rows_in_blocks(x, L, s, c)
    blocks = x.reshape(-1, L)
    all_near = np.repeat(np.abs(np.nan_to_num(blocks, nan=0.0)).max(axis=1) < SINCOS_NEAR_ARG, L)
    assert all_near[: near.size].all() and 0 < np.count_nonzero(~all_near[near.size:-2 * L]) < mixed.size
    rs, rc = np.empty_like(x), np.empty_like(x)
    _reduced_loop(x, rs, rc)
    fin = np.isfinite(x)
    far, inner = ~all_near & fin, all_near & fin
    big = fin & (np.abs(x) >= SINCOS_NEAR_ARG)
    assert np.array_equal(s[big], rs[big]) and np.array_equal(c[big], rc[big])
    mates = far & ~big  # near arguments in a block with a far one: their values as in a near block
    assert mates.sum() > 1000
    m = x[mates]
    pad = np.concatenate([m, np.full(-m.size % L, 0.1)])
    ms, mc = np.empty_like(pad), np.empty_like(pad)
    _rows_in_blocks(pad, L, ms, mc)
    assert np.array_equal(s[mates], ms[:m.size]) and np.array_equal(c[mates], mc[:m.size])
    assert np.count_nonzero(s[inner] != rs[inner]) + np.count_nonzero(c[inner] != rc[inner]) > 0  # not reduced
    ns, nc = _near(x[inner])
    assert _ulps(s[inner], ns).max() <= 1.0 and _ulps(c[inner], nc).max() <= 1.0
    worst, _, _ = _worst_against_numpy_and_glibc(x[inner], s[inner], c[inner])
    assert all(v <= 2.0 for v in worst.values()), worst
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 60
    pick = np.flatnonzero(inner)[::40]
    ref_s = np.array([float(mpmath.sin(mpmath.mpf(v))) for v in x[pick]])
    ref_c = np.array([float(mpmath.cos(mpmath.mpf(v))) for v in x[pick]])
    assert _ulps(s[pick], ref_s).max() <= 1.0 and _ulps(c[pick], ref_c).max() <= 1.0
    assert np.isnan(s[-L - 1]) and np.isnan(c[-L - 1]) and np.isnan(s[-1]) and np.isnan(c[-1])
    assert _ulps(s[-2 * L], _near(x[-2 * L:-2 * L + 1])[0][0]) <= 1.0 and s[-L] == s[-2 * L]  # 0.1 beside inf
