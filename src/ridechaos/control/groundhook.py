"""``groundhook``: the ground-hook damper and the hybrid sky/ground law, a road-holding baseline.

Each actuator acts between the body and its wheel (+u lifts the body and pushes the wheel down).  The
ground-hook law hooks a damper c_g between each wheel and the ground, damping the wheel hop that loads and
unloads the tire (Valasek et al. 1997); the hybrid law blends it with the skyhook damper on the body point
above the wheel (Ahmadian & Pare 2000):

    u_f = -c [a v_bf - (1 - a) v_f],   v_bf = v_b - l_f cos(theta) omega,
    u_r = -c [a v_br - (1 - a) v_r],   v_br = v_b + l_r cos(theta) omega,

with c = ``control.groundhook_c`` [N s/m] and the blend a = ``control.groundhook_blend`` in [0, 1]
(0: ground-hook, 1: skyhook).  No delay, no model: it targets no orbit.

M. Valasek, M. Novak, Z. Sika, O. Vaculin, "Extended ground-hook - new concept of semi-active control of
truck's suspension", Vehicle System Dynamics 27 (1997) 289-303, doi:10.1080/00423119708969658.
M. Ahmadian, C. A. Pare, "A quarter-car experimental analysis of alternative semiactive control methods",
J. Intell. Mater. Syst. Struct. 11 (2000) 604-612, doi:10.1106/MR3W-5D8W-0LPL-WGUQ.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..models.halfcar import P_LF, P_LR
from .common import C_ACTIVE, C_OWN, W_U
from .lane_loop import LQ_CP

CONTROLLER = {
    "name": "groundhook", "order": 45, "road_free": True, "fullcar": True, "compile_s": 8, "hooks": ["lane_law", "register_law"],
    "doc": "ground-hook damping of the wheels, blended with skyhook (Valasek et al. 1997; Ahmadian & Pare 2000)",
    "keys": [
        ("groundhook_c", "float", 3000.0, "N s/m", "groundhook: damping coefficient c of the blended law",
         "nonnegative"),
        ("groundhook_blend", "float", 0.0, "-", "groundhook: blend a of the body (skyhook) term; 0: pure ground-hook, "
         "1: skyhook", "unit_interval"),
    ],
}
CP_C = C_OWN  # c [N s/m]
CP_A = C_OWN + 1  # blend a [-]
CP_SIZE = C_OWN + 2
#: the lane law reads no delayed state (control/lane_loop.py)
LANE_READS_DELAY = False


@njit(inline="always")
def law(t, y, system, dz):
    """u = -c [a v_body_point - (1 - a) v_wheel] per axle into w[W_U:W_U+2]."""
    p, cp, w = system.p, system.cp, system.w
    if cp[C_ACTIVE] == 0.0:
        w[W_U] = 0.0
        w[W_U + 1] = 0.0
        return
    c = cp[CP_C]
    a = cp[CP_A]
    cth = math.cos(y[1])
    w[W_U] = -c * (a * (y[4] - p[P_LF] * cth * y[5]) - (1.0 - a) * y[6])
    w[W_U + 1] = -c * (a * (y[4] + p[P_LR] * cth * y[5]) - (1.0 - a) * y[7])


@njit(inline="always", fastmath={"contract"})
def lane_law(l, y, F, Q, sth, cth):
    """:func:`law` for lane l of a controlled ensemble (:mod:`ridechaos.control.lane_loop`); reads no delayed
    state."""
    c = Q[LQ_CP + CP_C, l]
    a = Q[LQ_CP + CP_A, l]
    u_f = -c * (a * (y[4, l] - Q[P_LF, l] * cth * y[5, l]) - (1.0 - a) * y[6, l])
    u_r = -c * (a * (y[4, l] + Q[P_LR, l] * cth * y[5, l]) - (1.0 - a) * y[7, l])
    return u_f, u_r


@njit(inline="always", fastmath={"contract"})
def register_law(system, y, yd, sd, cd, sth, cth, variant):
    """:func:`law` on values for one run in registers (:mod:`ridechaos.control.register_loop`); reads no delayed
    state."""
    c = system.cp[CP_C]
    a = system.cp[CP_A]
    p = system.p
    return (-c * (a * (y[4] - p[P_LF] * cth * y[5]) - (1.0 - a) * y[6]),
            -c * (a * (y[4] + p[P_LR] * cth * y[5]) - (1.0 - a) * y[7]))


def parameters(config, model) -> np.ndarray:
    """cp: the common block, then c [N s/m] and a [-]."""
    cp = np.zeros(CP_SIZE)
    cp[CP_C] = config.control.groundhook_c
    cp[CP_A] = config.control.groundhook_blend
    return cp
