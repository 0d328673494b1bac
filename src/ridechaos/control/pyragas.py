"""``pyragas``: delayed feedback control, u = K [s(t - tau) - s(t)] (Pyragas 1992).

The measured signals s are either the body's ``(x_b, theta, v_b, omega)`` (``signals = body``) or
the suspension deflections and rates ``(X_f, X_r, V_f, V_r)`` (``signals = suspension``).  The gain
matrix K (2 x 4) maps them to the front and rear actuator forces [N]:

* body: a heave force F = k_x,h (x~_b - x_b) + k_v,h (v~_b - v_b) and a pitch moment
  M = k_x,p (theta~ - theta) + k_v,p (omega~ - omega) shared by the actuators so that
  u_f + u_r = F and -u_f l_f + u_r l_r = M;
* suspension: u_f = k_x (X~_f - X_f) + k_v (V~_f - V_f), the same for the rear;

or the matrix given in full (``control.pyragas_matrix``).  tau defaults to the forcing period, so on a
T-periodic orbit the force vanishes: the control is non-invasive and its target the orbit itself.

K. Pyragas, "Continuous control of chaos by self-controlling feedback", Phys. Lett. A 170 (1992) 421,
doi:10.1016/0375-9601(92)90745-8.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..config import ConfigError
from ..models.halfcar import P_LF, P_LR
from .common import C_ACTIVE, C_OWN, C_TAU, W_U, W_YD
from .history import hist_eval
from .lane_loop import LQ_CP

CONTROLLER = {
    "name": "pyragas", "order": 10, "road_free": True, "doc": "delayed feedback u = K [s(t - tau) - s(t)] (Pyragas 1992)",
    "fullcar": True, "report": ["comparison", "robustness", "stops"], "compile_s": 12, "hooks": ["lane_law", "register_law"],
    "keys": [
        ('pyragas_signals', 'str', 'body', '',
         'pyragas: body (x_b, theta, v_b, omega) or suspension (deflections and rates)', None,
         ('body', 'suspension')),
        ('pyragas_kx_heave', 'float', 0.0, 'N/m', 'pyragas, body: heave position gain'),
        ('pyragas_kv_heave', 'float', 3000.0, 'N s/m', 'pyragas, body: heave velocity gain'),
        ('pyragas_kx_pitch', 'float', 0.0, 'N m/rad', 'pyragas, body: pitch angle gain'),
        ('pyragas_kv_pitch', 'float', 1500.0, 'N m s/rad', 'pyragas, body: pitch rate gain'),
        ('pyragas_kx', 'float', 0.0, 'N/m', 'pyragas, suspension: deflection gain per corner'),
        ('pyragas_kv', 'float', 1500.0, 'N s/m', 'pyragas, suspension: deflection-rate gain per corner'),
        ('pyragas_matrix', 'str', '', '',
         "pyragas: full gain matrix K (2 rows of 4, ';' between rows) on the chosen signals; empty: from the gains"),
    ],
}
CP_MODE = C_OWN  # 0 body, 1 suspension
CP_K = C_OWN + 1  # 8 entries, row-major (2, 4)
CP_SIZE = CP_K + 8


@njit(inline="always")
def _body_differences(y, yd):
    """s(t - tau) - s(t) of the body signals (x_b, theta, v_b, omega); ``y``, ``yd`` arrays or tuples."""
    return yd[0] - y[0], yd[1] - y[1], yd[4] - y[4], yd[5] - y[5]


@njit(inline="always")
def _suspension_differences(lf, lr, y, yd, s1, c1, s2, c2):
    """s(t - tau) - s(t) of the suspension signals (X_f, X_r, V_f, V_r) for the sines and cosines s1, c1 of the
    pitch and s2, c2 of the delayed pitch."""
    return ((yd[0] - yd[2] - lf * s2) - (y[0] - y[2] - lf * s1),
            (yd[0] - yd[3] + lr * s2) - (y[0] - y[3] + lr * s1),
            (yd[4] - yd[6] - lf * c2 * yd[5]) - (y[4] - y[6] - lf * c1 * y[5]),
            (yd[4] - yd[7] + lr * c2 * yd[5]) - (y[4] - y[7] + lr * c1 * y[5]))


@njit(inline="always")
def _gain_forces(cp, d):
    """(u_f, u_r) = K d [N], K row-major in cp[CP_K:CP_K + 8]."""
    k = CP_K
    return (cp[k] * d[0] + cp[k + 1] * d[1] + cp[k + 2] * d[2] + cp[k + 3] * d[3],
            cp[k + 4] * d[0] + cp[k + 5] * d[1] + cp[k + 6] * d[2] + cp[k + 7] * d[3])


@njit(inline="always")
def law(t, y, system, dz):
    """u = K [s(t - tau) - s(t)] into w[W_U], w[W_U + 1] (writes only: no return value)."""
    p, cp, H, w = system.p, system.cp, system.H, system.w
    if cp[C_ACTIVE] == 0.0:
        w[W_U] = 0.0
        w[W_U + 1] = 0.0
        return
    yd = w[W_YD:W_YD + 8]
    s = t - cp[C_TAU]
    if w[W_YD + 9] == 0.0 or w[W_YD + 8] != s:  # RK4's two mid-step stages share one delayed time
        hist_eval(H, s, yd, 0, 6 if cp[CP_MODE] == 0.0 else 8)  # body signals need x_b, theta, v_b, omega
        w[W_YD + 8] = s
        w[W_YD + 9] = 1.0
    if cp[CP_MODE] == 0.0:
        d = _body_differences(y, yd)
    else:
        d = _suspension_differences(p[P_LF], p[P_LR], y, yd, math.sin(y[1]), math.cos(y[1]), math.sin(yd[1]),
                                    math.cos(yd[1]))
    w[W_U], w[W_U + 1] = _gain_forces(cp, d)


@njit(inline="always", fastmath={"contract"})
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`): the state tuple
    ``y``, the delayed state ``yd``, sines and cosines of the two pitches; ``variant`` (compile-time,
    :func:`register_variant`) 0: the body signals, 1: the suspension signals."""
    if variant == 0:
        d = _body_differences(y, yd)
    else:
        d = _suspension_differences(system.p[P_LF], system.p[P_LR], y, yd, sth, cth, sd, cd)
    return _gain_forces(system.cp, d)


def register_variant(cp) -> int:
    """The register law's variant for the parameters ``cp``: 0 body signals, 1 suspension signals."""
    return int(cp[CP_MODE] != 0.0)


@njit(inline="always", fastmath={"contract"})
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`): the delayed state
    is F[4:12], sin and cos of its pitch F[12:14]; both signal sets are formed and the member's selected."""
    k = LQ_CP + CP_K
    lf = Q[P_LF, l]
    lr = Q[P_LR, l]
    body = Q[LQ_CP + CP_MODE, l] == 0.0
    s2 = F[12, l]
    c2 = F[13, l]
    a0 = (F[4, l] - F[6, l] - lf * s2) - (y[0, l] - y[2, l] - lf * sth)
    a1 = (F[4, l] - F[7, l] + lr * s2) - (y[0, l] - y[3, l] + lr * sth)
    a2 = (F[8, l] - F[10, l] - lf * c2 * F[9, l]) - (y[4, l] - y[6, l] - lf * cth * y[5, l])
    a3 = (F[8, l] - F[11, l] + lr * c2 * F[9, l]) - (y[4, l] - y[7, l] + lr * cth * y[5, l])
    d0 = F[4, l] - y[0, l] if body else a0
    d1 = F[5, l] - y[1, l] if body else a1
    d2 = F[8, l] - y[4, l] if body else a2
    d3 = F[9, l] - y[5, l] if body else a3
    u_f = Q[k, l] * d0 + Q[k + 1, l] * d1 + Q[k + 2, l] * d2 + Q[k + 3, l] * d3
    u_r = Q[k + 4, l] * d0 + Q[k + 5, l] * d1 + Q[k + 6, l] * d2 + Q[k + 7, l] * d3
    return u_f, u_r


@njit(inline="always")
def lane_delayed_pitch(L, Q):
    """True if a lane of the block feeds back the suspension signals (the only ones that read sin and cos of
    the delayed pitch)."""
    on = False
    for l in range(L):
        on = on or Q[LQ_CP + CP_MODE, l] != 0.0
    return on


def gain_matrix(config) -> np.ndarray:
    """K (2, 4) [N per signal unit] from the [control] keys."""
    c = config.control
    v = config.vehicle
    text = c.pyragas_matrix.strip()
    if text:
        try:
            rows = [[float(x) for x in r.replace(",", " ").split()] for r in text.split(";")]
            K = np.array(rows, dtype=float)
        except ValueError:
            raise ConfigError(f"control.pyragas_matrix: expected 2 rows of 4 numbers separated by ';', got {text!r}") from None
        if K.shape != (2, 4) or not np.all(np.isfinite(K)):
            raise ConfigError(f"control.pyragas_matrix: expected 2 rows of 4 finite numbers, got {text!r}")
        return K
    if c.pyragas_signals == "suspension":
        return np.array([[c.pyragas_kx, 0.0, c.pyragas_kv, 0.0], [0.0, c.pyragas_kx, 0.0, c.pyragas_kv]])
    # body: [F, M] = diag gains @ ds;  u = G^-1 [F, M], G = [[1, 1], [-l_f, l_r]]
    Ginv = np.linalg.inv(np.array([[1.0, 1.0], [-v.lf, v.lr]]))
    FM = np.array([[c.pyragas_kx_heave, 0.0, c.pyragas_kv_heave, 0.0],
                   [0.0, c.pyragas_kx_pitch, 0.0, c.pyragas_kv_pitch]])
    return Ginv @ FM


def parameters(config, model) -> np.ndarray:
    cp = np.zeros(CP_SIZE)
    cp[CP_MODE] = 0.0 if config.control.pyragas_signals == "body" else 1.0
    cp[CP_K:CP_K + 8] = gain_matrix(config).ravel()
    return cp
