"""The nonlinear 4-DOF half car of the source paper, eqs. (1)-(6), with active actuators.

State (SI): ``y = [x_b, theta, x_f, x_r, v_b, omega, v_f, v_r]``, displacements
[m] and pitch [rad] measured from the static equilibrium on a flat road.

Suspension deflections (positive in extension) and their rates, eq. (6):

    X_f = X_f,s + x_b - x_f - l_f sin(theta),   V_f = v_b - v_f - l_f cos(theta) omega
    X_r = X_r,s + x_b - x_r + l_r sin(theta),   V_r = v_b - v_r + l_r cos(theta) omega

with the static deflections X_s from :func:`static_equilibrium`.  Suspension
forces (tension positive), eq. (1): F = K X + K3 X^3 + C V + C3 V^3.  Tire
deflection zeta = zeta_s + x_w - z_road, contact force (upward on the wheel)
N = -(k1 zeta + k1,3 zeta^3 + c1 dzeta/dt), clipped at N >= 0 for unilateral
contact.  Actuators u_f, u_r act between body and wheel in parallel with the
suspension (+u on the body, -u on the wheel, moment about the centre of mass):

    m_b x_b''   = -F_f - F_r + u_f + u_r - m_b g
    J theta''   = (F_f - u_f) l_f cos(theta) - (F_r - u_r) l_r cos(theta)
    m_f x_f''   =  F_f - u_f + N_f - m_f g
    m_r x_r''   =  F_r - u_r + N_r - m_r g

This differs from the paper's eqs. (3)-(5), which omit the actuator moment and
put +u on the wheels (docs/paper-notes.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..integrate.lanes import CONTRACT, register_lanes, road_lanes_of
from ..integrate.plugins import jacobian_of, outputs_of, register_system, rhs_of
from ..integrate.registers import register_registers, road_registers_of
from ..integrate.vecmath import sincos, sincos_near, sincos_rows
from ..config import STOP_CURVE_MAX_KNOTS, Config, ConfigError
from ..roads import Road, make_road, road_eval

__all__ = [
    "HalfCar", "StaticEquilibrium", "STATE_NAMES", "STATE_UNITS", "OUTPUT_NAMES", "OUTPUT_UNITS",
    "PASSIVE", "rhs", "rhs_actuated", "outputs", "jacobian", "tangent", "static_equilibrium", "stop_force",
    "stop_outputs", "TIRE_OUTPUTS", "STOP_OUTPUTS",
]

STATE_NAMES = ("x_b", "theta", "x_f", "x_r", "v_b", "omega", "v_f", "v_r")
STATE_UNITS = ("m", "rad", "m", "m", "m/s", "rad/s", "m/s", "m/s")
STATE_LONG_NAMES = ("body heave", "body pitch", "front wheel heave", "rear wheel heave", "body heave rate",
                    "body pitch rate", "front wheel heave rate", "rear wheel heave rate")
OUTPUT_NAMES = ("road_f", "road_r", "u_f", "u_r", "tire_force_f", "tire_force_r", "suspension_deflection_f",
                "suspension_deflection_r", "jounce_stop_force_f", "jounce_stop_force_r", "rebound_stop_force_f",
                "rebound_stop_force_r")
OUTPUT_UNITS = ("m", "m", "N", "N", "N", "N", "m", "m", "N", "N", "N", "N")
OUTPUT_LONG_NAMES = ("front road displacement", "rear road displacement", "front actuator force",
                     "rear actuator force", "front tire contact force (upward on the wheel)",
                     "rear tire contact force (upward on the wheel)",
                     "front suspension deflection from static, extension positive",
                     "rear suspension deflection from static, extension positive",
                     "front bump (jounce) stop force, compressive magnitude", "rear bump (jounce) stop force, "
                     "compressive magnitude", "front rebound stop force, tensile magnitude",
                     "rear rebound stop force, tensile magnitude")
#: Indices of the tire contact forces among the outputs (lift-off when <= 0).
TIRE_OUTPUTS = (4, 5)
#: Indices of the stop force magnitudes (jounce f, r; rebound f, r): on a stop when > 0, 0 off the stops.
STOP_OUTPUTS = (8, 9, 10, 11)

# Packed parameter vector p: index constants.
(P_MB, P_J, P_MF, P_MR, P_KF2, P_KR2, P_KF1, P_KR1, P_CF2, P_CR2, P_CF1, P_CR1, P_LF, P_LR, P_G,
 P_KF2C, P_KR2C, P_CF2C, P_CR2C, P_KF1C, P_KR1C, P_NMIN, P_XSF, P_XSR, P_ZSF, P_ZSR,
 P_STOPS, P_SJC, P_SRC, P_SK, P_SE, P_SC, P_SD, P_STAB) = range(34)
# The stop table (stops.curve_file), a fixed block after P_STAB = its number of knots n (0: the power law):
# knots x_0 = 0 < ... < x_{n-1} [m] in p[P_SX + i], and per piece i four Horner coefficients
# p[P_SCOEF + 4 i + j] = a_ij [N/m^j] of f(x) = sum_j a_ij (x - x_i)^j on [x_i, x_{i+1}); piece n - 1 is the
# linear extrapolation beyond the last knot.  Unused slots are 0.
P_SX = P_STAB + 1
P_SCOEF = P_SX + STOP_CURVE_MAX_KNOTS
P_SIZE = P_SCOEF + 4 * STOP_CURVE_MAX_KNOTS

#: Newton iteration limit and relative tolerance of the static equilibrium.
_NEWTON_MAXITER = 100
_NEWTON_RTOL = 1e-15


@dataclass(frozen=True)
class StaticEquilibrium:
    """Static deflections at rest on a flat road (negative = compression) and static loads.

    Attributes
    ----------
    suspension_deflection_f, suspension_deflection_r : float  [m]
    tire_deflection_f, tire_deflection_r : float  [m]
    suspension_force_f, suspension_force_r : float  [N], tension positive
    tire_force_f, tire_force_r : float  [N], contact force upward
    """

    suspension_deflection_f: float
    suspension_deflection_r: float
    tire_deflection_f: float
    tire_deflection_r: float
    suspension_force_f: float
    suspension_force_r: float
    tire_force_f: float
    tire_force_r: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def _solve_cubic_law(k1: float, k3: float, force: float, what: str) -> float:
    """Solve k1 X + k3 X^3 = force for the root nearest the linear one (safeguarded Newton).

    For k3 < 0 (softening) a root exists on the stable branch |X| < sqrt(k1 / (3 |k3|))
    only if |force| does not exceed the peak force there.
    """
    if force == 0.0:
        return 0.0
    x_lin = force / k1
    if k3 >= 0.0:
        lo, hi = (x_lin, 0.0) if force < 0 else (0.0, x_lin)  # monotone: root between 0 and F/k1
    else:
        x_peak = math.sqrt(k1 / (3.0 * -k3))
        f_peak = k1 * x_peak + k3 * x_peak**3
        if abs(force) >= f_peak:
            raise ConfigError(f"nonlinear.{what}_cubic: the softening law cannot carry the static load "
                              f"{abs(force):.6g} N (peak {f_peak:.6g} N)")
        lo, hi = (-x_peak, 0.0) if force < 0 else (0.0, x_peak)
    if k3 > 0:  # the cubic term dominates for a stiff law: start from the smaller of the two asymptotes
        x_lin = math.copysign(min(abs(x_lin), (abs(force) / k3) ** (1.0 / 3.0)), force)
    x = min(max(x_lin, lo), hi)
    for _ in range(_NEWTON_MAXITER):
        r = k1 * x + k3 * x * x * x - force  # increasing in x on [lo, hi]
        (lo, hi) = (lo, x) if r > 0 else (x, hi)
        d = k1 + 3.0 * k3 * x * x
        x_new = x - r / d if d > 0 else 0.5 * (lo + hi)
        if not (lo <= x_new <= hi):
            x_new = 0.5 * (lo + hi)
        if abs(x_new - x) <= _NEWTON_RTOL * abs(x_new):
            x = x_new
            break
        x = x_new
    residual = k1 * x + k3 * x * x * x - force
    if not (math.isfinite(x) and abs(residual) <= 1e-9 * abs(force)):
        raise ConfigError(f"nonlinear.{what}_cubic: no static equilibrium found for the law "
                          f"{k1:.6g} X + {k3:.6g} X^3 = {force:.6g} N")
    return x


def static_equilibrium(cfg: Config) -> StaticEquilibrium:
    """Static deflections of the nonlinear springs on a flat road (Newton on eq. (1) laws).

    At rest with theta = 0 the moment balance splits the body weight as
    F_f = -m_b g l_r / (l_f + l_r), F_r = -m_b g l_f / (l_f + l_r) (tension
    positive), the wheels add their own weight to the tire loads
    N = m_w g - F; each law K X + K3 X^3 = F is then solved for X.
    """
    v, nl = cfg.vehicle, cfg.nonlinear
    wheelbase = v.lf + v.lr
    f_susp_f = -v.mb * v.g * v.lr / wheelbase
    f_susp_r = -v.mb * v.g * v.lf / wheelbase
    n_f = v.mf * v.g - f_susp_f
    n_r = v.mr * v.g - f_susp_r
    if not all(math.isfinite(x) for x in (f_susp_f, f_susp_r, n_f, n_r)):
        raise ConfigError(f"vehicle.mb: the static loads are not finite (body weight {v.mb * v.g:.3g} N, wheels "
                          f"{v.mf * v.g:.3g} / {v.mr * v.g:.3g} N): check vehicle.mb, vehicle.mf, vehicle.mr, vehicle.g, "
                          "vehicle.lf, vehicle.lr")
    return StaticEquilibrium(
        suspension_deflection_f=_solve_cubic_law(v.kf2, nl.kf2_cubic, f_susp_f, "kf2"),
        suspension_deflection_r=_solve_cubic_law(v.kr2, nl.kr2_cubic, f_susp_r, "kr2"),
        # N = -(k zeta + k3 zeta^3)  =>  k zeta + k3 zeta^3 = -N
        tire_deflection_f=_solve_cubic_law(v.kf1, nl.kf1_cubic, -n_f, "kf1"),
        tire_deflection_r=_solve_cubic_law(v.kr1, nl.kr1_cubic, -n_r, "kr1"),
        suspension_force_f=f_susp_f,
        suspension_force_r=f_susp_r,
        tire_force_f=n_f,
        tire_force_r=n_r,
    )


def pack_parameters(cfg: Config, static: StaticEquilibrium) -> np.ndarray:
    """The flat parameter vector ``p`` of the compiled functions (indices ``P_*``); the stop table of
    ``stops.curve_file`` (as the configuration read and checked it) packed by :func:`_pchip_block`."""
    v, nl = cfg.vehicle, cfg.nonlinear
    p = np.empty(P_SIZE)
    p[[P_MB, P_J, P_MF, P_MR]] = v.mb, v.J, v.mf, v.mr
    p[[P_KF2, P_KR2, P_KF1, P_KR1]] = v.kf2, v.kr2, v.kf1, v.kr1
    p[[P_CF2, P_CR2, P_CF1, P_CR1]] = v.cf2, v.cr2, v.cf1, v.cr1
    p[[P_LF, P_LR, P_G]] = v.lf, v.lr, v.g
    p[[P_KF2C, P_KR2C, P_CF2C, P_CR2C, P_KF1C, P_KR1C]] = (nl.kf2_cubic, nl.kr2_cubic, nl.cf2_cubic,
                                                            nl.cr2_cubic, nl.kf1_cubic, nl.kr1_cubic)
    p[P_NMIN] = 0.0 if nl.tire_contact == "unilateral" else -math.inf
    p[[P_XSF, P_XSR, P_ZSF, P_ZSR]] = (static.suspension_deflection_f, static.suspension_deflection_r,
                                        static.tire_deflection_f, static.tire_deflection_r)
    st = cfg.stops
    p[[P_STOPS, P_SJC, P_SRC, P_SK, P_SE, P_SC, P_SD]] = (1.0 if st.enabled else 0.0, st.jounce_clearance,
                                                          st.rebound_clearance, st.stiffness, st.exponent,
                                                          st.damping, st.damping_depth)
    p[P_STAB:] = 0.0
    table = cfg.file_content("stops.curve_file")
    if table is not None:
        p[P_STAB], p[P_SX:P_SCOEF], p[P_SCOEF:P_SIZE] = _pchip_block(table)
    return p


def _pchip_block(table: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The packed stop table: (n, knots padded to STOP_CURVE_MAX_KNOTS, Horner coefficients (4 per piece)).

    The elastic force through the knots (x_i, f_i) of ``table`` (n, 2) [m, N] is the monotone C^1 piecewise
    cubic Hermite interpolant (PCHIP) as ``scipy.interpolate.PchipInterpolator`` builds it (its breakpoints
    ``.x`` and coefficients ``.c``, c[0] the cubic one): knot slopes by the weighted harmonic mean of the
    neighbouring secants (Fritsch & Butland 1984, SIAM J. Sci. Stat. Comput. 5(2):300-304; 0 where a secant
    is 0), one-sided end slopes (Moler, *Numerical Computing with MATLAB*, SIAM 2004), which satisfy the
    monotonicity conditions of Fritsch & Carlson (1980, SIAM J. Numer. Anal. 17(2):238-246): monotone data
    give a monotone force with no overshoot between knots.  Beyond the last knot the force goes on linearly
    with the interpolant's slope there, f_{n-1} + f'(x_{n-1}) (x - x_{n-1}): a stop that stays as stiff as its
    table ends.  numba cannot call scipy, so only the evaluation is written by hand (:func:`_table_piece`,
    :func:`_elastic`).
    """
    from scipy.interpolate import PchipInterpolator

    x, f = table[:, 0], table[:, 1]
    n = x.size
    pchip = PchipInterpolator(x, f, extrapolate=True)
    knots = np.zeros(STOP_CURVE_MAX_KNOTS)
    knots[:n] = pchip.x
    coef = np.zeros((STOP_CURVE_MAX_KNOTS, 4))
    coef[:n - 1] = pchip.c[::-1].T  # a_i0 = f_i, a_i1 = f'(x_i), a_i2, a_i3
    coef[n - 1, :2] = f[-1], float(pchip(x[-1], 1))
    return float(n), knots, coef.ravel()


@njit(inline="always")
def _power(x, e):
    """x**e, without the pow call for the common exponents 1, 2 and 3."""
    if e == 2.0:
        return x * x
    if e == 1.0:
        return x
    if e == 3.0:
        return x * x * x
    return x**e


@njit(inline="always")
def _ramp(pen, depth):
    """The cubic STEP s(pen / depth) = h^2 (3 - 2 h), 1 beyond depth, and its derivative [1/m]."""
    if pen < depth:
        h = pen / depth
        return h * h * (3.0 - 2.0 * h), 6.0 * h * (1.0 - h) / depth
    return 1.0, 0.0


@njit(inline="always")
def _table_piece(pen, p):
    """The piece i of the stop table holding ``pen`` >= 0 [m]: x_i <= pen < x_{i+1} (bisection over the
    knots), n - 1 at and beyond the last knot (the linear extrapolation)."""
    hi = int(p[P_STAB]) - 1
    if pen >= p[P_SX + hi]:
        return hi
    lo = 0
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if pen >= p[P_SX + mid]:
            lo = mid
        else:
            hi = mid
    return lo


@njit(inline="always")
def _elastic(pen, p):
    """The elastic part of a stop's force [N] at penetration ``pen`` > 0 [m] and its derivative [N/m].

    Power law (P_STAB = 0): k_s pen^e, k_s e pen^(e - 1).  Table (P_STAB = n knots, ``stops.curve_file``): the
    PCHIP piece f = a_0 + a_1 dx + a_2 dx^2 + a_3 dx^3, dx = pen - x_i (Horner), and its exact derivative
    a_1 + 2 a_2 dx + 3 a_3 dx^2 (:func:`_pchip_block`).
    """
    if p[P_STAB] == 0.0:
        k = p[P_SK]
        e = p[P_SE]
        return k * _power(pen, e), k * e * _power(pen, e - 1.0)
    i = _table_piece(pen, p)
    dx = pen - p[P_SX + i]
    o = P_SCOEF + 4 * i
    a1 = p[o + 1]
    a2 = p[o + 2]
    a3 = p[o + 3]
    return p[o] + dx * (a1 + dx * (a2 + dx * a3)), a1 + dx * (2.0 * a2 + 3.0 * dx * a3)


@njit(inline="always")
def _elastic_value(pen, p):
    """:func:`_elastic`'s force alone."""
    if p[P_STAB] == 0.0:
        return p[P_SK] * _power(pen, p[P_SE])
    i = _table_piece(pen, p)
    dx = pen - p[P_SX + i]
    o = P_SCOEF + 4 * i
    return p[o] + dx * (p[o + 1] + dx * (p[o + 2] + dx * p[o + 3]))


@njit(inline="always")
def _stop_law(pen, rate, p):
    """One stop's force magnitude [N] at penetration ``pen`` > 0 [m] and penetration rate ``rate`` [m/s],
    with its derivatives: ``(f, df/dpen, df/drate)``.

    f = f_e(pen) + c s(pen / depth) rate, s(h) = h^2 (3 - 2 h) for h < 1 and 1 beyond (the cubic STEP ramp of
    MSC Adams' BISTOP/IMPACT laws: no force jump at contact), clipped at 0 (a stop never pulls); the elastic
    part f_e is k_s pen^e or the PCHIP of ``stops.curve_file`` (:func:`_elastic`).
    """
    c = p[P_SC]
    s, ds = _ramp(pen, p[P_SD])
    fe, dfe = _elastic(pen, p)
    f = fe + c * s * rate
    if f <= 0.0:
        return 0.0, 0.0, 0.0
    return f, dfe + c * ds * rate, c * s


@njit(inline="always")
def _stop_value(pen, rate, p):
    """:func:`_stop_law`'s force alone (the right-hand side needs no derivatives)."""
    f = _elastic_value(pen, p) + p[P_SC] * _ramp(pen, p[P_SD])[0] * rate
    return f if f > 0.0 else 0.0


@njit(inline="always")
def stop_value(d, v, p):
    """The stops' suspension force [N] alone (see :func:`stop_force`)."""
    pj = -d - p[P_SJC]
    if pj > 0.0:
        return -_stop_value(pj, -v, p)
    pr = d - p[P_SRC]
    if pr > 0.0:
        return _stop_value(pr, v, p)
    return 0.0


@njit(inline="always")
def stop_outputs(y, p, out, k):
    """The stop force magnitudes [N] at state y into out[k:k + 4] (jounce f, r; rebound f, r), each >= 0 and
    > 0 exactly while that stop pushes; zeros when ``stops.enabled`` is off."""
    for m in range(4):
        out[k + m] = 0.0
    if p[P_STOPS] != 0.0:
        sth = math.sin(y[1])
        cth = math.cos(y[1])
        df = y[0] - y[2] - p[P_LF] * sth
        dr = y[0] - y[3] + p[P_LR] * sth
        vf = y[4] - y[6] - p[P_LF] * cth * y[5]
        vr = y[4] - y[7] + p[P_LR] * cth * y[5]
        sf = stop_value(df, vf, p)
        sr = stop_value(dr, vr, p)
        out[k] = -sf if sf < 0.0 else 0.0  # no -0.0: off the stops the channels are exactly +0
        out[k + 1] = -sr if sr < 0.0 else 0.0
        out[k + 2] = sf if sf > 0.0 else 0.0
        out[k + 3] = sr if sr > 0.0 else 0.0


@njit
def stop_series(d, v, p, force, penetration):
    """:func:`stop_force` along a trajectory: the stop force [N] (tension positive) and the penetration [m]
    (> 0 on a stop: beyond the jounce clearance in compression or the rebound clearance in extension)."""
    for i in range(d.shape[0]):
        force[i] = stop_force(d[i], v[i], p)[0]
        penetration[i] = max(-d[i] - p[P_SJC], d[i] - p[P_SRC], 0.0)


@njit(inline="always")
def stop_force(d, v, p):
    """The stops' suspension force [N] (tension positive, as F) at the deflection from static ``d`` [m]
    (extension positive) and its rate ``v`` [m/s], with dF/dd [N/m] and dF/dv [N s/m].

    Jounce stop: penetration p_j = -d - jounce_clearance > 0, force -f(p_j, -v) (it pushes body and wheel
    apart); rebound stop: p_r = d - rebound_clearance > 0, force +f(p_r, v) (:func:`_stop_law`).
    """
    pj = -d - p[P_SJC]
    if pj > 0.0:
        f, dfp, dfr = _stop_law(pj, -v, p)
        return -f, dfp, dfr  # dF/dd = -df/dp * dp/dd = df/dp; dF/dv = -df/dr * dr/dv = df/dr
    pr = d - p[P_SRC]
    if pr > 0.0:
        f, dfp, dfr = _stop_law(pr, v, p)
        return f, dfp, dfr
    return 0.0, 0.0, 0.0


@njit(inline="always")
def _forces_full(t, y, p, rp):
    """The suspension and tire laws at (t, y) with their geometry (see :func:`_forces`)."""
    zf, zr, dzf, dzr = road_eval(t, rp)
    sth = math.sin(y[1])
    cth = math.cos(y[1])
    lf = p[P_LF]
    lr = p[P_LR]
    xf = p[P_XSF] + y[0] - y[2] - lf * sth
    xr = p[P_XSR] + y[0] - y[3] + lr * sth
    vf = y[4] - y[6] - lf * cth * y[5]
    vr = y[4] - y[7] + lr * cth * y[5]
    ff = (p[P_KF2] + p[P_KF2C] * xf * xf) * xf + (p[P_CF2] + p[P_CF2C] * vf * vf) * vf
    fr = (p[P_KR2] + p[P_KR2C] * xr * xr) * xr + (p[P_CR2] + p[P_CR2C] * vr * vr) * vr
    if p[P_STOPS] != 0.0:  # bump and rebound stops (off: the paper's model, bit for bit)
        ff += stop_value(xf - p[P_XSF], vf, p)
        fr += stop_value(xr - p[P_XSR], vr, p)
    zetf = p[P_ZSF] + y[2] - zf
    zetr = p[P_ZSR] + y[3] - zr
    nf = -((p[P_KF1] + p[P_KF1C] * zetf * zetf) * zetf + p[P_CF1] * (y[6] - dzf))
    nr = -((p[P_KR1] + p[P_KR1C] * zetr * zetr) * zetr + p[P_CR1] * (y[7] - dzr))
    nf = max(nf, p[P_NMIN])  # branch-free contact law: P_NMIN = 0 unilateral, -inf bilateral
    nr = max(nr, p[P_NMIN])
    return ff, fr, nf, nr, sth, cth, zf, zr, xf, xr, vf, vr, zetf, zetr


@njit(inline="always")
def _forces(t, y, p, rp):
    """Suspension forces F_f, F_r (tension +), tire contact forces N_f, N_r (up +), and geometry."""
    ff, fr, nf, nr, sth, cth, zf, zr, xf, xr, vf, vr, zetf, zetr = _forces_full(t, y, p, rp)
    return ff, fr, nf, nr, cth, zf, zr, xf, xr


@njit(inline="always")
def _accelerations(y, p, af, ar, nf, nr, cth, out):
    """dy/dt into ``out[:8]`` from the net body-wheel forces a = F - u [N] and the tire forces N [N]."""
    g = p[P_G]
    out[0] = y[4]
    out[1] = y[5]
    out[2] = y[6]
    out[3] = y[7]
    out[4] = -(af + ar) / p[P_MB] - g
    out[5] = (af * p[P_LF] - ar * p[P_LR]) * cth / p[P_J]
    out[6] = (af + nf) / p[P_MF] - g
    out[7] = (ar + nr) / p[P_MR] - g


@njit(inline="always")
def rhs_actuated(t, y, p, rp, uf, ur, out):
    """dy/dt of the half car with actuator forces ``uf``, ``ur`` [N] (module docstring)."""
    ff, fr, nf, nr, cth, zf, zr, xf, xr = _forces(t, y, p, rp)
    _accelerations(y, p, ff - uf, fr - ur, nf, nr, cth, out)


@njit(inline="always")
def _gradients(p, y, nf, nr, sth, cth, xf, xr, vf, vr, zetf, zetr):
    """The nonzero partial derivatives of the suspension and tire laws at a state.

    Returns ``(kf, kr, cf, cr, gf1, gr1, gf5, gr5, ktf, ktr, ctf, ctr)``: dF/dX = K + 3 K3 X^2 and
    dF/dV = C + 3 C3 V^2 front and rear; the theta and omega entries of grad F_f,
    gf1 = -k_f l_f cos(theta) + c_f l_f sin(theta) omega, gf5 = -c_f l_f cos(theta) (rear:
    l_f -> -l_r); the tire stiffness k_1 + 3 k_1,3 zeta^2 and damping c_1, each times the contact
    indicator (1 while the contact force ``nf``, ``nr``, clipped at P_NMIN, exceeds P_NMIN: the
    one-sided derivative, 0 off the road).  grad F_f over (x_b, theta, x_f, x_r, v_b, omega, v_f, v_r)
    is then (kf, gf1, -kf, 0, cf, gf5, -cf, 0).
    """
    lf = p[P_LF]
    lr = p[P_LR]
    om = y[5]
    kf = p[P_KF2] + 3 * p[P_KF2C] * xf * xf
    kr = p[P_KR2] + 3 * p[P_KR2C] * xr * xr
    cf = p[P_CF2] + 3 * p[P_CF2C] * vf * vf
    cr = p[P_CR2] + 3 * p[P_CR2C] * vr * vr
    if p[P_STOPS] != 0.0:  # the stops' stiffness and damping add to the suspension's
        _, skf, scf = stop_force(xf - p[P_XSF], vf, p)
        _, skr, scr = stop_force(xr - p[P_XSR], vr, p)
        kf += skf
        cf += scf
        kr += skr
        cr += scr
    contact_f = 1.0 if nf > p[P_NMIN] else 0.0
    contact_r = 1.0 if nr > p[P_NMIN] else 0.0
    gf1 = -kf * lf * cth + cf * lf * sth * om
    gr1 = kr * lr * cth - cr * lr * sth * om
    gf5 = -cf * lf * cth
    gr5 = cr * lr * cth
    ktf = contact_f * (p[P_KF1] + 3 * p[P_KF1C] * zetf * zetf)
    ktr = contact_r * (p[P_KR1] + 3 * p[P_KR1C] * zetr * zetr)
    ctf = contact_f * p[P_CF1]
    ctr = contact_r * p[P_CR1]
    return kf, kr, cf, cr, gf1, gr1, gf5, gr5, ktf, ktr, ctf, ctr


@njit(inline="always")
def rhs(t, y, system, out):
    """Passive half car (u = 0); ``system = (tag, p, rp)``."""
    rhs_actuated(t, y, system[1], system[2], 0.0, 0.0, out)


@njit(inline="always")
def outputs(t, y, system, out):
    """Derived channels :data:`OUTPUT_NAMES` of the passive car at (t, y); ``system = (tag, p, rp)``."""
    p = system[1]
    ff, fr, nf, nr, cth, zf, zr, xf, xr = _forces(t, y, p, system[2])
    out[0] = zf
    out[1] = zr
    out[2] = 0.0
    out[3] = 0.0
    out[4] = nf
    out[5] = nr
    out[6] = xf - p[P_XSF]
    out[7] = xr - p[P_XSR]
    stop_outputs(y, p, out, 8)


@njit(inline="always")
def _jacobian_actuated(t, y, p, rp, jac):
    """Analytic d(dy/dt)/dy at (t, y) of the passive car (u = 0), written into ``jac`` (8, 8).

    A controlled car adds its actuator terms (including -(u_f l_f - u_r l_r) sin(theta) / J
    in the pitch row) in its own system.

    With unilateral contact the tire rows use the one-sided derivative (0 while
    the wheel is off the road); the contact force is continuous across the
    switch, so the variational equations need no saltation (docs/paper-notes.md).
    """
    ff, fr, nf, nr, sth, cth, zf, zr, xf, xr, vf, vr, zetf, zetr = _forces_full(t, y, p, rp)
    kf, kr, cf, cr, gf1, gr1, gf5, gr5, ktf, ktr, ctf, ctr = _gradients(p, y, nf, nr, sth, cth, xf, xr, vf, vr,
                                                                        zetf, zetr)
    lf = p[P_LF]
    lr = p[P_LR]
    for i in range(8):
        for j in range(8):
            jac[i, j] = 0.0
    for i in range(4):
        jac[i, i + 4] = 1.0
    # gradients of the suspension forces F_f, F_r with respect to (x_b, theta, x_f, x_r, v_b, omega, v_f, v_r)
    gf0, gf2, gf4, gf6 = kf, -kf, cf, -cf
    gr0, gr3, gr4, gr7 = kr, -kr, cr, -cr
    mb, J, mf, mr = p[P_MB], p[P_J], p[P_MF], p[P_MR]
    # body heave: -(F_f + F_r) / m_b
    jac[4, 0] = -(gf0 + gr0) / mb
    jac[4, 1] = -(gf1 + gr1) / mb
    jac[4, 2] = -gf2 / mb
    jac[4, 3] = -gr3 / mb
    jac[4, 4] = -(gf4 + gr4) / mb
    jac[4, 5] = -(gf5 + gr5) / mb
    jac[4, 6] = -gf6 / mb
    jac[4, 7] = -gr7 / mb
    # pitch: (F_f l_f - F_r l_r) cos(theta) / J, plus the derivative of cos(theta)
    a = cth / J
    jac[5, 0] = (gf0 * lf - gr0 * lr) * a
    jac[5, 1] = (gf1 * lf - gr1 * lr) * a - (ff * lf - fr * lr) * sth / J
    jac[5, 2] = gf2 * lf * a
    jac[5, 3] = -gr3 * lr * a
    jac[5, 4] = (gf4 * lf - gr4 * lr) * a
    jac[5, 5] = (gf5 * lf - gr5 * lr) * a
    jac[5, 6] = gf6 * lf * a
    jac[5, 7] = -gr7 * lr * a
    # wheels: (F + N) / m_w
    jac[6, 0] = gf0 / mf
    jac[6, 1] = gf1 / mf
    jac[6, 2] = (gf2 - ktf) / mf
    jac[6, 4] = gf4 / mf
    jac[6, 5] = gf5 / mf
    jac[6, 6] = (gf6 - ctf) / mf
    jac[7, 0] = gr0 / mr
    jac[7, 1] = gr1 / mr
    jac[7, 3] = (gr3 - ktr) / mr
    jac[7, 4] = gr4 / mr
    jac[7, 5] = gr5 / mr
    jac[7, 7] = (gr7 - ctr) / mr


@njit(inline="always")
def jacobian(t, y, system, jac):
    """Analytic Jacobian of the passive :func:`rhs`; ``system = (tag, p, rp)``, ``jac`` (8, 8)."""
    _jacobian_actuated(t, y, system[1], system[2], jac)


@njit(inline="always")
def tangent(t, y, system, out):
    """Variational right-hand side of the passive car: ``y = [x, v_1, ..., v_k]`` (8 (k + 1)).

    ``out[:8]`` is :func:`rhs` (the same arithmetic, so the base trajectory is that of a
    plain run) and ``out[8 i : 8 (i + 1)] = J(t, x) v_i`` with the Jacobian of
    :func:`jacobian` applied through its structure rather than as a dense 8 x 8
    product: J = [[0, I], [A, B]], whose lower rows are combinations of the two
    suspension-force gradients,

        dF = grad F . v,   (J v)_4 = -(dF_f + dF_r) / m_b,
        (J v)_5 = (dF_f l_f - dF_r l_r) cos(theta) / J - (F_f l_f - F_r l_r) sin(theta) / J v_theta,
        (J v)_6 = (dF_f - c_N,f (k_1 + 3 k_1,3 zeta_f^2) v_xf - c_N,f c_1 v_vf) / m_f   (likewise rear),

    with c_N = 1 in contact and 0 off the road (one-sided derivative).  About 40
    flops per tangent vector instead of 128.
    """
    p = system[1]
    ff, fr, nf, nr, sth, cth, zf, zr, xf, xr, vf, vr, zetf, zetr = _forces_full(t, y, p, system[2])
    _accelerations(y, p, ff, fr, nf, nr, cth, out)
    kf, kr, cf, cr, gf1, gr1, gf5, gr5, ktf, ktr, ctf, ctr = _gradients(p, y, nf, nr, sth, cth, xf, xr, vf, vr,
                                                                        zetf, zetr)
    lf = p[P_LF]
    lr = p[P_LR]
    mb, J, mf, mr = p[P_MB], p[P_J], p[P_MF], p[P_MR]
    heave = -1.0 / mb
    pitch_f = lf * cth / J
    pitch_r = -lr * cth / J
    pitch_theta = -(ff * lf - fr * lr) * sth / J
    wheel_f = 1.0 / mf
    wheel_r = 1.0 / mr
    k = y.shape[0] // 8 - 1
    for v in range(k):
        o = 8 + 8 * v
        v0, v1, v2, v3 = y[o], y[o + 1], y[o + 2], y[o + 3]
        v4, v5, v6, v7 = y[o + 4], y[o + 5], y[o + 6], y[o + 7]
        dff = kf * (v0 - v2) + gf1 * v1 + cf * (v4 - v6) + gf5 * v5
        dfr = kr * (v0 - v3) + gr1 * v1 + cr * (v4 - v7) + gr5 * v5
        out[o] = v4
        out[o + 1] = v5
        out[o + 2] = v6
        out[o + 3] = v7
        out[o + 4] = heave * (dff + dfr)
        out[o + 5] = pitch_f * dff + pitch_r * dfr + pitch_theta * v1
        out[o + 6] = wheel_f * (dff - ktf * v2 - ctf * v6)
        out[o + 7] = wheel_r * (dfr - ktr * v3 - ctr * v7)


PASSIVE = register_system("halfcar", rhs, outputs, n_outputs=len(OUTPUT_NAMES), jacobian=jacobian,
                          tangent=tangent)


# --- the passive car in SIMD lanes (ridechaos.integrate.lanes) -----------------------------------------
# Lane parameter rows: p's rows, then the reciprocals 1/m_b, 1/J, 1/m_f, 1/m_r (a division costs several
# multiplications in a vector loop).
L_IMB, L_IJ, L_IMF, L_IMR = P_SIZE, P_SIZE + 1, P_SIZE + 2, P_SIZE + 3


def pack_lanes(P: np.ndarray) -> np.ndarray:
    """Lane rows of members' packed parameters P (N, P_SIZE): P and the reciprocal masses (N, P_SIZE + 4)."""
    return np.concatenate([P, 1.0 / P[:, [P_MB, P_J, P_MF, P_MR]]], axis=1)


@njit(inline="always", fastmath=CONTRACT)
def forcing_lanes(L, t, sysl, F):
    """The road of every lane at its time: F[0:4] = z_f, z_r, dz_f/dt, dz_r/dt [m, m/s]."""
    road_lanes_of(L, sysl[2], t, F)


@njit(inline="always", fastmath=CONTRACT)
def car_forces_at(l, y, ys, F, fs, Q, q, sth, cth):
    """Lane l's suspension forces F_f, F_r (without the stops), contact forces N_f, N_r [N] and deflection rates
    V_f, V_r [m/s] (:func:`_forces_full`) for the state y[ys:ys + 8, l], the road F[fs:fs + 4, l], the parameter
    rows Q[q:q + P_SIZE, l] and sin, cos of the pitch: a per-lane body, inlined into a lane loop (the offsets
    are constants there; a closed loop's model terms read the delayed state and the nominal car this way)."""
    lf = Q[q + P_LF, l]
    lr = Q[q + P_LR, l]
    xf = Q[q + P_XSF, l] + y[ys, l] - y[ys + 2, l] - lf * sth
    xr = Q[q + P_XSR, l] + y[ys, l] - y[ys + 3, l] + lr * sth
    vf = y[ys + 4, l] - y[ys + 6, l] - lf * cth * y[ys + 5, l]
    vr = y[ys + 4, l] - y[ys + 7, l] + lr * cth * y[ys + 5, l]
    ff = (Q[q + P_KF2, l] + Q[q + P_KF2C, l] * xf * xf) * xf + (Q[q + P_CF2, l] + Q[q + P_CF2C, l] * vf * vf) * vf
    fr = (Q[q + P_KR2, l] + Q[q + P_KR2C, l] * xr * xr) * xr + (Q[q + P_CR2, l] + Q[q + P_CR2C, l] * vr * vr) * vr
    zetf = Q[q + P_ZSF, l] + y[ys + 2, l] - F[fs, l]
    zetr = Q[q + P_ZSR, l] + y[ys + 3, l] - F[fs + 1, l]
    nf = -((Q[q + P_KF1, l] + Q[q + P_KF1C, l] * zetf * zetf) * zetf + Q[q + P_CF1, l] * (y[ys + 6, l] - F[fs + 2, l]))
    nr = -((Q[q + P_KR1, l] + Q[q + P_KR1C, l] * zetr * zetr) * zetr + Q[q + P_CR1, l] * (y[ys + 7, l] - F[fs + 3, l]))
    return ff, fr, max(nf, Q[q + P_NMIN, l]), max(nr, Q[q + P_NMIN, l]), vf, vr


@njit(inline="always", fastmath=CONTRACT)
def car_forces_lane(l, y, F, Q, sth, cth):
    """:func:`car_forces_at` of the state y[0:8], the road F[0:4] and the car's own rows Q[0:P_SIZE]."""
    return car_forces_at(l, y, 0, F, 0, Q, 0, sth, cth)


@njit(inline="always", fastmath=CONTRACT)
def car_lane(l, y, F, Q, sth, cth, uf, ur, k):
    """dy/dt of lane l (:func:`rhs_actuated`, the stops apart) with actuator forces uf, ur [N] into k[:, l]."""
    ff, fr, nf, nr, vf, vr = car_forces_lane(l, y, F, Q, sth, cth)
    af = ff - uf
    ar = fr - ur
    g = Q[P_G, l]
    k[0, l] = y[4, l]
    k[1, l] = y[5, l]
    k[2, l] = y[6, l]
    k[3, l] = y[7, l]
    k[4, l] = -(af + ar) * Q[L_IMB, l] - g
    k[5, l] = (af * Q[P_LF, l] - ar * Q[P_LR, l]) * cth * Q[L_IJ, l]
    k[6, l] = (af + nf) * Q[L_IMF, l] - g
    k[7, l] = (ar + nr) * Q[L_IMR, l] - g


@njit(inline="always")
def stops_in_lanes(L, Q):
    """True if a lane of the block has its stops enabled."""
    on = False
    for l in range(L):
        on = on or Q[P_STOPS, l] != 0.0
    return on


@njit(inline="always", fastmath=CONTRACT)
def rhs_lanes(L, t, y, F, sysl, k):
    """dy/dt of the passive car (:func:`rhs`) in every lane: sin and cos of the pitch by the inline
    :func:`~ridechaos.integrate.vecmath.sincos_rows` (no range reduction in a block whose pitches are all
    small), reciprocal masses.  The stops (the law branches and searches its table: no vector form) are added
    in a second, per-lane pass, taken only by a block with a member whose stops are enabled; without them the
    right-hand side is one vector loop."""
    Q = sysl[1]
    sincos_rows(L, y, 1, k, 0, 1)  # the pitch's sin and cos, held in k[0], k[1] until car_lane writes them
    for l in range(L):
        car_lane(l, y, F, Q, k[0, l], k[1, l], 0.0, 0.0, k)
    if stops_in_lanes(L, Q):
        stop_pass_lanes(L, y, Q, k)


@njit(_nrt=False, fastmath=CONTRACT)
def stop_pass_lanes(L, y, Q, k):
    """The stop forces' share of the accelerations, lane by lane (the stop law branches: this pass does not
    vectorise, and a block without stops skips it).  Inlined into the lane kernels all the same: it leaves
    ``forceinline`` unset, so numba gives it its always-inlined caller's flag (no call to it in the passive
    lane kernel's code, checked 2026-12-25)."""
    for l in range(L):
        if Q[P_STOPS, l] != 0.0:
            p = Q[:, l]
            sth, cth = sincos_near(y[1, l])
            sf = stop_value(y[0, l] - y[2, l] - p[P_LF] * sth, y[4, l] - y[6, l] - p[P_LF] * cth * y[5, l], p)
            sr = stop_value(y[0, l] - y[3, l] + p[P_LR] * sth, y[4, l] - y[7, l] + p[P_LR] * cth * y[5, l], p)
            k[4, l] -= (sf + sr) * p[L_IMB]
            k[5, l] += (sf * p[P_LF] - sr * p[P_LR]) * cth * p[L_IJ]
            k[6, l] += sf * p[L_IMF]
            k[7, l] += sr * p[L_IMR]


@njit(inline="always", fastmath=CONTRACT)
def outputs_lanes(L, t, y, F, sysl, o):
    """The derived channels :data:`OUTPUT_NAMES` (:func:`outputs`) in every lane."""
    Q = sysl[1]
    sincos_rows(L, y, 1, o, 6, 7)  # held in o[6], o[7] until the deflections are written there
    for l in range(L):
        sth = o[6, l]
        zetf = Q[P_ZSF, l] + y[2, l] - F[0, l]
        zetr = Q[P_ZSR, l] + y[3, l] - F[1, l]
        nf = -((Q[P_KF1, l] + Q[P_KF1C, l] * zetf * zetf) * zetf + Q[P_CF1, l] * (y[6, l] - F[2, l]))
        nr = -((Q[P_KR1, l] + Q[P_KR1C, l] * zetr * zetr) * zetr + Q[P_CR1, l] * (y[7, l] - F[3, l]))
        o[0, l] = F[0, l]
        o[1, l] = F[1, l]
        o[2, l] = 0.0
        o[3, l] = 0.0
        o[4, l] = max(nf, Q[P_NMIN, l])
        o[5, l] = max(nr, Q[P_NMIN, l])
        o[6, l] = y[0, l] - y[2, l] - Q[P_LF, l] * sth
        o[7, l] = y[0, l] - y[3, l] + Q[P_LR, l] * sth
        o[8, l] = 0.0
        o[9, l] = 0.0
        o[10, l] = 0.0
        o[11, l] = 0.0
    if stops_in_lanes(L, Q):
        _stop_outputs_lanes(L, y, Q, o)


@njit(_nrt=False)
def _stop_outputs_lanes(L, y, Q, o):
    """:func:`stop_outputs` lane by lane (inlined into the kernels, as :func:`stop_pass_lanes`)."""
    for l in range(L):
        stop_outputs(y[:, l], Q[:, l], o[:, l], 8)


LANES = register_lanes(PASSIVE, 8, 4, forcing_lanes, rhs_lanes, outputs_lanes, pack_lanes)


# --- the passive car in registers (ridechaos.integrate.registers: one trajectory, state as a tuple) -----------

@njit(inline="always", fastmath=CONTRACT)
def prepare_registers(system):
    """The packed car ``system = (tag, p, rp)`` as values: ``(c, p, rp)`` with ``c`` the right-hand side's
    parameters and the reciprocal masses in a tuple (values LLVM keeps in registers: no store can alias them)."""
    p = system[1]
    c = (p[P_LF], p[P_LR], p[P_XSF], p[P_XSR], p[P_KF2], p[P_KF2C], p[P_CF2], p[P_CF2C], p[P_KR2], p[P_KR2C],
         p[P_CR2], p[P_CR2C], p[P_ZSF], p[P_ZSR], p[P_KF1], p[P_KF1C], p[P_CF1], p[P_KR1], p[P_KR1C], p[P_CR1],
         p[P_NMIN], p[P_G], 1.0 / p[P_MB], 1.0 / p[P_J], 1.0 / p[P_MF], 1.0 / p[P_MR])
    return c, p, system[2]


@njit(inline="always", fastmath=CONTRACT)
def forcing_registers(q, t):
    """The road at t: (z_f, z_r, dz_f/dt, dz_r/dt) [m, m/s]."""
    return road_registers_of(t, q[2])


@njit(inline="always", fastmath=CONTRACT)
def rhs_registers(q, y, F, variant):
    """dy/dt of the passive car (:func:`rhs`) as a tuple, for the state tuple ``y`` and the road ``F``: the
    pitch's sine and cosine by the inline :func:`~ridechaos.integrate.vecmath.sincos_near`, reciprocal masses;
    ``variant`` (a compile-time constant, :func:`variant_registers`) 1: with the stops."""
    sth, cth = sincos_near(y[1])
    return car_registers(q, y, F, variant, sth, cth, 0.0, 0.0)


@njit(inline="always", fastmath=CONTRACT)
def _forces_registers(q, y, F, variant, sth, cth):
    """The suspension and tire laws of :func:`_forces_full` on values: (F_f, F_r, N_f, N_r, X_f, X_r, V_f, V_r,
    zeta_f, zeta_r) [N, m, m/s] at the car state y[0:8] (a longer tuple's first 8) and the road ``F``."""
    (lf, lr, xsf, xsr, kf2, kf2c, cf2, cf2c, kr2, kr2c, cr2, cr2c, zsf, zsr, kf1, kf1c, cf1, kr1, kr1c, cr1,
     nmin, g, imb, ij, imf, imr) = q[0]
    xf = xsf + y[0] - y[2] - lf * sth
    xr = xsr + y[0] - y[3] + lr * sth
    vf = y[4] - y[6] - lf * cth * y[5]
    vr = y[4] - y[7] + lr * cth * y[5]
    ff = (kf2 + kf2c * xf * xf) * xf + (cf2 + cf2c * vf * vf) * vf
    fr = (kr2 + kr2c * xr * xr) * xr + (cr2 + cr2c * vr * vr) * vr
    if variant == 1:
        ff += stop_value(xf - xsf, vf, q[1])
        fr += stop_value(xr - xsr, vr, q[1])
    zetf = zsf + y[2] - F[0]
    zetr = zsr + y[3] - F[1]
    nf = max(-((kf1 + kf1c * zetf * zetf) * zetf + cf1 * (y[6] - F[2])), nmin)
    nr = max(-((kr1 + kr1c * zetr * zetr) * zetr + cr1 * (y[7] - F[3])), nmin)
    return ff, fr, nf, nr, xf, xr, vf, vr, zetf, zetr


@njit(inline="always", fastmath=CONTRACT)
def _accelerations_registers(q, y, cth, af, ar, nf, nr):
    """dy/dt of the car from its net suspension forces af, ar (suspension minus actuator) and tire forces."""
    lf, lr = q[0][0], q[0][1]
    g, imb, ij, imf, imr = q[0][21], q[0][22], q[0][23], q[0][24], q[0][25]
    return (y[4], y[5], y[6], y[7], -(af + ar) * imb - g, (af * lf - ar * lr) * cth * ij,
            (af + nf) * imf - g, (ar + nr) * imr - g)


@njit(inline="always", fastmath=CONTRACT)
def car_registers(q, y, F, variant, sth, cth, uf, ur):
    """dy/dt of the car (:func:`rhs_actuated`) as a tuple with actuator forces ``uf``, ``ur`` [N], for the sine
    and cosine ``sth``, ``cth`` of its pitch (:func:`rhs_registers`)."""
    ff, fr, nf, nr, xf, xr, vf, vr, zetf, zetr = _forces_registers(q, y, F, variant, sth, cth)
    return _accelerations_registers(q, y, cth, ff - uf, fr - ur, nf, nr)


@njit(inline="always", fastmath=CONTRACT)
def tangent_registers(q, y, F, variant):
    """:func:`tangent` with one tangent vector as a tuple, ``y = (x (8), v (8))``: (f(x), J(x) v), the Jacobian
    applied through its structure (:func:`_gradients`; the stops' stiffness and damping with variant 1)."""
    (lf, lr, xsf, xsr, kf2, kf2c, cf2, cf2c, kr2, kr2c, cr2, cr2c, zsf, zsr, kf1, kf1c, cf1, kr1, kr1c, cr1,
     nmin, g, imb, ij, imf, imr) = q[0]
    sth, cth = sincos_near(y[1])
    ff, fr, nf, nr, xf, xr, vf, vr, zetf, zetr = _forces_registers(q, y, F, variant, sth, cth)
    dx = _accelerations_registers(q, y, cth, ff, fr, nf, nr)
    kf = kf2 + 3.0 * kf2c * xf * xf
    kr = kr2 + 3.0 * kr2c * xr * xr
    cf = cf2 + 3.0 * cf2c * vf * vf
    cr = cr2 + 3.0 * cr2c * vr * vr
    if variant == 1:
        _, skf, scf = stop_force(xf - xsf, vf, q[1])
        _, skr, scr = stop_force(xr - xsr, vr, q[1])
        kf += skf
        cf += scf
        kr += skr
        cr += scr
    om = y[5]
    gf1 = -kf * lf * cth + cf * lf * sth * om
    gr1 = kr * lr * cth - cr * lr * sth * om
    gf5 = -cf * lf * cth
    gr5 = cr * lr * cth
    ktf = kf1 + 3.0 * kf1c * zetf * zetf if nf > nmin else 0.0
    ktr = kr1 + 3.0 * kr1c * zetr * zetr if nr > nmin else 0.0
    ctf = cf1 if nf > nmin else 0.0
    ctr = cr1 if nr > nmin else 0.0
    v0, v1, v2, v3, v4, v5, v6, v7 = y[8], y[9], y[10], y[11], y[12], y[13], y[14], y[15]
    dff = kf * (v0 - v2) + gf1 * v1 + cf * (v4 - v6) + gf5 * v5
    dfr = kr * (v0 - v3) + gr1 * v1 + cr * (v4 - v7) + gr5 * v5
    return dx + (v4, v5, v6, v7, -(dff + dfr) * imb,
                 (dff * lf - dfr * lr) * cth * ij - (ff * lf - fr * lr) * sth * ij * v1,
                 (dff - ktf * v2 - ctf * v6) * imf, (dfr - ktr * v3 - ctr * v7) * imr)


@njit(inline="always", fastmath=CONTRACT)
def outputs_registers(q, y, F, variant):
    """:func:`outputs` on values (:data:`OUTPUT_NAMES`), the pitch's sincos by ``sincos_near``."""
    xsf, xsr = q[0][2], q[0][3]
    sth, cth = sincos_near(y[1])
    ff, fr, nf, nr, xf, xr, vf, vr, zetf, zetr = _forces_registers(q, y, F, 0, sth, cth)
    jf = 0.0
    jr = 0.0
    rf = 0.0
    rr = 0.0
    if variant == 1:
        sf = stop_value(xf - xsf, vf, q[1])
        sr = stop_value(xr - xsr, vr, q[1])
        jf = -sf if sf < 0.0 else 0.0  # no -0.0: off the stops the channels are exactly +0
        jr = -sr if sr < 0.0 else 0.0
        rf = sf if sf > 0.0 else 0.0
        rr = sr if sr > 0.0 else 0.0
    return (F[0], F[1], 0.0, 0.0, nf, nr, xf - xsf, xr - xsr, jf, jr, rf, rr)


def variant_registers(system) -> int:
    """The compiled variant of the register form for a packed car: 1 with the stops enabled, else 0 (a branch
    in every stage costs about 5 %; a constant folds away)."""
    return int(system[1][P_STOPS] != 0.0)


REGISTERS = register_registers(PASSIVE, 8, prepare_registers, forcing_registers, rhs_registers,
                               variant=variant_registers, outputs=outputs_registers)


@njit
def _eval(system, t, y, out):
    rhs_of(system, t, y, out)


@njit
def _eval_jacobian(system, t, y, jac):
    jacobian_of(system, t, y, jac)


@njit
def _eval_outputs(system, t, y, out):
    for i in range(t.shape[0]):
        outputs_of(system, t[i], y[i], out[i])


@njit
def _eval_derivatives(system, t, y, out):
    for i in range(t.shape[0]):
        rhs_of(system, t[i], y[i], out[i])


@dataclass(frozen=True)
class HalfCar:
    """The half car packed for the compiled core.

    Build it with :meth:`from_config`; :attr:`system` is the tuple the
    stepping kernels integrate (:data:`PASSIVE`: :func:`rhs`, :func:`outputs`).
    """

    config: Config
    static: StaticEquilibrium
    road: Road
    p: np.ndarray

    n_states = 8
    state_names = STATE_NAMES
    state_units = STATE_UNITS
    state_long_names = STATE_LONG_NAMES
    output_names = OUTPUT_NAMES
    output_units = OUTPUT_UNITS
    output_long_names = OUTPUT_LONG_NAMES
    tire_outputs = TIRE_OUTPUTS
    stop_outputs = STOP_OUTPUTS

    @classmethod
    def from_config(cls, cfg: Config) -> "HalfCar":
        static = static_equilibrium(cfg)
        return cls(cfg, static, make_road(cfg), pack_parameters(cfg, static))

    @property
    def system(self) -> tuple:
        """The tuple ``(tag, p, rp)`` the kernels integrate."""
        return (PASSIVE.tag, self.p, self.road.rp)

    def mass_matrix(self) -> np.ndarray:
        """M = diag(m_b, J, m_f, m_r) [kg, kg m^2]."""
        v = self.config.vehicle
        return np.diag([v.mb, v.J, v.mf, v.mr])

    def linear_stiffness(self) -> np.ndarray:
        """Stiffness matrix of the linear springs (K_f2, K_r2, K_f1, K_r1) about theta = 0 [N/m, N, N m]."""
        v = self.config.vehicle
        return _chain_matrix(v.kf2, v.kr2, v.kf1, v.kr1, v.lf, v.lr)

    def linear_damping(self) -> np.ndarray:
        """Damping matrix of the linear dampers (C_f2, C_r2, C_f1, C_r1) about theta = 0."""
        v = self.config.vehicle
        return _chain_matrix(v.cf2, v.cr2, v.cf1, v.cr1, v.lf, v.lr)

    def road_force_vector(self) -> np.ndarray:
        """B such that the linear model's road force is B @ [z_f, z_r, dz_f, dz_r]."""
        v = self.config.vehicle
        B = np.zeros((4, 4))
        B[2, 0], B[3, 1], B[2, 2], B[3, 3] = v.kf1, v.kr1, v.cf1, v.cr1
        return B

    def jacobian_at(self, y: np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
        """Analytic Jacobian (8, 8) at state ``y`` (default: the static equilibrium) and time ``t``."""
        jac = np.empty((8, 8))
        y = np.zeros(8) if y is None else np.ascontiguousarray(y, dtype=np.float64)
        _eval_jacobian(self.system, float(t), y, jac)
        return jac

    def derivative(self, y: np.ndarray, t: float = 0.0) -> np.ndarray:
        """dy/dt at state ``y`` (8,) and time ``t`` [s]."""
        out = np.empty(8)
        _eval(self.system, float(t), np.ascontiguousarray(y, dtype=np.float64), out)
        return out

    def evaluate_derivatives(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """dy/dt (len(t), 8) of the passive car at times ``t`` [s] and states ``y`` (len(t), 8): columns 4-7 are
        the accelerations x_b'' [m/s^2], theta'' [rad/s^2], x_f'', x_r'' [m/s^2]."""
        t = np.ascontiguousarray(t, dtype=np.float64)
        out = np.empty((t.size, 8))
        _eval_derivatives(self.system, t, np.ascontiguousarray(y, dtype=np.float64), out)
        return out

    def evaluate_outputs(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Derived outputs (len(t), 12) at times ``t`` and states ``y`` (len(t), 8)."""
        t = np.ascontiguousarray(t, dtype=np.float64)
        out = np.empty((t.size, len(OUTPUT_NAMES)))
        _eval_outputs(self.system, t, np.ascontiguousarray(y, dtype=np.float64), out)
        return out


def _chain_matrix(kf2, kr2, kf1, kr1, lf, lr) -> np.ndarray:
    """Matrix of springs (or dampers) kf2, kr2 body-wheel and kf1, kr1 wheel-ground, coordinates (x_b, theta, x_f, x_r)."""
    return np.array([
        [kf2 + kr2, -kf2 * lf + kr2 * lr, -kf2, -kr2],
        [-kf2 * lf + kr2 * lr, kf2 * lf**2 + kr2 * lr**2, kf2 * lf, -kr2 * lr],
        [-kf2, kf2 * lf, kf2 + kf1, 0.0],
        [-kr2, -kr2 * lr, 0.0, kr2 + kr1],
    ])
