"""``ogy``: Ott-Grebogi-Yorke control on the stroboscopic map (Ott, Grebogi & Yorke, Phys. Rev. Lett. 64
(1990) 1196, doi:10.1103/PhysRevLett.64.1196), with the pole-placement reading of Romeiras, Grebogi, Ott
& Dayawansa, Physica D 58 (1992) 165.

The stroboscopic map of the car with the actuator forces held constant over each forcing period,
x_(n+1) = P(x_n, p_n), p = (u_f, u_r) [N], is linearised at a period-1 UPO x* (with p = 0):

    x_(n+1) - x* ~ A (x_n - x*) + B p_n,   A = dP/dx (the monodromy), B = dP/dp (central differences).

OGY removes the unstable components in one period: with W_u the left invariant subspace of the
multipliers outside the unit circle (W_u A = A_u W_u, from an ordered real Schur form),

    p_n = -(W_u B)^+ A_u W_u (x_n - x*),

which puts x_(n+1) on the linearised stable manifold.  The control waits: p_n is applied only when
|p_n| <= p_max (``control.ogy_force_max`` per actuator), i.e. when the chaotic orbit comes close to x*;
otherwise p = 0 and the car is passive.  The waiting time is the number of periods before the first
activation from which the orbit stays captured.  For an ergodic attractor it is about exponentially
distributed with a mean scaling as p_max^-gamma, gamma = 1 + ln|l_u| / (2 ln(1 / |l_s|)) for a 2-D map
with multipliers l_u, l_s (OGY 1990): tests/test_ogy.py checks both on the Henon map (its map-level OGY loop lives there).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .common import C_ACTIVE, C_OWN, N_CL_OUTPUTS, W_U
from .lane_loop import LQ_CP

__all__ = ["ogy_gain", "unstable_left_subspace"]

CONTROLLER = {
    "name": "ogy", "order": 70, "doc": "Ott-Grebogi-Yorke: forces held over each period from the stroboscopic map",
    "hooks": ["per_period", "design", "register_law", "lane_law"], "compile_s": 15,
    "keys": [
        ('ogy_force_max', 'float', 5000.0, 'N',
         'ogy: largest held force per actuator; the control waits until the computed one is smaller', 'positive'),
    ],
}
CP_P = C_OWN  # the held forces (u_f, u_r) [N] of the current period
CP_SIZE = CP_P + 2
#: the law reads no delayed state (its register form: control/register_loop.py)
LANE_READS_DELAY = False


def unstable_left_subspace(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W_u (m, n), A_u (m, m)) real, with W_u A = A_u W_u spanning the multipliers |l| > 1 of A."""
    from scipy.linalg import schur

    T, Z, m = schur(A.T, output="real", sort=lambda re, im: re * re + im * im > 1.0)
    # A^T Z = Z T, leading m columns invariant: A^T Z_u = Z_u T_uu  =>  Z_u^T A = T_uu^T Z_u^T
    return Z[:, :m].T.copy(), T[:m, :m].T.copy()


def ogy_gain(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """K with p = -K (x - x*): the OGY feedback that zeroes the unstable components in one step."""
    Wu, Au = unstable_left_subspace(A)
    if Wu.shape[0] == 0:
        return np.zeros((B.shape[1], A.shape[0]))
    return np.linalg.pinv(Wu @ B) @ Au @ Wu


# --- the car: forces held over each period, updated between periods -------------------------------


@njit(inline="always")
def law(t, y, system, dz):
    """The held forces of this period (``cp[CP_P:CP_P+2]``) into w[W_U:W_U+2] once switched on."""
    cp, w = system.cp, system.w
    on = cp[C_ACTIVE] != 0.0
    w[W_U] = cp[CP_P] if on else 0.0
    w[W_U + 1] = cp[CP_P + 1] if on else 0.0


@njit(inline="always", fastmath={"contract"})
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`): this period's
    held forces, read from ``cp`` (set between periods by :func:`per_period`, each period a kernel call)."""
    cp = system.cp
    return cp[CP_P], cp[CP_P + 1]


@njit(inline="always", fastmath={"contract"})
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`): this period's held
    forces, the lane rows of ``cp[CP_P:CP_P+2]`` (set between periods by :func:`per_period`, each period a
    lane-kernel call; :func:`ridechaos.control.ensemble.controlled_ensemble`)."""
    return Q[LQ_CP + CP_P, l], Q[LQ_CP + CP_P + 1, l]


@dataclass
class CarOGY:
    """The design: the UPO x*, A, B, the gain K and the force bound."""

    x_star: np.ndarray
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    p_max: float
    multipliers: np.ndarray


#: the latest designs by configuration digest (a controlled ensemble passes its members' designs on itself)
_DESIGNS: OrderedDict = OrderedDict()
_DESIGNS_KEPT = 64
_DESIGNS_LOCK = threading.Lock()  # designs are made on threads (controlled_ensemble)


def design(config) -> CarOGY:
    """Linearise the stroboscopic map at the period-1 UPO (:func:`ridechaos.control.sliding.target_orbit`)."""
    key = config.digest()
    with _DESIGNS_LOCK:
        if key in _DESIGNS:
            _DESIGNS.move_to_end(key)
            return _DESIGNS[key]
    from ..analysis.orbits import flow_map
    from ..models.halfcar import HalfCar
    from .sliding import target_orbit

    orb = target_orbit(config)
    model = HalfCar.from_config(config)
    T = model.road.period
    spp = config.solver.steps_per_period
    _, A, _ = flow_map(model.system, orb.x0, t0=0.0, h=T / spp, n_steps=spp, monodromy=True)
    from .closedloop import closed_loop

    loop = closed_loop(config, "ogy")
    loop.cp[C_ACTIVE] = 1.0
    B = np.empty((8, 2))
    dp = 1.0  # N: the map is smooth in p; central differences, error O(dp^2)
    for j in range(2):
        cols = []
        for sgn in (1.0, -1.0):
            loop.cp[CP_P:CP_P + 2] = 0.0
            loop.cp[CP_P + j] = sgn * dp
            y = np.zeros(loop.n)
            y[:8] = orb.x0
            _period(loop, y, 0.0, spp)
            cols.append(y[:8].copy())
        B[:, j] = (cols[0] - cols[1]) / (2 * dp)
    d = CarOGY(orb.x0.copy(), A, B, ogy_gain(A, B), config.control.ogy_force_max, orb.multipliers)
    with _DESIGNS_LOCK:
        _DESIGNS[key] = d
        while len(_DESIGNS) > _DESIGNS_KEPT:
            _DESIGNS.popitem(last=False)
    return d


def _period(loop, y, t0, spp):
    from ..integrate.observers import Recorder
    from ..integrate.rk import integrate_fixed
    from ..integrate.tableau import RK4
    from .history import delay_observer, history_start

    history_start(loop.H, t0, y, loop.derivative(t0, y))
    obs = delay_observer(loop.H, Recorder(n_states=loop.n).state, N_CL_OUTPUTS)
    return integrate_fixed(loop.system, obs, RK4, y, t0, loop.h, spp)


def parameters(config, model) -> np.ndarray:
    return np.zeros(CP_SIZE)


def per_period(cp, design_: CarOGY, x: np.ndarray) -> bool:
    """Set the held forces for the next period from the stroboscopic state x (8,); True when active."""
    p = -design_.K @ (x[:8] - design_.x_star)
    on = bool(np.max(np.abs(p)) <= design_.p_max)
    cp[CP_P:CP_P + 2] = p if on else 0.0
    return on
