"""Compiled Mamdani fuzzy inference: the switching-gain tuner of the fuzzy sliding-mode controller.

Two inputs x1 = min(|S| / S_ref, 1) and x2 = min(|dS/dt| / Sdot_ref, 1) on [0, 1], each with three
triangular membership functions (zero Z, medium M, large L); one output on [0, 1] with five
(very small VS, small S, medium M, large L, very large VL); a 3 x 3 rule table

    |S| \\ |dS/dt|   Z    M    L
    Z               VS   S    M
    M               S    M    L
    L               M    L    VL

(rule strength = min of the two memberships; implication min; aggregation max); the crisp output
is the centroid of the aggregated set sampled at ``n`` points of [0, 1] and at the corners of each
clipped output term, integrated as a piecewise-linear function: the construction of scikit-fuzzy's
control module (``find_memberships`` then ``centroid``), so the two agree to round-off.  The gain is K = K_min + (K_max - K_min) * output: small near the sliding surface, which
removes chattering, and large far from it, which keeps the reaching fast.

Parameters live in one float array (``pack``, :func:`packed_size`): the triangles, the rules, the output
terms' membership table on the universe's samples and :func:`infer`'s scratch; the membership functions and
the rule table are configuration keys (``control.fuzzy_input_mf``, ``control.fuzzy_output_mf``,
``control.fuzzy_rules``).

References: E. H. Mamdani, S. Assilian, Int. J. Man-Mach. Stud. 7 (1975) 1; the tuning scheme follows
fuzzy sliding-mode gain adaptation as in S.-W. Kim, J.-J. Lee, Fuzzy Sets Syst. 71 (1995) 359.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..config import ConfigError

__all__ = ["OUTPUT_LABELS", "INPUT_LABELS", "pack", "packed_size", "parse_mf", "parse_rules", "infer",
           "to_scikit_fuzzy"]

INPUT_LABELS = ("Z", "M", "L")
OUTPUT_LABELS = ("VS", "S", "M", "L", "VL")
# packed layout
F_IN1, F_IN2, F_OUT, F_RULES, F_N, F_TABLE = 0, 9, 18, 33, 42, 43
#: Length of the packed header; the membership table of the output terms follows it (:func:`packed_size`).
F_SIZE = F_TABLE
MAX_UNIVERSE = 1001


def parse_mf(text: str, count: int, key: str) -> np.ndarray:
    """``"a b c; a b c; ..."``: ``count`` triangles (feet a <= c, peak b) on [0, 1]."""
    try:
        rows = [[float(v) for v in r.replace(",", " ").split()] for r in text.split(";")]
    except ValueError:
        raise ConfigError(f"{key}: expected {count} triangles 'a b c' separated by ';', got {text!r}") from None
    mf = np.array(rows) if all(len(r) == 3 for r in rows) else None
    if mf is None or mf.shape != (count, 3) or not np.all(np.isfinite(mf)):
        raise ConfigError(f"{key}: expected {count} triangles 'a b c' separated by ';', got {text!r}")
    if np.any(mf[:, 0] > mf[:, 1]) or np.any(mf[:, 1] > mf[:, 2]) or mf.min() < 0 or mf.max() > 1:
        raise ConfigError(f"{key}: each triangle needs 0 <= a <= b <= c <= 1, got {text!r}")
    return mf


def parse_rules(text: str, key: str = "control.fuzzy_rules") -> np.ndarray:
    """``"VS S M; S M L; M L VL"``: the output label for each (|S| row, |dS/dt| column)."""
    rows = [r.split() for r in text.split(";")]
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise ConfigError(f"{key}: expected 3 rows of 3 labels separated by ';', got {text!r}")
    try:
        return np.array([[OUTPUT_LABELS.index(v) for v in r] for r in rows], dtype=float)
    except ValueError:
        raise ConfigError(f"{key}: labels must be among {' '.join(OUTPUT_LABELS)}, got {text!r}") from None


def packed_size(n: int) -> int:
    """Length of a packed system on an output universe of n samples: the header; the table mu_q(u_k)
    (5 x n) of the output terms on the samples u_k = k / (n - 1); the ramp k (n); :func:`infer`'s scratch
    for y_k and k y_k (2 x n, rewritten by every call: a packed system serves one thread at a time, as the
    controller's parameters it lives in do)."""
    return F_TABLE + 8 * int(n)


def pack(in1: np.ndarray, in2: np.ndarray, out: np.ndarray, rules: np.ndarray, n: int) -> np.ndarray:
    """The system in one float array (:func:`packed_size`): input and output triangles, rules, n, the
    output terms' membership table on the universe's samples."""
    if not 2 <= n <= MAX_UNIVERSE:
        raise ConfigError(f"control.fuzzy_universe: must lie in [2, {MAX_UNIVERSE}], got {n!r}")
    F = np.zeros(packed_size(n))
    F[F_IN1:F_IN1 + 9] = in1.ravel()
    F[F_IN2:F_IN2 + 9] = in2.ravel()
    F[F_OUT:F_OUT + 15] = out.ravel()
    F[F_RULES:F_RULES + 9] = rules.ravel()
    F[F_N] = n
    u = np.arange(n) * (1.0 / (n - 1))  # the samples as infer's grid has them (k * du)
    for q in range(5):
        F[F_TABLE + q * n:F_TABLE + (q + 1) * n] = _tri_array(u, *out[q])
    F[F_TABLE + 5 * n:F_TABLE + 6 * n] = np.arange(n)
    return F


def to_scikit_fuzzy(in1: np.ndarray, in2: np.ndarray, out: np.ndarray, rules: np.ndarray, n: int):
    """The same system as a scikit-fuzzy ``ControlSystemSimulation`` (inputs ``"s"``, ``"sd"``, output
    ``"k"``, centroid defuzzification on n samples of [0, 1]): the independent implementation the tests
    compare :func:`infer` with, and an export for users of scikit-fuzzy (J. Warner et al., scikit-fuzzy,
    doi:10.5281/zenodo.1002946).  scikit-fuzzy holds each term as its sampled array, so a triangle whose
    feet or peak fall between samples is another triangle there; :func:`infer` evaluates the named ones.
    Needs scikit-fuzzy (``pip install scikit-fuzzy``; the ``test`` extra has it)."""
    import skfuzzy
    from skfuzzy import control as ctrl

    u = np.linspace(0.0, 1.0, int(n))
    s, sd = ctrl.Antecedent(u, "s"), ctrl.Antecedent(u, "sd")
    k = ctrl.Consequent(u, "k", defuzzify_method="centroid")
    for i, lab in enumerate(INPUT_LABELS):
        s[lab] = skfuzzy.trimf(u, np.asarray(in1[i], dtype=float))
        sd[lab] = skfuzzy.trimf(u, np.asarray(in2[i], dtype=float))
    for q, lab in enumerate(OUTPUT_LABELS):
        k[lab] = skfuzzy.trimf(u, np.asarray(out[q], dtype=float))
    table = np.asarray(rules).reshape(3, 3)
    return ctrl.ControlSystemSimulation(ctrl.ControlSystem(
        [ctrl.Rule(s[INPUT_LABELS[i]] & sd[INPUT_LABELS[j]], k[OUTPUT_LABELS[int(table[i, j])]])
         for i in range(3) for j in range(3)]))


def _tri_array(x: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """:func:`_tri` on an array, value for value (the same IEEE operations)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rise = (x - a) / (b - a)
        fall = (c - x) / (c - b)
    return np.where((x < a) | (x > c), 0.0, np.where(x == b, 1.0, np.where(x < b, rise, fall)))


@njit
def _tri(x, a, b, c):
    """Triangle with feet a, c and peak b (a == b or b == c: a shoulder)."""
    if x < a or x > c:
        return 0.0
    if x == b:
        return 1.0
    if x < b:
        return (x - a) / (b - a)
    return (c - x) / (c - b)


@njit(inline="always")
def _direct_y(u, F, o, w0, w1, w2, w3, w4):
    """The aggregated output set max_q min(w_q, mu_q(u)) at any u in [0, 1] (terms of strength 0 skipped)."""
    y = min(w0, _tri(u, F[o], F[o + 1], F[o + 2])) if w0 > 0.0 else 0.0
    if w1 > 0.0:
        y = max(y, min(w1, _tri(u, F[o + 3], F[o + 4], F[o + 5])))
    if w2 > 0.0:
        y = max(y, min(w2, _tri(u, F[o + 6], F[o + 7], F[o + 8])))
    if w3 > 0.0:
        y = max(y, min(w3, _tri(u, F[o + 9], F[o + 10], F[o + 11])))
    if w4 > 0.0:
        y = max(y, min(w4, _tri(u, F[o + 12], F[o + 13], F[o + 14])))
    return y


@njit
def infer(x1, x2, F, off, extra):
    """Crisp output in [0, 1] of the packed system ``F[off:off + packed_size(n)]`` for inputs x1, x2 (clipped
    to [0, 1]; NaN gives NaN); ``extra`` is scratch of 10 values (no allocation: the stepping kernels call
    this).

    The centroid integrates the linear interpolant of the aggregated set y(u) through the samples
    u_k = k du (du = 1 / (n - 1)) and the clipped terms' corners (module docstring).  On the grid alone, with
    A = sum_k y_k and B = sum_k k y_k (the trapezoid rule and the exact first moment of each linear piece,
    collected per sample):

        area = du (A - (y_0 + y_{n-1}) / 2),   moment = du^2 (B + y_0 / 6 - (3n - 2) y_{n-1} / 6),

    y_k from the membership table the packing stores (mu_q(u_k), input-independent), over the supports of the
    terms that fire only; then each grid interval holding corners has its chord replaced by the polyline
    through them.  At most n loads, min and max per call and no branch in the grid loop: the same integral as merging the corners into the samples, to
    round-off (tests/test_control.py)."""
    if not (x1 == x1 and x2 == x2):
        return math.nan
    x1 = min(max(x1, 0.0), 1.0)
    x2 = min(max(x2, 0.0), 1.0)
    w0, w1, w2, w3, w4 = strengths(x1, x2, F, off)
    n = int(F[off + F_N])
    o = off + F_OUT
    # the grid, over the active terms' supports only (y_k = 0 exactly elsewhere): y_k and k y_k into the
    # scratch (a loop LLVM vectorises: slices, no wrap-around index), then their sums in four fixed partial
    # sums by k mod 4 (the same bits on every machine, and as over the whole grid: the skipped terms are 0)
    lo = 2.0
    hi = -1.0
    for q in range(5):
        wq = w0 if q == 0 else (w1 if q == 1 else (w2 if q == 2 else (w3 if q == 3 else w4)))
        if wq > 0.0:
            lo = min(lo, F[o + 3 * q])
            hi = max(hi, F[o + 3 * q + 2])
    if hi < lo:  # no rule fires
        return 0.0
    klo = max(int(lo * (n - 1)) - 1, 0) & ~3
    kend = min((int(hi * (n - 1)) + 5) & ~3, n)
    tab = off + F_TABLE + klo
    span = kend - klo
    t0 = F[tab:tab + span]
    t1 = F[tab + n:tab + n + span]
    t2 = F[tab + 2 * n:tab + 2 * n + span]
    t3 = F[tab + 3 * n:tab + 3 * n + span]
    t4 = F[tab + 4 * n:tab + 4 * n + span]
    ramp = F[tab + 5 * n:tab + 5 * n + span]
    yw = F[tab + 6 * n:tab + 6 * n + span]
    kw = F[tab + 7 * n:tab + 7 * n + span]
    for k in range(span):  # slices from klo: the loop LLVM vectorises (from 0, the same length everywhere)
        y = max(max(max(min(w0, t0[k]), min(w1, t1[k])), max(min(w2, t2[k]), min(w3, t3[k]))), min(w4, t4[k]))
        yw[k] = y
        kw[k] = ramp[k] * y
    ys = F[off + F_TABLE + 6 * n:off + F_TABLE + 7 * n]
    ks = F[off + F_TABLE + 7 * n:off + F_TABLE + 8 * n]
    a0 = a1 = a2 = a3 = 0.0
    b0 = b1 = b2 = b3 = 0.0
    m = min(n - n % 4, kend)
    for k in range(klo, m, 4):
        a0 += ys[k]
        a1 += ys[k + 1]
        a2 += ys[k + 2]
        a3 += ys[k + 3]
        b0 += ks[k]
        b1 += ks[k + 1]
        b2 += ks[k + 2]
        b3 += ks[k + 3]
    for k in range(m, kend):
        a0 += ys[k]
        b0 += ks[k]
    return centroid(F, off, w0, w1, w2, w3, w4, a0, a1, a2, a3, b0, b1, b2, b3, extra)


@njit(inline="always")
def strengths(x1, x2, F, off):
    """The five output labels' rule strengths for inputs x1, x2 in [0, 1] (min of the two memberships, max over
    a label's rules)."""
    m1_0 = _tri(x1, F[off + 0], F[off + 1], F[off + 2])
    m1_1 = _tri(x1, F[off + 3], F[off + 4], F[off + 5])
    m1_2 = _tri(x1, F[off + 6], F[off + 7], F[off + 8])
    m2_0 = _tri(x2, F[off + 9], F[off + 10], F[off + 11])
    m2_1 = _tri(x2, F[off + 12], F[off + 13], F[off + 14])
    m2_2 = _tri(x2, F[off + 15], F[off + 16], F[off + 17])
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    w3 = 0.0
    w4 = 0.0
    for i in range(3):
        a = m1_0 if i == 0 else (m1_1 if i == 1 else m1_2)
        for j in range(3):
            b = m2_0 if j == 0 else (m2_1 if j == 1 else m2_2)
            w = min(a, b)
            r = F[off + F_RULES + 3 * i + j]
            w0 = max(w0, w) if r == 0.0 else w0
            w1 = max(w1, w) if r == 1.0 else w1
            w2 = max(w2, w) if r == 2.0 else w2
            w3 = max(w3, w) if r == 3.0 else w3
            w4 = max(w4, w) if not (r == 0.0 or r == 1.0 or r == 2.0 or r == 3.0) else w4
    return w0, w1, w2, w3, w4


@njit(inline="always")
def grid_value(F, off, n, k, w0, w1, w2, w3, w4):
    """The aggregated set at the universe's sample k: max_q min(w_q, mu_q(u_k)), from the packed table."""
    tab = off + F_TABLE + k
    return max(max(max(min(w0, F[tab]), min(w1, F[tab + n])), max(min(w2, F[tab + 2 * n]), min(w3, F[tab + 3 * n]))),
               min(w4, F[tab + 4 * n]))


@njit
def centroid(F, off, w0, w1, w2, w3, w4, a0, a1, a2, a3, b0, b1, b2, b3, extra):
    """The centroid from the grid's partial sums a_r = sum y_k, b_r = sum k y_k over k = r mod 4 (the last
    n mod 4 samples in a_0, b_0) and the rule strengths: the trapezoid area and first moment of the grid, each
    grid interval that holds corners of the clipped terms re-integrated through them (:func:`infer`).
    ``extra``: scratch of 10 values."""
    n = int(F[off + F_N])
    o = off + F_OUT
    # the corners of the clipped triangles, where a term reaches its rule strength, in order
    ne = 0
    for q in range(5):
        wq = w0 if q == 0 else (w1 if q == 1 else (w2 if q == 2 else (w3 if q == 3 else w4)))
        a = F[o + 3 * q]
        b = F[o + 3 * q + 1]
        c = F[o + 3 * q + 2]
        if 0.0 < wq < 1.0:
            if b > a:
                extra[ne] = a + wq * (b - a)
                ne += 1
            if c > b:
                extra[ne] = c - wq * (c - b)
                ne += 1
    for i in range(1, ne):  # insertion sort of at most 10 values
        v = extra[i]
        j = i - 1
        while j >= 0 and extra[j] > v:
            extra[j + 1] = extra[j]
            j -= 1
        extra[j + 1] = v
    du = 1.0 / (n - 1)
    y0 = grid_value(F, off, n, 0, w0, w1, w2, w3, w4)
    yn = grid_value(F, off, n, n - 1, w0, w1, w2, w3, w4)
    area = du * (((a0 + a1) + (a2 + a3)) - 0.5 * (y0 + yn))
    moment = du * du * (((b0 + b1) + (b2 + b3)) + y0 / 6.0 - (3.0 * n - 2.0) / 6.0 * yn)
    # the corners: the chord over each grid interval that holds some replaced by the polyline through them
    e = 0
    while e < ne:
        u = extra[e]
        j = min(int(u * (n - 1)), n - 1)
        while j > 0 and j * du > u:
            j -= 1
        while j + 1 < n and (j + 1) * du <= u:
            j += 1
        ul = j * du
        if u == ul:  # a corner on a sample
            e += 1
            continue
        yl = grid_value(F, off, n, j, w0, w1, w2, w3, w4)
        last = j + 1 == n  # beyond the last sample (its rounding below 1): no chord to replace
        ur = 2.0 if last else (j + 1) * du
        if not last:
            yr = grid_value(F, off, n, j + 1, w0, w1, w2, w3, w4)
            d = ur - ul
            area -= 0.5 * d * (yl + yr)
            moment -= d / 6.0 * (ul * (2.0 * yl + yr) + ur * (yl + 2.0 * yr))
        up = ul
        yp = yl
        while e < ne and extra[e] < ur:
            u = extra[e]
            e += 1
            if u > up:
                y = _direct_y(u, F, o, w0, w1, w2, w3, w4)
                d = u - up
                area += 0.5 * d * (yp + y)
                moment += d / 6.0 * (up * (2.0 * yp + y) + u * (yp + 2.0 * y))
                up = u
                yp = y
        if not last:
            d = ur - up
            area += 0.5 * d * (yp + yr)
            moment += d / 6.0 * (up * (2.0 * yp + yr) + ur * (yp + 2.0 * yr))
    if area <= 0.0:
        return 0.0
    return moment / area
