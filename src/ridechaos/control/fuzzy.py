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

Parameters live in one float array (``pack``); the membership functions and the rule table are
configuration keys (``control.fuzzy_input_mf``, ``control.fuzzy_output_mf``, ``control.fuzzy_rules``).

References: E. H. Mamdani, S. Assilian, Int. J. Man-Mach. Stud. 7 (1975) 1; the tuning scheme follows
fuzzy sliding-mode gain adaptation as in S.-W. Kim, J.-J. Lee, Fuzzy Sets Syst. 71 (1995) 359.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..config import ConfigError

__all__ = ["OUTPUT_LABELS", "INPUT_LABELS", "pack", "parse_mf", "parse_rules", "infer"]

INPUT_LABELS = ("Z", "M", "L")
OUTPUT_LABELS = ("VS", "S", "M", "L", "VL")
# packed layout
F_IN1, F_IN2, F_OUT, F_RULES, F_N, F_SIZE = 0, 9, 18, 33, 42, 43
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


def pack(in1: np.ndarray, in2: np.ndarray, out: np.ndarray, rules: np.ndarray, n: int) -> np.ndarray:
    if not 2 <= n <= MAX_UNIVERSE:
        raise ConfigError(f"control.fuzzy_universe: must lie in [2, {MAX_UNIVERSE}], got {n!r}")
    F = np.zeros(F_SIZE)
    F[F_IN1:F_IN1 + 9] = in1.ravel()
    F[F_IN2:F_IN2 + 9] = in2.ravel()
    F[F_OUT:F_OUT + 15] = out.ravel()
    F[F_RULES:F_RULES + 9] = rules.ravel()
    F[F_N] = n
    return F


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


@njit
def infer(x1, x2, F, off, extra):
    """Crisp output in [0, 1] of the packed system ``F[off:off + F_SIZE]`` for inputs x1, x2 (clipped to
    [0, 1]); ``extra`` is scratch of 10 values (no allocation: the stepping kernels call this)."""
    x1 = min(max(x1, 0.0), 1.0)
    x2 = min(max(x2, 0.0), 1.0)
    m1_0 = _tri(x1, F[off + 0], F[off + 1], F[off + 2])
    m1_1 = _tri(x1, F[off + 3], F[off + 4], F[off + 5])
    m1_2 = _tri(x1, F[off + 6], F[off + 7], F[off + 8])
    m2_0 = _tri(x2, F[off + 9], F[off + 10], F[off + 11])
    m2_1 = _tri(x2, F[off + 12], F[off + 13], F[off + 14])
    m2_2 = _tri(x2, F[off + 15], F[off + 16], F[off + 17])
    # strength of each output label: max over its rules of min(m1_i, m2_j)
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
            r = int(F[off + F_RULES + 3 * i + j])
            if r == 0:
                w0 = max(w0, w)
            elif r == 1:
                w1 = max(w1, w)
            elif r == 2:
                w2 = max(w2, w)
            elif r == 3:
                w3 = max(w3, w)
            else:
                w4 = max(w4, w)
    n = int(F[off + F_N])
    o = off + F_OUT
    # the sample points of [0, 1] plus, per output term, the two points where it reaches its rule
    # strength (the corners of the clipped triangle), merged in order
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
    area = 0.0
    moment = 0.0
    yp = 0.0
    up = -1.0
    k = 0
    e = 0
    while k < n or e < ne:
        uk = k * du if k < n else 2.0
        if e < ne and extra[e] < uk:
            u = extra[e]
            e += 1
        else:
            u = uk
            k += 1
            if e < ne and extra[e] == u:
                e += 1
        y = min(w0, _tri(u, F[o], F[o + 1], F[o + 2]))
        y = max(y, min(w1, _tri(u, F[o + 3], F[o + 4], F[o + 5])))
        y = max(y, min(w2, _tri(u, F[o + 6], F[o + 7], F[o + 8])))
        y = max(y, min(w3, _tri(u, F[o + 9], F[o + 10], F[o + 11])))
        y = max(y, min(w4, _tri(u, F[o + 12], F[o + 13], F[o + 14])))
        if up >= 0.0 and u > up:  # exact integrals of the linear interpolant on [up, u]
            d = u - up
            area += 0.5 * d * (yp + y)
            moment += d / 6.0 * (up * (2.0 * yp + y) + u * (yp + 2.0 * y))
        yp = y
        up = u
    if area <= 0.0:
        return 0.0
    return moment / area
