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

import functools

import numpy as np

from .._jit import njit
from ..config import ConfigError
from ..models.halfcar import rhs_actuated
from .common import C_ACTIVE, C_OWN, W_U
from .lane_loop import LQ_CP

__all__ = ["linearise", "lqr_gain", "gain_matrix"]

CONTROLLER = {
    "name": "lqr", "order": 50, "road_free": True, "doc": "state feedback u = -K x from the linearised car (python-control's lqr)",
    "fullcar": True, "compile_s": 11, "hooks": ["lane_law", "register_law"],
    "keys": [
        ('lqr_q', 'str', '1e4 1e4 0 0 100 100 0 0', '',
         'lqr: state weights diag(Q) on x_b theta x_f x_r v_b omega v_f v_r [1/unit^2]'),
        ('lqr_r', 'str', '1e-6 1e-6', '', 'lqr: input weights diag(R) on u_f u_r [1/N^2]'),
    ],
}
CP_K = C_OWN  # K (2, 8) row-major
CP_SIZE = CP_K + 16
#: the lane law reads no delayed state (control/lane_loop.py)
LANE_READS_DELAY = False


@njit(inline="always")
def law(t, y, system, dz):
    """u = -K y into w[W_U:W_U+2]."""
    cp, w = system.cp, system.w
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



@njit(inline="always", fastmath={"contract"})
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`), written out (no
    loop, so that the lane loop vectorises); each member's K is its own design."""
    k = LQ_CP + CP_K
    u_f = -(Q[k, l] * y[0, l] + Q[k + 1, l] * y[1, l] + Q[k + 2, l] * y[2, l] + Q[k + 3, l] * y[3, l]
            + Q[k + 4, l] * y[4, l] + Q[k + 5, l] * y[5, l] + Q[k + 6, l] * y[6, l] + Q[k + 7, l] * y[7, l])
    k += 8
    u_r = -(Q[k, l] * y[0, l] + Q[k + 1, l] * y[1, l] + Q[k + 2, l] * y[2, l] + Q[k + 3, l] * y[3, l]
            + Q[k + 4, l] * y[4, l] + Q[k + 5, l] * y[5, l] + Q[k + 6, l] * y[6, l] + Q[k + 7, l] * y[7, l])
    return u_f, u_r

@njit(inline="always", fastmath={"contract"})
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`), written out;
    reads no delayed state."""
    cp = system.cp
    k = CP_K
    u_f = -(cp[k] * y[0] + cp[k + 1] * y[1] + cp[k + 2] * y[2] + cp[k + 3] * y[3]
            + cp[k + 4] * y[4] + cp[k + 5] * y[5] + cp[k + 6] * y[6] + cp[k + 7] * y[7])
    k += 8
    u_r = -(cp[k] * y[0] + cp[k + 1] * y[1] + cp[k + 2] * y[2] + cp[k + 3] * y[3]
            + cp[k + 4] * y[4] + cp[k + 5] * y[5] + cp[k + 6] * y[6] + cp[k + 7] * y[7])
    return u_f, u_r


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
    return _cached_gain(A.tobytes(), B.tobytes(), Q.tobytes(), R.tobytes()).copy()


@functools.lru_cache(maxsize=256)
def _cached_gain(a: bytes, b: bytes, q: bytes, r: bytes) -> np.ndarray:
    """K for these exact matrices: a map over road keys designs one K, not one a member (the linearisation is
    at rest on a flat road, so the road does not enter it); the same K the solve gives, bit for bit."""
    A, B = np.frombuffer(a).reshape(8, 8), np.frombuffer(b).reshape(8, 2)
    Q, R = np.frombuffer(q).reshape(8, 8), np.frombuffer(r).reshape(2, 2)
    return lqr_gain(A, B, Q, R)[0]


def parameters(config, model) -> np.ndarray:
    cp = np.zeros(CP_SIZE)
    cp[CP_K:CP_K + 16] = gain_matrix(config).ravel()
    return cp
