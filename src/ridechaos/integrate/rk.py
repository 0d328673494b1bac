"""The stepping kernels: one compiled loop per step-size policy, generic over tableau, system and observer.

The system and the observer are plug-ins resolved at compile time from the
type of their tag (:mod:`ridechaos.integrate.plugins`): the kernel calls
``rhs_of(system, t, y, out)`` for dy/dt and, after every accepted step from
``t0`` to ``t0 + h``, ``observe_of(ostate, system, t0, h, y0, y1, K, P)`` with
the states at both ends, the stage matrix ``K`` (s + 1 rows: the stages and
``f(t0 + h, y1)``) and the dense-output matrix ``P`` of the tableau, so that an
observer can evaluate the solution anywhere in the step (:func:`dense_eval`).
The observer returns 0 to continue, a stop code >= 10, or
:data:`STATE_CHANGED` after modifying ``y1`` in place.  Both are inlined:
the specialised kernel is one loop.

Kernels are pure: all buffers are arguments or locals, ``y`` is updated in
place and holds the final state on return.  Python never loops over steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .plugins import is_package_tag, observe_of, rhs_of, step_factor_of
from .stepsize import make_step_control

__all__ = [
    "STATUS_OK", "STATUS_NONFINITE", "STATUS_STEP_UNDERFLOW", "STATUS_MAX_STEPS", "STATUS_PAUSED",
    "STATUS_DIVERGED", "STATUS_BUFFER_FULL", "STATUS_DEGENERATE", "STATUS_NO_DESIGN", "STATE_CHANGED",
    "RunStatus", "dense_eval", "fixed_kernel", "adaptive_kernel", "integrate_fixed", "integrate_adaptive",
]

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_STEP_UNDERFLOW = 2
STATUS_MAX_STEPS = 3
#: The adaptive kernel stopped after its budget of accepted steps (``piece_steps``); continue it from t, y and the
#: returned step (a run in pieces, :mod:`ridechaos.integrate.pieces`).
STATUS_PAUSED = 4
#: A state exceeded the divergence bound (observers that check it).
STATUS_DIVERGED = 10
#: An observer's output buffer is full.
STATUS_BUFFER_FULL = 11
#: An observer met a degenerate state it cannot continue from (e.g. a tangent vector of zero norm).
STATUS_DEGENERATE = 12
#: Not run: the member's controller has no design on its configuration (a controlled ensemble's member whose
#: design raised :class:`ridechaos.errors.DesignError`, e.g. no period-1 target orbit).
STATUS_NO_DESIGN = 20
#: Consecutive rejected steps with a non-finite trial state after which the adaptive kernel gives up.
MAX_NONFINITE_REJECTIONS = 8
#: Returned by an observer that modified y1 in place (e.g. re-orthonormalised tangent vectors):
#: the kernel re-evaluates f(t1, y1) before the next step and goes on.
STATE_CHANGED = -1

_MESSAGES = {
    STATUS_OK: "completed",
    STATUS_NONFINITE: "the state became non-finite (NaN or inf)",
    STATUS_STEP_UNDERFLOW: "the adaptive step size fell below the floating-point resolution of t",
    STATUS_MAX_STEPS: "the adaptive solver reached solver.max_steps",
    STATUS_PAUSED: "paused after the piece's accepted steps (to be continued)",
    STATUS_DIVERGED: "diverged: a state exceeded solver.divergence_bound",
    STATUS_BUFFER_FULL: "an output buffer is full (more samples than allocated)",
    STATUS_DEGENERATE: "degenerate state: a separation or tangent vector shrank to exactly zero",
    STATUS_NO_DESIGN: "not run: the controller has no design on this configuration (no target orbit)",
}



@dataclass(frozen=True)
class RunStatus:
    """Outcome of a kernel call.

    Attributes
    ----------
    code : int
        0 completed, 1 non-finite state, 2 step-size underflow, 3 step limit, 4 paused (adaptive, a piece's
        budget of accepted steps spent), >= 10 stopped by the observer.
    steps : int
        Accepted steps taken (adaptive: counted from ``accepted0``, i.e. of the whole run).
    t_end : float
        Time reached [s].
    rejected : int
        Rejected steps (adaptive only; counted from ``rejected0``).
    message : str
    h_next : float
        The adaptive solver's proposed next step [s] (0 for fixed steps): a paused run continues with it.
    """

    code: int
    steps: int
    t_end: float
    rejected: int = 0
    message: str = ""
    h_next: float = 0.0

    @property
    def success(self) -> bool:
        return self.code == STATUS_OK


@njit(inline="always")
def dense_eval(theta, h, y0, K, P, out):
    """Evaluate the step's dense output at ``t0 + theta * h`` into ``out``."""
    n = y0.shape[0]
    nrow, q = P.shape
    for m in range(n):
        out[m] = 0.0
    for j in range(nrow):
        w = 0.0
        th = theta
        for k in range(q):
            w += P[j, k] * th
            th *= theta
        if w != 0.0:
            for m in range(n):
                out[m] += w * K[j, m]
    for m in range(n):
        out[m] = y0[m] + h * out[m]


@njit(_nrt=False, nogil=True)
def fixed_kernel(system, ostate, A, b, c, P, y, t0, h, nsteps, work, step0=0, k0_given=False):
    """Fixed-step explicit Runge–Kutta: steps ``step0`` to ``step0 + nsteps`` of size ``h`` from ``t0``.

    Returns ``(code, steps_taken, t_end)``; ``y`` (shape (n,)) is the state at
    ``t0 + step0 h`` on entry and the final state on return.  Times are
    ``t0 + i h`` (no accumulated round-off), so a run continued from ``step0``
    is bit-identical to one taken in a single call; a stage at the step's end
    (c_i = 1) uses the end time itself.  ``work`` is a (s + 5, n) scratch array;
    its row 0 holds f at the final state on a completed return, and with
    ``k0_given`` it is taken as f at the initial state (the previous piece's),
    not evaluated again.
    Compiled without numba's reference counting (``_nrt=False``): the hot loop
    then holds no atomic increments, which doubled its speed.
    """
    s = b.shape[0]
    n = y.shape[0]
    K = work[: s + 1]
    kb = work[s + 1]  # stage buffer: f writes here, then it is copied into K
    yt = work[s + 2]
    y0 = work[s + 3]
    if not k0_given:
        rhs_of(system, t0 + step0 * h, y, kb)
        for m in range(n):
            K[0, m] = kb[m]
    for step in range(step0, step0 + nsteps):
        t = t0 + step * h
        for m in range(n):
            y0[m] = y[m]
        for i in range(1, s):
            for m in range(n):
                yt[m] = y0[m]
            for j in range(i):
                w = h * A[i, j]
                if w != 0.0:  # explicit tableaux are sparse (RK4: one entry per stage)
                    for m in range(n):
                        yt[m] += w * K[j, m]
            ti = t0 + (step + 1) * h if c[i] == 1.0 else t + c[i] * h
            rhs_of(system, ti, yt, kb)
            for m in range(n):
                K[i, m] = kb[m]
        for j in range(s):
            w = h * b[j]
            if w != 0.0:
                for m in range(n):
                    y[m] += w * K[j, m]
        total = 0.0
        for m in range(n):
            total += y[m]
        t1 = t0 + (step + 1) * h
        if not math.isfinite(total):
            return STATUS_NONFINITE, step + 1 - step0, t1
        rhs_of(system, t1, y, kb)
        for m in range(n):
            K[s, m] = kb[m]
        code = observe_of(ostate, system, t, h, y0, y, K, P)
        if code == STATE_CHANGED:
            rhs_of(system, t1, y, kb)
        elif code != 0:
            return code, step + 1 - step0, t1
        for m in range(n):
            K[0, m] = kb[m]
    return STATUS_OK, nsteps, t0 + (step0 + nsteps) * h


@njit(_nrt=False, nogil=True)
def adaptive_kernel(system, ostate, ctrl, A, b, c, E, P, err_order, y, t0, t_end, h0, h_max, rtol, atol, max_steps,
                    work, piece_steps=0, accepted0=0, rejected0=0, k0_given=False):
    """Embedded explicit Runge–Kutta with error control, from ``t0`` exactly to ``t_end``.

    The local error estimate ``h * sum_j E_j K_j`` is measured in the RMS norm
    scaled by ``atol + rtol * max(|y0|, |y1|)``; the step factor comes from the
    step-size controller ``ctrl`` (:mod:`ridechaos.integrate.stepsize`; the
    standard one: ``0.9 * err**(-1 / (err_order + 1))`` clipped to [0.2, 10], no
    increase right after a rejection).  ``h0 <= 0`` selects the initial
    step by Hairer's algorithm.  ``work`` is a (s + 5, n) scratch array.

    In pieces: with ``piece_steps`` > 0 the kernel returns :data:`STATUS_PAUSED`
    after that many accepted steps (unless t_end is reached).  Between accepted
    steps its whole state is t, y, the proposed step h, the counts (``max_steps``
    bounds ``accepted0`` + the steps taken here) and the observer's arrays
    (right after an accepted step no rejection is pending and no non-finite
    trial counted), so a call from (t, y) with ``h0`` = h, ``accepted0``,
    ``rejected0`` and ``k0_given`` (row 0 of ``work`` = the FSAL stage f(t, y)
    as left by the paused call) continues bit-identically to one call.

    Returns ``(code, accepted, rejected, t, h)``: counts including ``accepted0``,
    ``rejected0``; h the proposed next step [s].
    """
    s = b.shape[0]
    n = y.shape[0]
    K = work[: s + 1]
    kb = work[s + 1]
    yt = work[s + 2]
    y0 = work[s + 3]
    y1 = work[s + 4]
    expo = -1.0 / (err_order + 1.0)
    t = t0
    accepted = accepted0
    rejected = rejected0
    if not k0_given:
        rhs_of(system, t, y, kb)
        total = 0.0
        for m in range(n):
            K[0, m] = kb[m]
            total += kb[m]
        if not math.isfinite(total):
            return STATUS_NONFINITE, accepted, rejected, t, h0
    if h0 > 0.0:
        h = h0
    else:  # Hairer, Norsett & Wanner, Solving ODE I, p. 169
        d0 = 0.0
        d1 = 0.0
        for m in range(n):
            sc = atol + rtol * abs(y[m])
            d0 += (y[m] / sc) ** 2
            d1 += (K[0, m] / sc) ** 2
        d0 = math.sqrt(d0 / n)
        d1 = math.sqrt(d1 / n)
        hh = 1e-6 if (d0 < 1e-5 or d1 < 1e-5 or not math.isfinite(d1)) else 0.01 * d0 / d1
        hh = min(hh, h_max)
        for m in range(n):
            yt[m] = y[m] + hh * K[0, m]
        rhs_of(system, t + hh, yt, kb)
        d2 = 0.0
        for m in range(n):
            sc = atol + rtol * abs(y[m])
            d2 += ((kb[m] - K[0, m]) / sc) ** 2
        d2 = math.sqrt(d2 / n) / hh
        if max(d1, d2) <= 1e-15:
            h1 = max(1e-6, hh * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (err_order + 1.0))
        h = min(100 * hh, h1, h_max)
    nonfinite = 0
    just_rejected = False
    while t < t_end:
        if accepted >= max_steps:
            return STATUS_MAX_STEPS, accepted, rejected, t, h
        h = min(h, h_max)
        last = False
        if t + h >= t_end:
            h = t_end - t
            last = True
        if h <= 4.0 * 2.220446049250313e-16 * abs(t):
            return STATUS_STEP_UNDERFLOW, accepted, rejected, t, h
        for i in range(1, s):
            for m in range(n):
                acc = 0.0
                for j in range(i):
                    acc += A[i, j] * K[j, m]
                yt[m] = y[m] + h * acc
            rhs_of(system, t + c[i] * h, yt, kb)
            for m in range(n):
                K[i, m] = kb[m]
        total = 0.0
        for m in range(n):
            acc = 0.0
            for j in range(s):
                acc += b[j] * K[j, m]
            y1[m] = y[m] + h * acc
            total += y1[m]
        t1 = t_end if last else t + h
        if not math.isfinite(total):
            err = math.inf
            nonfinite += 1
            if nonfinite >= MAX_NONFINITE_REJECTIONS:
                return STATUS_NONFINITE, accepted, rejected, t, h
        else:
            nonfinite = 0
            rhs_of(system, t1, y1, kb)
            for m in range(n):
                K[s, m] = kb[m]
            err = 0.0
            for m in range(n):
                acc = 0.0
                for j in range(s + 1):
                    acc += E[j] * K[j, m]
                sc = atol + rtol * max(abs(y[m]), abs(y1[m]))
                err += (h * acc / sc) ** 2
            err = math.sqrt(err / n)
        if err <= 1.0:
            for m in range(n):
                y0[m] = y[m]
                y[m] = y1[m]
            code = observe_of(ostate, system, t, h, y0, y, K, P)
            t = t1
            accepted += 1
            if code == STATE_CHANGED:
                rhs_of(system, t, y, kb)
                for m in range(n):
                    K[s, m] = kb[m]
            elif code != 0:
                return code, accepted, rejected, t, h
            for m in range(n):
                K[0, m] = K[s, m]
            factor = step_factor_of(ctrl, err, expo, True, just_rejected)
            just_rejected = False
            h *= factor
            if piece_steps > 0 and accepted - accepted0 >= piece_steps and t < t_end:
                return STATUS_PAUSED, accepted, rejected, t, h
        else:
            rejected += 1
            just_rejected = True
            h *= step_factor_of(ctrl, err, expo, False, False)
    return STATUS_OK, accepted, rejected, t, h


def _message(code: int) -> str:
    return _MESSAGES.get(code, f"stopped by the observer (code {code})")


def _kernels(system, ostate, ctrl=None):
    """The cached kernels for the package's own plug-ins, uncached ones otherwise (numba cannot see
    when user plug-in code changes, so their specialisations must not outlive the process)."""
    if is_package_tag(system[0]) and is_package_tag(ostate[0]) and (ctrl is None or is_package_tag(ctrl[0])):
        return fixed_kernel, adaptive_kernel
    return _fixed_kernel_uncached, _adaptive_kernel_uncached


_fixed_kernel_uncached = njit(fixed_kernel.py_func, cache=False, _nrt=False)
_adaptive_kernel_uncached = njit(adaptive_kernel.py_func, cache=False, _nrt=False)


def _work(tableau, y) -> np.ndarray:
    return np.empty((tableau.stages + 5, y.shape[0]))


def integrate_fixed(system, ostate, tableau, y, t0, h, nsteps, step0=0, *, k0=None, k0_given=False) -> RunStatus:
    """Run :func:`fixed_kernel`; ``y`` (float64, C-contiguous) is updated in place.

    Parameters
    ----------
    system, ostate : tuples starting with a registered tag (:mod:`ridechaos.integrate.plugins`)
    tableau : ButcherTableau
    y : (n,) float64 array, initial state in, final state out
    t0 : float, initial time [s]
    h : float, step [s], > 0
    nsteps : int, >= 0
    step0 : int, >= 0
        Index of the first step: y is the state at t0 + step0 h (a run continued in pieces).
    k0 : (n,) float64 array, optional
        The first stage: on return f at the final state (after a completed call); with ``k0_given`` it is
        used as f at the initial state instead of evaluating it (the previous piece's k0), which continues a
        run bit-identically even where f reads state the observer changes (a delay history).
    """
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"step size must be positive and finite, got {h!r}")
    kern = _kernels(system, ostate)[0]
    work = _work(tableau, y)
    given = k0 is not None and bool(k0_given)
    if given:
        work[0] = k0
    code, steps, t_end = kern(system, ostate, tableau.A, tableau.b, tableau.c, tableau.P, y, float(t0), float(h),
                              int(nsteps), work, int(step0), given)
    if k0 is not None:
        k0[:] = work[0]
    return RunStatus(int(code), int(steps), float(t_end), 0, _message(int(code)))


def integrate_adaptive(system, ostate, tableau, y, t0, t_end, *, rtol, atol, h_max, h0=0.0,
                       max_steps=100_000_000, piece_steps=0, accepted0=0, rejected0=0, k0=None,
                       k0_given=False, control=None) -> RunStatus:
    """Run :func:`adaptive_kernel` from ``t0`` to ``t_end`` [s]; ``y`` is updated in place.

    ``h0`` [s] the first step (<= 0: chosen); ``piece_steps`` > 0 pauses after that many accepted steps
    (code :data:`STATUS_PAUSED`; continue from ``t_end`` with ``h0 = h_next``, ``accepted0 = steps``,
    ``rejected0 = rejected`` and ``k0_given``); ``k0`` (n,) as in :func:`integrate_fixed`: f at the state
    on return (after a completed or paused call), the initial f with ``k0_given``; ``control`` the
    step-size controller state (:func:`ridechaos.integrate.stepsize.make_step_control`, default standard;
    its arrays carry its memory between pieces).
    """
    if not tableau.adaptive:
        raise ValueError(f"{tableau.name} has no embedded error estimate")
    ctrl = make_step_control() if control is None else control
    kern = _kernels(system, ostate, ctrl)[1]
    work = _work(tableau, y)
    given = k0 is not None and bool(k0_given)
    if given:
        work[0] = k0
    code, acc, rej, t, h = kern(system, ostate, ctrl, tableau.A, tableau.b, tableau.c, tableau.E, tableau.P,
                                tableau.error_order, y, float(t0), float(t_end), float(h0), float(h_max), float(rtol),
                                float(atol), int(max_steps), work, int(piece_steps), int(accepted0), int(rejected0),
                                given)
    if k0 is not None:
        k0[:] = work[0]
    return RunStatus(int(code), int(acc), float(t), int(rej), _message(int(code)), float(h))
