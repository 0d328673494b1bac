"""Pieces shared by the compiled controllers: the closed-loop system layout, outputs and the
half car's input map.

A closed-loop system is the tuple ``(tag, p, rp, cp, H, w, pn)``:

* ``p``, ``rp``: the plant's packed parameters and road (:mod:`ridechaos.models.halfcar`);
* ``cp``: the controller's float parameters, ``cp[C_ACTIVE]`` (0 before the switch-on, 1 after),
  ``cp[C_TAU]`` the delay tau [s], ``cp[C_FMAX]`` the actuator saturation F_max [N] (0: none),
  ``cp[C_LAG]`` the actuator time constant [s] (0: ideal), then the controller's own (its module's ``CP_*``);
* ``H``: the delay history (:mod:`ridechaos.control.history`);
* ``w``: scratch (``W_SIZE``);
* ``pn``: the *nominal* packed parameters the controller's model terms use (= ``p`` unless the
  plant is perturbed: robustness studies).

The state is the car's 8 states, the controller's internal states (integrals of the tracking error,
filter states), then, when the actuator has a lag, its two forces (:func:`actuate`), all integrated
with the plant.  Every controller writes the same
derived outputs :data:`CL_OUTPUT_NAMES`.
"""

from __future__ import annotations

import math
from collections import namedtuple

from .._jit import njit
from ..integrate.plugins import register_system
from ..models.halfcar import P_LF, P_LR, P_MB, P_J, P_XSF, P_XSR, _forces, rhs_actuated, stop_outputs

__all__ = ["in_threads", "LoopSystem", "closed_loop_system", "CL_OUTPUT_NAMES", "CL_OUTPUT_UNITS", "C_ACTIVE", "C_TAU", "C_FMAX", "C_LAG", "C_OWN", "N_ACTUATOR_STATES",
           "W_SIZE", "W_DZ", "W_FZ", "actuate", "actuate_rhs", "forces_for", "cl_outputs", "nominal_accel"]

C_ACTIVE, C_TAU, C_FMAX, C_LAG, C_OWN = 0, 1, 2, 3, 4
#: The actuator-lag states, the last two of a closed-loop state when ``cp[C_LAG]`` > 0.
N_ACTUATOR_STATES = 2
# scratch layout: delayed state (16), two 8-vectors, u (2), aux (6), dz (4), fuzzy (12), commanded u (2), lag (2)
W_YD, W_T1, W_T2, W_U, W_AUX, W_DZ, W_FZ, W_UC, W_DA, W_SIZE = 0, 16, 24, 32, 34, 40, 44, 56, 58, 60

CL_OUTPUT_NAMES = ("road_f", "road_r", "u_f", "u_r", "tire_force_f", "tire_force_r", "suspension_deflection_f",
                   "suspension_deflection_r", "suspension_rate_f", "suspension_rate_r", "body_acceleration",
                   "sliding_surface_heave", "sliding_surface_pitch", "switching_gain_heave", "switching_gain_pitch",
                   "switching_term_heave", "switching_term_pitch", "u_cmd_f", "u_cmd_r", "jounce_stop_force_f",
                   "jounce_stop_force_r", "rebound_stop_force_f", "rebound_stop_force_r")
CL_OUTPUT_UNITS = ("m", "m", "N", "N", "N", "N", "m", "m", "m/s", "m/s", "m/s^2", "m/s", "rad/s", "m/s^2",
                   "rad/s^2", "m/s^2", "rad/s^2", "N", "N", "N", "N", "N", "N")
N_CL_OUTPUTS = len(CL_OUTPUT_NAMES)
#: Where the outputs' groups start: the six controller channels (w[W_AUX:W_AUX+6]), the two switching terms
#: among them (read back one period later by the sliding laws), the commanded forces, the four stop forces.
O_AUX = CL_OUTPUT_NAMES.index("sliding_surface_heave")
O_SWITCHING = CL_OUTPUT_NAMES.index("switching_term_heave")
O_UCMD = CL_OUTPUT_NAMES.index("u_cmd_f")
O_STOPS = CL_OUTPUT_NAMES.index("jounce_stop_force_f")

#: The closed-loop system the kernels run (a numba-compatible named tuple; module docstring): the tag, the
#: plant's packed parameters ``p`` and road ``rp``, the controller's parameters ``cp``, the delay history ``H``
#: (:class:`ridechaos.control.history.History`), the scratch ``w`` (``W_*`` slots), the nominal parameters ``pn``.
LoopSystem = namedtuple("LoopSystem", ["tag", "p", "rp", "cp", "H", "w", "pn"])


@njit(inline="always")
def actuate(y, cp, w, dact):
    """The actuator between the controller and the plant: the commanded forces w[W_U:W_U+2] [N] are kept in
    w[W_UC:W_UC+2], saturated at +-F_max (``cp[C_FMAX]`` > 0) and passed through the first-order lag
    tau_a u_a' = sat(u_c) - u_a (``cp[C_LAG]`` = tau_a > 0 [s], states y[-2:], derivatives into dact);
    the applied forces replace w[W_U:W_U+2].  Writes only."""
    n = y.shape[0]
    fmax = cp[C_FMAX]
    ta = cp[C_LAG]
    for m in range(2):
        uc = w[W_U + m]
        w[W_UC + m] = uc
        if fmax > 0.0:
            uc = min(max(uc, -fmax), fmax)
        if ta > 0.0:
            ua = y[n - 2 + m]
            dact[m] = (uc - ua) / ta
            w[W_U + m] = ua
        else:
            dact[m] = 0.0
            w[W_U + m] = uc


@njit(inline="always")
def actuate_rhs(y, cp, w, out):
    """:func:`actuate` inside a right-hand side: the lag derivatives go to the state's last two slots when
    there is a lag (and those slots exist), else to scratch."""
    n = y.shape[0]
    if cp[C_LAG] > 0.0:
        actuate(y, cp, w, out[n - 2:n])
    else:
        actuate(y, cp, w, w[W_DA:W_DA + 2])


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
def cl_outputs(t, y, p, rp, u, aux, tmp, out, ucmd):
    """The closed loop's derived outputs for the applied forces u (2,), controller channels aux (6,) and the
    commanded forces ucmd (2,)."""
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
        out[O_AUX + m] = aux[m]
    out[O_UCMD] = ucmd[0]
    out[O_UCMD + 1] = ucmd[1]
    stop_outputs(y, p, out, O_STOPS)


def closed_loop_system(name: str, law, n_states: int):
    """Register the closed loop of a controller ``law(t, y, system, dz)`` with ``n_states`` own states.

    The law writes the commanded forces (u_f, u_r) [N] into ``w[W_U:W_U+2]``, its channels (sliding surfaces,
    gains, switching terms) into ``w[W_AUX:W_AUX+6]`` (zeroed before it is called) and its states'
    derivatives into ``dz`` (``n_states``); it reads the system's fields and may use the rest of ``w`` as
    scratch.  The right-hand side is then law, actuator (:func:`actuate_rhs`), car (``rhs_actuated``); the
    outputs are law, actuator, :func:`cl_outputs`: the one loop every controller shares
    (docs/howto/extend.md)."""
    nz = int(n_states)
    if not 0 <= nz <= W_FZ - W_DZ:
        raise ValueError(f"{name}: a controller has 0 to {W_FZ - W_DZ} own states, not {nz}")

    @njit(inline="always", cache=False)
    def rhs(t, y, system, out):
        w = system.w
        law(t, y, system, out[8:8 + nz])
        actuate_rhs(y, system.cp, w, out)
        rhs_actuated(t, y, system.p, system.rp, w[W_U], w[W_U + 1], out)

    @njit(inline="always", cache=False)
    def outputs(t, y, system, out):
        w = system.w
        for m in range(6):
            w[W_AUX + m] = 0.0
        law(t, y, system, w[W_DZ:W_DZ + nz])
        actuate(y, system.cp, w, w[W_DA:W_DA + 2])
        cl_outputs(t, y, system.p, system.rp, w[W_U:W_U + 2], w[W_AUX:W_AUX + 6], w[W_T1:W_T1 + 8], out,
                   w[W_UC:W_UC + 2])

    return register_system(f"closed_loop_{name}", rhs, outputs=outputs, n_outputs=N_CL_OUTPUTS)


def in_threads(fn, items, workers: int | None = None, done=None) -> list:
    """[fn(x) for x in items] on up to ``workers`` threads (default numba's thread count,
    ``NUMBA_NUM_THREADS``), in the items' order; ``done()`` after each.  The stepping kernels release the GIL
    (``nogil``), so the items' integrations and designs overlap; each item has its own arrays, so a result does
    not depend on the thread count.  An error or an interrupt starts no new item and is raised once the running
    ones end."""
    if workers is None:
        import numba

        workers = numba.get_num_threads()
    done = done or (lambda: None)
    if workers <= 1 or len(items) <= 1:
        out = []
        for x in items:
            out.append(fn(x))
            done()
        return out
    from concurrent.futures import ThreadPoolExecutor, as_completed

    out = [None] * len(items)
    futures = {}
    with ThreadPoolExecutor(max_workers=min(workers, len(items))) as pool:
        try:
            for i, x in enumerate(items):
                futures[pool.submit(fn, x)] = i
            for f in as_completed(futures):
                out[futures[f]] = f.result()
                done()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return out
