"""``sine`` and ``wavelength``: the paper's sinusoidal road.

X_fd = A sin(omega t), X_rd = A sin(omega t + alpha).  ``sine``: omega = 2 pi f (``road.frequency``), alpha =
``road.phase``.  ``wavelength``: omega = 2 pi v / lambda and the rear wheel sees the front profile delayed
by the wheelbase, alpha = -omega (l_f + l_r) / v.  The packed data ``(A, omega, cos alpha, sin alpha,
t_1, sin_1, cos_1, t_2, sin_2, cos_2)`` caches its last two evaluations: RK4's stages 2 and 3 ask for the same
time, and a step starts where the last one ended, which then costs no sin or cos; the second entry keeps the
full car's two tracks (t and t - shift, :mod:`ridechaos.models.fullcar`) from evicting each other.  So a packed
road is private to one run at a time.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..integrate.lanes import CONTRACT, register_road_lanes
from ..integrate.plugins import register_road
from ..integrate.registers import register_road_registers
from ..integrate.vecmath import SINCOS_MAX_ARG, sincos, sincos_reduced
from . import Road, frequency_from_speed

ROAD = {"name": ["sine", "wavelength"], "order": 0, "periodic": True,
        "doc": "A sin(omega t), the rear at phase alpha (the paper's road); or by wavelength and speed"}


@njit(inline="always")
def evaluate(t, rp):
    """(z_f, z_r, dz_f/dt, dz_r/dt) [m, m/s]: one sin and one cos per new time, the rear by angle addition."""
    d = rp[1]
    amp = d[0]
    omega = d[1]
    if t == d[4]:  # a time seen last (RK4 stages 2 and 3, a step's start): reuse sin, cos
        s = d[5]
        c = d[6]
    elif t == d[7]:  # the time seen before it (the full car's other track)
        s = d[8]
        c = d[9]
    else:
        s = math.sin(omega * t)
        c = math.cos(omega * t)
        d[7] = d[4]
        d[8] = d[5]
        d[9] = d[6]
        d[4] = t
        d[5] = s
        d[6] = c
    ca = d[2]
    sa = d[3]
    return amp * s, amp * (s * ca + c * sa), amp * omega * c, amp * omega * (c * ca - s * sa)


SINE = register_road("sine", evaluate)


@njit(inline="always", fastmath=CONTRACT)
def evaluate_lanes(L, t, rl, F):
    """:func:`evaluate` in SIMD lanes: F[0:4, l] at the lane times t[l], ``rl = (tag, RQ)`` with the packed data
    as rows RQ (10, L); the inline sincos (ridechaos.integrate.lanes)."""
    d = rl[1]
    for l in range(L):
        amp = d[0, l]
        omega = d[1, l]
        s, c = sincos_reduced(omega * t[l])
        ca = d[2, l]
        sa = d[3, l]
        F[0, l] = amp * s
        F[1, l] = amp * (s * ca + c * sa)
        F[2, l] = amp * omega * c
        F[3, l] = amp * omega * (c * ca - s * sa)


def lanes_valid(RP: np.ndarray, t_end: float) -> bool:
    """The lanes' sincos is within 1 ulp while |omega t| <= SINCOS_MAX_ARG (about 1.6e6 rad)."""
    return bool(np.all(np.abs(RP[:, 1]) * abs(t_end) <= SINCOS_MAX_ARG))


register_road_lanes(SINE, evaluate_lanes, lanes_valid)


@njit(inline="always", fastmath=CONTRACT)
def evaluate_registers(t, rp):
    """:func:`evaluate` for the register kernel (ridechaos.integrate.registers): the inline sincos (within 1 ulp,
    libm's beyond its range), no cache (the kernel evaluates each distinct stage time once)."""
    d = rp[1]
    amp = d[0]
    omega = d[1]
    s, c = sincos(omega * t)
    ca = d[2]
    sa = d[3]
    return amp * s, amp * (s * ca + c * sa), amp * omega * c, amp * omega * (c * ca - s * sa)


register_road_registers(SINE, evaluate_registers)


#: The two cache entries (t, sin, cos) of a new packed road: no time seen.
_EMPTY_CACHE = (math.nan, 0.0, 0.0, math.nan, 0.0, 0.0)


def make(cfg) -> Road:
    r = cfg.road
    if r.kind == "sine":
        omega = 2 * math.pi * r.frequency
        d = np.array([r.amplitude, omega, math.cos(r.phase), math.sin(r.phase), *_EMPTY_CACHE])
        return Road("sine", (SINE.tag, d), 1.0 / r.frequency,
                    f"sine A={r.amplitude:g} m f={r.frequency:g} Hz alpha={r.phase:g} rad")
    wheelbase = cfg.vehicle.lf + cfg.vehicle.lr
    f = frequency_from_speed(r.speed, r.wavelength)
    omega = 2 * math.pi * f
    alpha = -omega * wheelbase / r.speed
    d = np.array([r.amplitude, omega, math.cos(alpha), math.sin(alpha), *_EMPTY_CACHE])
    return Road("wavelength", (SINE.tag, d), 1.0 / f,
                f"sinusoidal road lambda={r.wavelength:g} m at v={r.speed:g} m/s (f={f:g} Hz), "
                f"rear delay {wheelbase / r.speed:g} s")
