"""Pieces shared by the compiled controllers: the closed-loop system layout, outputs and the
half car's input map.

A closed-loop system is the tuple ``(tag, p, rp, cp, H, w, pn)``:

* ``p``, ``rp``: the plant's packed parameters and road (:mod:`ridechaos.models.halfcar`);
* ``cp``: the controller's float parameters, ``cp[C_ACTIVE]`` (0 before the switch-on, 1 after),
  ``cp[C_TAU]`` the delay tau [s], then the controller's own (its module's ``CP_*``);
* ``H``: the delay history (:mod:`ridechaos.control.history`);
* ``w``: scratch (``W_SIZE``);
* ``pn``: the *nominal* packed parameters the controller's model terms use (= ``p`` unless the
  plant is perturbed: robustness studies).

The state is the car's 8 states followed by the controller's internal states (integrals of the
tracking error, filter states), integrated with the plant.  Every controller writes the same
derived outputs :data:`CL_OUTPUT_NAMES`.
"""

from __future__ import annotations

import math

from .._jit import njit
from ..models.halfcar import P_LF, P_LR, P_MB, P_J, P_XSF, P_XSR, _forces, rhs_actuated

__all__ = ["CL_OUTPUT_NAMES", "CL_OUTPUT_UNITS", "C_ACTIVE", "C_TAU", "C_OWN", "W_SIZE", "W_DZ", "W_FZ", "forces_for",
           "cl_outputs", "nominal_accel"]

C_ACTIVE, C_TAU, C_OWN = 0, 1, 2
# scratch layout: delayed state (16), two 8-vectors, u (2), aux (4)
W_YD, W_T1, W_T2, W_U, W_AUX, W_DZ, W_FZ, W_SIZE = 0, 16, 24, 32, 34, 40, 44, 56

CL_OUTPUT_NAMES = ("road_f", "road_r", "u_f", "u_r", "tire_force_f", "tire_force_r", "suspension_deflection_f",
                   "suspension_deflection_r", "suspension_rate_f", "suspension_rate_r", "body_acceleration",
                   "sliding_surface_heave", "sliding_surface_pitch", "switching_gain_heave", "switching_gain_pitch",
                   "switching_term_heave", "switching_term_pitch")
CL_OUTPUT_UNITS = ("m", "m", "N", "N", "N", "N", "m", "m", "m/s", "m/s", "m/s^2", "m/s", "rad/s", "m/s^2",
                   "rad/s^2", "m/s^2", "rad/s^2")
N_CL_OUTPUTS = len(CL_OUTPUT_NAMES)


@njit
def forces_for(a_h, a_p, y, pn, u):
    """Actuator forces (u_f, u_r) [N] giving body heave and pitch accelerations a_h [m/s^2], a_p [rad/s^2]
    in the nominal model: u_f + u_r = m_b a_h, (-u_f l_f + u_r l_r) cos(theta) = J a_p."""
    lf = pn[P_LF]
    lr = pn[P_LR]
    c = max(math.cos(y[1]), 0.05)
    fz = pn[P_MB] * a_h
    my = pn[P_J] * a_p / c
    ur = (lf * fz + my) / (lf + lr)
    u[0] = fz - ur
    u[1] = ur


@njit
def nominal_accel(t, y, pn, rp, tmp):
    """(x_b'', theta'') of the nominal model at (t, y) with u = 0: the model terms f-hat."""
    rhs_actuated(t, y, pn, rp, 0.0, 0.0, tmp)
    return tmp[4], tmp[5]


@njit
def cl_outputs(t, y, p, rp, u, aux, tmp, out):
    """The closed loop's derived outputs for the forces u (2,) and controller channels aux (6,)."""
    ff, fr, nf, nr, cth, zf, zr, xf, xr = _forces(t, y, p, rp)
    rhs_actuated(t, y, p, rp, u[0], u[1], tmp)
    out[0] = zf
    out[1] = zr
    out[2] = u[0]
    out[3] = u[1]
    out[4] = nf
    out[5] = nr
    out[6] = xf - p[P_XSF]
    out[7] = xr - p[P_XSR]
    out[8] = y[4] - y[6] - p[P_LF] * cth * y[5]
    out[9] = y[4] - y[7] + p[P_LR] * cth * y[5]
    out[10] = tmp[4]
    for m in range(6):
        out[11 + m] = aux[m]
