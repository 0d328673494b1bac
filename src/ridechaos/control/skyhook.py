"""``skyhook``: the classical active skyhook damper (Karnopp, Crosby & Harwood 1974), a baseline.

Each actuator pushes against the absolute vertical velocity of the body point above it, as a damper
hooked to an inertial "sky" would:

    u_f = -c_sky (v_b - l_f cos(theta) omega),   u_r = -c_sky (v_b + l_r cos(theta) omega),

with c_sky = ``control.skyhook_c`` [N s/m].  No delay, no model: it damps the body modes and does not
target any orbit.

D. Karnopp, M. J. Crosby, R. A. Harwood, "Vibration control using semi-active force generators",
J. Eng. Ind. 96 (1974) 619-626, doi:10.1115/1.3438373.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..models.halfcar import P_LF, P_LR
from .common import C_ACTIVE, C_OWN, W_U
from .lane_loop import LQ_CP

CONTROLLER = {
    "name": "skyhook", "order": 40, "road_free": True, "doc": "the classical active skyhook damper (Karnopp et al. 1974)",
    "fullcar": True, "compile_s": 8, "hooks": ["lane_law", "register_law"],
    "keys": [
        ('skyhook_c', 'float', 3000.0, 'N s/m', 'skyhook: damping to the sky per corner', 'nonnegative'),
    ],
}
CP_C = C_OWN  # c_sky [N s/m]
CP_SIZE = CP_C + 1
#: the lane law reads no delayed state (control/lane_loop.py)
LANE_READS_DELAY = False


@njit(inline="always")
def law(t, y, system, dz):
    """u = -c_sky (absolute body velocity above each actuator) into w[W_U:W_U+2]."""
    p, cp, w = system.p, system.cp, system.w
    if cp[C_ACTIVE] == 0.0:
        w[W_U] = 0.0
        w[W_U + 1] = 0.0
        return
    c = cp[CP_C]
    cth = math.cos(y[1])
    w[W_U] = -c * (y[4] - p[P_LF] * cth * y[5])
    w[W_U + 1] = -c * (y[4] + p[P_LR] * cth * y[5])


@njit(inline="always", fastmath={"contract"})
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`); reads no delayed
    state."""
    c = Q[LQ_CP + CP_C, l]
    u_f = -c * (y[4, l] - Q[P_LF, l] * cth * y[5, l])
    u_r = -c * (y[4, l] + Q[P_LR, l] * cth * y[5, l])
    return u_f, u_r


@njit(inline="always", fastmath={"contract"})
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`); reads no delayed
    state."""
    c = system.cp[CP_C]
    p = system.p
    return -c * (y[4] - p[P_LF] * cth * y[5]), -c * (y[4] + p[P_LR] * cth * y[5])


def parameters(config, model) -> np.ndarray:
    cp = np.zeros(CP_SIZE)
    cp[CP_C] = config.control.skyhook_c
    return cp
