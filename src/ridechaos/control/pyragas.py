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
from ..integrate.plugins import register_system
from ..models.halfcar import P_LF, P_LR, rhs_actuated
from .common import C_ACTIVE, C_OWN, C_TAU, N_CL_OUTPUTS, W_AUX, W_T1, W_U, W_YD, cl_outputs
from .history import hist_eval

N_STATES = 0
CP_MODE = C_OWN  # 0 body, 1 suspension
CP_K = C_OWN + 1  # 8 entries, row-major (2, 4)
CP_SIZE = CP_K + 8


@njit
def _signal(y, p, mode, i):
    if mode == 0.0:
        return y[i] if i < 2 else y[i + 2]
    lf = p[P_LF]
    lr = p[P_LR]
    if i == 0:
        return y[0] - y[2] - lf * math.sin(y[1])
    if i == 1:
        return y[0] - y[3] + lr * math.sin(y[1])
    if i == 2:
        return y[4] - y[6] - lf * math.cos(y[1]) * y[5]
    return y[4] - y[7] + lr * math.cos(y[1]) * y[5]


@njit
def _law(t, y, system):
    p, cp, H, w = system[1], system[3], system[4], system[5]
    uf = 0.0
    ur = 0.0
    if cp[C_ACTIVE] != 0.0:
        yd = w[W_YD:W_YD + 8]
        hist_eval(H, t - cp[C_TAU], yd, 0, 8)
        mode = cp[CP_MODE]
        for i in range(4):
            ds = _signal(yd, p, mode, i) - _signal(y, p, mode, i)
            uf += cp[CP_K + i] * ds
            ur += cp[CP_K + 4 + i] * ds
    w[W_U] = uf
    w[W_U + 1] = ur
    return uf, ur


@njit(inline="always")
def _rhs(t, y, system, out):
    uf, ur = _law(t, y, system)
    rhs_actuated(t, y, system[1], system[2], uf, ur, out)


@njit(inline="always")
def _outputs(t, y, system, out):
    w = system[5]
    _law(t, y, system)
    for m in range(6):
        w[W_AUX + m] = 0.0
    cl_outputs(t, y, system[1], system[2], w[W_U:W_U + 2], w[W_AUX:W_AUX + 6], w[W_T1:W_T1 + 8], out)


SYSTEM = register_system("closed_loop_pyragas", _rhs, outputs=_outputs, n_outputs=N_CL_OUTPUTS)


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
