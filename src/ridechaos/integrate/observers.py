"""Streaming observers: what a run keeps, computed while it runs, in O(1) memory per kept quantity.

:func:`record` is the general-purpose observer plug-in.  One call of the
stepping kernel feeds it every accepted step; depending on its switches it keeps

* the trajectory on a uniform output grid ``t_k = t_out0 + k dt_out``
  (decimation; off-step times by the tableau's dense output),
* stroboscopic samples ``t_k = t_s0 + k T`` (once per forcing period, at any phase),
* running max |.|, RMS and the time spent <= 0 over a time window, for the
  states and for the model's monitored outputs (tire forces give lift-off time),
* a divergence check: the run stops (code :data:`STOP_DIVERGED`) when any
  |state| exceeds the bound.

Its state is the tuple built by :class:`Recorder`; the Python side never loops
over steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .plugins import outputs_of, register_observer
from .registers import register_dense_steps, register_given_outputs
from .rk import STATUS_BUFFER_FULL, STATUS_DIVERGED, dense_eval

__all__ = ["RECORD", "STOP_DIVERGED", "STOP_BUFFER_FULL", "Recorder", "record"]

STOP_DIVERGED = STATUS_DIVERGED
STOP_BUFFER_FULL = STATUS_BUFFER_FULL

# integer switches, counters and buffer offsets (ip)
(I_TRAJ, I_TRAJ_CAP, I_TRAJ_N, I_STROBE, I_STROBE_CAP, I_STROBE_N, I_N, I_NM,
 O_TRAJ_T, O_TRAJ_Y, O_TRAJ_M, O_STROBE_T, O_STROBE_Y, O_SMAX, O_SSQ, O_SNONPOS, O_YBUF, O_MBUF, I_GIVEN,
 I_SIZE) = range(20)
# float settings and accumulators at the head of fp; the buffers follow at the O_* offsets
F_TRAJ_T0, F_TRAJ_DT, F_STROBE_T0, F_STROBE_T, F_WIN_T0, F_WIN_T1, F_BOUND, F_WIN_TIME, F_NEXT, F_NBOUND, F_SIZE = range(11)

#: Relative distance to a step end below which a sample is taken at the end itself (exact grid hits).
_GRID_EPS = 1e-9


@njit(inline="always")
def _sample(theta, h, y0, y1, K, P, fp, off):
    """State at t0 + theta h into fp[off:off + n] (the step end itself on exact grid hits)."""
    n = y1.shape[0]
    if theta >= 1.0 - _GRID_EPS:
        for m in range(n):
            fp[off + m] = y1[m]
    else:
        dense_eval(max(theta, 0.0), h, y0, K, P, fp[off:off + n])


@njit
def _record_samples(ip, fp, system, t0, h, y0, y1, K, P):
    """Trajectory and stroboscopic samples falling in (t0, t0 + h], taken only in the steps that have some.  It
    leaves ``forceinline`` unset, so numba compiles it with the flag of its caller :func:`record` (whose
    ``inline="always"`` the package's ``njit`` turns into LLVM's always-inline): it is inlined into the kernels,
    behind the branch (no call to it in simulate's fixed kernel, checked 2026-12-25)."""
    n = ip[I_N]
    nm = ip[I_NM]
    nxt = math.inf
    if ip[I_TRAJ] != 0:
        k = ip[I_TRAJ_N]
        while True:
            tk = fp[F_TRAJ_T0] + k * fp[F_TRAJ_DT]
            theta = (tk - t0) / h
            if theta > 1.0 + _GRID_EPS:
                nxt = tk
                break
            if k >= ip[I_TRAJ_CAP]:
                return STOP_BUFFER_FULL
            oy = ip[O_TRAJ_Y] + k * n
            _sample(theta, h, y0, y1, K, P, fp, oy)
            fp[ip[O_TRAJ_T] + k] = tk
            if nm > 0:
                om = ip[O_TRAJ_M] + k * nm
                outputs_of(system, tk, fp[oy:oy + n], fp[om:om + nm])
            k += 1
        ip[I_TRAJ_N] = k
    if ip[I_STROBE] != 0:
        k = ip[I_STROBE_N]
        while True:
            tk = fp[F_STROBE_T0] + k * fp[F_STROBE_T]
            theta = (tk - t0) / h
            if theta > 1.0 + _GRID_EPS:
                nxt = min(nxt, tk)
                break
            if k >= ip[I_STROBE_CAP]:
                return STOP_BUFFER_FULL
            _sample(theta, h, y0, y1, K, P, fp, ip[O_STROBE_Y] + k * n)
            fp[ip[O_STROBE_T] + k] = tk
            k += 1
        ip[I_STROBE_N] = k
    fp[F_NEXT] = nxt
    return 0


@njit
def _record_stats(ip, fp, system, t1, h, y1, given=False):
    """Accumulate max |.|, RMS (rectangle rule on the step end, weighted by h) and time <= 0; ``given``: the
    outputs at t1 are already in the recorder's buffer (the register kernel's, :func:`record_give_outputs`)."""
    n = ip[I_N]
    nm = ip[I_NM]
    fp[F_WIN_TIME] += h
    smax = ip[O_SMAX]
    ssq = ip[O_SSQ]
    for m in range(n):
        a = abs(y1[m])
        if a > fp[smax + m]:
            fp[smax + m] = a
        fp[ssq + m] += h * y1[m] * y1[m]
    if nm > 0:
        ob = ip[O_MBUF]
        if not given:
            outputs_of(system, t1, y1, fp[ob:ob + nm])
        nonpos = ip[O_SNONPOS]
        for m in range(nm):
            v = fp[ob + m]
            if abs(v) > fp[smax + n + m]:
                fp[smax + n + m] = abs(v)
            fp[ssq + n + m] += h * v * v
            if v <= 0.0:
                fp[nonpos + m] += h


@njit(inline="always")
def _in_window(fp, t1, h):
    """The step ending at t1 lies in the statistics window (its ends on the step grid to _GRID_EPS)."""
    return fp[F_WIN_T0] + _GRID_EPS * h < t1 <= fp[F_WIN_T1] + _GRID_EPS * h


@njit(inline="always")
def record(ostate, system, t0, h, y0, y1, K, P):
    """The general observer plug-in (module docstring); returns 0 or a stop code.

    ``ostate = (tag, ip, fp)``: all switches, counters and buffers live in one
    int64 and one float64 array.  The per-step path is a few comparisons;
    sampling and statistics run behind branches, only in the steps that need
    them (inlined too: :func:`_record_samples`).
    """
    ip = ostate[1]
    fp = ostate[2]
    t1 = t0 + h
    given = ip[I_GIVEN] != 0  # outputs handed over for this step (record_give_outputs): consumed here, whatever
    ip[I_GIVEN] = 0           # the step does next, so that none outlives its step
    bound = fp[F_BOUND]
    for m in range(min(y1.shape[0], int(fp[F_NBOUND]))):
        if abs(y1[m]) > bound:
            return STOP_DIVERGED
    if fp[F_NEXT] <= t1 + _GRID_EPS * h:
        code = _record_samples(ip, fp, system, t0, h, y0, y1, K, P)
        if code != 0:
            return code
    if _in_window(fp, t1, h):
        _record_stats(ip, fp, system, t1, h, y1, given)
    return 0


RECORD = register_observer("record", record)


@njit(inline="always")
def record_dense(ostate, t0, h):
    """True if :func:`record`'s step from t0 by h [s] samples (by dense output, reading the stages)."""
    return ostate[2][F_NEXT] <= t0 + h + _GRID_EPS * h


register_dense_steps(RECORD, record_dense)


@njit(inline="always")
def record_wants_outputs(ostate, t0, h):
    """True if :func:`record`'s step from t0 by h [s] accumulates the outputs' window statistics."""
    return ostate[1][I_NM] > 0 and _in_window(ostate[2], t0 + h, h)


@njit(inline="always")
def record_give_outputs(ostate, values):
    """The outputs at the step's end, computed by the register kernel, for the step's statistics (a tuple of the
    monitored channels; a recorder that monitors another count computes its own)."""
    ip = ostate[1]
    fp = ostate[2]
    nm = ip[I_NM]
    if nm != len(values):
        return
    ob = ip[O_MBUF]
    for m in range(nm):
        fp[ob + m] = values[m]
    ip[I_GIVEN] = 1


register_given_outputs(RECORD, record_wants_outputs, record_give_outputs)


@dataclass
class Recorder:
    """Allocates and reads back the state tuple of :func:`record`.

    Parameters
    ----------
    n_states, n_monitor : int
        State dimension and number of monitored output channels.
    traj_t0, traj_dt : float [s] or None
        Output grid of the trajectory; ``traj_dt=None`` keeps no trajectory.
    traj_count : int
        Samples to allocate.
    strobe_t0, strobe_period : float [s] or None
        Stroboscopic sampling; ``strobe_period=None`` keeps none.
    strobe_count : int
    window : (float, float) [s] or None
        Window of the running statistics; None keeps none.
    bound : float
        Divergence bound on |state|.
    bound_states : int or None
        How many leading states the bound applies to (None: all); a controlled loop bounds the car's
        states only, not its actuator forces [N].
    """

    n_states: int
    n_monitor: int = 0
    traj_t0: float = 0.0
    traj_dt: float | None = None
    traj_count: int = 0
    strobe_t0: float = 0.0
    strobe_period: float | None = None
    strobe_count: int = 0
    window: tuple[float, float] | None = None
    bound: float = math.inf
    bound_states: int | None = None

    def __post_init__(self) -> None:
        n, nm = self.n_states, self.n_monitor
        nt = self.traj_count if self.traj_dt is not None else 0
        ns = self.strobe_count if self.strobe_period is not None else 0
        ip = np.zeros(I_SIZE, dtype=np.int64)
        sizes = ((O_TRAJ_T, nt), (O_TRAJ_Y, nt * n), (O_TRAJ_M, nt * nm), (O_STROBE_T, ns), (O_STROBE_Y, ns * n),
                 (O_SMAX, n + nm), (O_SSQ, n + nm), (O_SNONPOS, nm), (O_YBUF, n), (O_MBUF, nm))
        offset = F_SIZE
        for slot, size in sizes:
            ip[slot] = offset
            offset += size
        fp = np.zeros(offset)
        ip[I_N], ip[I_NM] = n, nm
        if self.traj_dt is not None:
            ip[I_TRAJ], ip[I_TRAJ_CAP] = 1, nt
            fp[F_TRAJ_T0], fp[F_TRAJ_DT] = self.traj_t0, self.traj_dt
        if self.strobe_period is not None:
            ip[I_STROBE], ip[I_STROBE_CAP] = 1, ns
            fp[F_STROBE_T0], fp[F_STROBE_T] = self.strobe_t0, self.strobe_period
        fp[F_WIN_T0], fp[F_WIN_T1] = self.window if self.window is not None else (math.inf, -math.inf)
        fp[F_BOUND] = self.bound
        fp[F_NBOUND] = n if self.bound_states is None else min(int(self.bound_states), n)
        starts = [self.traj_t0] * (self.traj_dt is not None) + [self.strobe_t0] * (self.strobe_period is not None)
        fp[F_NEXT] = min(starts, default=math.inf)
        self.ip, self.fp = ip, fp

    def _block(self, slot: int, rows: int, cols: int | None = None) -> np.ndarray:
        start = int(self.ip[slot])
        if cols is None:
            return self.fp[start:start + rows]
        return self.fp[start:start + rows * cols].reshape(rows, cols)

    def stacked(self, strobe_period, window_start, window_end) -> tuple[np.ndarray, np.ndarray]:
        """(IP, FP): this recorder's integer and float blocks repeated for N ensemble members, each member's
        stroboscopic period [s] and statistics window [s] set (strobe from t = 0; arrays of N).  A member's
        blocks, set into a recorder (``ip``, ``fp``), read back as its own."""
        strobe_period = np.asarray(strobe_period, dtype=float)
        n = strobe_period.shape[0]
        ip = np.tile(self.ip, (n, 1))
        fp = np.tile(self.fp, (n, 1))
        fp[:, F_STROBE_T0] = 0.0
        fp[:, F_STROBE_T] = strobe_period
        fp[:, F_WIN_T0] = window_start
        fp[:, F_WIN_T1] = window_end
        fp[:, F_NEXT] = 0.0
        return ip, fp

    @property
    def state(self) -> tuple:
        return (RECORD.tag, self.ip, self.fp)

    def trajectory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, states, monitored outputs) kept so far (views into the buffer)."""
        k = int(self.ip[I_TRAJ_N])
        return (self._block(O_TRAJ_T, k), self._block(O_TRAJ_Y, k, self.n_states),
                self._block(O_TRAJ_M, k, self.n_monitor))

    def strobe(self) -> tuple[np.ndarray, np.ndarray]:
        k = int(self.ip[I_STROBE_N])
        return self._block(O_STROBE_T, k), self._block(O_STROBE_Y, k, self.n_states)

    def window_stats(self) -> dict[str, np.ndarray | float]:
        """max |.|, RMS of states then monitored outputs, time <= 0 of monitored outputs, window time [s]."""
        span = float(self.fp[F_WIN_TIME])
        m = self.n_states + self.n_monitor
        ssq = self._block(O_SSQ, m)
        rms = np.sqrt(ssq / span) if span > 0 else np.full(m, np.nan)
        return {"max_abs": self._block(O_SMAX, m).copy(), "rms": rms,
                "nonpositive_time": self._block(O_SNONPOS, self.n_monitor).copy(), "time": span}
