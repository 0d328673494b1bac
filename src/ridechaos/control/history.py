"""Delay-differential integration in the ordinary stepping kernels: a ring-buffer history.

A delay equation y'(t) = f(t, y(t), y(t - tau)) is stepped by the same
compiled Runge-Kutta kernels as an ODE.  The system tuple carries a history
``H`` of the accepted steps: times t_j, states y_j and derivatives
d_j = f(t_j, y_j) (the kernels' end-of-step evaluation, reused as the next
step's first stage, so storing it costs nothing).  The delayed state at any
time s is the cubic Hermite interpolant on the step [t_j, t_j+1] holding s,

    y(s) = h00 y_j + h10 dt d_j + h01 y_j+1 + h11 dt d_j+1,   theta = (s - t_j) / dt,
    h00 = (1 + 2 theta)(1 - theta)^2, h10 = theta (1 - theta)^2, h01 = theta^2 (3 - 2 theta),
    h11 = theta^2 (theta - 1),

whose error O(dt^4) keeps RK4's global order 4 (Hairer, Norsett & Wanner,
Solving ODE I, 2nd ed., sec. II.17; Bellen & Zennaro, Numerical Methods for
Delay Differential Equations, OUP 2003, ch. 4).  Before the first stored point
the history is a constant vector (``hconst``, by default the initial state);
"the uncontrolled run" as history is obtained by running the loop with the
controller off for at least tau before switching it on.

The observer :data:`DELAY` pushes every accepted step into ``H`` and then
hands the step to an inner observer (a :class:`~ridechaos.integrate.observers.Recorder`).
Every stage time of a step lies at most one step after the last stored point,
so a delay tau >= dt reads stored data only (checked by :func:`make_history`).
Fixed steps use a direct index; variable steps (the adaptive solver with
``h_max <= tau / 2``) a binary search in the ring.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .._jit import njit
from ..integrate.plugins import observe_of, outputs_of, register_observer
from ..integrate.registers import dense_of, register_dense_steps
from ..io import check_memory

__all__ = ["DELAY", "History", "make_history", "history_start", "hist_eval", "hist_aux_eval", "hist_push", "delay_observer"]

# meta slots
M_COUNT, M_NBUF, M_UNIFORM, M_T0, M_H, M_INVH, M_SIZE = range(7)

#: The delay history (a numba-compatible named tuple): the ring of times ``t`` (nbuf,), states ``y`` and
#: derivatives ``dy`` (nbuf, n), the bookkeeping ``meta`` (``M_*`` slots), the constant history before the
#: first point ``hconst`` (n,), the kept outputs ``aux`` (nbuf, n_aux) and their read-back scratch ``aux_out``.
History = namedtuple("History", ["t", "y", "dy", "meta", "hconst", "aux", "aux_out"])


def ring_size(tau_max: float, h_min: float) -> int:
    """Points the ring of a history keeps for delays up to ``tau_max`` [s] in steps of at least ``h_min`` [s]:
    the next power of two above ceil(tau_max / h_min) + 4, so that a ring index is a mask."""
    return 1 << (int(math.ceil(tau_max / h_min)) + 4).bit_length()


def make_history(n: int, tau_max: float, h: float, hconst: np.ndarray, *, uniform: bool = True,
                 h_min: float | None = None, n_aux: int = 0) -> tuple:
    """An empty history for an n-state loop with delays up to ``tau_max`` [s] and steps ``h`` [s].

    ``h_min`` (variable steps): the smallest step expected, which sizes the ring.  ``n_aux`` > 0 also
    keeps the system's first ``n_aux`` outputs at every point (a controller's own past force), read
    back by linear interpolation (:func:`hist_aux_eval`; zero before the first point).
    """
    if not tau_max >= h:
        raise ValueError(f"the delay {tau_max:g} s must be at least one step ({h:g} s)")
    hmin = h if h_min is None else h_min
    nbuf = ring_size(tau_max, hmin)
    nbytes = 8.0 * nbuf * (1 + 2 * n + n_aux)
    if nbytes > 2**26:  # a history that could not be kept: refused up front (reading the free memory costs 0.1 ms)
        check_memory(nbytes, f"the delay history (a delay of {tau_max:g} s in steps of {hmin:g} s)",
                     "give a shorter delay (control.tau) or a longer step")
    meta = np.zeros(M_SIZE)
    meta[M_NBUF] = nbuf
    meta[M_UNIFORM] = 1.0 if uniform else 0.0
    meta[M_H] = h
    meta[M_INVH] = 1.0 / h
    return History(np.zeros(nbuf), np.zeros((nbuf, n)), np.zeros((nbuf, n)), meta,
                   np.ascontiguousarray(hconst, dtype=np.float64), np.zeros((nbuf, n_aux)), np.zeros(max(n_aux, 1)))


@njit(inline="always")
def hist_push(H, t, y, d):
    """Append the point (t, y, d = y'(t)).  Inlined: a call passes the history's seven arrays field by field
    (66 words on the stack), which cost the delay loop in registers 7 % of its time (sampled, W4)."""
    tb, yb, db, meta = H.t, H.y, H.dy, H.meta
    count = int(meta[M_COUNT])
    i = count & (int(meta[M_NBUF]) - 1)  # nbuf is a power of two
    tb[i] = t
    for m in range(yb.shape[1]):
        yb[i, m] = y[m]
        db[i, m] = d[m]
    if count == 0:
        meta[M_T0] = t
    meta[M_COUNT] = count + 1


def history_start(H, t0: float, y0: np.ndarray, d0: np.ndarray) -> None:
    """Store the initial point; the kernels then push every accepted step through :data:`DELAY`."""
    hist_push(H, float(t0), np.ascontiguousarray(y0, dtype=np.float64), np.ascontiguousarray(d0, dtype=np.float64))


@njit(inline="always")
def _hermite(tb, yb, db, j0, j1, s, out, lo, hi):
    dt = tb[j1] - tb[j0]
    th = (s - tb[j0]) / dt
    if th == 0.0:
        for m in range(lo, hi):
            out[m - lo] = yb[j0, m]
        return
    if th == 1.0:
        for m in range(lo, hi):
            out[m - lo] = yb[j1, m]
        return
    u = 1.0 - th
    h00 = (1.0 + 2.0 * th) * u * u
    h10 = th * u * u * dt
    h01 = th * th * (3.0 - 2.0 * th)
    h11 = th * th * (th - 1.0) * dt
    for m in range(lo, hi):
        out[m - lo] = h00 * yb[j0, m] + h10 * db[j0, m] + h01 * yb[j1, m] + h11 * db[j1, m]


@njit(inline="always")
def _locate(H, s):
    """Global index j of the stored step [t_j, t_j+1] holding s (clipped to the kept range)."""
    tb, meta = H.t, H.meta
    count = int(meta[M_COUNT])
    nbuf = int(meta[M_NBUF])
    first = max(0, count - nbuf)
    last = count - 1
    if meta[M_UNIFORM] != 0.0:
        j = int((s - meta[M_T0]) * meta[M_INVH])
    else:
        a = first
        b = last
        while b - a > 1:  # tb increases with the global index
            mid = (a + b) // 2
            if tb[mid % nbuf] <= s:
                a = mid
            else:
                b = mid
        j = a
    if j < first:
        j = first
    if j > last - 1:
        j = last - 1
    return j


@njit(inline="always")
def hist_aux_eval(H, s, out, lo, hi):
    """Auxiliary channels lo..hi-1 at time s, linear between stored points (0 before the first)."""
    tb, meta, ab = H.t, H.meta, H.aux
    count = int(meta[M_COUNT])
    if count < 2 or s < meta[M_T0]:
        for m in range(lo, hi):
            out[m - lo] = 0.0
        return
    mask = int(meta[M_NBUF]) - 1
    j = _locate(H, s)
    i0 = j & mask
    i1 = (j + 1) & mask
    th = (s - tb[i0]) / (tb[i1] - tb[i0])
    for m in range(lo, hi):
        out[m - lo] = ab[i0, m] + th * (ab[i1, m] - ab[i0, m])


@njit(inline="always")
def hist_eval(H, s, out, lo, hi):
    """Components lo..hi-1 of y(s) into out[0:hi-lo]: Hermite on the stored step holding s, the constant
    history before the first point, the last step's extrapolation after the last (never for tau >= 2 dt)."""
    tb, yb, db, meta, hc = H.t, H.y, H.dy, H.meta, H.hconst
    count = int(meta[M_COUNT])
    if count == 0 or s < meta[M_T0]:
        for m in range(lo, hi):
            out[m - lo] = hc[m]
        return
    if count == 1:
        for m in range(lo, hi):
            out[m - lo] = yb[0, m]
        return
    mask = int(meta[M_NBUF]) - 1
    j = _locate(H, s)
    _hermite(tb, yb, db, j & mask, (j + 1) & mask, s, out, lo, hi)


@njit(inline="always")
def _delay_observe(ostate, system, t0, h, y0, y1, K, P):
    H = ostate[1]
    ab = H.aux
    if ab.shape[1] > 0:
        i = int(H.meta[M_COUNT]) & (int(H.meta[M_NBUF]) - 1)
        buf = ostate[3]
        outputs_of(system, t0 + h, y1, buf)
        for m in range(ab.shape[1]):
            ab[i, m] = buf[m]
    hist_push(H, t0 + h, y1, K[K.shape[0] - 1])
    return observe_of(ostate[2], system, t0, h, y0, y1, K, P)


#: The history-recording observer: state ``(DELAY.tag, H, inner_observer_state)``.
DELAY = register_observer("delay_history", _delay_observe)


@njit(inline="always")
def _delay_dense(ostate, t0, h):
    """The history reads only f at the step's end (kept in every step): the stages as the inner observer needs."""
    return dense_of(ostate[2], t0, h)


register_dense_steps(DELAY, _delay_dense)


def delay_observer(H: tuple, inner: tuple, n_outputs: int = 0) -> tuple:
    """The observer state; ``n_outputs``: the system's output count when the history keeps auxiliaries."""
    return (DELAY.tag, H, inner, np.zeros(max(n_outputs, 1)))
