"""A 7-DOF nonlinear full car: the half car's laws at four corners, with body roll and left/right tracks.

State (SI, from the static equilibrium on a flat road), 14 entries:
``[x_b, theta, phi, x_fl, x_fr, x_rl, x_rr, v_b, omega, omega_phi, v_fl, v_fr, v_rl, v_rr]``
(heave, pitch, roll positive with the left side up; wheel heave).  Corner c at longitudinal arm
l_c (+l_f front, -l_r rear, as the half car's geometry) and side s_c = +1 left, -1 right at half track
b_c (``fullcar.track_front`` / 2, ``track_rear`` / 2):

    X_c = X_s + x_b - x_c - l_c sin(theta) + s_c b_c sin(phi)
    V_c = v_b - v_c - l_c cos(theta) omega + s_c b_c cos(phi) omega_phi

Each corner carries half of the half car's axle: spring, cubic spring, damper, cubic damper, bump and
rebound stops (``[stops]``), wheel mass and tire laws all halved (so the static deflections are the half car's), forces as in
:mod:`ridechaos.models.halfcar` (tension positive; unilateral tire contact), actuators u_c between body
and wheel:

    m_b x_b''      = -sum (F_c - u_c) - m_b g
    J theta''      = sum (F_c - u_c) l_c cos(theta)
    I_x phi''      = -sum (F_c - u_c) s_c b_c cos(phi)
    (m_w / 2) x_c'' = F_c - u_c + N_c - (m_w / 2) g

The left track is the configured road; the right track is the same road shifted by
``fullcar.track_phase`` (a fraction phase / 2 pi of the forcing period; periodic roads only).  With
equal tracks and u_fl = u_fr, u_rl = u_rr the roll stays 0 and heave, pitch and each side's wheels obey
the half car with u_f = 2 u_fl (tests/test_fullcar.py).  The track widths (1.52 m) and the roll
inertia (460 kg m^2) are assumptions of the order of a mid-size saloon of this mass: the paper gives none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..config import Config, ConfigError
from ..integrate.lanes import CONTRACT, register_lanes, road_lanes_of
from ..integrate.plugins import register_system
from ..integrate.vecmath import sincos_near, sincos_rows
from ..roads import Road, make_road, road_eval
from . import halfcar as hc

__all__ = ["FullCar", "STATE_NAMES", "STATE_UNITS", "OUTPUT_NAMES", "OUTPUT_UNITS", "rhs_actuated", "PASSIVE",
           "FREE", "side_projection", "outputs_actuated", "track_shift",
           "axle_view"]

STATE_NAMES = ("x_b", "theta", "phi", "x_fl", "x_fr", "x_rl", "x_rr", "v_b", "omega", "omega_phi", "v_fl", "v_fr",
               "v_rl", "v_rr")
STATE_UNITS = ("m", "rad", "rad", "m", "m", "m", "m", "m/s", "rad/s", "rad/s", "m/s", "m/s", "m/s", "m/s")
#: The corners, in the order of the wheel states and of every per-corner output.
CORNERS = ("fl", "fr", "rl", "rr")
_OUTPUTS = (("road", "m"), ("u", "N"), ("tire_force", "N"), ("suspension_deflection", "m"),
            ("jounce_stop_force", "N"), ("rebound_stop_force", "N"))
#: The derived channels, per corner (the half car's :data:`ridechaos.models.halfcar.OUTPUT_NAMES` with
#: ``_f``/``_r`` replaced by the four corners): the road under the corner, the actuator force, the tire
#: contact force (upward on the wheel; a corner carries half an axle), the suspension deflection from static
#: (extension positive) and the stop force magnitudes (the corner's half of the axle's stops).
OUTPUT_NAMES = tuple(f"{q}_{c}" for q, _ in _OUTPUTS for c in CORNERS)
OUTPUT_UNITS = tuple(u for _, u in _OUTPUTS for _ in CORNERS)

# extra packed parameters after the half car's p: half tracks, roll inertia, right-track time shift
Q_BF, Q_BR, Q_IX, Q_SHIFT, Q_SIZE = range(hc.P_SIZE, hc.P_SIZE + 5)


@njit(inline="always")
def _corner(p, y, fr_idx, left, zr, dzr, sth, cth, sph, cph):
    """Suspension force F (tension +), tire force N (up +) at one corner; fr_idx 0 front, 1 rear; sth, cth,
    sph, cph the sine and cosine of the pitch y[1] and of the roll y[2]."""
    s = 1.0 if left else -1.0
    if fr_idx == 0:
        l = p[hc.P_LF]
        b = p[Q_BF]
        k, k3, c, c3 = p[hc.P_KF2], p[hc.P_KF2C], p[hc.P_CF2], p[hc.P_CF2C]
        kt, kt3, ct = p[hc.P_KF1], p[hc.P_KF1C], p[hc.P_CF1]
        xs, zs = p[hc.P_XSF], p[hc.P_ZSF]
        iw = 3 if left else 4
    else:
        l = -p[hc.P_LR]
        b = p[Q_BR]
        k, k3, c, c3 = p[hc.P_KR2], p[hc.P_KR2C], p[hc.P_CR2], p[hc.P_CR2C]
        kt, kt3, ct = p[hc.P_KR1], p[hc.P_KR1C], p[hc.P_CR1]
        xs, zs = p[hc.P_XSR], p[hc.P_ZSR]
        iw = 5 if left else 6
    X = xs + y[0] - y[iw] - l * sth + s * b * sph
    V = y[7] - y[iw + 7] - l * cth * y[8] + s * b * cph * y[9]
    F = 0.5 * ((k + k3 * X * X) * X + (c + c3 * V * V) * V)
    if p[hc.P_STOPS] != 0.0:  # each corner carries half of the axle's bump and rebound stops
        F += 0.5 * hc.stop_value(X - xs, V, p)
    zeta = zs + y[iw] - zr
    N = -0.5 * ((kt + kt3 * zeta * zeta) * zeta + ct * (y[iw + 7] - dzr))
    N = max(N, p[hc.P_NMIN])
    return F, N, l, s * b, X, V


@njit(inline="always")
def rhs_actuated(t, y, p, rp, u, out):
    """dy/dt of the full car with corner forces u = (u_fl, u_fr, u_rl, u_rr) [N]."""
    zfL, zrL, dzfL, dzrL = road_eval(t, rp)
    zfR, zrR, dzfR, dzrR = road_eval(t - p[Q_SHIFT], rp)
    sth = math.sin(y[1])
    cth = math.cos(y[1])
    sph = math.sin(y[2])
    cph = math.cos(y[2])
    g = p[hc.P_G]
    fz = 0.0
    my = 0.0
    mx = 0.0
    for i in range(14):
        out[i] = 0.0
    for m in range(7):
        out[m] = y[m + 7]
    for c in range(4):
        fr_idx = 0 if c < 2 else 1
        left = c % 2 == 0
        if fr_idx == 0:
            zr_, dz_ = (zfL, dzfL) if left else (zfR, dzfR)
            mw = 0.5 * p[hc.P_MF]
        else:
            zr_, dz_ = (zrL, dzrL) if left else (zrR, dzrR)
            mw = 0.5 * p[hc.P_MR]
        F, N, l, sb, X, V = _corner(p, y, fr_idx, left, zr_, dz_, sth, cth, sph, cph)
        a = F - u[c]
        fz -= a
        my += a * l * cth
        mx -= a * sb * cph
        out[10 + c] = (a + N) / mw - g
    out[7] = fz / p[hc.P_MB] - g
    out[8] = my / p[hc.P_J]
    out[9] = mx / p[Q_IX]


@njit(inline="always")
def outputs_actuated(t, y, p, rp, u, out):
    """The derived channels :data:`OUTPUT_NAMES` at (t, y) with corner forces u (4,) [N] into out (24,)."""
    zfL, zrL, dzfL, dzrL = road_eval(t, rp)
    zfR, zrR, dzfR, dzrR = road_eval(t - p[Q_SHIFT], rp)
    sth = math.sin(y[1])
    cth = math.cos(y[1])
    sph = math.sin(y[2])
    cph = math.cos(y[2])
    for c in range(4):
        fr_idx = 0 if c < 2 else 1
        left = c % 2 == 0
        if fr_idx == 0:
            zr_, dz_ = (zfL, dzfL) if left else (zfR, dzfR)
            xs = p[hc.P_XSF]
        else:
            zr_, dz_ = (zrL, dzrL) if left else (zrR, dzrR)
            xs = p[hc.P_XSR]
        F, N, l, sb, X, V = _corner(p, y, fr_idx, left, zr_, dz_, sth, cth, sph, cph)
        out[c] = zr_
        out[4 + c] = u[c]
        out[8 + c] = N
        out[12 + c] = X - xs
        st = 0.5 * hc.stop_value(X - xs, V, p) if p[hc.P_STOPS] != 0.0 else 0.0
        out[16 + c] = -st if st < 0.0 else 0.0  # no -0.0: off the stops the channels are exactly +0
        out[20 + c] = st if st > 0.0 else 0.0


@njit(inline="always")
def rhs(t, y, system, out):
    """Passive full car; ``system = (tag, p, rp, u)`` with u (4,) constant corner forces."""
    rhs_actuated(t, y, system[1], system[2], system[3], out)


@njit(inline="always")
def outputs(t, y, system, out):
    """:data:`OUTPUT_NAMES` of the passive full car; ``system = (tag, p, rp, u)``."""
    outputs_actuated(t, y, system[1], system[2], system[3], out)


PASSIVE = register_system("fullcar_passive", rhs, outputs, n_outputs=len(OUTPUT_NAMES))

_NO_FORCES = (0.0, 0.0, 0.0, 0.0)


@njit(inline="always")
def rhs_free(t, y, system, out):
    """The passive full car as the ensembles pack it: ``system = (tag, p, rp)``, no corner forces."""
    rhs_actuated(t, y, system[1], system[2], _NO_FORCES, out)


@njit(inline="always")
def outputs_free(t, y, system, out):
    outputs_actuated(t, y, system[1], system[2], _NO_FORCES, out)


#: The passive full car of the ensembles (maps, exponents): the half car's ``(tag, p, rp)`` layout.
FREE = register_system("fullcar", rhs_free, outputs_free, n_outputs=len(OUTPUT_NAMES))


# --- the passive full car in SIMD lanes (ridechaos.integrate.lanes), the layout of FREE ---------------------
# Lane parameter rows: p's rows, then the reciprocals 1/m_b, 1/J, 1/I_x, 2/m_f, 2/m_r (a corner's wheel mass is
# half an axle's).  The forcing rows: the left track's road (z_f, z_r, dz_f/dt, dz_r/dt) in F[0:4], the right
# track's (at t - shift) in F[4:8], the right track's times in F[8].
L_IMB, L_IJ, L_IIX, L_IMF, L_IMR = Q_SIZE, Q_SIZE + 1, Q_SIZE + 2, Q_SIZE + 3, Q_SIZE + 4
N_LANE_FORCING = 9


def pack_lanes(P: np.ndarray) -> np.ndarray:
    """Lane rows of members' packed parameters P (N, Q_SIZE): P and the reciprocal inertias (N, Q_SIZE + 5)."""
    return np.concatenate([P, 1.0 / P[:, [hc.P_MB, hc.P_J, Q_IX]], 2.0 / P[:, [hc.P_MF, hc.P_MR]]], axis=1)


@njit(inline="always", fastmath=CONTRACT)
def forcing_lanes(L, t, sysl, F):
    """Both tracks' roads of every lane at its time (the right one at t - shift, as :func:`rhs_actuated`)."""
    Q = sysl[1]
    road_lanes_of(L, sysl[2], t, F)
    for l in range(L):
        F[8, l] = t[l] - Q[Q_SHIFT, l]
    road_lanes_of(L, sysl[2], F[8], F[4:])


@njit(inline="always", fastmath=CONTRACT)
def _corner_lane(l, y, Q, iw, arm, sb, k, k3, c, c3, kt, kt3, ct, xs, zs, zr, dzr, sth, cth, sph, cph):
    """Lane l's corner: its suspension force without the stops (tension +, the corner's half) and its tire
    force (:func:`_corner`), for the wheel state iw, arm l_c [m] and signed half track s_c b_c [m]."""
    X = Q[xs, l] + y[0, l] - y[iw, l] - arm * sth + sb * sph
    V = y[7, l] - y[iw + 7, l] - arm * cth * y[8, l] + sb * cph * y[9, l]
    F = 0.5 * ((Q[k, l] + Q[k3, l] * X * X) * X + (Q[c, l] + Q[c3, l] * V * V) * V)
    zeta = Q[zs, l] + y[iw, l] - zr
    N = -0.5 * ((Q[kt, l] + Q[kt3, l] * zeta * zeta) * zeta + Q[ct, l] * (y[iw + 7, l] - dzr))
    return F, max(N, Q[hc.P_NMIN, l])


@njit(inline="always", fastmath=CONTRACT)
def _front(l, y, Q, iw, sb, zr, dzr, sth, cth, sph, cph):
    return _corner_lane(l, y, Q, iw, Q[hc.P_LF, l], sb, hc.P_KF2, hc.P_KF2C, hc.P_CF2, hc.P_CF2C, hc.P_KF1,
                        hc.P_KF1C, hc.P_CF1, hc.P_XSF, hc.P_ZSF, zr, dzr, sth, cth, sph, cph)


@njit(inline="always", fastmath=CONTRACT)
def _rear(l, y, Q, iw, sb, zr, dzr, sth, cth, sph, cph):
    return _corner_lane(l, y, Q, iw, -Q[hc.P_LR, l], sb, hc.P_KR2, hc.P_KR2C, hc.P_CR2, hc.P_CR2C, hc.P_KR1,
                        hc.P_KR1C, hc.P_CR1, hc.P_XSR, hc.P_ZSR, zr, dzr, sth, cth, sph, cph)


@njit(inline="always", fastmath=CONTRACT)
def rhs_lanes(L, t, y, F, sysl, k):
    """dy/dt of the passive full car (:func:`rhs_free`) in every lane: sin and cos of pitch and roll by the
    inline :func:`~ridechaos.integrate.vecmath.sincos_rows`, reciprocal inertias; the stops in a second,
    per-lane pass taken only by a block with a member whose stops are enabled (as the half car's lanes)."""
    Q = sysl[1]
    sincos_rows(L, y, 1, k, 0, 1)  # held in k[0:4] until the velocities are written there
    sincos_rows(L, y, 2, k, 2, 3)
    for l in range(L):
        sth, cth, sph, cph = k[0, l], k[1, l], k[2, l], k[3, l]
        bf = Q[Q_BF, l]
        br = Q[Q_BR, l]
        lf = Q[hc.P_LF, l]
        lr = -Q[hc.P_LR, l]
        f0, n0 = _front(l, y, Q, 3, bf, F[0, l], F[2, l], sth, cth, sph, cph)
        f1, n1 = _front(l, y, Q, 4, -bf, F[4, l], F[6, l], sth, cth, sph, cph)
        f2, n2 = _rear(l, y, Q, 5, br, F[1, l], F[3, l], sth, cth, sph, cph)
        f3, n3 = _rear(l, y, Q, 6, -br, F[5, l], F[7, l], sth, cth, sph, cph)
        g = Q[hc.P_G, l]
        for m in range(7):
            k[m, l] = y[m + 7, l]
        k[7, l] = -(f0 + f1 + f2 + f3) * Q[L_IMB, l] - g
        k[8, l] = ((f0 + f1) * lf + (f2 + f3) * lr) * cth * Q[L_IJ, l]
        k[9, l] = -((f0 - f1) * bf + (f2 - f3) * br) * cph * Q[L_IIX, l]
        k[10, l] = (f0 + n0) * Q[L_IMF, l] - g
        k[11, l] = (f1 + n1) * Q[L_IMF, l] - g
        k[12, l] = (f2 + n2) * Q[L_IMR, l] - g
        k[13, l] = (f3 + n3) * Q[L_IMR, l] - g
    if hc.stops_in_lanes(L, Q):
        stop_pass_lanes(L, y, Q, k)


@njit(inline="always")
def _stop_corner(y, p, iw, arm, sb, sth, cth, sph, cph):
    """One corner's stop force [N] (half its axle's, tension +) for the wheel state iw, arm l_c, s_c b_c."""
    d = y[0] - y[iw] - arm * sth + sb * sph
    v = y[7] - y[iw + 7] - arm * cth * y[8] + sb * cph * y[9]
    return 0.5 * hc.stop_value(d, v, p)


@njit(inline="always")
def _stop_corners(y, p):
    """The four corners' stop forces [N] of one lane's state y (14,) and parameters p, and cos(theta),
    cos(phi)."""
    sth, cth = sincos_near(y[1])
    sph, cph = sincos_near(y[2])
    lf, lr, bf, br = p[hc.P_LF], -p[hc.P_LR], p[Q_BF], p[Q_BR]
    return (_stop_corner(y, p, 3, lf, bf, sth, cth, sph, cph), _stop_corner(y, p, 4, lf, -bf, sth, cth, sph, cph),
            _stop_corner(y, p, 5, lr, br, sth, cth, sph, cph), _stop_corner(y, p, 6, lr, -br, sth, cth, sph, cph),
            cth, cph)


@njit(_nrt=False, fastmath=CONTRACT)
def stop_pass_lanes(L, y, Q, k):
    """The stop forces' share of the accelerations, lane by lane (inlined into the lane kernels, as the half
    car's: it leaves ``forceinline`` unset)."""
    for l in range(L):
        if Q[hc.P_STOPS, l] != 0.0:
            p = Q[:, l]
            s0, s1, s2, s3, cth, cph = _stop_corners(y[:, l], p)
            bf, br = p[Q_BF], p[Q_BR]
            k[7, l] -= (s0 + s1 + s2 + s3) * p[L_IMB]
            k[8, l] += ((s0 + s1) * p[hc.P_LF] - (s2 + s3) * p[hc.P_LR]) * cth * p[L_IJ]
            k[9, l] -= ((s0 - s1) * bf + (s2 - s3) * br) * cph * p[L_IIX]
            k[10, l] += s0 * p[L_IMF]
            k[11, l] += s1 * p[L_IMF]
            k[12, l] += s2 * p[L_IMR]
            k[13, l] += s3 * p[L_IMR]


@njit(inline="always", fastmath=CONTRACT)
def outputs_lanes(L, t, y, F, sysl, o):
    """:data:`OUTPUT_NAMES` (:func:`outputs_free`) in every lane."""
    Q = sysl[1]
    sincos_rows(L, y, 1, o, 4, 5)  # held in the (zero) actuator rows until they are written
    sincos_rows(L, y, 2, o, 6, 7)
    for l in range(L):
        sth, cth, sph, cph = o[4, l], o[5, l], o[6, l], o[7, l]
        bf = Q[Q_BF, l]
        br = Q[Q_BR, l]
        f0, n0 = _front(l, y, Q, 3, bf, F[0, l], F[2, l], sth, cth, sph, cph)
        f1, n1 = _front(l, y, Q, 4, -bf, F[4, l], F[6, l], sth, cth, sph, cph)
        f2, n2 = _rear(l, y, Q, 5, br, F[1, l], F[3, l], sth, cth, sph, cph)
        f3, n3 = _rear(l, y, Q, 6, -br, F[5, l], F[7, l], sth, cth, sph, cph)
        lf = Q[hc.P_LF, l]
        lr = Q[hc.P_LR, l]
        o[0, l] = F[0, l]
        o[1, l] = F[4, l]
        o[2, l] = F[1, l]
        o[3, l] = F[5, l]
        o[8, l] = n0
        o[9, l] = n1
        o[10, l] = n2
        o[11, l] = n3
        o[12, l] = y[0, l] - y[3, l] - lf * sth + bf * sph
        o[13, l] = y[0, l] - y[4, l] - lf * sth - bf * sph
        o[14, l] = y[0, l] - y[5, l] + lr * sth + br * sph
        o[15, l] = y[0, l] - y[6, l] + lr * sth - br * sph
        for m in range(4, 8):
            o[m, l] = 0.0
        for m in range(16, 24):
            o[m, l] = 0.0
    if hc.stops_in_lanes(L, Q):
        _stop_outputs_lanes(L, y, Q, o)


@njit(_nrt=False)
def _stop_outputs_lanes(L, y, Q, o):
    """The stop force magnitudes (:func:`outputs_actuated`) lane by lane (inlined into the lane kernels, as the
    half car's)."""
    for l in range(L):
        if Q[hc.P_STOPS, l] != 0.0:
            s0, s1, s2, s3, cth, cph = _stop_corners(y[:, l], Q[:, l])
            for c, st in enumerate((s0, s1, s2, s3)):
                o[16 + c, l] = -st if st < 0.0 else 0.0
                o[20 + c, l] = st if st > 0.0 else 0.0


LANES = register_lanes(FREE, 14, N_LANE_FORCING, forcing_lanes, rhs_lanes, outputs_lanes, pack_lanes)


@njit(inline="always")
def side_projection(y, p, left, out):
    """The half-car state (8,) one side sees: body heave and rate at the side's track line, pitch, its wheels."""
    s = 1.0 if left else -1.0
    b = 0.5 * (p[Q_BF] + p[Q_BR])
    out[0] = y[0] + s * b * math.sin(y[2])
    out[1] = y[1]
    out[2] = y[3] if left else y[4]
    out[3] = y[5] if left else y[6]
    out[4] = y[7] + s * b * math.cos(y[2]) * y[9]
    out[5] = y[8]
    out[6] = y[10] if left else y[11]
    out[7] = y[12] if left else y[13]


@njit(cache=True)
def _eval(system, t, y, out):
    rhs(t, y, system, out)


def axle_view(names: tuple, max_abs: np.ndarray, nonpositive: np.ndarray | None):
    """A full-car ensemble's window figures as the half car's axles see them, for the validity limits and the
    map quantities (:func:`ridechaos.studies.maps.point_quantities`): the states as they are, then each of the
    half car's :data:`ridechaos.models.halfcar.OUTPUT_NAMES` from the axle's worse corner: the larger max |.|
    of its two corners (lengths as they are; forces doubled, a corner carrying half an axle, so the limits on
    the axle's static loads apply), and the fraction of the window <= 0 as the worse corner's (the longer
    lift-off, the longer time on a stop).  Returns ``(names, max_abs (N, 14 + 12), nonpositive (N, 12))``."""
    idx = {nm: k for k, nm in enumerate(names)}
    n_st = len(STATE_NAMES)
    cols, nonpos = [max_abs[:, :n_st]], []
    for name in hc.OUTPUT_NAMES:
        q, axle = name.rsplit("_", 1)
        a, b = idx[f"{q}_{axle}l"], idx[f"{q}_{axle}r"]
        scale = 1.0 if q in ("road", "suspension_deflection") else 2.0
        cols.append(scale * np.fmax(max_abs[:, a], max_abs[:, b])[:, None])
        if nonpositive is not None:
            fa, fb = nonpositive[:, a - n_st], nonpositive[:, b - n_st]
            nonpos.append(np.fmax(fa, fb) if q == "tire_force" else np.fmin(fa, fb))
    return (STATE_NAMES + hc.OUTPUT_NAMES, np.concatenate(cols, axis=1),
            None if nonpositive is None else np.stack(nonpos, axis=1))


def track_shift(cfg: Config, road: Road) -> float:
    """The right track's time shift [s]: ``fullcar.track_phase`` / 2 pi of the road's period (0 on a road
    without period when the phase is 0; a phase needs a periodic road)."""
    phase = cfg.fullcar.track_phase
    if phase != 0.0 and road.period is None:
        raise ConfigError("fullcar.track_phase: a left/right phase needs a periodic road")
    return phase / (2 * math.pi) * road.period if road.period is not None else 0.0


@dataclass(frozen=True)
class FullCar:
    """The full car packed for the compiled core; :attr:`system` is the passive system tuple."""

    config: Config
    road: Road
    p: np.ndarray

    n_states = 14
    state_names = STATE_NAMES
    state_units = STATE_UNITS
    output_names = OUTPUT_NAMES
    output_units = OUTPUT_UNITS

    @classmethod
    def from_config(cls, cfg: Config) -> "FullCar":
        static = hc.static_equilibrium(cfg)
        road = make_road(cfg)
        p = np.empty(Q_SIZE)
        p[:hc.P_SIZE] = hc.pack_parameters(cfg, static)
        f = cfg.fullcar
        p[Q_BF] = 0.5 * f.track_front
        p[Q_BR] = 0.5 * f.track_rear
        p[Q_IX] = f.roll_inertia
        p[Q_SHIFT] = track_shift(cfg, road)
        return cls(cfg, road, p)

    def system(self, u=None) -> tuple:
        """The tuple the kernels integrate, with constant corner forces u (4,) [N] (default 0)."""
        return (PASSIVE.tag, self.p, self.road.rp, np.zeros(4) if u is None else np.asarray(u, dtype=float))

    @staticmethod
    def road_row(p: np.ndarray, cfg: Config, road: Road) -> np.ndarray:
        """A copy of the packed ``p`` with the right-track shift of ``cfg`` on ``road`` (:func:`track_shift`)."""
        q = p.copy()
        q[Q_SHIFT] = track_shift(cfg, road)
        return q

    @staticmethod
    def road_rows(P: np.ndarray, cfg: Config, T: np.ndarray) -> None:
        """The right-track shifts of members of periods T (N,) [s] into their rows P (N, Q_SIZE), as
        :func:`track_shift` forms them (bit for bit)."""
        P[:, Q_SHIFT] = cfg.fullcar.track_phase / (2 * math.pi) * T

    @staticmethod
    def road_lead(P: np.ndarray) -> np.ndarray:
        """How far before the stage time [s] each member (rows P) reads its road: the right track's shift."""
        return np.abs(P[:, Q_SHIFT])

    def free_system(self) -> tuple:
        """The passive tuple of the ensembles, ``(FREE.tag, p, rp)``: what :func:`rhs_free` integrates."""
        return (FREE.tag, self.p, self.road.rp)

    def derivative(self, y: np.ndarray, t: float = 0.0, u=None) -> np.ndarray:
        out = np.empty(14)
        _eval(self.system(u), float(t), np.ascontiguousarray(y, dtype=np.float64), out)
        return out
