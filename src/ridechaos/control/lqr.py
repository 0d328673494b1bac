"""``lqr``: linear-quadratic state feedback about the static equilibrium, the classical active-suspension
baseline (Hrovat, Automatica 33 (1997) 1781, doi:10.1016/S0005-1098(97)00101-5).

The half car is linearised at rest on a flat road, y' = A y + B u (the analytic Jacobian of
:mod:`ridechaos.models.halfcar`; B exact, the model being linear in u), and

    u = -K y,   K = R^-1 B^T X,   A^T X + X A - X B R^-1 B^T X + Q = 0,

from python-control's ``lqr`` (the continuous algebraic Riccati equation) with diagonal weights
Q = diag(``control.lqr_q``) on the 8 states [1/unit^2] and R = diag(``control.lqr_r``) [1/N^2].
The road is a disturbance it does not know; it targets the equilibrium, not an orbit.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..config import ConfigError
from ..integrate.plugins import register_system
from ..models.halfcar import rhs_actuated
from .common import C_ACTIVE, C_OWN, N_CL_OUTPUTS, W_AUX, W_DA, W_T1, W_U, W_UC, actuate, actuate_rhs, cl_outputs

__all__ = ["linearise", "lqr_gain", "gain_matrix"]

N_STATES = 0
CP_K = C_OWN  # K (2, 8) row-major
CP_SIZE = CP_K + 16


@njit(inline="always")
def _law(y, cp, w):
    if cp[C_ACTIVE] == 0.0:
        w[W_U] = 0.0
        w[W_U + 1] = 0.0
        return
    a = 0.0
    b = 0.0
    for j in range(8):
        a -= cp[CP_K + j] * y[j]
        b -= cp[CP_K + 8 + j] * y[j]
    w[W_U] = a
    w[W_U + 1] = b


@njit(inline="always")
def _rhs(t, y, system, out):
    w = system[5]
    _law(y, system[3], w)
    actuate_rhs(y, system[3], w, out)
    rhs_actuated(t, y, system[1], system[2], w[W_U], w[W_U + 1], out)


@njit(inline="always")
def _outputs(t, y, system, out):
    w = system[5]
    _law(y, system[3], w)
    actuate(y, system[3], w, w[W_DA:W_DA + 2])
    for m in range(6):
        w[W_AUX + m] = 0.0
    cl_outputs(t, y, system[1], system[2], w[W_U:W_U + 2], w[W_AUX:W_AUX + 6], w[W_T1:W_T1 + 8], out,
               w[W_UC:W_UC + 2])


SYSTEM = register_system("closed_loop_lqr", _rhs, outputs=_outputs, n_outputs=N_CL_OUTPUTS)


@njit(cache=True)
def _actuated(p, rp, t, y, uf, ur, out):
    rhs_actuated(t, y, p, rp, uf, ur, out)


def linearise(config) -> tuple[np.ndarray, np.ndarray]:
    """(A (8, 8) [SI], B (8, 2) [per N]) of the half car at rest on a flat road."""
    from ..models.halfcar import HalfCar

    flat = HalfCar.from_config(config.replace({"road.kind": "sine", "road.amplitude": 0.0}))
    A = flat.jacobian_at()
    y0 = np.zeros(8)
    f0, f1 = np.empty(8), np.empty(8)
    B = np.empty((8, 2))
    _actuated(flat.p, flat.road.rp, 0.0, y0, 0.0, 0.0, f0)
    for j in range(2):
        _actuated(flat.p, flat.road.rp, 0.0, y0, 1.0 if j == 0 else 0.0, 1.0 if j == 1 else 0.0, f1)
        B[:, j] = f1 - f0  # exact: the model is affine in u
    return A, B


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, closed-loop eigenvalues) of the continuous LQR problem, by python-control's ``lqr``."""
    import control

    K, _, E = control.lqr(A, B, Q, R)
    return np.asarray(K, dtype=float), np.asarray(E)


def _diag(text: str, n: int, key: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.replace(",", " ").split()])
    except ValueError:
        raise ConfigError(f"{key}: expected {n} numbers, got {text!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"{key}: expected {n} finite non-negative numbers, got {text!r}")
    return np.diag(v)


def gain_matrix(config) -> np.ndarray:
    """K (2, 8) [N per state unit] from the [control] weights."""
    Q = _diag(config.control.lqr_q, 8, "control.lqr_q")
    R = _diag(config.control.lqr_r, 2, "control.lqr_r")
    if np.any(np.diag(R) <= 0):
        raise ConfigError("control.lqr_r: the input weights must be > 0")
    A, B = linearise(config)
    return lqr_gain(A, B, Q, R)[0]


def parameters(config, model) -> np.ndarray:
    cp = np.zeros(CP_SIZE)
    cp[CP_K:CP_K + 16] = gain_matrix(config).ravel()
    return cp
