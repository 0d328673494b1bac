"""The closed loop in registers (:mod:`ridechaos.integrate.registers`): one controlled run of the half car with its
state as a tuple, the delayed state read from the history once per distinct stage time.

A controller joins by declaring the hook ``register_law`` (its ``CONTROLLER`` literal) and defining, next to its
``law``, a form of it on values::

    register_law(system, y, yd, sd, cd, sth, cth) -> (u_f, u_r)   [N]

with ``system`` the closed-loop tuple (:data:`ridechaos.control.common.LoopSystem`: it reads its parameters from
``system.cp`` and ``system.p``), ``y`` the car's state tuple, ``yd`` the delayed state y(t - tau) (the history's
cubic Hermite interpolant, as :func:`ridechaos.control.history.hist_eval` gives the scalar law), ``sd``, ``cd``
the sine and cosine of the delayed pitch, ``sth``, ``cth`` those of the pitch.  The loop around it is the scalar
loop's (:func:`ridechaos.control.common.closed_loop_system`): zero force before the switch-on
(``cp[C_ACTIVE]``), the saturation at +-F_max, then the car.  A register law has no states of its own and the
actuator no lag; those loops, and the laws without a register form, run on the reference kernel.
"""

from __future__ import annotations

from .._jit import njit
from ..integrate.registers import CONTRACT, register_registers, road_registers_of
from ..integrate.vecmath import sincos
from ..models.halfcar import car_registers, prepare_registers, variant_registers
from .common import C_ACTIVE, C_FMAX, C_LAG, C_TAU, W_YD
from .history import hist_eval

__all__ = ["closed_loop_registers"]


def _accepts(system, y) -> bool:
    """The register form covers the loop: the car's 8 states only (no controller states, no actuator lag)."""
    return y.shape[0] == 8 and system.cp[C_LAG] == 0.0


def closed_loop_registers(system, register_law):
    """Register the register form of the closed loop ``system`` (:func:`ridechaos.control.common.closed_loop_system`)
    of a controller whose law on values is ``register_law`` (module docstring)."""

    @njit(inline="always", fastmath=CONTRACT)
    def prepare(loop):
        car = prepare_registers(loop)  # (tag, p, rp, ...): the car's values
        cp = loop.cp
        return car[0], car[1], car[2], loop, cp[C_ACTIVE] != 0.0, cp[C_TAU], cp[C_FMAX]

    @njit(inline="always", fastmath=CONTRACT)
    def forcing(q, t):
        road = road_registers_of(t, q[2])
        loop = q[3]
        if q[4]:
            yd = loop.w[W_YD:W_YD + 8]
            hist_eval(loop.H, t - q[5], yd, 0, 8)
            d = (yd[0], yd[1], yd[2], yd[3], yd[4], yd[5], yd[6], yd[7])
        else:  # before the switch-on the law is not evaluated (the scalar loop reads no history either)
            d = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        sd, cd = sincos(d[1])
        return road, d, sd, cd

    @njit(inline="always", fastmath=CONTRACT)
    def rhs(q, y, F, variant):
        sth, cth = sincos(y[1])
        u_f = 0.0
        u_r = 0.0
        if q[4]:
            u_f, u_r = register_law(q[3], y, F[1], F[2], F[3], sth, cth)
            fmax = q[6]
            if fmax > 0.0:
                u_f = min(max(u_f, -fmax), fmax)
                u_r = min(max(u_r, -fmax), fmax)
        return car_registers(q, y, F[0], variant, sth, cth, u_f, u_r)

    return register_registers(system, 8, prepare, forcing, rhs, variant=variant_registers, accepts=_accepts)
