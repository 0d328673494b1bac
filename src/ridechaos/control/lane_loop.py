"""The closed loop in SIMD lanes (:mod:`ridechaos.integrate.lanes`): delayed-feedback controllers of the half car
run as controlled ensembles, one delay history per lane.

A controller joins by declaring the hook ``lane_law`` (its ``CONTROLLER`` literal) and defining, next to its
``law``, a per-lane form of it::

    lane_law(l, y, F, Q, sth, cth) -> (u_f, u_r)   [N]

inlined into the lane loop of the right-hand side: ``y`` (n, L) the states, ``Q`` the lane rows (the car's
:func:`ridechaos.models.halfcar.pack_lanes` rows, then the controller's parameters ``cp`` from row
:data:`LQ_CP`), ``sth``, ``cth`` the sine and cosine of lane l's pitch, and ``F`` the lane forcing:

* F[0:4]: the road (z_f, z_r, dz_f/dt, dz_r/dt) [m, m/s];
* F[4:12]: the delayed car state y(t - tau) (the history's cubic Hermite interpolant, as the scalar loop's
  :func:`ridechaos.control.history.hist_eval` gives it);
* F[12], F[13]: sin and cos of the delayed pitch (0 and 1 in a block none of whose lanes reads them, when the
  module says which by an optional ``lane_delayed_pitch(L, Q) -> bool``).

The loop around the law is the scalar loop's (:func:`ridechaos.control.common.closed_loop_system`): zero force
before the switch-on (``cp[C_ACTIVE]``), the saturation at +-F_max, then the car.  A lane law has no states of
its own and the actuator no lag (those loops, and the laws without a lane form, run on the scalar kernels:
:func:`ridechaos.control.ensemble.controlled_ensemble` chooses).  A law branches by selects only (no call, no
loop), so that the lane loop vectorises.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..integrate.lanes import CONTRACT, hist_eval_lanes, register_lanes, road_lanes_of
from ..integrate.vecmath import sincos_rows
from ..models.halfcar import (L_IMB, L_IMR, P_G, P_LF, P_LR, P_SIZE, car_forces_lane, car_lane, pack_lanes,
                              stop_outputs, stop_pass_lanes, stops_in_lanes)
from .common import C_ACTIVE, C_FMAX, C_TAU, O_STOPS, O_UCMD

__all__ = ["LQ_CP", "N_LOOP_FORCING", "closed_loop_lanes", "pack_loop"]

#: The lane row of cp[0]: the controller's parameters follow the car's lane rows.
LQ_CP = L_IMR + 1
#: Lane forcing rows: the road (4), the delayed car state (8), sin and cos of the delayed pitch.
N_LOOP_FORCING = 14
_O_ACCEL = 10  # CL_OUTPUT_NAMES: body_acceleration


def pack_loop(X: np.ndarray) -> np.ndarray:
    """Lane rows of members' [p, cp, pn] (N, 2 P_SIZE + len(cp)): the car's lane rows, then cp (a lane law reads
    no nominal car)."""
    return np.concatenate([pack_lanes(X[:, :P_SIZE]), X[:, P_SIZE:X.shape[1] - P_SIZE]], axis=1)


@njit(inline="always", fastmath=CONTRACT)
def _forces_in(l, Q, u_f, u_r):
    """The applied forces: zero before the switch-on, saturated at +-F_max (:func:`common.actuate`, no lag)."""
    on = Q[LQ_CP + C_ACTIVE, l] != 0.0
    fmax = Q[LQ_CP + C_FMAX, l]
    u_f = u_f if on else 0.0
    u_r = u_r if on else 0.0
    a_f = min(max(u_f, -fmax), fmax) if fmax > 0.0 else u_f
    a_r = min(max(u_r, -fmax), fmax) if fmax > 0.0 else u_r
    return u_f, u_r, a_f, a_r


@njit(inline="always", fastmath=CONTRACT)
def car_outputs_lane(l, y, F, Q, sth, cth, a_f, a_r, o):
    """The car's closed-loop channels o[0:11, l] (:data:`ridechaos.control.common.CL_OUTPUT_NAMES`: the road's
    heights, the applied forces a_f, a_r [N], the tire forces, the suspension deflections and rates, the body's
    acceleration) of lane l, for sin, cos of its pitch; the stops' share is added apart."""
    ff, fr, nf, nr, vf, vr = car_forces_lane(l, y, F, Q, sth, cth)
    o[0, l] = F[0, l]
    o[1, l] = F[1, l]
    o[2, l] = a_f
    o[3, l] = a_r
    o[4, l] = nf
    o[5, l] = nr
    o[6, l] = y[0, l] - y[2, l] - Q[P_LF, l] * sth
    o[7, l] = y[0, l] - y[3, l] + Q[P_LR, l] * sth
    o[8, l] = vf
    o[9, l] = vr
    o[_O_ACCEL, l] = -((ff - a_f) + (fr - a_r)) * Q[L_IMB, l] - Q[P_G, l]


@njit(_nrt=False, fastmath=CONTRACT)
def _stop_outputs_loop(L, y, Q, o):
    """The stop forces into o[O_STOPS:O_STOPS + 4] and their share of the body acceleration (the signed stop
    forces s = rebound - jounce, -(s_f + s_r) / m_b), lane by lane."""
    for l in range(L):
        p = Q[:, l]
        stop_outputs(y[:, l], p, o[:, l], O_STOPS)
        o[_O_ACCEL, l] -= (o[O_STOPS + 2, l] - o[O_STOPS, l] + o[O_STOPS + 3, l] - o[O_STOPS + 1, l]) * p[L_IMB]


@njit(inline="always")
def _always(L, Q):
    return True


@njit(inline="always")
def any_switched_on(L, Q, row):
    """True if a lane of the block has its law switched on (Q[row] the law's ``C_ACTIVE`` row).  Before that the
    law's forces are 0 (:func:`_forces_in`) whatever its terms, as the scalar laws return at once, so the passes
    that only feed the law (the delayed read, the sliding laws' model terms and fuzzy gain) are skipped: an
    uncontrolled stretch costs what the passive car does, the same values."""
    on = False
    for l in range(L):
        on = on or Q[row, l] != 0.0
    return on


def closed_loop_lanes(system, lane_law, reads_delay: bool = True, delayed_pitch=None):
    """Register the lane form of the closed loop ``system`` (:func:`ridechaos.control.common.closed_loop_system`)
    of a controller whose per-lane law is ``lane_law`` (module docstring).  ``reads_delay`` False (a law that
    reads no delayed state: the module's ``LANE_READS_DELAY = False``): F[4:14] is not filled, the history is
    still kept.  ``delayed_pitch(L, Q) -> bool`` (the module's optional ``lane_delayed_pitch``): whether a lane
    of the block reads sin and cos of the delayed pitch; when none does, F[12], F[13] hold 0 and 1 and the two
    are not computed (default: always computed)."""
    needs_pitch = _always if delayed_pitch is None else delayed_pitch

    @njit(inline="always", fastmath=CONTRACT)
    def forcing(L, t, sysl, F):
        road_lanes_of(L, sysl[2], t, F)
        Q = sysl[1]
        if reads_delay and any_switched_on(L, Q, LQ_CP + C_ACTIVE):
            hist_eval_lanes(L, sysl[3], t, Q[LQ_CP + C_TAU], F, 4, 8)
            if needs_pitch(L, Q):
                sincos_rows(L, F, 5, F, 12, 13)
            else:
                for l in range(L):
                    F[12, l] = 0.0
                    F[13, l] = 1.0

    @njit(inline="always", fastmath=CONTRACT)
    def control(l, y, F, Q, sth, cth):
        """Lane l's commanded forces (u_f, u_r) and applied forces (a_f, a_r) [N] for sin, cos of its pitch."""
        u_f, u_r = lane_law(l, y, F, Q, sth, cth)
        return _forces_in(l, Q, u_f, u_r)

    @njit(inline="always", fastmath=CONTRACT)
    def rhs(L, t, y, F, sysl, k):
        Q = sysl[1]
        sincos_rows(L, y, 1, k, 0, 1)  # the pitch's sin and cos, held in k[0], k[1] until car_lane writes them
        for l in range(L):
            sth = k[0, l]
            cth = k[1, l]
            u_f, u_r, a_f, a_r = control(l, y, F, Q, sth, cth)
            car_lane(l, y, F, Q, sth, cth, a_f, a_r, k)
        if stops_in_lanes(L, Q):
            stop_pass_lanes(L, y, Q, k)

    @njit(inline="always", fastmath=CONTRACT)
    def outputs(L, t, y, F, sysl, o):
        Q = sysl[1]
        sincos_rows(L, y, 1, o, 6, 7)  # held in o[6], o[7] until the deflections are written there
        for l in range(L):
            sth = o[6, l]
            cth = o[7, l]
            u_f, u_r, a_f, a_r = control(l, y, F, Q, sth, cth)
            car_outputs_lane(l, y, F, Q, sth, cth, a_f, a_r, o)
            for m in range(11, O_UCMD):  # the sliding laws' channels: none in a lane law
                o[m, l] = 0.0
            o[O_UCMD, l] = u_f
            o[O_UCMD + 1, l] = u_r
            for m in range(4):
                o[O_STOPS + m, l] = 0.0
        if stops_in_lanes(L, Q):
            _stop_outputs_loop(L, y, Q, o)

    return register_lanes(system, 8, N_LOOP_FORCING, forcing, rhs, outputs, pack_loop, delay=True,
                          reads_history=reads_delay)
