"""The sliding-mode delayed-feedback laws in SIMD lanes (:mod:`ridechaos.integrate.lanes`): ``sliding-delayed``,
``fuzzy-sliding-delayed`` (the paper's controller) and ``fuzzy-sliding-ni`` as controlled ensembles, one delay
history per lane.

The law is :func:`ridechaos.control.sliding_delayed.law` lane by lane, with what the lane loops of
:mod:`ridechaos.control.lane_loop` do not have:

* four states of its own (the error integrals e^_1 and the dS/dt filters): a lane state of 12 rows;
* the model terms f^(t, y) and f^(t - T, y~) of the *nominal* car: its lane rows follow the plant's, and the
  road is evaluated at t - T too;
* the delayed switching term K~ sign(S~) / a_3, read from the history's auxiliary channels (linear between
  points, :func:`ridechaos.integrate.lanes.hist_aux_eval_lanes`), which the kernel stores at every accepted
  point (:func:`aux`), as the scalar delay observer stores the loop's outputs;
* the fuzzy tuner's Mamdani inference (:func:`ridechaos.control.fuzzy.infer`): the rule strengths and the grid
  sums as vector loops over the lanes (in a block whose members share one fuzzy system, :func:`pack`'s last
  row, its values read once for the block), the centroid's corners lane by lane (branches, a sort and a
  search do not vectorise) with the nominal car's bump stops, in one out-of-line pass taken only by a block
  with a fuzzy lane or a nominal car with stops.

Before the switch-on in every lane of a block, only the road, the pitch's sincos and the car are computed
(the law's forces are 0 then, as the scalar law returns at once).

The right-hand side is three passes over the lanes: the model terms, S and dS/dt (a vector loop); the fuzzy
gains and the nominal stops (per lane, out of line); the law, the actuator and the car (a vector loop).  Lane
rows Q: the plant's :func:`ridechaos.models.halfcar.pack_lanes` rows, the nominal car's, then cp
(:func:`pack`).  Forcing rows F: the road (0:4), the delayed car state (4:12), sin and cos of the delayed pitch
(12, 13), the road at t - tau (14:18), the delayed switching terms (18, 19), t - tau (20), then the law's
scratch (21 on), rewritten by every call.

Accuracy: the lanes round as the other lane forms do (FMA, reciprocal masses, the inline sincos); the switch-on
offsets e(t_on) are taken from the lane history by the same read the law makes
(:func:`ridechaos.integrate.lanes.history_read`, then the law's ``switch_on`` hook), so
S(t_on) = 0 exactly, as in the scalar loop.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..integrate.lanes import (CONTRACT, hist_aux_eval_lanes, hist_eval_lanes, register_lanes, road_lanes_of)
from ..integrate.vecmath import sincos_rows
from ..models.halfcar import (L_IJ, L_IMB, P_G, P_J, P_LF, P_LR, P_MB, P_SIZE, P_STOPS, car_forces_at,
                              car_lane, pack_lanes, stop_pass_lanes, stop_value, stops_in_lanes)
from . import fuzzy
from .common import C_ACTIVE, C_FMAX, C_TAU, O_AUX, O_STOPS, O_UCMD
from .lane_loop import _stop_outputs_loop, any_switched_on, car_outputs_lane
from .sliding_layout import (CP_ALPHA, CP_EON, CP_FUZZY, CP_K, CP_KMIN, CP_MODE, CP_MODEL, CP_PHI, CP_SDREF,
                              CP_SREF, CP_TAUF, CP_UDELAY, CP_WASH, MODE_FUZZY, MODE_LAYER)

__all__ = ["lane_system", "pack", "N_STATES", "N_FORCING"]

#: Lane rows: the plant's (P_SIZE + 4), the nominal car's (P_SIZE + 4), cp.
LQ_NOM = P_SIZE + 4
LQ_CP = 2 * LQ_NOM
N_STATES = 12
# forcing rows
F_YD, F_SD, F_CD, F_RD, F_SW, F_TD = 4, 12, 13, 14, 18, 20
# scratch rows: sin, cos of the pitch; f^_h, f^_p now and delayed; S; K; dS/dt; the centroid's 10 values; the
# fuzzy rule strengths (5 per channel) and the grid's partial sums (4 of y_k, 4 of k y_k per channel)
F_STH, F_CTH, F_FN, F_FD, F_S, F_K, F_SDOT, F_X, F_W, F_A = 21, 22, 23, 25, 27, 29, 31, 33, 43, 53
N_FORCING = F_A + 16


def pack(X: np.ndarray) -> np.ndarray:
    """Lane rows of members' [p, cp, pn] (N, 2 P_SIZE + len(cp)): the plant's lane rows, the nominal car's, cp,
    and last a flag: 1 where the member's fuzzy system (its triangles, rules and tables; not the scalar
    inference's scratch) is the first member's, bit for bit.  A block whose lanes all have it reads one
    system for the whole block (:func:`_fuzzy_channel`)."""
    P, CP, PN = X[:, :P_SIZE], X[:, P_SIZE:X.shape[1] - P_SIZE], X[:, X.shape[1] - P_SIZE:]
    n = int(CP[0, CP_FUZZY + fuzzy.F_N])
    fz = CP[:, CP_FUZZY:CP_FUZZY + fuzzy.F_TABLE + 6 * n]
    shared = np.all(fz.view(np.int64) == fz[:1].view(np.int64), axis=1)
    return np.concatenate([pack_lanes(P), pack_lanes(PN), CP, shared[:, None].astype(float)], axis=1)


# The vector passes (forcing, right-hand side, aux, outputs) are inlined into the lane kernel, as numba hands a
# callee that leaves ``forceinline`` unset its caller's flag: compiled apart they would see run-time row
# strides, and their lane loops then need more overlap checks than LLVM makes (5x slower, measured).  Only the
# per-lane scalar pass (_gain_pass: the nominal car's stops, the fuzzy inference) says ``forceinline=False`` and
# stays a call: inlined with the stop law and the inference into the kernel's seven right-hand-side and output sites, the kernel took 159 s to compile.


@njit(_nrt=False, fastmath=CONTRACT)
def _forcing_pass(L, t, Q, rl, hist, F):
    road_lanes_of(L, rl, t, F)
    if not any_switched_on(L, Q, LQ_CP + C_ACTIVE):
        return
    tau = Q[LQ_CP + C_TAU]
    hist_eval_lanes(L, hist, t, tau, F, F_YD, 8)
    sincos_rows(L, F, F_YD + 1, F, F_SD, F_CD)
    for l in range(L):
        F[F_TD, l] = t[l] - tau[l]
    road_lanes_of(L, rl, F[F_TD], F[F_RD:F_RD + 4])
    hist_aux_eval_lanes(L, hist, t, tau, F, F_SW, 2)


@njit(inline="always")
def _forcing(L, t, sysl, F):
    """The road now and at t - tau, the delayed car state and its pitch's sin and cos, the delayed switching
    terms."""
    _forcing_pass(L, t, sysl[1], sysl[2], sysl[3], F)


@njit(inline="always", fastmath=CONTRACT)
def _nominal(l, y, ys, F, fs, Q, sth, cth):
    """The nominal car's (x_b'', theta'') at u = 0 without its stops (:func:`common.nominal_accel`), for the
    state y[ys:ys + 8, l] and the road F[fs:fs + 4, l]."""
    ff, fr, nf, nr, vf, vr = car_forces_at(l, y, ys, F, fs, Q, LQ_NOM, sth, cth)
    fh = -(ff + fr) * Q[LQ_NOM + L_IMB, l] - Q[LQ_NOM + P_G, l]
    fp = (ff * Q[LQ_NOM + P_LF, l] - fr * Q[LQ_NOM + P_LR, l]) * cth * Q[LQ_NOM + L_IJ, l]
    return fh, fp


@njit(inline="always", fastmath=CONTRACT)
def _surface(L, y, F, Q):
    """Pass 1: the model terms, S and dS/dt of each channel, the fixed gains (module docstring); the pitch's
    sine and cosine in F[F_STH], F[F_CTH] already there (:func:`_prepare`)."""
    for l in range(L):
        fh, fp = _nominal(l, y, 0, F, 0, Q, F[F_STH, l], F[F_CTH, l])
        fhd, fpd = _nominal(l, F, F_YD, F, F_RD, Q, F[F_SD, l], F[F_CD, l])
        F[F_FN, l] = fh
        F[F_FN + 1, l] = fp
        F[F_FD, l] = fhd
        F[F_FD + 1, l] = fpd
        for c in range(2):
            e = y[c, l] - F[F_YD + c, l]
            ed = y[c + 4, l] - F[F_YD + 4 + c, l]
            S = (Q[LQ_CP + CP_ALPHA + 3 * c, l] * y[8 + c, l] + Q[LQ_CP + CP_ALPHA + 3 * c + 1, l]
                 * (e - Q[LQ_CP + CP_EON + 2 * c, l]) + Q[LQ_CP + CP_ALPHA + 3 * c + 2, l]
                 * (ed - Q[LQ_CP + CP_EON + 2 * c + 1, l]))
            F[F_S + c, l] = S
            F[F_SDOT + c, l] = (S - y[10 + c, l]) / Q[LQ_CP + CP_TAUF, l]
            F[F_K + c, l] = Q[LQ_CP + CP_K + c, l]


@njit(inline="always")
def _needs_pass(L, Q):
    """True if a lane of the block tunes its gain or its nominal car has stops."""
    on = False
    for l in range(L):
        on = on or Q[LQ_CP + CP_MODE, l] == MODE_FUZZY or Q[LQ_NOM + P_STOPS, l] != 0.0
    return on


@njit(inline="always")
def _any_fuzzy(L, Q):
    on = False
    for l in range(L):
        on = on or Q[LQ_CP + CP_MODE, l] == MODE_FUZZY
    return on


@njit(inline="always")
def _inputs(l, c, F, Q):
    """The fuzzy inputs |S| / S_ref, |dS/dt| / Sdot_ref of channel c (unclipped: NaN stays NaN)."""
    return (abs(F[F_S + c, l]) / Q[LQ_CP + CP_SREF + c, l], abs(F[F_SDOT + c, l]) / Q[LQ_CP + CP_SDREF + c, l])


@njit(inline="always")
def _sample(F, w, Q, tab, n, k, l):
    """The aggregated output set at sample k of lane l (:func:`fuzzy.grid_value`, strengths in F[w:w + 5])."""
    return max(max(max(min(F[w, l], Q[tab + k, l]), min(F[w + 1, l], Q[tab + n + k, l])),
                   max(min(F[w + 2, l], Q[tab + 2 * n + k, l]), min(F[w + 3, l], Q[tab + 3 * n + k, l]))),
               min(F[w + 4, l], Q[tab + 4 * n + k, l]))


@njit(inline="always")
def _shared(L, Q):
    """True if every lane of the block has the first member's fuzzy system (:func:`pack`'s last row)."""
    last = Q.shape[0] - 1
    on = True
    for l in range(L):
        on = on and Q[last, l] == 1.0
    return on


@njit(inline="always")
def _tri_select(x, a, b, c):
    """:func:`fuzzy._tri` by selects (both slopes computed, the branch's value chosen): the same values."""
    rise = (x - a) / (b - a)
    fall = (c - x) / (c - b)
    v = rise if x < b else fall
    v = 1.0 if x == b else v
    return 0.0 if (x < a or x > c) else v


@njit(inline="always")
def _strengths_shared(F, Q, c, w):
    """:func:`fuzzy.strengths` of channel c in every lane into F[w:w + 5], the block's one system (lane 0's
    triangles and rules, read once): a vector loop over the lanes, the same operations."""
    off = LQ_CP + CP_FUZZY
    a10, b10, c10 = Q[off, 0], Q[off + 1, 0], Q[off + 2, 0]
    a11, b11, c11 = Q[off + 3, 0], Q[off + 4, 0], Q[off + 5, 0]
    a12, b12, c12 = Q[off + 6, 0], Q[off + 7, 0], Q[off + 8, 0]
    a20, b20, c20 = Q[off + 9, 0], Q[off + 10, 0], Q[off + 11, 0]
    a21, b21, c21 = Q[off + 12, 0], Q[off + 13, 0], Q[off + 14, 0]
    a22, b22, c22 = Q[off + 15, 0], Q[off + 16, 0], Q[off + 17, 0]
    ru = off + fuzzy.F_RULES
    r00, r01, r02 = Q[ru, 0], Q[ru + 1, 0], Q[ru + 2, 0]
    r10, r11, r12 = Q[ru + 3, 0], Q[ru + 4, 0], Q[ru + 5, 0]
    r20, r21, r22 = Q[ru + 6, 0], Q[ru + 7, 0], Q[ru + 8, 0]
    S, SD = F[F_S + c], F[F_SDOT + c]
    SR, SDR = Q[LQ_CP + CP_SREF + c], Q[LQ_CP + CP_SDREF + c]
    W0, W1, W2, W3, W4 = F[w], F[w + 1], F[w + 2], F[w + 3], F[w + 4]
    for l in range(F.shape[1]):  # to the lane count as a run-time value (the loop vectoriser takes it)
        x1 = min(max(abs(S[l]) / SR[l], 0.0), 1.0)
        x2 = min(max(abs(SD[l]) / SDR[l], 0.0), 1.0)
        m10, m11, m12 = _tri_select(x1, a10, b10, c10), _tri_select(x1, a11, b11, c11), _tri_select(x1, a12, b12, c12)
        m20, m21, m22 = _tri_select(x2, a20, b20, c20), _tri_select(x2, a21, b21, c21), _tri_select(x2, a22, b22, c22)
        w0 = w1 = w2 = w3 = w4 = 0.0
        for i in range(3):
            a = m10 if i == 0 else (m11 if i == 1 else m12)
            for j in range(3):
                b = m20 if j == 0 else (m21 if j == 1 else m22)
                r = ((r00 if j == 0 else (r01 if j == 1 else r02)) if i == 0 else
                     ((r10 if j == 0 else (r11 if j == 1 else r12)) if i == 1 else
                      (r20 if j == 0 else (r21 if j == 1 else r22))))
                v = min(a, b)
                w0 = max(w0, v) if r == 0.0 else w0
                w1 = max(w1, v) if r == 1.0 else w1
                w2 = max(w2, v) if r == 2.0 else w2
                w3 = max(w3, v) if r == 3.0 else w3
                w4 = max(w4, v) if not (r == 0.0 or r == 1.0 or r == 2.0 or r == 3.0) else w4
        W0[l] = w0
        W1[l] = w1
        W2[l] = w2
        W3[l] = w3
        W4[l] = w4


@njit(inline="always")
def _grid_shared(F, Q, c, w, a):
    """The grid sums of channel c with the block's one system: each sample's five table values read once for
    the whole block, a vector loop over the lanes per sample, over the union of the lanes' active supports
    only (elsewhere every y_k is exactly 0, so the sums are the same bits); partial sum k mod 4 as in
    :func:`fuzzy.infer`."""
    off = LQ_CP + CP_FUZZY
    n = int(Q[off + fuzzy.F_N, 0])
    tab = off + fuzzy.F_TABLE
    ramp = tab + 5 * n
    m4 = n - n % 4
    o = off + fuzzy.F_OUT
    for r in range(8):
        R = F[a + r]
        for l in range(F.shape[1]):
            R[l] = 0.0
    lo = 2.0
    hi = -1.0
    for q in range(5):
        Wq = F[w + q]
        on = False
        for l in range(F.shape[1]):
            on = on or Wq[l] > 0.0
        if on:
            lo = min(lo, Q[o + 3 * q, 0])
            hi = max(hi, Q[o + 3 * q + 2, 0])
    if hi < lo:  # no rule fires in any lane
        return
    klo = max(int(lo * (n - 1)) - 1, 0)
    kend = min(int(hi * (n - 1)) + 2, n)
    W0, W1, W2, W3, W4 = F[w], F[w + 1], F[w + 2], F[w + 3], F[w + 4]
    for k in range(klo, kend):
        j = k & 3 if k < m4 else 0
        t0, t1, t2 = Q[tab + k, 0], Q[tab + n + k, 0], Q[tab + 2 * n + k, 0]
        t3, t4, rk = Q[tab + 3 * n + k, 0], Q[tab + 4 * n + k, 0], Q[ramp + k, 0]
        A = F[a + j]
        B = F[a + 4 + j]
        for l in range(F.shape[1]):
            y = max(max(max(min(W0[l], t0), min(W1[l], t1)), max(min(W2[l], t2), min(W3[l], t3))), min(W4[l], t4))
            A[l] += y
            B[l] += rk * y


@njit(inline="always")
def _fuzzy_channel(L, F, Q, c):
    """:func:`_fuzzy_grid` of channel c (a constant at each call: every row below is a fixed offset, which lets
    the lane loops vectorise without run-time overlap checks)."""
    w = F_W + 5 * c
    a = F_A + 8 * c
    if _shared(L, Q):
        _strengths_shared(F, Q, c, w)
        _grid_shared(F, Q, c, w, a)
        return
    off = LQ_CP + CP_FUZZY
    n = int(Q[off + fuzzy.F_N, 0])  # the universe is one size for the whole ensemble (the loops' shapes agree)
    tab = off + fuzzy.F_TABLE
    ramp = tab + 5 * n
    m4 = n - n % 4
    for l in range(L):
        x1, x2 = _inputs(l, c, F, Q)
        w0, w1, w2, w3, w4 = fuzzy.strengths(min(max(x1, 0.0), 1.0), min(max(x2, 0.0), 1.0), Q[:, l], off)
        F[w, l] = w0
        F[w + 1, l] = w1
        F[w + 2, l] = w2
        F[w + 3, l] = w3
        F[w + 4, l] = w4
        for r in range(8):
            F[a + r, l] = 0.0
    for k in range(0, m4, 4):  # the partial sums by k mod 4, in the scalar inference's order
        for l in range(L):
            y0 = _sample(F, w, Q, tab, n, k, l)
            y1 = _sample(F, w, Q, tab, n, k + 1, l)
            y2 = _sample(F, w, Q, tab, n, k + 2, l)
            y3 = _sample(F, w, Q, tab, n, k + 3, l)
            F[a, l] += y0
            F[a + 1, l] += y1
            F[a + 2, l] += y2
            F[a + 3, l] += y3
            F[a + 4, l] += Q[ramp + k, l] * y0
            F[a + 5, l] += Q[ramp + k + 1, l] * y1
            F[a + 6, l] += Q[ramp + k + 2, l] * y2
            F[a + 7, l] += Q[ramp + k + 3, l] * y3
    for k in range(m4, n):
        for l in range(L):
            y0 = _sample(F, w, Q, tab, n, k, l)
            F[a, l] += y0
            F[a + 4, l] += Q[ramp + k, l] * y0


@njit(inline="always")
def _fuzzy_grid(L, F, Q):
    """The fuzzy tuner's inference up to its grid sums, both channels, as vector loops over the lanes: the rule
    strengths (:func:`fuzzy.strengths`) and the partial sums of y_k and k y_k, over the whole output universe
    lane by lane, or over the union of the lanes' active supports in a block with one system
    (:func:`_grid_shared`).  :func:`fuzzy.infer` sums over each lane's own active supports; the other samples
    are exactly 0, so the sums are the same bits.  No FMA contraction (``fastmath`` off): the scalar
    inference's operations."""
    _fuzzy_channel(L, F, Q, 0)
    _fuzzy_channel(L, F, Q, 1)


@njit(_nrt=False, forceinline=False)
def _gain_pass(L, y, F, Q):
    """Pass 2, lane by lane: the nominal car's stop forces added to its model terms, and the fuzzy gain
    K = K_min + (K_max - K_min) infer(|S| / S_ref, |dS/dt| / Sdot_ref) (the scalar law's operations).  Out of
    line (module comment above)."""
    for l in range(L):
        if Q[LQ_NOM + P_STOPS, l] != 0.0:
            p = Q[LQ_NOM:, l]
            for which in range(2):
                ys = 0 if which == 0 else F_YD
                z = y if which == 0 else F
                sth = F[F_STH, l] if which == 0 else F[F_SD, l]
                cth = F[F_CTH, l] if which == 0 else F[F_CD, l]
                sf = stop_value(z[ys, l] - z[ys + 2, l] - p[P_LF] * sth,
                                z[ys + 4, l] - z[ys + 6, l] - p[P_LF] * cth * z[ys + 5, l], p)
                sr = stop_value(z[ys, l] - z[ys + 3, l] + p[P_LR] * sth,
                                z[ys + 4, l] - z[ys + 7, l] + p[P_LR] * cth * z[ys + 5, l], p)
                r = F_FN if which == 0 else F_FD
                F[r, l] -= (sf + sr) * p[L_IMB]
                F[r + 1, l] += (sf * p[P_LF] - sr * p[P_LR]) * cth * p[L_IJ]
        if Q[LQ_CP + CP_MODE, l] == MODE_FUZZY:  # the centroid from the grid sums (_fuzzy_grid)
            cp = Q[LQ_CP:, l]
            last = Q.shape[0] - 1
            fzs = Q[LQ_CP:, 0] if Q[last, l] == 1.0 and Q[last, 0] == 1.0 else cp  # one system: read lane 0's
            for c in range(2):
                x1, x2 = _inputs(l, c, F, Q)
                w = F_W + 5 * c
                a = F_A + 8 * c
                if not (x1 == x1 and x2 == x2):
                    out = np.nan
                elif F[w, l] == 0.0 and F[w + 1, l] == 0.0 and F[w + 2, l] == 0.0 and F[w + 3, l] == 0.0 \
                        and F[w + 4, l] == 0.0:
                    out = 0.0  # no rule fires
                else:
                    out = fuzzy.centroid(fzs, CP_FUZZY, F[w, l], F[w + 1, l], F[w + 2, l], F[w + 3, l], F[w + 4, l],
                                         F[a, l], F[a + 1, l], F[a + 2, l], F[a + 3, l], F[a + 4, l], F[a + 5, l],
                                         F[a + 6, l], F[a + 7, l], F[F_X:F_X + 10, l])
                kmin = cp[CP_KMIN + c]
                K = cp[CP_K + c]
                F[F_K + c, l] = kmin + (K - kmin) * out


@njit(inline="always", fastmath=CONTRACT)
def _channel(l, c, y, F, Q, mode):
    """Channel c's commanded acceleration, dz (the integral's and the filter's derivatives), S, K and the
    switching term K sw / a_3 (:func:`sliding_delayed.law`)."""
    a1 = Q[LQ_CP + CP_ALPHA + 3 * c, l]
    a2 = Q[LQ_CP + CP_ALPHA + 3 * c + 1, l]
    a3 = Q[LQ_CP + CP_ALPHA + 3 * c + 2, l]
    e = y[c, l] - F[F_YD + c, l]
    ed = y[c + 4, l] - F[F_YD + 4 + c, l]
    S = F[F_S + c, l]
    K = F[F_K + c, l]
    phi = Q[LQ_CP + CP_PHI + c, l]
    layer = phi > 0.0 and (mode == MODE_FUZZY or mode == MODE_LAYER)
    sgn = 1.0 if S > 0.0 else (-1.0 if S < 0.0 else 0.0)
    sw = min(max(S / phi, -1.0), 1.0) if layer else sgn
    a = Q[LQ_CP + CP_MODEL, l] * (F[F_FD + c, l] - F[F_FN + c, l]) - (a1 * e + a2 * ed + K * sw) / a3
    R = Q[LQ_CP + CP_UDELAY, l]
    a = a - R * F[F_SW + c, l] if R != 0.0 else a
    dz = e - Q[LQ_CP + CP_WASH, l] * y[8 + c, l]
    sdot = F[F_SDOT + c, l] if mode == MODE_FUZZY else 0.0
    return a, dz, sdot, S, K, K * sw / a3


@njit(inline="always", fastmath=CONTRACT)
def _law(l, y, F, Q):
    """Lane l's law and actuator: commanded (u_f, u_r), applied (a_f, a_r) [N], the own states' derivatives,
    and the channels S, K, switching term of heave and pitch (0 before the switch-on, as the scalar law)."""
    on = Q[LQ_CP + C_ACTIVE, l] != 0.0
    mode = Q[LQ_CP + CP_MODE, l]
    ah, dz0, dz2, S0, K0, w0 = _channel(l, 0, y, F, Q, mode)
    ap, dz1, dz3, S1, K1, w1 = _channel(l, 1, y, F, Q, mode)
    # forces_for on the nominal car: u_f + u_r = m_b a_h, (-u_f l_f + u_r l_r) cos(theta) = J a_p
    lf = Q[LQ_NOM + P_LF, l]
    lr = Q[LQ_NOM + P_LR, l]
    cth = max(F[F_CTH, l], 0.05)
    fz = Q[LQ_NOM + P_MB, l] * ah
    my = Q[LQ_NOM + P_J, l] * ap / cth
    ur = (lf * fz + my) / (lf + lr)
    uf = fz - ur
    uf = uf if on else 0.0
    ur = ur if on else 0.0
    fmax = Q[LQ_CP + C_FMAX, l]
    af = min(max(uf, -fmax), fmax) if fmax > 0.0 else uf
    ar = min(max(ur, -fmax), fmax) if fmax > 0.0 else ur
    z = 0.0
    return (uf, ur, af, ar, dz0 if on else z, dz1 if on else z, dz2 if on else z, dz3 if on else z,
            S0 if on else z, S1 if on else z, K0 if on else z, K1 if on else z, w0 if on else z, w1 if on else z)


@njit(inline="always", fastmath=CONTRACT)
def _prepare(L, y, F, Q):
    """The pitch's sine and cosine; once the law is on in a lane of the block, its terms (passes 1 and 2)."""
    sincos_rows(L, y, 1, F, F_STH, F_CTH)
    if not any_switched_on(L, Q, LQ_CP + C_ACTIVE):
        return
    _surface(L, y, F, Q)
    if _any_fuzzy(L, Q):
        _fuzzy_grid(L, F, Q)
    if _needs_pass(L, Q):
        _gain_pass(L, y, F, Q)


@njit(_nrt=False, fastmath=CONTRACT)
def _rhs_pass(L, y, F, Q, k):
    _prepare(L, y, F, Q)
    for l in range(L):
        uf, ur, af, ar, dz0, dz1, dz2, dz3, S0, S1, K0, K1, w0, w1 = _law(l, y, F, Q)
        car_lane(l, y, F, Q, F[F_STH, l], F[F_CTH, l], af, ar, k)
        k[8, l] = dz0
        k[9, l] = dz1
        k[10, l] = dz2
        k[11, l] = dz3
    if stops_in_lanes(L, Q):
        stop_pass_lanes(L, y, Q, k)


@njit(inline="always")
def _rhs(L, t, y, F, sysl, k):
    _rhs_pass(L, y, F, sysl[1], k)


@njit(_nrt=False, fastmath=CONTRACT)
def _aux_pass(L, y, F, Q, a):
    _prepare(L, y, F, Q)
    for l in range(L):
        uf, ur, af, ar, dz0, dz1, dz2, dz3, S0, S1, K0, K1, w0, w1 = _law(l, y, F, Q)
        a[0, l] = w0
        a[1, l] = w1


@njit(inline="always")
def _aux(L, t, y, F, sysl, a):
    """The switching terms K sw / a_3 (heave, pitch) at an accepted point: the history's auxiliary channels."""
    _aux_pass(L, y, F, sysl[1], a)


@njit(_nrt=False, fastmath=CONTRACT)
def _outputs_pass(L, y, F, Q, o):
    _prepare(L, y, F, Q)
    for l in range(L):
        uf, ur, af, ar, dz0, dz1, dz2, dz3, S0, S1, K0, K1, w0, w1 = _law(l, y, F, Q)
        car_outputs_lane(l, y, F, Q, F[F_STH, l], F[F_CTH, l], af, ar, o)
        o[O_AUX, l] = S0
        o[O_AUX + 1, l] = S1
        o[O_AUX + 2, l] = K0
        o[O_AUX + 3, l] = K1
        o[O_AUX + 4, l] = w0
        o[O_AUX + 5, l] = w1
        o[O_UCMD, l] = uf
        o[O_UCMD + 1, l] = ur
        for m in range(4):
            o[O_STOPS + m, l] = 0.0
    if stops_in_lanes(L, Q):
        _stop_outputs_loop(L, y, Q, o)


@njit(inline="always")
def _outputs(L, t, y, F, sysl, o):
    """The closed loop's outputs (:data:`ridechaos.control.common.CL_OUTPUT_NAMES`) in every lane."""
    _outputs_pass(L, y, F, sysl[1], o)


def lane_system(system):
    """Register the lane form of a sliding law's closed loop ``system`` (the controllers' ``lane_system`` hook)."""
    return register_lanes(system, N_STATES, N_FORCING, _forcing, _rhs, _outputs, pack, delay=True, n_aux=2,
                          aux=_aux)
