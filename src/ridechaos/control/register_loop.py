"""The closed loop in registers (:mod:`ridechaos.integrate.registers`): one controlled run of the half car with its
state as a tuple, the delayed state read from the history once per distinct stage time.

A controller joins by declaring the hook ``register_law`` (its ``CONTROLLER`` literal) and defining, next to its
``law``, a form of it on values::

    register_law(system, y, yd, sd, cd, sth, cth, variant) -> (u_f, u_r)   [N]

with ``system`` the closed-loop tuple (:data:`ridechaos.control.common.LoopSystem`: it reads its parameters from
``system.cp`` and ``system.p``), ``y`` the car's state tuple, ``yd`` the delayed state y(t - tau) (the history's
cubic Hermite interpolant, as :func:`ridechaos.control.history.hist_eval` gives the scalar law), ``sd``, ``cd``
the sine and cosine of the delayed pitch, ``sth``, ``cth`` those of the pitch, and ``variant`` a compile-time
integer from the module's optional ``register_variant(cp) -> int`` (Python; 0 without it): a switch of the law
(e.g. Pyragas's body or suspension signals) as a constant, so that what the chosen form does not read (the
delayed pitch's sincos, unused delayed components) is never computed.  A law that reads no delayed state
declares ``LANE_READS_DELAY = False`` (as for the lanes) and the history is not read.  The loop around it is
the scalar loop's (:func:`ridechaos.control.common.closed_loop_system`): zero force before the switch-on
(``cp[C_ACTIVE]``), the saturation at +-F_max, then the car.  A register law has no states of its own and the
actuator no lag; those loops, and the laws without a register form, run on the reference kernel.

The delayed read.  With a uniform history whose delay is a whole number L of its steps (tau = L h, the
usual tau = T with the period a whole number of steps), every stage time of a step on the same grid
reads the ring at a fixed offset: the stored point y_j at the grid stages, the Hermite interpolant at
theta = 1/2 on [t_j, t_j+1] at the mid stages,

    y(t_j + h/2) = (y_j + y_j+1) / 2 + h/8 (f_j - f_j+1),

without a search, a division or scratch memory (loads and a pure expression: LLVM drops the components a
law does not read).  Any other time (a delay off the grid, a time outside the kept points, a variable-step
history) is read by :func:`~ridechaos.control.history.hist_eval`.  The two agree to rounding (a delay within
:data:`GRID_TOLERANCE` of L h, times on the grid to their own rounding).
"""

from __future__ import annotations

import math

from .._jit import njit
from ..integrate.lanes import GRID_TOLERANCE  # the same read's tolerance (farther off, hist_eval reads it)
from ..integrate.registers import CONTRACT, register_registers, road_registers_of
from ..integrate.vecmath import sincos_near
from ..models.halfcar import car_registers, prepare_registers, variant_registers
from .common import C_ACTIVE, C_FMAX, C_LAG, C_TAU, W_YD
from .history import M_COUNT, M_H, M_INVH, M_NBUF, M_T0, M_UNIFORM, hist_eval

__all__ = ["closed_loop_registers"]


def _accepts(system, y) -> bool:
    """The register form covers the loop: the car's 8 states only (no controller states, no actuator lag)."""
    return y.shape[0] == 8 and system.cp[C_LAG] == 0.0


@njit(inline="always", fastmath=CONTRACT)
def _row(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5], a[i, 6], a[i, 7])


@njit(inline="always", fastmath=CONTRACT)
def _vec(a):
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])


@njit(inline="always", fastmath=CONTRACT)
def _midpoint(Y, D, i0, i1, h8):
    """The cubic Hermite interpolant at theta = 1/2 on the stored step (i0, i1) with h8 = h / 8."""
    return ((Y[i0, 0] + Y[i1, 0]) * 0.5 + h8 * (D[i0, 0] - D[i1, 0]),
            (Y[i0, 1] + Y[i1, 1]) * 0.5 + h8 * (D[i0, 1] - D[i1, 1]),
            (Y[i0, 2] + Y[i1, 2]) * 0.5 + h8 * (D[i0, 2] - D[i1, 2]),
            (Y[i0, 3] + Y[i1, 3]) * 0.5 + h8 * (D[i0, 3] - D[i1, 3]),
            (Y[i0, 4] + Y[i1, 4]) * 0.5 + h8 * (D[i0, 4] - D[i1, 4]),
            (Y[i0, 5] + Y[i1, 5]) * 0.5 + h8 * (D[i0, 5] - D[i1, 5]),
            (Y[i0, 6] + Y[i1, 6]) * 0.5 + h8 * (D[i0, 6] - D[i1, 6]),
            (Y[i0, 7] + Y[i1, 7]) * 0.5 + h8 * (D[i0, 7] - D[i1, 7]))


@njit(inline="always", fastmath=CONTRACT)
def _ring_of(loop, tau):
    """What the fixed-offset read needs, once per kernel call: (on_grid, y, dy, meta, mask, T0, 1/h, h/8, y_const);
    on_grid is False for a variable-step history, an empty one, or a delay not a whole number of its steps."""
    H = loop.H
    meta = H.meta
    steps = tau * meta[M_INVH]
    on_grid = (meta[M_UNIFORM] != 0.0 and meta[M_COUNT] >= 1.0 and steps >= 1.0
               and abs(steps - math.floor(steps + 0.5)) <= GRID_TOLERANCE * steps)
    return (on_grid, H.y, H.dy, meta, int(meta[M_NBUF]) - 1, meta[M_T0], meta[M_INVH], 0.125 * meta[M_H],
            H.hconst)


@njit(inline="always", fastmath=CONTRACT)
def _delayed(q, t):
    """y(t - tau) (module docstring): the ring at its grid, else :func:`hist_eval`."""
    s = t - q[5]
    ring = q[7]
    if ring[0]:
        x2 = 2.0 * (s - ring[5]) * ring[6]  # twice the position in steps from the first point
        m = math.floor(x2 + 0.5)
        if abs(x2 - m) <= 2.0 * GRID_TOLERANCE * (1.0 + abs(x2)):
            k = int(m)
            if k < 0 or s < ring[5]:  # before the first point: the constant history (as hist_eval, s < T0)
                return _vec(ring[8])
            count = int(ring[3][M_COUNT])
            j = k >> 1
            if j >= count - ring[4] - 1:  # the step's first point is still kept (the ring holds mask + 1)
                if k & 1 == 0:
                    if j < count:
                        return _row(ring[1], j & ring[4])
                elif j + 1 < count:
                    return _midpoint(ring[1], ring[2], j & ring[4], (j + 1) & ring[4], ring[7])
    loop = q[3]
    yd = loop.w[W_YD:W_YD + 8]
    hist_eval(loop.H, s, yd, 0, 8)
    loop.w[W_YD + 9] = 0.0  # the scalar law's cache of this scratch (its time in W_YD + 8) no longer holds
    return _vec(yd)


def closed_loop_registers(system, register_law, register_variant=None, reads_delay: bool = True):
    """Register the register form of the closed loop ``system`` (:func:`ridechaos.control.common.closed_loop_system`)
    of a controller whose law on values is ``register_law``, its compile-time switch ``register_variant(cp) -> int``
    (None: 0) and ``reads_delay`` False for a law that reads no delayed state (module docstring)."""

    @njit(inline="always", fastmath=CONTRACT)
    def prepare(loop):
        car = prepare_registers(loop)  # (tag, p, rp, ...): the car's values
        cp = loop.cp
        tau = cp[C_TAU]
        return car[0], car[1], car[2], loop, cp[C_ACTIVE] != 0.0, tau, cp[C_FMAX], _ring_of(loop, tau)

    @njit(inline="always", fastmath=CONTRACT)
    def forcing(q, t):
        road = road_registers_of(t, q[2])
        if reads_delay and q[4]:
            d = _delayed(q, t)
        else:  # before the switch-on the law is not evaluated (the scalar loop reads no history either)
            d = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        sd, cd = sincos_near(d[1])  # dropped by the compiler where the law's variant reads no delayed pitch
        return road, d, sd, cd

    @njit(inline="always", fastmath=CONTRACT)
    def rhs(q, y, F, variant):
        sth, cth = sincos_near(y[1])
        u_f = 0.0
        u_r = 0.0
        if q[4]:
            u_f, u_r = register_law(q[3], y, F[1], F[2], F[3], sth, cth, variant >> 1)
            fmax = q[6]
            if fmax > 0.0:
                u_f = min(max(u_f, -fmax), fmax)
                u_r = min(max(u_r, -fmax), fmax)
        return car_registers(q, y, F[0], variant & 1, sth, cth, u_f, u_r)

    def variant(loop) -> int:
        """Bit 0: the car's (the stops); the bits above: the law's."""
        law = 0 if register_variant is None else int(register_variant(loop.cp))
        return variant_registers(loop) | (law << 1)

    return register_registers(system, 8, prepare, forcing, rhs, variant=variant, accepts=_accepts)
