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
from ..integrate.plugins import register_system
from ..models.halfcar import P_LF, P_LR, rhs_actuated
from .common import C_ACTIVE, C_OWN, N_CL_OUTPUTS, W_AUX, W_DA, W_T1, W_U, W_UC, actuate, actuate_rhs, cl_outputs

N_STATES = 0
CP_C = C_OWN  # c_sky [N s/m]
CP_SIZE = CP_C + 1


@njit(inline="always")
def _law(y, p, cp, w):
    if cp[C_ACTIVE] == 0.0:
        w[W_U] = 0.0
        w[W_U + 1] = 0.0
        return
    c = cp[CP_C]
    cth = math.cos(y[1])
    w[W_U] = -c * (y[4] - p[P_LF] * cth * y[5])
    w[W_U + 1] = -c * (y[4] + p[P_LR] * cth * y[5])


@njit(inline="always")
def _rhs(t, y, system, out):
    w = system[5]
    _law(y, system[1], system[3], w)
    actuate_rhs(y, system[3], w, out)
    rhs_actuated(t, y, system[1], system[2], w[W_U], w[W_U + 1], out)


@njit(inline="always")
def _outputs(t, y, system, out):
    w = system[5]
    _law(y, system[1], system[3], w)
    actuate(y, system[3], w, w[W_DA:W_DA + 2])
    for m in range(6):
        w[W_AUX + m] = 0.0
    cl_outputs(t, y, system[1], system[2], w[W_U:W_U + 2], w[W_AUX:W_AUX + 6], w[W_T1:W_T1 + 8], out,
               w[W_UC:W_UC + 2])


SYSTEM = register_system("closed_loop_skyhook", _rhs, outputs=_outputs, n_outputs=N_CL_OUTPUTS)


def parameters(config, model) -> np.ndarray:
    cp = np.zeros(CP_SIZE)
    cp[CP_C] = config.control.skyhook_c
    return cp
